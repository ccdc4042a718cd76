"""Greedy joint-space shortcutting of a planned path with the planner's own validity checker.

OMPL's simplifier shortcuts between random pairs of points and converges on long
LBKPIECE1 paths well above their shortest homotopic length (MotionBenchMaker cage: 6-23 rad
after its 1 s; docs/plan.md). This is the classic deterministic pass instead: the path
(P, n) is first resampled so that consecutive waypoints are at most ``step`` apart
(Euclidean, rad; the original waypoints kept), then from the start the farthest waypoint
``j`` reachable by one valid straight segment ``q_i -> q_j`` (:meth:`Validity.motion`, at the
checker's resolution) is kept and the pass continues from it::

    i_0 = 0,   i_{k+1} = max { j > i_k : motion(q_{i_k}, q_j) }

and passes repeat while the length drops by more than 1 %. The triangle inequality makes
every pass no longer than its input; a result that the final check at the resolution does
not accept (a short piece of a valid segment sampled at other points) is dropped for the
input path, so the output is valid whenever the input is.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from pbds.errors import DomainError, ShapeError

__all__ = ["length", "resample", "shortcut"]


def length(path: np.ndarray) -> float:
    """Joint-space length sum_i |q_{i+1} - q_i| (rad, Euclidean) of a path (P, n)."""
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def resample(path: np.ndarray, step: float) -> np.ndarray:
    """The path (P, n) with every segment split into ceil(|q_{i+1} - q_i| / step) equal
    pieces (M, n), M >= P, its waypoints kept."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        m = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        s = np.arange(1, m)[:, None] / m
        out += [a + s * (b - a), b[None]]
    return np.concatenate(out)


def _pass(validity: Any, P: np.ndarray) -> np.ndarray:
    out, i, last = [P[0]], 0, len(P) - 1
    while i < last:
        j = last
        while j > i + 1 and not validity.motion(P[i], P[j]):
            j -= 1
        out.append(P[j])
        i = j
    return np.stack(out)


def shortcut(validity: Any, path: Any, step: float = 0.25, passes: int = 3) -> np.ndarray:
    """The greedy shortcut (module docstring) of ``path`` (P, n) under ``validity`` (a
    :class:`pbds.plan.validity.Validity`): a path (Q, n) with the same endpoints, no longer
    than ``path``, valid at the checker's resolution when ``path`` is."""
    if not (np.isfinite(step) and step > 0):
        raise DomainError(f"shortcut step must be finite and > 0, got {step}")
    path = np.asarray(path, np.float64)
    if path.ndim != 2 or len(path) < 2:
        raise ShapeError(f"path must have shape (P >= 2, n), got {path.shape}")
    best = path
    for _ in range(passes):
        new = _pass(validity, resample(best, step))
        if length(new) > 0.99 * length(best):
            if length(new) < length(best):
                best = new
            break
        best = new
    if best is path or not np.all(validity.path(best) > 0):
        return path
    return best
