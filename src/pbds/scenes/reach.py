r"""Reaching scenes: any revolute arm, a world of primitives, a goal in joint space or as a
frame pose, with joint limits, self-collision and allowed contacts.

``reach(robot, world, goal)`` builds the task tree (on ``M = R^n``)::

    root q in R^n
    |- joint damping          R^n     F = -D qd
    |- joint goal attractor   R^n     soft quadratic of |q - q_goal|     (JointGoal)
    |  or posture             R^n     weak pull to mid-range             (PoseGoal)
    |- joint limits           R_+ x2n the limits widened by ``joint_limit_margin``
    |- [joint speeds, braking to the joint limits]          (hardware limits, below)
    '- kinematics node        ArmKinematics(robot, all spheres, frame)
       |- arm vs <kind>       R_+ x(S K) per kind of the world with K > 0 slots (masked)
       |- self-collision      R_+ xP   the robot's sphere pairs
       |- frame position      R^3      soft quadratic of |p - p_goal|, damped  (PoseGoal)
       |- frame orientation   SO(3)    Frobenius |R - R_goal|^2, damped        (PoseGoal)
       '- [braking per arm-vs-kind family, frame speed]     (hardware limits, below)

Hardware limits (issue 17; ``ReachDesign.hardware_limits``, on by default): for a robot with
``robot.hardware_limits`` (the Panda; a URDF with ``<limit velocity= effort=>``) the
bracketed tangent-bundle tasks of ``pbds.tasks.limits.arm_limit_tasks`` join the tree and
the acceleration box is a final stage on eq. 7's solution (``pbds.limit_stage``), in every
call and rollout; ``ReachDesign(hardware_limits=False)`` is the policy without them.

The world (:class:`pbds.world.World`) and the goal (:class:`JointGoal`, :class:`PoseGoal`)
are *runtime inputs*: the returned :class:`ReachPolicy` keeps its task tree as a template with
holes where they go, and fills them at every call, so one compiled program serves every world
of the same capacity and every goal of the same kind. What recompiles: the world's capacity,
the robot's structure (its joints, spheres, pairs; robots equal by value share programs), the
goal kind (joint or pose), the design, the frame, the contact groups and the dtype; and for
rollouts the sample count (duration / dt). What does not: obstacle poses, sizes, velocities,
masks, allowed contacts and goal values.

Barrier sizes scale with the length they act at: ``g = exp(a / (b x^b)) = exp((L / x)^b)``
for ``a = b L^b`` (:func:`barrier_for_length`), so a barrier designed for a unit-sized world
carries over to one of length scale L by that rule (the dynamics in x / L are then the same).
For an arm in metres the defaults (:class:`ReachDesign`) use L = 3 cm for obstacles
((1.8e-3, 2), activation distance beta = 4 L = 0.12 m), 2.2 cm for self-collision and
0.05 rad for joint limits.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import fold, integrate
from pbds._pytree import pytree, replace, static
from pbds._validate import float_array
from pbds.compile import ARM_COMPILE_OPTIONS, BATCHED_COMPILE_OPTIONS, jit
from pbds.energy import embedding_lyapunov
from pbds.errors import (
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    ShapeError,
)
from pbds.policy import Policy, pinv_solve, sum_shares, validate_state
from pbds.robots import SerialRobot
from pbds.rollout import (
    DIVERGENCE_FACTOR,
    SPEED_FLOOR,
    TimeVaryingPolicy,
    Trajectory,
    finish,
    prepare,
)
from pbds.scenes.reach_tasks import (
    Goal,
    JointGoal,
    PoseGoal,
    ReachDesign,
    acceleration_stage,
    as_goal,
    barrier_for_length,
    build_tree,
)
from pbds.world import Slots, World

__all__ = [
    "Goal",
    "Hole",
    "JointGoal",
    "PoseGoal",
    "ReachDesign",
    "ReachPolicy",
    "barrier_for_length",
    "fill",
    "interned",
    "reach",
]

Array = jax.Array

_ARM_VS = "arm_vs_"
"""The name prefix of the arm-vs-world constraint tasks (``reach_tasks.build_tree``)."""


# -- holes: where the runtime inputs go ---------------------------------------------------------
@pytree
class Hole:
    """A placeholder in a policy template: ``what`` is a world kind or ``"goal"``."""

    what: str = static()


def _is_input(x: Any) -> bool:
    return isinstance(x, (Slots, Goal, Hole))


def _holes(tree: Any) -> Any:
    """``tree`` with every world block and goal replaced by a :class:`Hole`."""

    def cut(x):
        if isinstance(x, Slots):
            return Hole(x.kind)
        return Hole("goal") if isinstance(x, Goal) else x

    return jax.tree.map(cut, tree, is_leaf=_is_input)


def fill(template: Any, world: World, goal: Goal) -> Any:
    """``template`` with its holes filled by the world's blocks and the goal (trace-safe)."""

    def put(x):
        if not isinstance(x, Hole):
            return x
        return goal if x.what == "goal" else world.slots(x.what)

    return jax.tree.map(put, template, is_leaf=_is_input)


# -- robots by value ----------------------------------------------------------------------------
class _ByValue:
    """A robot keyed by its value (type, static fields, array bytes), for :func:`interned`."""

    __slots__ = ("key", "robot")

    def __init__(self, robot: Any) -> None:
        parts: list[Any] = [type(robot)]
        for f in dataclasses.fields(robot):
            v = getattr(robot, f.name)
            if isinstance(v, (np.ndarray, jax.Array)):
                a = np.asarray(v)
                v = (a.dtype.str, a.shape, a.tobytes())
            parts.append((f.name, v))
        self.key, self.robot = tuple(parts), robot

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ByValue) and self.key == other.key


@functools.lru_cache(maxsize=32)
def _first(ref: _ByValue) -> Any:
    return ref.robot


def interned(robot: Any) -> Any:
    """The first robot seen that equals ``robot`` by value (an interning memo): robots are
    static data of the kinematics map and compare by identity, so this makes a new but
    equal robot instance hit the same compiled programs."""
    return _first(_ByValue(robot))


# -- the policy ----------------------------------------------------------------------------------
@pytree
class ReachPolicy(TimeVaryingPolicy):
    """A reaching policy with the world and the goal as runtime inputs (see :func:`reach`).

    ``template`` is the task tree with holes, ``world`` and ``goal`` the bound inputs (used
    when a call gives none). Calls: :meth:`acceleration` (validated), :meth:`jit` (the
    compiled ``(q, qd, world, goal) -> qdd``), :meth:`rollout`; :meth:`at` gives the plain
    ``pbds.Policy`` with the world at time t. A time-varying policy of ``pbds.rollout`` and
    ``pbds.safe.rollout``: obstacles move with their velocities ``v_world_obj``.
    """

    template: Policy
    world: World
    goal: Any
    robot: Any = static()
    frame: str = static()
    design: ReachDesign = static()
    stage: Any = None
    """The acceleration stage (``reach_tasks.acceleration_stage``) or None."""

    @property
    def manifold(self):
        return self.template.manifold

    @property
    def rcond(self) -> float:
        return self.template.rcond

    @property
    def policy(self) -> Policy:
        """The plain policy with the bound world and goal."""
        return fill(self.template, self.world, self.goal)

    @property
    def children(self):
        return self.policy.children

    @property
    def tasks(self):
        return self.policy.tasks

    def at(self, t: Any) -> Policy:
        """The plain policy with the world at time t (trace-safe)."""
        return fill(self.template, self.world.at(t), self.goal)

    # -- inputs ------------------------------------------------------------------------------
    def bind(self, world: World, goal: Goal) -> ReachPolicy:
        """This policy with other inputs, unvalidated (trace-safe)."""
        return replace(self, world=world, goal=goal)

    def with_inputs(self, world: World | None = None, goal: Any = None) -> ReachPolicy:
        """This policy with a validated new world and/or goal (same capacity, same goal kind:
        DomainError otherwise)."""
        w = self.world if world is None else _check_world(world, self.world.capacity)
        g = self.goal if goal is None else as_goal(self.robot, goal)
        if g.kind != self.goal.kind:
            raise DomainError(
                f"this policy was built for a {self.goal.kind} goal, got a {g.kind} goal (a "
                "goal of the other kind needs its own policy: pbds.scenes.reach)"
            )
        return self.bind(w, g)

    # -- calls -------------------------------------------------------------------------------
    def _program(self, mode: str, n: int = 0):
        """The compiled program of ``mode`` ("call", "checked", "rollout" of n samples) bound
        to this template's JAX leaves (shared by every template of this structure)."""
        leaves, treedef = jax.tree.flatten((self.template, self.stage))
        const = tuple(
            (i, a.dtype.str, a.shape, a.tobytes())
            for i, a in enumerate(leaves)
            if isinstance(a, np.ndarray)
        )
        dyn = [jnp.asarray(a) for a in leaves if not isinstance(a, np.ndarray)]
        return functools.partial(_program(treedef, const, mode, n), dyn)

    def jit(self):
        """The compiled ``f(q, qd, world, goal) -> qdd`` (no validation; one program per
        structure, shared by every world of this capacity and goal of this kind)."""
        return self._program("call")

    def acceleration(
        self, q: Any, qd: Any, world: World | None = None, goal: Any = None
    ) -> np.ndarray:
        """qdd (n,) at (q, qd) for the given (validated) world and goal, default the bound
        ones. NonFiniteError for a non-finite state or result (naming the task),
        ConstraintViolationError on or inside a constraint (naming it, as
        :meth:`check_start`), IllPosedPolicyError where (A2) fails."""
        bound = self.with_inputs(world, goal)
        n = self.manifold.dim
        q = float_array(q, "q", nonfinite=NonFiniteError)
        qd = float_array(qd, "qd", nonfinite=NonFiniteError)
        if q.shape != (n,) or qd.shape != (n,):
            raise ShapeError(f"q and qd must have shape ({n},), got {q.shape} and {qd.shape}")
        calls = self.__dict__.setdefault("_calls", {})
        if "checked" not in calls:
            calls["checked"] = self._program("checked")
        out = np.asarray(calls["checked"](q, qd, bound.world, bound.goal))
        if not out[n + 2] > 0:  # on or inside a constraint: no PBDS acceleration there
            bound.check_start(q, what="the state")
        if not out[n + 1]:
            cause = bound.policy.nonfinite_cause(q)
            raise NonFiniteError(f"non-finite acceleration at q={q}{cause}")
        if not out[n] > self.rcond:
            raise IllPosedPolicyError(f"(A2) fails at q={q}: rcond {out[n]:.2e}")
        return out[:n]

    def clearances(self, q: Any, world: World | None = None) -> dict[str, np.ndarray]:
        """Every constraint's distances at q (one compiled call): ``joint_limits`` (2n,) to
        the widened limits (lower, then upper), ``arm_vs_<kind>`` (S, K) (moving robot
        spheres x slots; inactive rows ``INACTIVE_DISTANCE``), ``self_collision`` (P,)."""
        bound = self.with_inputs(world, None)
        q = float_array(q, "q", nonfinite=NonFiniteError)
        calls = self.__dict__.setdefault("_calls", {})
        if "values" not in calls:
            calls["values"] = self._program("values")
        values = calls["values"](q, bound.world, bound.goal)
        out = {}
        for task, v in zip(self.template.tasks, values, strict=True):
            if task.metric.is_barrier:
                v = np.asarray(v).reshape(-1)
                if task.name.startswith(_ARM_VS):  # rows sphere-major: (S, K)
                    v = v.reshape(-1, bound.world.slots(task.name[len(_ARM_VS) :]).capacity)
                out[task.name] = v
        return out

    def check_start(self, q0: Any, world: World | None = None, what: str = "the start") -> None:
        """ConstraintViolationError naming the constraint, robot sphere and world slot (or
        joint, or sphere pair) when q0 lies on or inside one (``what``: how the message names
        q0)."""
        names = self.robot.sphere_names
        moving = np.flatnonzero(self.robot.sphere_link > 0)
        pairs = self.robot.self_collision_pairs
        joints = self.robot.movable_joint_names
        for task, d in self.clearances(q0, world).items():
            if not d.size or d.min() > 0:
                continue
            j = np.unravel_index(int(np.argmin(d)), d.shape)
            if task == "joint_limits":
                side = "lower" if j[0] < len(joints) else "upper"
                where = f"joint {joints[j[0] % len(joints)]} beyond its {side} limit"
            elif task == "self_collision":
                a, b = pairs[j[0]]
                where = f"robot spheres {names[a]!r} and {names[b]!r}"
            else:
                kind = task[len(_ARM_VS) :]
                where = f"robot sphere {names[moving[j[0]]]!r} and {kind} slot {j[1]}"
            raise ConstraintViolationError(
                f"{what} q={np.asarray(q0)} lies inside constraint {task!r}: {where} at "
                f"distance {d.min():.3g}"
            )

    def rollout(
        self,
        q0: Any,
        qd0: Any = None,
        duration: float = 5.0,
        dt: float = 0.01,
        world: World | None = None,
        goal: Any = None,
        safe: bool = False,
        on_error: str = "raise",
    ) -> Trajectory:
        """A rollout from (q0, qd0 = 0) with this world and goal (validated), N = duration /
        dt samples: fixed-step RK4 (one ``lax.scan``, the stages in an inner scan, so the
        policy is traced once; compiled once per structure and sample count), or
        ``safe=True`` the adaptive ``pbds.safe.rollout``. Obstacles move with their
        velocities. ConstraintViolationError for a start inside a constraint (named);
        ``on_error`` as ``pbds.rollout`` (the divergence monitor applies to starts at rest in
        a still world, where E(0) = V(0))."""
        bound = self.with_inputs(world, goal)
        m = self.manifold.dim
        qd0 = np.zeros(m) if qd0 is None else qd0
        if safe:
            from pbds import safe as safe_mode

            self.check_start(q0, bound.world)
            return safe_mode.rollout(bound, q0, qd0, duration, dt, on_error=on_error)
        n = prepare(bound, None, duration, dt, on_error)
        x0, v0 = validate_state(self.manifold, q0, qd0)
        self.check_start(x0, bound.world)
        outs = self._program("rollout", n)(x0, v0, bound.world, bound.goal, float(dt))
        V0, still = float(np.asarray(outs[3])[0]), not bool(bound.world.moving)
        at_rest = not np.any(np.asarray(v0))
        limit = DIVERGENCE_FACTOR * np.sqrt(2 * max(V0, 0.0)) if still and at_rest else np.inf
        return finish(bound, outs, n, float(dt), on_error, lambda: max(limit, SPEED_FLOOR))

    # -- the time-varying protocol (pbds.rollout, pbds.safe.rollout) --------------------------
    def chart_acceleration_at(self, chart: Any, q: Array, qd: Array, t: Array):
        if self.stage is None:
            return self.at(t).chart_acceleration(chart, q, qd)
        qdd, (cond, _, _) = _accelerate(self.at(t), q, qd, self.stage)
        return qdd, cond

    def chart_barrier_distances(self, chart: Any, q: Array, t: Array) -> Array:
        from pbds.safe import static_barrier_distances

        return static_barrier_distances(self.at(t), chart, q)

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array):
        return self.policy.chart_lyapunov(chart, q, qd)

    def speed_limit(self, x0: Any, v0: Any) -> Array:
        """The divergence monitor's limit: ``DIVERGENCE_FACTOR max(sqrt(2 E(0)), |v0|)`` (E
        the weighted energy of ``pbds.energy``) for a still world, none (inf) while an
        obstacle moves (it feeds energy in)."""
        E0 = embedding_lyapunov(self.policy, x0, v0)
        ref = jnp.maximum(jnp.sqrt(2.0 * jnp.maximum(E0, 0.0)), jnp.sqrt(jnp.sum(v0**2)))
        limit = jnp.maximum(DIVERGENCE_FACTOR * ref, SPEED_FLOOR)
        return jnp.where(self.world.moving | jnp.isnan(limit), jnp.inf, limit)


def _accelerate(
    policy: Policy, q: Array, qd: Array, stage: Any = None
) -> tuple[Array, tuple[Array, ...]]:
    """(qdd, (rcond, V, log barrier energy)) from one evaluation of the shares; ``stage``
    (``pbds.limit_stage.AccelerationLimit`` or None) limits eq. 7's solution."""
    P, r, V, lb = sum_shares(policy.shares(0, q, qd), policy.manifold.dim)
    qdd, cond = pinv_solve(P, r)
    if stage is not None:
        qdd = stage.limit(P, r, qdd)
    return qdd, (cond, V, lb)


@functools.lru_cache(maxsize=32)
def _program(treedef: Any, const: tuple, mode: str, n: int):
    """The compiled program of every reach template (and acceleration stage) of this
    structure and these constant (NumPy) leaves, taking their JAX leaves first: ``"call"``
    (q, qd, world, goal) -> qdd; ``"checked"`` the same -> (qdd, rcond, finite, smallest
    constraint distance); ``"values"`` (q, world, goal) -> every leaf task's value;
    ``"rollout"`` (q0, qd0, world, goal, dt) -> the outputs of ``pbds.rollout.finish`` for
    n samples."""
    fixed = {i: np.frombuffer(b, dtype=d).reshape(shape) for i, d, shape, b in const}

    def template(leaves):
        it = iter(leaves)
        full = [fixed[i] if i in fixed else next(it) for i in range(treedef.num_leaves)]
        return jax.tree.unflatten(treedef, full)

    def values(leaves, q, world, goal):
        return tuple(fold.values(fill(template(leaves)[0], world, goal).children, q))

    def call(leaves, q, qd, world, goal):
        template_tree, stage = template(leaves)
        tree = fill(template_tree, world, goal)
        qdd, (cond, _, _) = _accelerate(tree, q, qd, stage)
        if mode == "call":
            return qdd
        ok = jnp.all(jnp.isfinite(qdd)) & jnp.isfinite(cond)
        d = [jnp.min(v) for v in fold.barrier_values(tree.children, q)]
        d_min = jnp.min(jnp.stack(d)) if d else jnp.asarray(jnp.inf, qdd.dtype)
        return jnp.concatenate([qdd, jnp.stack([cond, ok.astype(qdd.dtype), d_min])])

    def run(leaves, q0, qd0, world, goal, dt):
        tree, stage = template(leaves)

        def field(t, y, s):
            qdd, aux = _accelerate(fill(tree, world.at(t), goal), *y, stage)
            return (y[1], qdd), aux

        def observe(t, y, s, aux):
            return (y[0], y[1], jnp.zeros((), jnp.int32), aux[1], aux[2], aux[0])

        _, outs = integrate.fixed_step(
            integrate.RK4, field, (q0, qd0), 0, n, dt, observe=observe, scan_stages=True
        )
        return outs

    if mode == "rollout":
        return jit(run, options=BATCHED_COMPILE_OPTIONS)
    if mode == "values":
        return jit(values, options=ARM_COMPILE_OPTIONS)
    return jit(call, options=ARM_COMPILE_OPTIONS)


def _check_world(world: Any, capacity: Any) -> World:
    if not isinstance(world, World):
        raise DomainError(f"world must be a pbds.world.World, got {type(world).__name__}")
    if capacity is not None and world.capacity != capacity:
        raise DomainError(
            f"this policy was compiled for a world of capacity {capacity}, got "
            f"{world.capacity} (build a world with the same capacity: World.empty(capacity))"
        )
    world.check()
    return world


def reach(
    robot: Any,
    world: World,
    goal: Any,
    design: ReachDesign | None = None,
    frame: str | None = None,
    contact_groups: Sequence[Sequence[str]] = (),
    self_collision: bool = True,
) -> ReachPolicy:
    """A reaching policy for ``robot`` (a ``pbds.robots.SerialRobot`` of revolute joints,
    e.g. ``Panda()`` or ``from_urdf(...)``) among the obstacles of ``world``
    (:class:`pbds.world.World`; its capacity is part of the compiled structure) towards
    ``goal`` (:class:`JointGoal` / :class:`PoseGoal`, or an array (n,) / (4, 4)).

    ``design``: gains and barriers (:class:`ReachDesign`, defaults for an arm in metres);
    ``frame``: the frame a pose goal acts on (default ``"hand_centre"`` when the robot has
    it, else its last link); ``contact_groups``: sequences of link or body names (group g is
    bit g of the world's ``allow`` fields: ``world.with_allowed_contact(kind, slot, g)`` lets
    that group's spheres touch that object); ``self_collision``: the robot's sphere pairs.
    Every robot sphere on a moving link is kept away from every occupied slot.
    """
    D = ReachDesign() if design is None else design
    if not isinstance(D, ReachDesign):
        raise DomainError(f"design must be a ReachDesign, got {type(D).__name__}")
    if not isinstance(robot, SerialRobot):
        raise DomainError(
            f"robot must be a pbds.robots.SerialRobot (Panda(), UR5e(), from_urdf(...)), got "
            f"{type(robot).__name__}"
        )
    if not isinstance(self_collision, (bool, np.bool_)):
        raise DomainError(f"self_collision must be True or False, got {self_collision!r}")
    for g in contact_groups if isinstance(contact_groups, (list, tuple)) else [contact_groups]:
        names = (g,) if isinstance(g, str) else g
        if not (isinstance(names, (list, tuple)) and all(isinstance(x, str) for x in names)):
            raise DomainError(
                "contact_groups must be a sequence of groups, each a link/body name or a "
                f"sequence of names, got {contact_groups!r}"
            )
    robot = interned(robot)
    world = _check_world(world, None)
    goal = as_goal(robot, goal)
    if frame is None:
        frame = "hand_centre" if "hand_centre" in robot.frame_names else robot.link_names[-1]
    groups = tuple(tuple((g,) if isinstance(g, str) else g) for g in contact_groups)
    policy = build_tree(robot, world, goal, D, frame, groups, bool(self_collision))
    stage = acceleration_stage(robot, D)
    return ReachPolicy(_holes(policy), world, goal, robot, frame, D, stage)
