"""Optimization Fabrics reference timing for a 7-DoF Panda: goal + 3 spheres + joint limits.

Standalone: run it with the Python of a venv that has the ``fabrics`` package (0.10), e.g.

    /tmp/fabrics_venv/bin/python src/pbds/bench/fabrics_panda.py N [URDF]

It imports only fabrics (and its dependencies), numpy and the standard library -- never pbds
or jax. Neither fabrics, forwardkinematics nor any other package of that venv ships a Panda
URDF, so by default it reads the kinematics-only Panda URDF kept with the pbds tests
(``tests/data/panda.urdf``, as a plain file); another URDF path may be given as the second
argument.

The planner is a ``ParameterizedFabricPlanner`` with the default fabric configuration
(``FabricPlannerConfig()``: speed-controlled forcing, default attractor, collision and limit
geometries / Finsler structures, damper), built with ``set_components``:

- a static 3-D position goal for ``panda_hand`` (relative to ``panda_link0``);
- 3 spherical obstacles against 4 collision links (``panda_link3``, ``panda_link5``,
  ``panda_link7``, ``panda_hand``, each with a body-sphere radius), i.e. 12 obstacle leaves;
- lower and upper joint limits for all 7 joints (from the URDF), i.e. 14 limit leaves.

``planner.compute_action`` (the CasADi ``Function`` evaluation path, no C code generation) is
timed at q = mid-range of the joint limits, qdot = 0.1 (each joint). The last line of stdout
is a JSON object {"median_us", "p10_us", "p90_us", "calls"}; build messages and a one-line
sanity check of the action go to stderr.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
import time
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from fabrics.planner.parameterized_planner import ParameterizedFabricPlanner
from forwardkinematics.urdfFks.generic_urdf_fk import GenericURDFFk
from mpscenes.goals.goal_composition import GoalComposition

DEFAULT_URDF = Path(__file__).resolve().parents[3] / "tests" / "data" / "panda.urdf"
ROOT_LINK = "panda_link0"
END_LINK = "panda_hand"
# Links whose origin moves with q (fabrics skips a link whose position expression is sparse,
# e.g. panda_link1, which sits at a fixed point on the base axis).
COLLISION_LINKS = ["panda_link3", "panda_link5", "panda_link7", "panda_hand"]
BODY_RADII = {"panda_link3": 0.1, "panda_link5": 0.1, "panda_link7": 0.1, "panda_hand": 0.1}
GOAL = [0.5, -0.3, 0.4]
CENTRES = [[0.5, 0.3, 0.4], [0.3, -0.5, 0.8], [0.7, 0.0, 0.1]]
RADII = [0.1, 0.12, 0.08]
WARMUP = 20


def joint_limits(urdf: str) -> np.ndarray:
    """(n, 2) [lower, upper] of the revolute/prismatic joints, in URDF order."""
    limits = []
    for joint in ET.fromstring(urdf).iter("joint"):
        if joint.get("type") in ("revolute", "prismatic"):
            lim = joint.find("limit")
            limits.append([float(lim.get("lower")), float(lim.get("upper"))])
    return np.array(limits)


def build_planner(urdf: str) -> tuple[ParameterizedFabricPlanner, GoalComposition, GenericURDFFk]:
    fk = GenericURDFFk(urdf, root_link=ROOT_LINK, end_links=[END_LINK])
    goal = GoalComposition(
        name="goal",
        content_dict={
            "subgoal0": {
                "weight": 1.0,
                "is_primary_goal": True,
                "indices": [0, 1, 2],
                "parent_link": ROOT_LINK,
                "child_link": END_LINK,
                "desired_position": GOAL,
                "epsilon": 0.02,
                "type": "staticSubGoal",
            }
        },
    )
    planner = ParameterizedFabricPlanner(fk.n(), fk)  # default FabricPlannerConfig
    planner.set_components(
        collision_links=COLLISION_LINKS,
        goal=goal,
        limits=joint_limits(urdf).tolist(),
        number_obstacles=len(RADII),
    )
    planner.concretize()  # mode='acc': the action is the joint acceleration
    expected = len(COLLISION_LINKS) * len(RADII) + 2 * fk.n() + 1
    if len(planner.leaves) != expected:  # e.g. a collision link silently skipped as sparse
        raise RuntimeError(f"{len(planner.leaves)} leaves, expected {expected}")
    return planner, goal, fk


def arguments(goal: GoalComposition, q: np.ndarray, qdot: np.ndarray) -> dict:
    sub_goal = goal.sub_goals()[0]
    args = {
        "q": q,
        "qdot": qdot,
        "x_goal_0": np.asarray(sub_goal.position(), dtype=float),
        "weight_goal_0": float(sub_goal.weight()),
    }
    for link, r in BODY_RADII.items():
        args[f"radius_body_{link}"] = r
    for i, (c, r) in enumerate(zip(CENTRES, RADII, strict=True)):
        args[f"x_obst_{i}"] = np.asarray(c, dtype=float)
        args[f"radius_obst_{i}"] = float(r)
    return args


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    urdf_path = Path(sys.argv[2]) if len(sys.argv) > 2 else DEFAULT_URDF
    urdf = urdf_path.read_text()
    logging.basicConfig(stream=sys.stderr, level=logging.ERROR)
    t_build = time.perf_counter()
    with contextlib.redirect_stdout(sys.stderr):  # the planner prints while building
        planner, goal, fk = build_planner(urdf)
    t_build = time.perf_counter() - t_build
    q = joint_limits(urdf).mean(axis=1)
    qdot = 0.1 * np.ones_like(q)
    args = arguments(goal, q, qdot)

    for _ in range(WARMUP):
        action = planner.compute_action(**args)
    ts = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        planner.compute_action(**args)
        ts.append((time.perf_counter_ns() - t0) / 1e3)

    with warnings.catch_warnings():  # forwardkinematics' numpy FK trips a casadi FutureWarning
        warnings.simplefilter("ignore", FutureWarning)
        positions = {
            link: np.asarray(fk.numpy(q, link, position_only=True)).ravel()
            for link in COLLISION_LINKS
        }
    clearance = min(
        np.linalg.norm(positions[link] - np.asarray(c)) - r - BODY_RADII[link]
        for link in COLLISION_LINKS
        for c, r in zip(CENTRES, RADII, strict=True)
    )
    print(
        f"fabrics panda ({urdf_path.name}, {len(planner.leaves)} leaves): build {t_build:.2f} s, "
        f"min clearance {clearance:.3f} m, action at q=mid-range qdot=0.1: "
        f"{np.array2string(np.asarray(action), precision=4)}",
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
