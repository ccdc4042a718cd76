"""Ready-made scenes: reaching among obstacles for any arm (``reach``) and the paper's
dynamic mug grasp with the Franka Panda (Sec. V)."""

from pbds.scenes.mug_grasp import (
    MUG_HEIGHT,
    MUG_RADIUS,
    SCENARIOS,
    MugGraspScene,
    MugState,
    MugTrajectory,
    mug_grasp,
    scene_boxes,
)
from pbds.scenes.mug_tasks import MugDesign
from pbds.scenes.reach import (
    Goal,
    JointGoal,
    PoseGoal,
    ReachDesign,
    ReachPolicy,
    barrier_for_length,
    reach,
)

__all__ = [
    "MUG_HEIGHT",
    "MUG_RADIUS",
    "SCENARIOS",
    "Goal",
    "JointGoal",
    "MugDesign",
    "MugGraspScene",
    "MugState",
    "MugTrajectory",
    "PoseGoal",
    "ReachDesign",
    "ReachPolicy",
    "barrier_for_length",
    "mug_grasp",
    "reach",
    "scene_boxes",
]
