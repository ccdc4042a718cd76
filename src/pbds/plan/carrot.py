r"""How far ahead of the progress a tracker's carrot may be, per point of a path.

A tracker (:mod:`pbds.plan.track`) pulls the arm towards the carrot ``q(sigma + reach)``, and
the arm moves roughly along the chord from where it is towards it, not along the path: where
the path bends round an obstacle, a long reach cuts the corner (measured on MotionBenchMaker:
a grasp whose plan keeps every sphere 3 cm from a shelf board in its last 0.4 rad; the carrot
at the goal pulled a finger sphere to 1.4 mm of the board, where its barrier held the arm
0.12 rad short). :func:`reach_path` sets the reach from two rules on samples of the path every
``h`` = 0.05 rad (the host sphere model, :class:`pbds.plan.host.HostClearance`):

- *room* (where the path has it, a longer reach): ``reach_0(sigma) = lookahead + extra *
  clip((c(sigma) - c_0) / (c_1 - c_0), 0, 1)``, with ``c(sigma)`` the smallest robot-to-world
  distance along the path over ``[sigma, sigma + lookahead + extra]``, ``c_0`` = 1.5 cm,
  ``c_1`` = 5 cm;
- *chord* (where the path bends near the world, a shorter one): the largest ``l`` of the grid
  ``shortest, shortest + 0.1, ... <= reach_0(sigma)`` such that for every grid value up to
  it, every point of the chord ``q(sigma) + f (q(sigma + l) - q(sigma))`` (every 0.1 rad)
  keeps each robot sphere s as far from the world as the path does at the matched arc length,
  up to c_0: ``d_s(chord(f)) >= min(d_s(q(sigma + f l)), c_0) - 1 mm``. A chord along one
  segment of the path is the path itself and is not checked.

The reach is stored as the path's ``lead`` (``reach - lookahead``, negative where the chord
rule shortens it) on knots inserted along the path's segments (the geometry is unchanged),
each knot the smallest reach within a knot spacing of it, so the interpolated reach never
exceeds the sampled one by more than a spacing's variation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.plan.path import JointPath

__all__ = ["reach_path"]

_H = 0.05  # rad: the sampling of the path
_STEP = 0.1  # rad: the reach grid and the chord's sampling
_C0, _C1, _TOL = 0.015, 0.05, 0.001  # m


def _interp(u: np.ndarray, s: np.ndarray, W: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(u, s, W[:, j]) for j in range(W.shape[1])], axis=-1)


def _knots(W: np.ndarray, s: np.ndarray, capacity: int) -> np.ndarray:
    """The waypoints W (m, n) with points inserted along their segments, at most ``capacity``
    in all (spacing >= 0.1 rad); the path's geometry is unchanged."""
    spare = capacity - len(W)
    L = s[-1]
    if spare <= 0 or L <= 0:
        return W
    h = max(L / spare, _STEP)
    out = [W[:1]]
    for i in range(len(W) - 1):
        k = int(np.floor((s[i + 1] - s[i]) / h))
        f = np.arange(1, k + 1)[:, None] / (k + 1)
        out.append(W[i] + f * (W[i + 1] - W[i]))
        out.append(W[i + 1 : i + 2])
    return np.concatenate(out)  # sum_i floor(len_i / h) <= L / h <= spare


def reach_path(
    model: Any,
    waypoints: Any,
    capacity: int,
    lookahead: float,
    extra: float,
    shortest: float,
) -> JointPath:
    """The compiled path through ``waypoints`` (m, n) with the carrot's reach of the module
    docstring as its lead; ``model`` a :class:`pbds.plan.host.HostClearance` of the world;
    ``shortest`` >= lookahead: no chord rule; ``extra`` 0: no room rule."""
    path = JointPath.of(waypoints, capacity)
    L = float(path.length)
    if L <= 0 or (extra <= 0 and shortest >= lookahead):
        return path
    W = path.waypoints()
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))]
    u = np.linspace(0.0, L, max(int(np.ceil(L / _H)), 1) + 1)
    Cs = model.sphere_clearance(_interp(u, s, W))  # (N, S)
    c = Cs.min(1)
    span = int(np.ceil((lookahead + extra) / _H))
    ahead = np.array([c[i : i + span + 1].min() for i in range(len(c))])
    reach = lookahead + extra * np.clip((ahead - _C0) / (_C1 - _C0), 0.0, 1.0)
    if shortest < lookahead:
        reach = _chord_reach(model, W, s, u, Cs, reach, shortest)
    K = _knots(W, s, capacity)
    out = JointPath.of(K, capacity)
    sk = np.asarray(out.s)
    gap = np.max(np.diff(np.r_[0.0, np.unique(sk)]), initial=_H)
    lead = np.array([reach[np.abs(u - x) <= gap].min(initial=reach[-1]) for x in sk])
    return out.with_lead(lead - lookahead)


def _chord_reach(model, W, s, u, Cs, reach, shortest):
    """The chord rule of the module docstring on the samples u (N,) with the room rule's
    ``reach`` (N,) as the upper bound; Cs (N, S) the path's per-sphere clearances."""
    L = s[-1]
    grid = np.arange(shortest, float(reach.max()) + 1e-9, _STEP)
    corners = s[1:-1]  # a chord within one segment is the path itself
    jobs, points = [], []
    for i, ui in enumerate(u):
        for g, ell in enumerate(grid):
            if ell > reach[i] + 1e-9:
                break
            end = min(ui + ell, L)
            if not np.any((corners > ui + 1e-9) & (corners < end - 1e-9)):
                continue
            J = max(int(np.ceil((end - ui) / _STEP)), 2)
            f = np.arange(1, J) / J
            a, b = _interp(np.array([ui, end]), s, W)
            jobs.append((i, g, len(points), len(f), ui + f * (end - ui)))
            points.append(a + f[:, None] * (b - a))
    if not jobs:
        return reach
    P = np.concatenate(points)
    Cc = model.sphere_clearance(P)  # (M, S)
    ok = np.ones((len(u), len(grid)), bool)
    for i, g, start, n, arcs in jobs:
        j = np.clip(np.rint(arcs / _H).astype(int), 0, len(u) - 1)
        want = np.minimum(Cs[j], _C0) - _TOL
        ok[i, g] = bool(np.all(Cc[start : start + n] >= want))
    out = reach.copy()
    for i in range(len(u)):
        fits = int(np.sum(grid <= reach[i] + 1e-9))  # grid ascending: a prefix fits
        good = np.cumprod(ok[i, :fits]).astype(bool)  # every grid value up to it fits
        if fits and not good.all():
            out[i] = grid[:fits][good].max() if good.any() else shortest
    return out
