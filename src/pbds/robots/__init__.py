"""Robot models: generic serial chains, the Franka Panda and URDF import."""

from __future__ import annotations

from pbds.robots.panda import Panda
from pbds.robots.serial import ForwardKinematics, JointSpec, SerialRobot
from pbds.robots.urdf import from_urdf

__all__ = ["ForwardKinematics", "JointSpec", "Panda", "SerialRobot", "from_urdf"]
