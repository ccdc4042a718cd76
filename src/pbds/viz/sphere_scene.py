"""Bodies and camera of an S^2 scene for :func:`pbds.viz.web.scene_page`: the unit sphere,
obstacle caps with their rims, start and goal markers, trails growing with time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pbds.viz import _geom, _style

__all__ = ["sphere_scene_bodies", "sphere_scene_camera"]


def _cap_mesh(axis: np.ndarray, alpha: float, lift: float) -> tuple[np.ndarray, np.ndarray]:
    n_r = max(4, int(np.ceil(alpha / 0.06)) + 1)
    n_phi = 48
    g = lift * _geom.cap_grid(axis, alpha, n_r, n_phi + 1)[:, :n_phi]  # drop the repeat
    v = np.vstack([g[0, :1], g[1:].reshape(-1, 3)])
    faces = []
    ring = lambda i, j: 1 + (i - 1) * n_phi + (j % n_phi)  # noqa: E731
    for j in range(n_phi):
        faces.append((0, ring(1, j), ring(1, j + 1)))
    for i in range(1, n_r - 1):
        for j in range(n_phi):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1)
            faces += [(a, c, d), (a, d, b)]
    return v, np.array(faces, dtype=np.int64)


def sphere_scene_bodies(
    trajs: Mapping[str, Any] | Any,
    start: Any = None,
    goal: Any = None,
    obstacles: Sequence[tuple[Any, float]] | None = None,
    colors: Mapping[str, Any] | None = None,
    *,
    show_balls: bool = False,
    marker_radius: float = 0.03,
    width: float = 2.5,
) -> list[dict[str, Any]]:
    """Bodies of an S^2 scene for :func:`scene_page`: the unit sphere, the obstacle caps
    (where each ball meets the sphere, with its boundary circle), start and goal markers,
    and per trajectory a trail growing with time and a moving dot.

    Args:
        trajs: name -> (N, 3) trajectory, or a (B, N, 3) / (N, 3) array (more than 12
            trajectories are coloured by initial direction, as in Fig. 5c). Every trajectory
            needs one point per frame of the page's ``times``.
        start, goal: (3,) points (cyan and green markers).
        obstacles: ``(centre (3,), radius)`` balls of R^3.
        colors: name -> colour; the names ``south``/``north``/``switch`` default to the
            paper's red/blue/purple.
        show_balls: also draw the obstacle balls themselves, translucent.

    Use :func:`sphere_scene_camera` for a view that faces the start and goal.
    """
    if isinstance(trajs, Mapping):
        named = {str(k): np.asarray(v, dtype=float).reshape(-1, 3) for k, v in trajs.items()}
    else:
        a = np.asarray(trajs, dtype=float)
        a = a.reshape(-1, *a.shape[-2:])
        named = {f"trajectory {i}": a[i] for i in range(len(a))}
    bodies: list[dict[str, Any]] = [
        {
            "name": "S2",
            "kind": "sphere",
            "radius": 1.0,
            "resolution": 4,
            "color": "#d5dde6",
            "label": "S² (unit sphere)",
        }
    ]
    for j, (centre, radius) in enumerate(obstacles or []):
        cp = _geom.cap(centre, radius)
        label = "obstacle (ball ∩ S²)"
        if cp is not None:
            v, f = _cap_mesh(cp[0], min(cp[1], np.pi), 1.002)
            bodies.append(
                {
                    "name": f"obstacle{j} cap",
                    "kind": "mesh",
                    "vertices": v,
                    "faces": f,
                    "color": _style.OBSTACLE_COLOR,
                    "label": label,
                }
            )
            ring = _geom.cap_boundary(centre, radius)
            if ring is not None:
                bodies.append(
                    {
                        "name": f"obstacle{j} rim",
                        "kind": "line",
                        "points": 1.004 * ring,
                        "color": "#111111",
                        "width": 1.5,
                        "legend": False,
                    }
                )
        if show_balls:
            bodies.append(
                {
                    "name": f"obstacle{j}",
                    "kind": "sphere",
                    "radius": float(radius),
                    "resolution": 3,
                    "position": np.asarray(centre, float).reshape(3),
                    "color": "#8a8a8a",
                    "opacity": 0.3,
                    "label": "obstacle ball",
                }
            )
    many = len(named) > 12
    if many:
        stack = np.stack(list(named.values()))
        hues = _style.hue_colors(_geom.start_direction_angles(stack))
    for i, (name, x) in enumerate(named.items()):
        col = hues[i] if many else _style.color_for(name, i, dict(colors) if colors else None)
        bodies.append(
            {
                "name": name,
                "kind": "line",
                "points": 1.004 * x,
                "reveal": True,
                "width": width if not many else 1.5,
                "color": col,
                "label": f"{len(named)} trajectories (colour: initial direction)" if many else name,
            }
        )
        bodies.append(
            {
                "name": f"{name} (now)",
                "kind": "sphere",
                "radius": marker_radius * (0.6 if many else 1.0),
                "resolution": 1,
                "positions": x,
                "color": col,
                "legend": False,
            }
        )
    for key, point, col in (
        ("start", start, _style.START_COLOR),
        ("goal", goal, _style.GOAL_COLOR),
    ):
        if point is not None:
            bodies.append(
                {
                    "name": key,
                    "kind": "sphere",
                    "radius": 1.4 * marker_radius,
                    "resolution": 2,
                    "position": _geom.unit(np.asarray(point, float)),
                    "color": col,
                    "label": key,
                }
            )
    return bodies


def sphere_scene_camera(start: Any, goal: Any, *more: Any) -> dict[str, Any]:
    """Camera for :func:`scene_page` that sees the start and the goal on the unit sphere
    (``pbds.viz._geom.view_direction``: their bisector, or for antipodal points a side view
    turned towards the start and the most of the ``more`` points), framing the sphere."""
    d = _geom.view_direction(start, goal, [np.asarray(p, float) for p in more])
    elev, azim = _geom.direction_angles(d)
    return {"azimuth": azim, "elevation": elev, "target": [0.0, 0.0, 0.0]}
