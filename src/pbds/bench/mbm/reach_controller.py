"""The MotionBenchMaker runner's controller on the public reaching-scene builder.

``ReachSceneController(robot)`` builds one :func:`pbds.scenes.reach` policy for a world of
fixed capacity (``CAPACITY``: 12 boxes and 10 cylinders cover every problem of the
benchmark; cylinders are exact, not bounding boxes) and a joint goal, and runs every problem
through it with the world and the goal as runtime inputs: one compiled rollout serves all
seven scenarios. The grasped object (``allowed``) is an allowed contact of the fingers
(contact group 0: the ``left_finger`` and ``right_finger`` spheres), as in the judge.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.bench.mbm.controllers import Rollout, classified
from pbds.bench.mbm.loader import World as SceneWorld
from pbds.scenes.reach import reach
from pbds.scenes.reach_tasks import JointGoal, ReachDesign
from pbds.world import Capacity, World

__all__ = ["CAPACITY", "FINGERS", "ReachSceneController", "to_world"]

CAPACITY = Capacity(box=12, cylinder=10)
FINGERS = ("left_finger", "right_finger")


def to_world(scene: SceneWorld, allowed: str | None = None, capacity: Capacity = CAPACITY) -> World:
    """The planning scene as a :class:`pbds.world.World` of ``capacity``; the primitives of
    object ``allowed`` get contact group 0 (the fingers)."""
    w = World.empty(capacity)
    for i, name in enumerate(scene.box_object):
        w = w.with_box(
            i, scene.box_size[i] / 2, scene.box_centre[i], scene.box_rotation[i], name=name
        )
        if name == allowed:
            w = w.with_allowed_contact("box", i, 0)
    for i, name in enumerate(scene.cylinder_object):
        w = w.with_cylinder(
            i,
            scene.cylinder_radius[i],
            scene.cylinder_height[i] / 2,
            scene.cylinder_centre[i],
            scene.cylinder_rotation[i],
            name=name,
        )
        if name == allowed:
            w = w.with_allowed_contact("cylinder", i, 0)
    return w


class ReachSceneController:
    """The runner's controller protocol (:mod:`pbds.bench.mbm.controllers`) on
    :func:`pbds.scenes.reach` (``design``: its :class:`ReachDesign`, None the default)."""

    name = "pbds"

    def __init__(self, robot: Any, design: ReachDesign | None = None) -> None:
        self.robot = robot
        lo, hi = (np.asarray(a, dtype=np.float64) for a in robot.joint_limits)
        self._lo, self._hi, self._mid = lo, hi, (lo + hi) / 2
        self.policy = reach(
            robot,
            World.empty(CAPACITY),
            JointGoal(self._mid),
            design,
            contact_groups=(FINGERS,),
        )

    def compile(self, duration: float, dt: float) -> float:
        """Compile the rollout (empty world); the first run's wall time minus a second's."""
        first = self.rollout(self._mid, None, self._mid, duration, dt).seconds
        again = self.rollout(self._mid, None, self._mid, duration, dt).seconds
        return max(first - again, 0.0)

    def rollout(
        self,
        q0: Any,
        world: SceneWorld | None,
        q_goal: Any,
        duration: float,
        dt: float,
        allowed: str | None = None,
    ) -> Rollout:
        """The run of one problem from rest at ``q0``: the scene as a World, the goal clipped
        to the joint limits, then :meth:`run_from_rest` (the part a subclass replaces)."""
        w = World.empty(CAPACITY) if world is None else to_world(world, allowed)
        # A goal outside the joint limits (the runner warns: 1 of problems 1-50) is aimed at
        # its nearest legal configuration; the judge still measures the distance to the file's.
        goal = np.clip(np.asarray(q_goal, dtype=np.float64), self._lo, self._hi)
        return self.run_from_rest(np.asarray(q0, dtype=np.float64), w, goal, duration, dt)

    def run_from_rest(
        self, q0: np.ndarray, world: World, q_goal: np.ndarray, duration: float, dt: float
    ) -> Rollout:
        """The rollout from rest at ``q0`` (n,) in ``world`` to ``q_goal`` (n,), within the
        joint limits, as a classified :class:`Rollout`."""
        z, goal = np.zeros_like(q0), JointGoal(q_goal)
        return classified(
            lambda on_error: self.policy.rollout(
                q0, z, duration, dt, world=world, goal=goal, on_error=on_error
            ),
            q0,
            dt,
        )
