"""Hardware-limit tasks for an arm's task tree (issue 17), as base tasks for ``pbds.Policy``.

``arm_limit_tasks`` returns the tangent-bundle limit tasks of ``pbds.tangent.limits`` in their
exact base form (``pbds.tangent.base_form``), ready to be placed in a tree:

- at the root (the joints): |qd_i| < fraction * qd_max,i (``joint_velocity_limit``) and the
  braking barrier on the distances to the position limits (``braking_limit``);
- under the kinematics node: the hand-centre speed |v_hand| < hand_speed (``speed_limit``)
  and, per distance family (arm spheres vs boxes, vs the mug, ...), the braking barrier
  d' > -sqrt(2 alpha d) (``braking_limit``), which keeps the approach to an obstacle within
  what a task deceleration alpha can stop.

The acceleration and jerk limits are not tasks (see ``pbds.limit_stage``).
"""

from __future__ import annotations

from collections.abc import Sequence

from pbds.maps.base import Map
from pbds.maps.library import JointLimitDistances
from pbds.robots.limits import JointLimits
from pbds.tangent.base_form import base_form
from pbds.tangent.limits import braking_limit, joint_velocity_limit, speed_limit
from pbds.tasks.task import Task

__all__ = ["arm_limit_tasks"]


def arm_limit_tasks(
    limits: JointLimits,
    hand_map: Map | None,
    distance_maps: Sequence[tuple[str, Map]] = (),
    *,
    velocity_fraction: float = 0.9,
    hand_speed: float = 1.5,
    deceleration: float = 1.0,
    joint_deceleration: float | None = 2.0,
    barrier: tuple[float, float] = (1.0, 1.0),
    activation: float = 0.5,
    speed_damping: float = 0.0,
    speed_activation: float | None = None,
) -> tuple[list[Task], list[Task]]:
    """(root tasks, kinematics-node tasks) enforcing ``limits``' joint velocities (scaled by
    ``velocity_fraction``), the hand speed (m/s; ``hand_map``: the hand-centre coordinates
    of the kinematics node, None: no hand limit), braking on each ``(label, distance
    family map)`` of ``distance_maps`` (``deceleration`` alpha in m/s^2) and on the distances
    to the joints' position limits (``joint_deceleration`` in rad/s^2, None: none).
    ``barrier`` (a, b) and ``activation`` are shared by all (see ``pbds.tangent.limits``);
    ``speed_damping`` c > 0 makes the joint and hand speed tasks ask for the deceleration
    -c xdot (``pbds.tangent.limits.FibreDamping``) instead of none, ``speed_activation``
    (default ``activation``) is theirs."""
    vmax = velocity_fraction * limits.numpy("velocity")
    c = speed_damping
    act = activation if speed_activation is None else speed_activation
    root = [base_form(joint_velocity_limit(vmax, barrier, act, damping=c))]
    if joint_deceleration is not None:
        to_limits = JointLimitDistances(limits.numpy("lower"), limits.numpy("upper"))
        brake = braking_limit(
            to_limits, joint_deceleration, barrier, activation, name="braking_joint_limits"
        )
        root.append(base_form(brake))
    node = [
        base_form(braking_limit(m, deceleration, barrier, activation, name=f"braking_{label}"))
        for label, m in distance_maps
    ]
    if hand_map is not None:
        node.append(
            base_form(
                speed_limit(hand_map, hand_speed, barrier, act, name="hand_speed_limit", damping=c)
            )
        )
    return root, node
