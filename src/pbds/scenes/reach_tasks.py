"""The tasks of a reaching scene (``pbds.scenes.reach``): design parameters, goals, the
goal potentials (goal values as leaves, so new goals never recompile), the task tree and the
hardware-limit stage (``acceleration_stage``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import maps, tasks
from pbds._pytree import pytree, static
from pbds._validate import float_array
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.limit_stage import AccelerationLimit
from pbds.manifolds import SO3, Euclidean
from pbds.maps.primitives import (
    SphereBoxSlots,
    SphereCapsuleSlots,
    SphereCylinderSlots,
    SphereHalfSpaceSlots,
    SphereSphereSlots,
)
from pbds.maps.robot import ArmKinematics, SpherePairDistances
from pbds.policy import Node, Policy
from pbds.tasks.components import STIFFNESS_REF, ConstantMetric, LinearDamping, Potential
from pbds.tasks.limits import arm_limit_tasks
from pbds.world import World, rotation_from_quaternion

__all__ = [
    "FAMILIES",
    "FrameRotation",
    "Goal",
    "JointGoal",
    "JointGoalPotential",
    "OrientationGoalPotential",
    "PoseGoal",
    "PositionGoalPotential",
    "PosturePotential",
    "ReachDesign",
    "SoftGoalPotential",
    "acceleration_stage",
    "as_goal",
    "barrier_for_length",
    "build_tree",
]

Array = jax.Array

FAMILIES = (
    SphereSphereSlots,
    SphereBoxSlots,
    SphereCylinderSlots,
    SphereCapsuleSlots,
    SphereHalfSpaceSlots,
)
"""The distance family of each world kind (``family.kind``), in the order of ``KINDS``."""


# -- design ----------------------------------------------------------------------------------
def barrier_for_length(length: float, b: float = 2.0) -> tuple[float, float]:
    """The barrier (a, b) of eq. 12 acting at ``length``: ``a = b L^b``, so that
    ``g = exp(a / (b x^b)) = exp((L / x)^b)`` (g = e at x = L, e^4 at L / 2).

    The scaling rule: a barrier's dynamics in x / L do not depend on L (its geodesic term
    ``a xdot^2 / (2 x^(b+1))`` scales as 1 / L in x / L's units), so the paper's (2, 2) of a
    unit-sized world is ``barrier_for_length(1)`` and the same behaviour at 3 cm in a world
    in metres is ``barrier_for_length(0.03) = (1.8e-3, 2)``. Take beta ~ 4 L."""
    L = float(length)
    if not (np.isfinite(L) and L > 0):
        raise DomainError(f"barrier length must be finite and > 0, got {length!r}")
    return (float(b) * L ** float(b), float(b))


@dataclasses.dataclass(frozen=True)
class ReachDesign:
    """Gains and barriers of :func:`reach` (SI units: metres, radians, seconds).

    Barriers ``(a, b)`` of eq. 12 (see :func:`barrier_for_length` for the scaling rule),
    ``beta_*`` the activation distances of eq. 13; attractors are soft quadratics
    ``k delta^2 (sqrt(1 + (d / delta)^2) - 1)`` (stiffness k within delta of the goal, a
    bounded pull k delta beyond). ``joint_limit_margin``: the joint-limit barrier sits this far
    outside the robot's limits, so a state exactly on a limit (distance 0 to it: legal, e.g.
    150 of MotionBenchMaker's goals) has a finite, positive barrier distance; the policy can
    overshoot a limit by at most the margin. ``stiffness`` is the G_ref of the constraint
    weights (``tasks.BarrierWeight``).

    ``hardware_limits`` (default True): where ``robot.hardware_limits`` is not None (the
    Panda's published limits, a URDF's ``<limit velocity= effort=>``), the limit tasks of
    ``pbds.tasks.limits.arm_limit_tasks`` (joint speeds below ``velocity_fraction`` of the
    rated, the frame's speed below ``frame_speed`` m/s, approaches to every world kind and
    to the joint limits slow enough to stop at ``braking_deceleration`` m/s^2 and
    ``joint_braking`` rad/s^2) and the acceleration stage of ``pbds.limit_stage`` (eq. 7
    with the acceleration box as bounds, where the limits give one). The speed tasks come on
    from ``speed_activation`` of their limit and ask for the deceleration ``speed_damping``
    times the speed (1/s; 0: none, Sec. IV-B's "high inertia": a joint cruising at its
    barrier then overshoots its goal). False: the policy without them.
    """

    joint_damping: float | tuple[float, ...] = 14.0
    joint_gain: float = 40.0
    joint_delta: float = 0.7
    position_gain: float = 100.0
    position_delta: float = 0.1
    position_damping: float = 20.0
    orientation_gain: float = 50.0
    orientation_damping: float = 14.0
    pose_weight: float = 30.0
    posture_gain: float = 0.5
    obstacle_barrier: tuple[float, float] = barrier_for_length(0.03)
    beta_obstacle: float = 0.12
    self_barrier: tuple[float, float] = (1e-3, 2.0)
    beta_self: float = 0.06
    joint_barrier: tuple[float, float] = barrier_for_length(0.05)
    beta_joint: float = 0.2
    joint_limit_margin: float = 0.01
    stiffness: float = STIFFNESS_REF
    hardware_limits: bool = True
    velocity_fraction: float = 0.9
    frame_speed: float = 1.5
    braking_deceleration: float = 1.0
    joint_braking: float = 2.0
    speed_damping: float = 5.0
    speed_activation: float = 0.8

    def __post_init__(self) -> None:
        if not isinstance(self.hardware_limits, (bool, np.bool_)):
            raise DomainError(
                f"ReachDesign.hardware_limits must be a bool: {self.hardware_limits!r}"
            )
        rates = ("velocity_fraction", "frame_speed", "braking_deceleration", "joint_braking")
        if not all(getattr(self, n) > 0 for n in rates):  # NaN fails too
            raise DomainError(f"ReachDesign: {rates} must be > 0")
        if not 0 <= self.speed_activation < 1:
            raise DomainError("ReachDesign.speed_activation must be in [0, 1)")
        for f in dataclasses.fields(self):
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise DomainError(f"ReachDesign.{f.name} must be finite and >= 0, got {v}")
        for name in ("obstacle_barrier", "self_barrier", "joint_barrier"):
            a, b = getattr(self, name)
            if not (a > 0 and b > 1):
                raise DomainError(f"ReachDesign.{name} needs a > 0 and b > 1 (eq. 12)")
        if not self.joint_limit_margin > 0:
            raise DomainError("ReachDesign.joint_limit_margin must be > 0 (a state on a limit)")


# -- goals -----------------------------------------------------------------------------------
class Goal:
    """A reaching goal (runtime input of a :class:`ReachPolicy`)."""

    kind: str


@pytree
class JointGoal(Goal):
    """Reach the configuration ``q_goal`` (n,)."""

    q_goal: Array
    kind = "joint"


@pytree
class PoseGoal(Goal):
    """Bring the policy's frame to the position ``p_world_goal`` (3,) with the orientation
    ``R_world_goal`` (3, 3) (frame-to-world rotation)."""

    p_world_goal: Array
    R_world_goal: Array
    kind = "pose"

    @classmethod
    def from_transform(cls, T_world_goal: Any) -> PoseGoal:
        """From a (4, 4) homogeneous transform."""
        T = float_array(T_world_goal, "T_world_goal", nonfinite=NonFiniteError)
        if T.shape != (4, 4):
            raise ShapeError(f"T_world_goal must have shape (4, 4), got {T.shape}")
        return cls(T[:3, 3], T[:3, :3])

    @classmethod
    def from_quaternion(cls, p_world_goal: Any, q_world_goal_xyzw: Any) -> PoseGoal:
        """From a position and an (x, y, z, w) quaternion."""
        return cls(p_world_goal, rotation_from_quaternion(q_world_goal_xyzw, "goal orientation"))


def as_goal(robot: Any, goal: Any) -> Goal:
    """``goal`` validated for ``robot``: a JointGoal / PoseGoal, or an array (n,) (joint
    goal) or (4, 4) (pose goal). DomainError for a joint goal outside the joint limits
    (naming the joints; a goal exactly on a limit is legal), a rotation that is not one."""
    if not isinstance(goal, Goal):
        arr = float_array(goal, "goal", nonfinite=NonFiniteError)
        if arr.shape == (4, 4):
            goal = PoseGoal.from_transform(arr)
        elif arr.shape == (robot.dof,):
            goal = JointGoal(arr)
        else:
            raise ShapeError(
                f"goal must be a JointGoal, a PoseGoal, a configuration ({robot.dof},) or a "
                f"(4, 4) pose, got shape {arr.shape}"
            )
    if goal.kind == "joint":
        q = float_array(goal.q_goal, "JointGoal q_goal", nonfinite=NonFiniteError)
        if q.shape != (robot.dof,):
            raise ShapeError(f"JointGoal q_goal must have shape ({robot.dof},), got {q.shape}")
        lo, hi = robot.joint_limits
        bad = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9))
        if bad.size:
            names = robot.movable_joint_names
            msg = ", ".join(f"{names[i]}={q[i]:.6g} not in [{lo[i]:.6g}, {hi[i]:.6g}]" for i in bad)
            raise DomainError(f"JointGoal outside the joint limits of {robot.name}: {msg}")
        return JointGoal(jnp.asarray(np.clip(q, lo, hi)))
    p = float_array(goal.p_world_goal, "PoseGoal p_world_goal", nonfinite=NonFiniteError)
    R = float_array(goal.R_world_goal, "PoseGoal R_world_goal", nonfinite=NonFiniteError)
    if p.shape != (3,) or R.shape != (3, 3):
        raise ShapeError(f"PoseGoal needs p (3,) and R (3, 3), got {p.shape} and {R.shape}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise DomainError("PoseGoal R_world_goal must be a proper rotation matrix")
    return PoseGoal(jnp.asarray(p), jnp.asarray(R))


# -- potentials (goal values are leaves) --------------------------------------------------------
def _soft_quadratic(d2: Array, gain: Array, delta: Array) -> Array:
    """k delta^2 (sqrt(1 + d^2 / delta^2) - 1): k d^2 / 2 near the goal, k delta d far."""
    return gain * delta**2 * (jnp.sqrt(1.0 + d2 / delta**2) - 1.0)


@pytree
class SoftGoalPotential(Potential):
    """Soft quadratic of |y - goal| (bounded pull ``gain * delta``), the goal value read
    from the ``goal`` input by :meth:`target`."""

    goal: Any = None
    gain: Any = 1.0
    delta: Any = 1.0

    def target(self) -> Array:
        raise NotImplementedError

    def __call__(self, y: Array) -> Array:
        return _soft_quadratic(jnp.sum((y - self.target()) ** 2), self.gain, self.delta)


@pytree
class JointGoalPotential(SoftGoalPotential):
    """Soft quadratic of |q - q_goal| (bounded pull ``gain * delta``)."""

    def target(self) -> Array:
        return self.goal.q_goal


@pytree
class PositionGoalPotential(SoftGoalPotential):
    """Soft quadratic of |p - p_goal| for the frame position p (3,)."""

    def target(self) -> Array:
        return self.goal.p_world_goal


@pytree
class OrientationGoalPotential(Potential):
    """``gain / 2 |R - R_goal|_F^2 = gain (3 - tr(R_goal^T R))`` on SO(3) in R^9 (row-major)."""

    goal: Any = None
    gain: Any = 1.0

    def __call__(self, y: Array) -> Array:
        return 0.5 * self.gain * jnp.sum((y - self.goal.R_world_goal.reshape(9)) ** 2)


@pytree
class PosturePotential(Potential):
    """``gain / 2 |q - q_rest|^2`` (a fixed rest configuration, not an input)."""

    q_rest: Any = None
    gain: Any = 1.0

    def __call__(self, y: Array) -> Array:
        return 0.5 * self.gain * jnp.sum((y - self.q_rest) ** 2)


@pytree
class FrameRotation(maps.Map):
    """The kinematics node's vector -> the frame's rotation ``[y x z, y, z]`` on SO(3)
    (flattened row-major), from the frame's z and y axes of the layout."""

    layout: Any = static()

    @property
    def codomain(self):
        return SO3()

    @property
    def domain_dim(self) -> int:
        return self.layout.dim

    def __call__(self, x: Array) -> Array:
        z, y = x[self.layout.z_axis], x[self.layout.y_axis]
        return jnp.stack([jnp.cross(y, z), y, z], axis=1).reshape(9)


# -- the tree ----------------------------------------------------------------------------------
def _group_bits(robot: Any, groups: Sequence[Sequence[str]]) -> np.ndarray:
    """(S,) contact-group bits of every sphere: bit g when its link name or the body prefix
    of its name (``body/k``) is in ``groups[g]``."""
    bits = np.zeros(robot.num_spheres, np.int64)
    links = [robot.link_names[k] for k in robot.sphere_link]
    bodies = [n.split("/")[0] for n in robot.sphere_names]
    for g, names in enumerate(groups):
        if isinstance(names, str):
            names = (names,)
        for name in names:
            hit = np.array([name in (a, b) for a, b in zip(links, bodies, strict=True)])
            if not hit.any():
                raise DomainError(
                    f"contact group {g}: {name!r} names no sphere of {robot.name} (links "
                    f"{sorted(set(links))}, bodies {sorted(set(bodies))})"
                )
            bits[hit] |= 1 << g
    return bits


def _limits(robot: Any, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits widened by ``margin`` (infinite limits: +-1e3, i.e. none)."""
    lo, hi = robot.joint_limits
    lo = np.where(np.isfinite(lo), lo - margin, -1e3)
    hi = np.where(np.isfinite(hi), hi + margin, 1e3)
    return lo, hi


def _obstacle(m: maps.Map, barrier: tuple, beta: float, name: str, D: ReachDesign) -> tasks.Task:
    return tasks.Obstacle(m, barrier, beta, name=name, stiffness=D.stiffness)


def build_tree(
    robot: Any,
    world: World,
    goal: Goal,
    design: ReachDesign,
    frame: str,
    contact_groups: Sequence[Sequence[str]],
    self_collision: bool,
) -> Policy:
    """The task tree of the module docstring for these inputs (a plain ``pbds.Policy``)."""
    D = design
    n = robot.dof
    Rn = Euclidean(n)
    kin = ArmKinematics(robot, None, frame)
    L = kin.layout
    radii = np.asarray(robot.sphere_radii, np.float64)
    moving = np.flatnonzero(robot.sphere_link > 0)
    bits = _group_bits(robot, contact_groups)[moving]
    children: list[Any] = []
    for family in FAMILIES:
        slots = world.slots(family.kind)
        if slots.capacity:
            m = family(L, moving, radii[moving], slots, bits)
            children.append(
                _obstacle(m, D.obstacle_barrier, D.beta_obstacle, "arm_vs_" + m.kind, D)
            )
    pairs = robot.self_collision_pairs
    if self_collision and len(pairs):
        m = SpherePairDistances(
            L, pairs[:, 0], pairs[:, 1], radii[pairs[:, 0]] + radii[pairs[:, 1]]
        )
        children.append(_obstacle(m, D.self_barrier, D.beta_self, "self_collision", D))
    g = np.asarray
    if goal.kind == "pose":
        w = D.pose_weight  # metric = weight = w I; gains scaled by w: same task accelerations
        hand = maps.Coordinate(tuple(range(L.position.start, L.position.stop)), L.dim)
        gain, delta = g(w * D.position_gain), g(D.position_delta)
        pot = PositionGoalPotential(None, "embedding", goal, gain, delta)
        children.append(
            tasks.Attractor(
                hand,
                pot,
                metric=ConstantMetric(w * np.eye(3)),
                dissipation=LinearDamping(w * D.position_damping),
                name="frame_position",
            )
        )
        pot = OrientationGoalPotential(None, "embedding", goal, g(w * D.orientation_gain))
        children.append(
            tasks.Attractor(
                FrameRotation(L),
                pot,
                metric=ConstantMetric(w * np.eye(9)),
                dissipation=LinearDamping(w * D.orientation_damping),
                name="frame_orientation",
            )
        )
    root: list[Any] = [
        tasks.Damping(maps.Identity(Rn), gain=np.asarray(D.joint_damping), name="joint_damping")
    ]
    if goal.kind == "joint":
        pot = JointGoalPotential(None, "embedding", goal, g(D.joint_gain), g(D.joint_delta))
        root.append(tasks.Attractor(maps.Identity(Rn), pot, name="joint_goal"))
    elif D.posture_gain > 0:
        lo, hi = robot.joint_limits
        mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
        pot = PosturePotential(None, "embedding", mid, g(D.posture_gain))
        root.append(tasks.Attractor(maps.Identity(Rn), pot, name="posture"))
    lo, hi = _limits(robot, D.joint_limit_margin)
    root.append(tasks.JointLimit(lo, hi, D.joint_barrier, D.beta_joint, stiffness=D.stiffness))
    limits = robot.hardware_limits if D.hardware_limits else None
    if limits is not None:  # issue 17: the limit tasks, braking from the widened limits
        at_root, at_node = arm_limit_tasks(
            limits.with_positions(lo, hi),
            maps.Coordinate(tuple(range(L.position.start, L.position.stop)), L.dim),
            [(t.name, t.map) for t in children if t.name.startswith("arm_vs_")],
            velocity_fraction=D.velocity_fraction,
            hand_speed=D.frame_speed,
            deceleration=D.braking_deceleration,
            joint_deceleration=D.joint_braking,
            speed_damping=D.speed_damping,
            speed_activation=D.speed_activation,
        )
        root.extend(at_root)
        children.extend(at_node)
    if children:
        root.append(Node(kin, children, name="kinematics"))
    return Policy(Rn, root)


def acceleration_stage(robot: Any, design: ReachDesign) -> AccelerationLimit | None:
    """The acceleration box of ``robot.hardware_limits`` as the final stage on eq. 7's
    solution (``pbds.limit_stage``), or None (limits off, none known, or all accelerations
    unlimited)."""
    limits = robot.hardware_limits if design.hardware_limits else None
    if limits is None or not np.isfinite(limits.numpy("acceleration")).any():
        return None
    return AccelerationLimit(limits.numpy("acceleration"))
