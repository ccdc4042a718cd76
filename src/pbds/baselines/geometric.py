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

from pbds import manifolds, paper, tasks
from pbds.paper import FIG5_GOAL, FIG5_START
from pbds.policy import Policy
from pbds.rollout import Trajectory, rollout

__all__ = ["CHART_SCHEMES", "FIG5_GOAL", "FIG5_START", "consistency", "fig5_start", "fig5_tasks"]

CHART_SCHEMES = ("south", "north", "switch")
"""Colours in the figures: red, blue, purple (as in the paper)."""


def fig5_tasks(
    goal: Any = FIG5_GOAL, damping: float = 4.0, formulation: str | paper.Formulation = "default"
) -> list[tasks.Task]:
    """The attractor (Phi = y^2 on |x - goal|) and damping (gain 4) tasks on S^2
    (``pbds.paper.table1_tasks`` without obstacles; ``formulation="paper"``: the exact
    distance to the goal)."""
    return paper.table1_tasks(formulation, obstacles=False, goal=goal, damping=damping)


def fig5_start() -> tuple[np.ndarray, np.ndarray]:
    """(x0, v0): the start and (2, 1, 1) projected onto its tangent plane."""
    return FIG5_START.copy(), paper.fig5_start_velocity()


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
    formulation: str | paper.Formulation = "default",
) -> dict[str, Any]:
    """Run the Fig. 5 scene under each chart scheme.

    ``framework``: ``"pbds"``, ``"rmpflow"`` or a constructor ``(manifold, tasks) -> policy``.
    Returns a dict with ``trajectories`` (scheme -> Trajectory), ``summed_distance`` (sum over
    samples and over the pairs of schemes of |x_a(t_k) - x_b(t_k)|), ``pairwise`` (the same per
    pair), ``final_error`` (scheme -> distance of the last sample to the goal), ``goal``,
    ``start``, ``v0``, ``framework``, ``duration``, ``dt``, ``formulation`` (its name;
    ``"paper"``: the exact goal distance of Table I, see ``pbds.paper``).
    """
    name, make = _framework(framework)
    policy = make(manifolds.Sphere(2), fig5_tasks(formulation=formulation))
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
        "formulation": paper.resolve(formulation).name,
    }
