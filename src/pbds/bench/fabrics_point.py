"""Optimization Fabrics reference timing for the planar scene of ``pbds bench perf``.

Standalone: run it with the Python of a venv that has the ``fabrics`` package (0.10), e.g.

    /tmp/fabrics_venv/bin/python src/pbds/bench/fabrics_point.py N

It imports only fabrics (and its dependencies), numpy and the standard library -- never pbds
or jax. It builds a ``ParameterizedFabricPlanner`` for a 2-D point robot (the package's own
planar point forward kinematics, so no URDF is needed) with the default fabric configuration
(``FabricPlannerConfig()``: speed-controlled forcing, default attractor, collision geometry /
Finsler structure and damper), one static goal at (4, 1) and three spherical obstacles, then
times ``planner.compute_action`` (the CasADi ``Function`` evaluation path, no C code
generation) at x = (0, 0), xdot = (0.5, 0.1).

The last line of stdout is a JSON object {"median_us", "p10_us", "p90_us", "calls"}; build
messages and a one-line sanity check of the action go to stderr.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
import time

import numpy as np
from fabrics.planner.parameterized_planner import ParameterizedFabricPlanner
from forwardkinematics.planarFks.point_fk import PointFk
from mpscenes.goals.goal_composition import GoalComposition

GOAL = [4.0, 1.0]
CENTRES = [[1.0, 0.5], [2.0, -1.0], [2.5, 1.5]]
RADII = [0.4, 0.5, 0.3]
# The pbds scene is a true point (distance to the circle itself); fabrics needs a body radius
# parameter for the collision link, so it is set to zero.
BODY_RADIUS = 0.0
COLLISION_LINK = 1  # PointFk: link 0 is the origin, any link > 0 is the point q itself
WARMUP = 20


def build_planner() -> tuple[ParameterizedFabricPlanner, GoalComposition]:
    goal = GoalComposition(
        name="goal",
        content_dict={
            "subgoal0": {
                "weight": 1.0,
                "is_primary_goal": True,
                "indices": [0, 1],
                "parent_link": 0,
                "child_link": COLLISION_LINK,
                "desired_position": GOAL,
                "epsilon": 0.02,
                "type": "staticSubGoal",
            }
        },
    )
    planner = ParameterizedFabricPlanner(2, PointFk())  # default FabricPlannerConfig
    planner.set_components(
        collision_links=[COLLISION_LINK],
        goal=goal,
        number_obstacles=len(RADII),
    )
    planner.concretize()  # mode='acc': the action is the joint acceleration
    return planner, goal


def arguments(goal: GoalComposition) -> dict:
    sub_goal = goal.sub_goals()[0]
    args = {
        "q": np.array([0.0, 0.0]),
        "qdot": np.array([0.5, 0.1]),
        "x_goal_0": np.asarray(sub_goal.position(), dtype=float),
        "weight_goal_0": float(sub_goal.weight()),
        f"radius_body_{COLLISION_LINK}": BODY_RADIUS,
    }
    for i, (c, r) in enumerate(zip(CENTRES, RADII, strict=True)):
        args[f"x_obst_{i}"] = np.asarray(c, dtype=float)
        args[f"radius_obst_{i}"] = float(r)
    return args


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    logging.basicConfig(stream=sys.stderr, level=logging.ERROR)
    t_build = time.perf_counter()
    with contextlib.redirect_stdout(sys.stderr):  # the planner prints while building
        planner, goal = build_planner()
    t_build = time.perf_counter() - t_build
    args = arguments(goal)

    for _ in range(WARMUP):
        action = planner.compute_action(**args)
    ts = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        planner.compute_action(**args)
        ts.append((time.perf_counter_ns() - t0) / 1e3)

    print(
        f"fabrics point: build {t_build:.2f} s, action at x=(0,0) xdot=(0.5,0.1): "
        f"{np.array2string(np.asarray(action), precision=6)}",
        file=sys.stderr,
    )
    print(
        json.dumps(
            {
                "median_us": float(np.median(ts)),
                "p10_us": float(np.percentile(ts, 10)),
                "p90_us": float(np.percentile(ts, 90)),
                "calls": n,
            }
        )
    )


if __name__ == "__main__":
    main()
