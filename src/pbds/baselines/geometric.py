"""Geometric consistency test of Fig. 5a/b: one policy, three chart schemes on S^2.

The scene (Sec. IV-A, Table I without obstacles): on the unit sphere, an attractor on the
ambient distance to the goal (1, -1, -1)/sqrt 3 with Phi = y^2 and a damping task on S^2 with
gain 4 (metric: the identity of R^3); start (-1, 1, 1)/sqrt 3 with the velocity (2, 1, 1)
projected onto the tangent plane; T = 15 s, dt = 0.01. The trajectory is rolled out with the
robot chart (and the charts of the damping task, which follow it) always ``"south"``, always
``"north"``, or switching by hemisphere (``"switch"``). A geometrically consistent policy gives
the same curve each time.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import combinations
from typing import Any

import numpy as np

from pbds import manifolds, maps, tasks
from pbds.policy import Policy
from pbds.rollout import Trajectory, rollout

__all__ = ["CHART_SCHEMES", "FIG5_GOAL", "FIG5_START", "consistency", "fig5_start", "fig5_tasks"]

FIG5_GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3.0)
FIG5_START = np.array([-1.0, 1.0, 1.0]) / np.sqrt(3.0)
CHART_SCHEMES = ("south", "north", "switch")
"""Colours in the figures: red, blue, purple (as in the paper)."""


def _square(y):
    return y[0] ** 2


def fig5_tasks(goal: Any = FIG5_GOAL, damping: float = 4.0) -> list[tasks.Task]:
    """The attractor (Phi = y^2 on |x - goal|) and damping (gain 4) tasks on S^2."""
    S2 = manifolds.Sphere(2)
    return [
        tasks.Attractor(maps.DistanceToPoint(np.asarray(goal, float)), potential=_square),
        tasks.Damping(maps.Identity(S2), gain=damping),
    ]


def fig5_start() -> tuple[np.ndarray, np.ndarray]:
    """(x0, v0): the start and (2, 1, 1) projected onto its tangent plane."""
    x0 = FIG5_START
    v = np.array([2.0, 1.0, 1.0])
    return x0.copy(), v - (v @ x0) * x0


def _framework(framework: Any) -> tuple[str, Callable[..., Any]]:
    if isinstance(framework, str):
        key = framework.lower()
        if key == "pbds":
            return "PBDS", Policy
        if key in ("rmpflow", "gds", "rmp"):
            from pbds.baselines.rmpflow import RMPflow

            return "RMPflow", RMPflow
        raise ValueError(f"framework must be 'pbds' or 'rmpflow', got {framework!r}")
    return getattr(framework, "__name__", type(framework).__name__), framework


def consistency(
    framework: Any = "pbds",
    duration: float = 15.0,
    dt: float = 0.01,
    schemes: tuple[str, ...] = CHART_SCHEMES,
) -> dict[str, Any]:
    """Run the Fig. 5 scene under each chart scheme.

    ``framework``: ``"pbds"``, ``"rmpflow"`` or a constructor ``(manifold, tasks) -> policy``.
    Returns a dict with ``trajectories`` (scheme -> Trajectory), ``summed_distance`` (sum over
    samples and over the pairs of schemes of |x_a(t_k) - x_b(t_k)|), ``pairwise`` (the same per
    pair), ``final_error`` (scheme -> distance of the last sample to the goal), ``goal``,
    ``start``, ``v0``, ``framework``, ``duration``, ``dt``.
    """
    name, make = _framework(framework)
    policy = make(manifolds.Sphere(2), fig5_tasks())
    x0, v0 = fig5_start()
    trajs: dict[str, Trajectory] = {
        s: rollout(policy, x0, v0, duration, dt, charts=s) for s in schemes
    }
    pairwise = {
        f"{a}-{b}": float(np.linalg.norm(trajs[a].x - trajs[b].x, axis=1).sum())
        for a, b in combinations(schemes, 2)
    }
    return {
        "framework": name,
        "trajectories": trajs,
        "summed_distance": float(sum(pairwise.values())),
        "pairwise": pairwise,
        "final_error": {s: float(np.linalg.norm(t.x[-1] - FIG5_GOAL)) for s, t in trajs.items()},
        "goal": FIG5_GOAL.copy(),
        "start": x0,
        "v0": v0,
        "duration": float(duration),
        "dt": float(dt),
    }
