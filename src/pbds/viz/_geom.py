"""Small geometry helpers of the S^2 figures and pages (NumPy only)."""

from __future__ import annotations

from typing import Any

import numpy as np


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal vectors spanning the plane orthogonal to the unit vector ``n``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = unit(a - (a @ n) * n)
    return e1, np.cross(n, e1)


def cap(center: Any, radius: float) -> tuple[np.ndarray, float] | None:
    """Axis and angular radius [rad] of {x in S^2 : |x - c| <= r}; None if empty.

    |x - c|^2 = 1 + |c|^2 - 2 x.c, so the set is the cap x.c_hat >= h with
    h = (1 + |c|^2 - r^2) / (2 |c|); an angular radius of pi means the whole sphere.
    """
    c = np.asarray(center, dtype=float).reshape(3)
    r = float(radius)
    d = float(np.linalg.norm(c))
    if d < 1e-12:
        return (np.array([0.0, 0.0, 1.0]), np.pi) if r >= 1.0 else None
    h = (1.0 + d * d - r * r) / (2.0 * d)
    if h >= 1.0:
        return None
    return c / d, float(np.arccos(max(h, -1.0)))


def cap_boundary(center: Any, radius: float, n: int = 181) -> np.ndarray | None:
    """(n, 3) points of the circle where the ball (centre, radius) meets the unit sphere.

    None when the ball misses the sphere (or swallows it whole).
    """
    cp = cap(center, radius)
    if cp is None or cp[1] >= np.pi:
        return None
    axis, alpha = cp
    e1, e2 = tangent_basis(axis)
    phi = np.linspace(0.0, 2.0 * np.pi, n)
    ring = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    return np.cos(alpha) * axis + np.sin(alpha) * ring


def cap_grid(axis: np.ndarray, alpha: float, n_r: int, n_phi: int) -> np.ndarray:
    """(n_r, n_phi, 3) points of a polar grid over the cap (ring 0 is the cap centre)."""
    e1, e2 = tangent_basis(axis)
    s = np.linspace(0.0, alpha, n_r)[:, None, None]
    phi = np.linspace(0.0, 2.0 * np.pi, n_phi)[None, :, None]
    ring = np.cos(phi) * e1 + np.sin(phi) * e2
    return np.cos(s) * axis + np.sin(s) * ring


def start_direction_angles(trajs: Any) -> np.ndarray:
    """(B,) angle in [0, 360) degrees of each trajectory's initial direction.

    The direction is the first step ``x[1] - x[0]`` (when all trajectories share a start) or
    the offset of the start from the mean start, measured in a fixed basis of the tangent
    plane at the mean start.
    """
    x = np.asarray(trajs, dtype=float)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"trajs: expected shape (B, N, 3), got {x.shape}")
    s0 = x[:, 0]
    base = unit(s0.mean(axis=0))
    if np.linalg.norm(base) == 0:
        base = np.array([0.0, 0.0, 1.0])
    spread = np.linalg.norm(s0 - s0.mean(axis=0), axis=1).max()
    d = s0 - s0.mean(axis=0) if spread > 1e-6 else x[:, min(1, x.shape[1] - 1)] - s0
    e1, e2 = tangent_basis(base)
    return np.degrees(np.arctan2(d @ e2, d @ e1)) % 360.0


def view_angles(points: list[np.ndarray]) -> tuple[float, float]:
    """(elevation, azimuth) [deg] of a camera looking at the mean direction of ``points``."""
    m = unit(sum(unit(np.asarray(p, float).reshape(3)) for p in points))
    if np.linalg.norm(m) == 0:
        m = np.array([1.0, 0.0, 0.3])
    elev = float(np.clip(np.degrees(np.arcsin(np.clip(m[2], -1, 1))), -25.0, 60.0))
    return elev, float(np.degrees(np.arctan2(m[1], m[0])))


def view_direction(
    start: Any, goal: Any, extra: list[np.ndarray] | tuple = (), tilt: float = 30.0
) -> np.ndarray:
    """Unit direction (3,) from the sphere's centre to a camera for a scene from ``start``
    to ``goal`` on the unit sphere.

    Their bisector when it is well defined (both then face the camera). For (nearly)
    antipodal points, as in Fig. 5, no view shows both in front, and the bisector is
    undefined (it used to put the start on the hidden back): the camera then looks from the
    side of the start-goal axis, turned ``tilt`` degrees towards the start, so the start and
    the departing trajectories face it and the goal lies behind, seen through the sphere.
    Of the side views it takes the one that shows most of the ``extra`` points (e.g.
    trajectory samples), at an elevation in [-10, 45] deg where possible.
    """
    s = unit(np.asarray(start, float).reshape(3))
    g = unit(np.asarray(goal, float).reshape(3))
    m = s + g
    if np.linalg.norm(m) > 0.5:
        return unit(m)
    axis = unit(s - g)
    e1, e2 = tangent_basis(axis)
    phi = np.radians(np.arange(0.0, 360.0, 2.5))
    side = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    tau = np.radians(tilt)
    cand = np.cos(tau) * side + np.sin(tau) * axis
    pts = np.array([np.asarray(p, float).reshape(3) for p in extra]).reshape(-1, 3)
    shown = (pts @ cand.T > 0).mean(axis=0) if len(pts) else np.zeros(len(cand))
    elev = np.degrees(np.arcsin(np.clip(cand[:, 2], -1.0, 1.0)))
    penalty = np.maximum(elev - 45.0, 0.0) + np.maximum(-10.0 - elev, 0.0)
    score = shown - penalty / 30.0 + 1e-3 * cand[:, 2]
    return cand[int(np.argmax(score))]


def direction_angles(d: np.ndarray) -> tuple[float, float]:
    """(elevation, azimuth) [deg] of a unit direction."""
    d = unit(np.asarray(d, float).reshape(3))
    return (
        float(np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0)))),
        float(np.degrees(np.arctan2(d[1], d[0]))),
    )
