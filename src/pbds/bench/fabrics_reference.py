"""Optimization Fabrics reference timings for ``pbds bench perf``: a planar point, a Panda.

Standalone: run it with the Python of a venv that has the ``fabrics`` package (0.10), e.g.

    /tmp/fabrics_venv/bin/python src/pbds/bench/fabrics_reference.py point N
    /tmp/fabrics_venv/bin/python src/pbds/bench/fabrics_reference.py panda N [URDF]

It imports only fabrics (and its dependencies), numpy and the standard library -- never pbds
or jax. Both scenes build a ``ParameterizedFabricPlanner`` with the default fabric
configuration (``FabricPlannerConfig()``: speed-controlled forcing, default attractor,
collision (and limit) geometries / Finsler structures, damper) through ``set_components``,
and time ``planner.compute_action`` (the CasADi ``Function`` evaluation path, no C code
generation):

- ``point``: a 2-D point robot (the package's own planar point forward kinematics, so no
  URDF is needed), one static goal at (4, 1) and three spherical obstacles, timed at
  x = (0, 0), xdot = (0.5, 0.1);
- ``panda``: a 7-DoF Panda with a static 3-D position goal for ``panda_hand`` (relative to
  ``panda_link0``), 3 spherical obstacles against 4 collision links (``panda_link3``,
  ``panda_link5``, ``panda_link7``, ``panda_hand``, each with a body-sphere radius: 12
  obstacle leaves) and lower and upper limits for all 7 joints (14 limit leaves), timed at
  q = mid-range of the joint limits, qdot = 0.1 (each joint). Neither fabrics,
  forwardkinematics nor any other package of that venv ships a Panda URDF, so by default it
  reads the kinematics-only Panda URDF kept with the pbds tests (``tests/data/panda.urdf``,
  as a plain file); another URDF path may be given as the third argument.

The last line of stdout is a JSON object {"median_us", "p10_us", "p90_us", "calls"}; build
messages and a one-line sanity check of the action go to stderr.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
import time
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from fabrics.planner.parameterized_planner import ParameterizedFabricPlanner
from forwardkinematics.planarFks.point_fk import PointFk
from forwardkinematics.urdfFks.generic_urdf_fk import GenericURDFFk
from mpscenes.goals.goal_composition import GoalComposition

WARMUP = 20

POINT_GOAL = [4.0, 1.0]
POINT_CENTRES = [[1.0, 0.5], [2.0, -1.0], [2.5, 1.5]]
POINT_RADII = [0.4, 0.5, 0.3]
# The pbds scene is a true point (distance to the circle itself); fabrics needs a body radius
# parameter for the collision link, so it is set to zero.
POINT_BODY_RADIUS = 0.0
POINT_LINK = 1  # PointFk: link 0 is the origin, any link > 0 is the point q itself

DEFAULT_URDF = Path(__file__).resolve().parents[3] / "tests" / "data" / "panda.urdf"
ROOT_LINK = "panda_link0"
END_LINK = "panda_hand"
# Links whose origin moves with q (fabrics skips a link whose position expression is sparse,
# e.g. panda_link1, which sits at a fixed point on the base axis).
COLLISION_LINKS = ["panda_link3", "panda_link5", "panda_link7", "panda_hand"]
BODY_RADII = {"panda_link3": 0.1, "panda_link5": 0.1, "panda_link7": 0.1, "panda_hand": 0.1}
PANDA_GOAL = [0.5, -0.3, 0.4]
PANDA_CENTRES = [[0.5, 0.3, 0.4], [0.3, -0.5, 0.8], [0.7, 0.0, 0.1]]
PANDA_RADII = [0.1, 0.12, 0.08]


def goal_composition(dim: int, parent: object, child: object, position: list) -> GoalComposition:
    """One static primary position goal of ``dim`` coordinates for link ``child``."""
    return GoalComposition(
        name="goal",
        content_dict={
            "subgoal0": {
                "weight": 1.0,
                "is_primary_goal": True,
                "indices": list(range(dim)),
                "parent_link": parent,
                "child_link": child,
                "desired_position": position,
                "epsilon": 0.02,
                "type": "staticSubGoal",
            }
        },
    )


def arguments(
    goal: GoalComposition,
    q: np.ndarray,
    qdot: np.ndarray,
    body_radii: dict,
    centres: list,
    radii: list,
) -> dict:
    """The keyword arguments of ``planner.compute_action`` at (q, qdot)."""
    sub_goal = goal.sub_goals()[0]
    args = {
        "q": q,
        "qdot": qdot,
        "x_goal_0": np.asarray(sub_goal.position(), dtype=float),
        "weight_goal_0": float(sub_goal.weight()),
    }
    for link, r in body_radii.items():
        args[f"radius_body_{link}"] = r
    for i, (c, r) in enumerate(zip(centres, radii, strict=True)):
        args[f"x_obst_{i}"] = np.asarray(c, dtype=float)
        args[f"radius_obst_{i}"] = float(r)
    return args


def joint_limits(urdf: str) -> np.ndarray:
    """(n, 2) [lower, upper] of the revolute/prismatic joints, in URDF order."""
    limits = []
    for joint in ET.fromstring(urdf).iter("joint"):
        if joint.get("type") in ("revolute", "prismatic"):
            lim = joint.find("limit")
            limits.append([float(lim.get("lower")), float(lim.get("upper"))])
    return np.array(limits)


def point_scene() -> tuple[ParameterizedFabricPlanner, dict, Callable[[], str]]:
    """The planar point's planner, its call arguments and its sanity line for stderr."""
    goal = goal_composition(2, 0, POINT_LINK, POINT_GOAL)
    planner = ParameterizedFabricPlanner(2, PointFk())  # default FabricPlannerConfig
    planner.set_components(
        collision_links=[POINT_LINK], goal=goal, number_obstacles=len(POINT_RADII)
    )
    planner.concretize()  # mode='acc': the action is the joint acceleration
    body = {POINT_LINK: POINT_BODY_RADIUS}
    q, qdot = np.array([0.0, 0.0]), np.array([0.5, 0.1])
    args = arguments(goal, q, qdot, body, POINT_CENTRES, POINT_RADII)
    return planner, args, lambda: "fabrics point: action at x=(0,0) xdot=(0.5,0.1)"


def panda_scene(urdf_path: Path) -> tuple[ParameterizedFabricPlanner, dict, Callable[[], str]]:
    """The Panda's planner, its call arguments and its sanity line (leaves, clearance at q),
    computed after the timing."""
    urdf = urdf_path.read_text()
    fk = GenericURDFFk(urdf, root_link=ROOT_LINK, end_links=[END_LINK])
    goal = goal_composition(3, ROOT_LINK, END_LINK, PANDA_GOAL)
    planner = ParameterizedFabricPlanner(fk.n(), fk)  # default FabricPlannerConfig
    planner.set_components(
        collision_links=COLLISION_LINKS,
        goal=goal,
        limits=joint_limits(urdf).tolist(),
        number_obstacles=len(PANDA_RADII),
    )
    planner.concretize()  # mode='acc': the action is the joint acceleration
    expected = len(COLLISION_LINKS) * len(PANDA_RADII) + 2 * fk.n() + 1
    if len(planner.leaves) != expected:  # e.g. a collision link silently skipped as sparse
        raise RuntimeError(f"{len(planner.leaves)} leaves, expected {expected}")
    q = joint_limits(urdf).mean(axis=1)
    args = arguments(goal, q, 0.1 * np.ones_like(q), BODY_RADII, PANDA_CENTRES, PANDA_RADII)
    return planner, args, lambda: _panda_note(urdf_path, planner, fk, q)


def _panda_note(urdf_path: Path, planner: ParameterizedFabricPlanner, fk: Any, q: Any) -> str:
    with warnings.catch_warnings():  # forwardkinematics' numpy FK trips a casadi FutureWarning
        warnings.simplefilter("ignore", FutureWarning)
        positions = {
            link: np.asarray(fk.numpy(q, link, position_only=True)).ravel()
            for link in COLLISION_LINKS
        }
    clearance = min(
        np.linalg.norm(positions[link] - np.asarray(c)) - r - BODY_RADII[link]
        for link in COLLISION_LINKS
        for c, r in zip(PANDA_CENTRES, PANDA_RADII, strict=True)
    )
    return (
        f"fabrics panda ({urdf_path.name}, {len(planner.leaves)} leaves): min clearance "
        f"{clearance:.3f} m, action at q=mid-range qdot=0.1"
    )


def main() -> None:
    scene = sys.argv[1] if len(sys.argv) > 1 else "point"
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    if scene not in ("point", "panda"):
        raise SystemExit(f"scene must be 'point' or 'panda', got {scene!r}")
    logging.basicConfig(stream=sys.stderr, level=logging.ERROR)
    t_build = time.perf_counter()
    with contextlib.redirect_stdout(sys.stderr):  # the planner prints while building
        if scene == "point":
            planner, args, describe = point_scene()
        else:
            urdf_path = Path(sys.argv[3]) if len(sys.argv) > 3 else DEFAULT_URDF
            planner, args, describe = panda_scene(urdf_path)
    t_build = time.perf_counter() - t_build

    for _ in range(WARMUP):
        action = planner.compute_action(**args)
    ts = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        planner.compute_action(**args)
        ts.append((time.perf_counter_ns() - t0) / 1e3)

    print(
        f"{describe()}: {np.array2string(np.asarray(action), precision=6)} (build {t_build:.2f} s)",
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
