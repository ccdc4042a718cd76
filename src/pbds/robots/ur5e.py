"""The Universal Robots UR5e from its published parameters (a second, non-Panda arm).

Kinematics: the standard Denavit-Hartenberg parameters Universal Robots publishes for the
UR5e ("Parameters for calculations of kinematics and dynamics", universal-robots.com, article
45257): with ``T_{i-1,i} = RotZ(q_i) TransZ(d_i) TransX(a_i) RotX(alpha_i)``,

======  =========  =======  ==========
joint   a (m)      d (m)    alpha
======  =========  =======  ==========
1       0          0.1625   pi/2
2       -0.425     0        0
3       -0.3922    0        0
4       0          0.1333   pi/2
5       0          0.0997   -pi/2
6       0          0.0996   0
======  =========  =======  ==========

As a :class:`~pbds.robots.SerialRobot`, joint i sits at the origin of DH frame i-1
(``T_parent_joint = TransZ(d_{i-1}) TransX(a_{i-1}) RotX(alpha_{i-1})``, identity for joint 1)
and rotates about its z axis, so link i's frame is DH frame i-1 turned by q_i and DH frame i
is ``T_world_link_i @ dh_offset(i)``. The base is UR's ``base`` frame (DH frame 0; the ROS
``base_link`` is this frame turned by pi about z). Extra frame ``flange``: DH frame 6, the tool
flange (UR's TCP with zero offset). Joint limits: +-2 pi, the elbow +-pi.

Collision spheres: each link is modelled as solid cylinders around its kinematic skeleton
(the tube between two joints, and the joint housing along its axis), each covered exactly by
:func:`pbds.robots.spherize.segment_spheres`. The radii are the "manually measured" link radii
of the ROS-Industrial ``ur_description`` package (``config/ur5e/physical_parameters.yaml``:
shoulder 0.060, upper arm 0.054, elbow 0.060, forearm 0.040, wrist 0.045 m; flange 0.0375 m,
0.0458 m long) with its lateral offsets of the upper arm (0.138 m along the joint-2 axis) and
the forearm (0.007 m); the base uses the shoulder radius. This is an approximate model of the
arm's shell, not a cover of UR's meshes (which pbds does not ship). Self-collision pairs:
:func:`pbds.robots.collision.kinematic_pairs`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pbds._pytree import pytree
from pbds.robots.collision import kinematic_pairs
from pbds.robots.serial import JointSpec, SerialRobot
from pbds.robots.spherize import segment_spheres

__all__ = ["UR5E_DH", "UR5E_LOWER", "UR5E_UPPER", "UR5e", "dh_offset"]

#: (a_i, d_i, alpha_i) per joint, standard DH convention (Universal Robots, UR5e).
UR5E_DH = np.array(
    [
        [0.0, 0.1625, np.pi / 2],
        [-0.425, 0.0, 0.0],
        [-0.3922, 0.0, 0.0],
        [0.0, 0.1333, np.pi / 2],
        [0.0, 0.0997, -np.pi / 2],
        [0.0, 0.0996, 0.0],
    ]
)
UR5E_UPPER = np.array([2, 2, 1, 2, 2, 2]) * np.pi
UR5E_LOWER = -UR5E_UPPER
LINKS = (
    "base",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# Published link radii (m) and offsets, see the module docstring.
R_SHOULDER, R_UPPER_ARM, R_ELBOW, R_FOREARM, R_WRIST = 0.060, 0.054, 0.060, 0.040, 0.045
R_FLANGE, FLANGE_LENGTH = 0.0375, 0.0458
UPPER_ARM_OFFSET, FOREARM_OFFSET = 0.138, 0.007
BASE_HEIGHT = 0.10  # the fixed base housing, from the mounting plane


def dh_offset(i: int) -> np.ndarray:
    """(4, 4) ``TransZ(d_i) TransX(a_i) RotX(alpha_i)`` of joint i (1-based)."""
    a, d, alpha = UR5E_DH[i - 1]
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0, 0, a], [0, c, -s, 0], [0, s, c, d], [0, 0, 0, 1.0]])


def ur5e_joint_specs() -> list[JointSpec]:
    """The six revolute joints (module docstring)."""
    return [
        JointSpec(
            name=JOINTS[i],
            type="revolute",
            T_parent_joint=np.eye(4) if i == 0 else dh_offset(i),
            child=LINKS[i + 1],
            lower=float(UR5E_LOWER[i]),
            upper=float(UR5E_UPPER[i]),
        )
        for i in range(6)
    ]


def _segments() -> list[tuple[int, tuple[float, ...], tuple[float, ...], float]]:
    """``(link index, p0, p1, radius)``, points in DH frame ``link index`` (frame 0 = base)."""
    d1 = UR5E_DH[0, 1]
    a2, a3 = -UR5E_DH[1, 0], -UR5E_DH[2, 0]  # tube lengths
    d4, d5, d6 = UR5E_DH[3:, 1]
    return [
        (0, (0, 0, 0), (0, 0, BASE_HEIGHT), R_SHOULDER),  # base housing
        (1, (0, BASE_HEIGHT - d1, 0), (0, 0, 0), R_SHOULDER),  # joint-1 housing (y1 = up)
        (1, (0, 0, -R_SHOULDER), (0, 0, UPPER_ARM_OFFSET), R_SHOULDER),  # joint-2 housing
        (2, (a2, 0, UPPER_ARM_OFFSET), (0, 0, UPPER_ARM_OFFSET), R_UPPER_ARM),  # upper arm
        (2, (0, 0, FOREARM_OFFSET), (0, 0, UPPER_ARM_OFFSET), R_ELBOW),  # elbow housing
        (3, (a3, 0, FOREARM_OFFSET), (0, 0, FOREARM_OFFSET), R_FOREARM),  # forearm
        (3, (0, 0, FOREARM_OFFSET), (0, 0, d4), R_WRIST),  # wrist-1 housing
        (4, (0, 0, 0), (0, 0, d5), R_WRIST),  # wrist-2 housing
        (5, (0, 0, 0), (0, 0, d6 - FLANGE_LENGTH), R_WRIST),  # wrist-3 housing
        (6, (0, 0, -FLANGE_LENGTH), (0, 0, 0), R_FLANGE),  # flange
    ]


def ur5e_spheres() -> tuple[list[tuple[str, np.ndarray, float]], list[str]]:
    """Spheres in link frames and their names ``link/k``: each segment of radius r and length
    L gets ``ceil(L / r)`` spheres (radius <= 1.12 r)."""
    spheres, names = [], []
    for i, p0, p1, r in _segments():
        T = np.eye(4) if i == 0 else dh_offset(i)  # DH frame i in link i's frame
        n = max(1, math.ceil(float(np.linalg.norm(np.subtract(p1, p0))) / r))
        for s in segment_spheres(p0, p1, r, n):
            spheres.append((LINKS[i], T[:3, :3] @ s[:3] + T[:3, 3], float(s[3])))
            names.append(f"{LINKS[i]}/{len(names)}")
    return spheres, names


@pytree
class UR5e(SerialRobot):
    """Universal Robots UR5e: links ``base, shoulder_link, ..., wrist_3_link``, extra frame
    ``flange``; ``q`` (6,) in radians (module docstring). ``UR5e(T_world_base=None)``."""

    def __init__(self, T_world_base: Any = None) -> None:
        spheres, names = ur5e_spheres()
        robot = SerialRobot.build(
            ur5e_joint_specs(),
            base="base",
            T_world_base=T_world_base,
            frames=[("flange", "wrist_3_link", dh_offset(6))],
            spheres=spheres,
            sphere_names=names,
            name="ur5e",
        )
        pairs = kinematic_pairs(robot)
        robot = robot.replace(pairs=tuple((int(a), int(b)) for a, b in pairs))
        for f in robot.__dataclass_fields__:
            object.__setattr__(self, f, getattr(robot, f))

    def __repr__(self) -> str:
        return SerialRobot.__repr__(self)
