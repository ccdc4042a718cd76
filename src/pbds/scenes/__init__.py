"""Ready-made scenes: the paper's dynamic mug grasp with the Franka Panda (Sec. V)."""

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

__all__ = [
    "MUG_HEIGHT",
    "MUG_RADIUS",
    "SCENARIOS",
    "MugDesign",
    "MugGraspScene",
    "MugState",
    "MugTrajectory",
    "mug_grasp",
    "scene_boxes",
]
