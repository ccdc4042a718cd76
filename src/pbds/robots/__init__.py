"""Robot models: generic serial chains, the Franka Panda, the UR5e and URDF import."""

from __future__ import annotations

from pbds.robots.collision import NoCollisionGeometryWarning, kinematic_pairs
from pbds.robots.panda import PANDA_FINGER_TRAVEL, Panda
from pbds.robots.serial import ForwardKinematics, JointSpec, SerialRobot
from pbds.robots.ur5e import UR5e
from pbds.robots.urdf import PANDA_SPHERIZED_URDF, PANDA_SRDF, from_urdf

__all__ = [
    "PANDA_FINGER_TRAVEL",
    "PANDA_SPHERIZED_URDF",
    "PANDA_SRDF",
    "ForwardKinematics",
    "JointSpec",
    "NoCollisionGeometryWarning",
    "Panda",
    "SerialRobot",
    "UR5e",
    "from_urdf",
    "kinematic_pairs",
]
