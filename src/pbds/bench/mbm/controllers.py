"""Controllers for ``pbds bench mbm``: the protocol, the default reactive PBDS controller,
and RMPflow / APF on the same tasks.

The runner (:mod:`pbds.bench.mbm.run`) needs only this protocol::

    make_controller(robot) -> controller
    controller.name                                       # str, the table's column
    controller.compile(duration, dt) -> float             # warm-up; seconds spent compiling
    controller.rollout(q0, world, q_goal, duration, dt, allowed=None) -> Rollout

``world`` is a :class:`pbds.bench.mbm.loader.World`, ``q0`` and ``q_goal`` (7,) arm
configurations, ``allowed`` the object the fingers may touch (the grasped one). A rollout
returns the executed trajectory from q0, sampled at dt, and why it ended (:class:`Rollout`);
it never raises for a problem it cannot solve.

The default controller (:class:`ReachController`) is built from the public API only: joint
damping, a joint-space goal attractor (:class:`JointError`, the goal a leaf), joint limits,
and one kinematics node (``ArmKinematics``) feeding a ``SphereBoxDistances`` family of every
moving collision sphere against every obstacle slot and a ``SpherePairDistances`` family of
the self-collision pairs. The world is data: the obstacle slots have a fixed capacity
(cylinders as their bounding boxes), unused slots and the finger rows of the grasped object
hold a box 100 m away, and every pose, size and the goal are array leaves, so one compiled
rollout (``pbds.rollout``'s program is keyed by the tree's structure) serves every problem
and scenario. Joint limits are padded by ``joint_margin``: a start or goal exactly on a
limit is then at distance ``joint_margin`` > 0 (the barrier of a state at distance 0 is
infinite and ``pbds.rollout`` refuses such a start).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds._pytree import pytree
from pbds.bench.mbm.loader import World
from pbds.errors import (
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
)
from pbds.maps.base import Map
from pbds.maps.robot import ArmKinematics, SphereBoxDistances, SpherePairDistances

__all__ = [
    "APFController",
    "JointError",
    "ReachController",
    "ReachDesign",
    "Rollout",
    "SoftQuadratic",
    "make_controller",
    "open_hand_panda",
]

FAR = np.array([0.0, 0.0, -100.0])
"""Centre of the box in unused obstacle slots (100 m below the base: never within reach)."""


@dataclasses.dataclass(frozen=True)
class Rollout:
    """An executed trajectory: ``t`` (N,), ``q`` and ``qd`` (N, 7) from the start at the
    rollout's dt, and ``status``: ``"ran"`` (the whole duration), ``"diverged"`` (NaN or a
    ``pbds.DivergenceError``: the samples up to the last finite one), ``"ill_posed"``, or
    ``"start_refused"`` (the controller's own model puts the start inside a constraint: one
    sample); ``message`` says why for the others; ``info`` a controller's own figures (the
    plan-guided controller's planning time, replans, path lengths) for the run's record."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    status: str
    message: str = ""
    seconds: float = 0.0
    info: dict = dataclasses.field(default_factory=dict)


@pytree
class JointError(Map):
    """q -> q - goal on R^n (a goal attractor's map; the goal is an array leaf, so a new goal
    is new data for the same compiled program)."""

    goal: jax.Array

    def __init__(self, goal: Any) -> None:
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(g)):
            raise DomainError(f"the joint goal must be finite, got {g}")
        object.__setattr__(self, "goal", jnp.asarray(g))

    @property
    def codomain(self) -> manifolds.Manifold:
        return manifolds.Euclidean(int(self.goal.shape[0]))

    @property
    def domain_dim(self) -> int:
        return int(self.goal.shape[0])

    def __call__(self, x: jax.Array) -> jax.Array:
        return x - self.goal

    def jet(self, jet: tuple) -> tuple:
        """A translation: (q - goal, qd, k, J) unchanged otherwise."""
        y, u, k, J = jet
        return y - self.goal, u, k, J


def open_hand_panda(opening: float = 0.04) -> pbds.robots.Panda:
    """``pbds.robots.Panda(finger_opening=opening)``: the judge's open hand."""
    return pbds.robots.Panda(finger_opening=opening)


@dataclasses.dataclass(frozen=True)
class ReachDesign:
    """Gains (SI units, radians) of the default reaching policy.

    Goal: ``goal_gain * delta^2 (sqrt(1 + (|q - g| / delta)^2) - 1)`` (quadratic within
    ``goal_delta`` rad of the goal, linear beyond: with the damping, a terminal joint speed
    of about goal_gain goal_delta / joint_damping). Barriers ``(a, b)`` of eq. 12 and
    activation distances ``beta`` of eq. 13. ``capacity``: obstacle slots (the largest
    MotionBenchMaker Panda scene has 21 primitives).
    """

    joint_damping: float = 4.0
    goal_gain: float = 16.0
    goal_delta: float = 0.5
    joint_barrier: tuple[float, float] = (0.02, 2.0)
    beta_joint: float = 0.3
    joint_margin: float = 0.01
    box_barrier: tuple[float, float] = (2e-3, 2.0)
    beta_box: float = 0.12
    self_barrier: tuple[float, float] = (2e-3, 2.0)
    beta_self: float = 0.05
    capacity: int = 24


@dataclasses.dataclass(frozen=True)
class SoftQuadratic:
    """Phi(y) = gain delta^2 (sqrt(1 + |y|^2 / delta^2) - 1): quadratic (gain |y|^2 / 2)
    within delta, linear (slope gain delta) beyond. Compares and hashes by value, so two
    controllers with the same gains share one compiled program (a potential is static)."""

    gain: float
    delta: float

    def __call__(self, y: jax.Array) -> jax.Array:
        d2 = self.delta**2
        return self.gain * d2 * (jnp.sqrt(1.0 + jnp.sum(y**2) / d2) - 1.0)


class _TaskTree:
    """The task tree of :class:`ReachController` for one robot and design; :meth:`children`
    builds it for a world and a goal (same structure every time)."""

    def __init__(self, robot: Any, design: ReachDesign) -> None:
        self.robot, self.design = robot, design
        self.kin = ArmKinematics(robot, None, "hand_centre")
        self.moving = np.flatnonzero(np.asarray(robot.sphere_link) != 0)
        self.radii = np.asarray(robot.sphere_radii)
        names = tuple(robot.sphere_names)
        self.finger = np.array([n.split("/")[0].endswith("finger") for n in names])
        self.pairs = np.asarray(robot.self_collision_pairs).reshape(-1, 2)
        self.goal = SoftQuadratic(float(design.goal_gain), float(design.goal_delta))
        lo, hi = robot.joint_limits
        self.lower = np.asarray(lo) - design.joint_margin
        self.upper = np.asarray(hi) + design.joint_margin

    def slots(self, world: World, allowed: str | None) -> tuple[np.ndarray, ...]:
        """(centre, rotation, half extents) per row (sphere-major), padded with the far box."""
        c, R, size, obj = world.bounding_boxes()
        cap = self.design.capacity
        if len(obj) > cap:
            raise DomainError(f"the world has {len(obj)} primitives, more than capacity {cap}")
        C = np.tile(FAR, (cap, 1))
        Rs = np.tile(np.eye(3), (cap, 1, 1))
        H = np.full((cap, 3), 0.01)
        C[: len(obj)], Rs[: len(obj)], H[: len(obj)] = c, R, size / 2
        grasped = np.array([o == allowed for o in obj] + [False] * (cap - len(obj)))
        s = np.repeat(self.moving, cap)
        b = np.tile(np.arange(cap), self.moving.size)
        off = self.finger[s] & grasped[b]  # fingers may touch the grasped object
        centre = np.where(off[:, None], FAR, C[b])
        return s, centre, Rs[b], H[b]

    def children(self, world: World, q_goal: Any, allowed: str | None) -> list[Any]:
        D = self.design
        R7 = manifolds.Euclidean(self.robot.dof)
        s, centre, rot, half = self.slots(world, allowed)
        boxes = SphereBoxDistances(self.kin.layout, s, self.radii[s], centre, rot, half)
        p = self.pairs
        selfc = SpherePairDistances(
            self.kin.layout, p[:, 0], p[:, 1], self.radii[p[:, 0]] + self.radii[p[:, 1]]
        )
        return [
            tasks.Damping(maps.Identity(R7), gain=D.joint_damping, name="joint_damping"),
            tasks.Attractor(JointError(q_goal), potential=self.goal, name="joint_goal"),
            tasks.JointLimit(self.lower, self.upper, D.joint_barrier, beta=D.beta_joint),
            pbds.Node(
                self.kin,
                [
                    tasks.Obstacle(boxes, D.box_barrier, beta=D.beta_box, name="arm_vs_world"),
                    tasks.Obstacle(selfc, D.self_barrier, beta=D.beta_self, name="self"),
                ],
                name="kinematics",
            ),
        ]


def run_policy(policy: Any, q0: Any, duration: float, dt: float) -> Rollout:
    """``pbds.rollout`` of ``policy`` from q0 at rest, classified (see :func:`classified`)."""
    q0 = np.asarray(q0, dtype=np.float64)
    z = np.zeros_like(q0)
    return classified(
        lambda on_error: pbds.rollout(policy, q0, z, duration, dt, on_error=on_error), q0, dt
    )


def classified(rollout: Callable[[str], Any], q0: np.ndarray, dt: float) -> Rollout:
    """The :class:`Rollout` of ``rollout(on_error)`` (a trajectory with t, x, v) from q0 at
    rest: a refused start, or a failed rollout rerun with ``on_error="return"`` to keep what
    was executed, cut at the first non-finite state."""
    z = np.zeros_like(q0)
    t0 = time.perf_counter()
    try:
        tr = rollout("raise")
        status, msg = "ran", ""
    except ConstraintViolationError as e:
        return Rollout(np.zeros(1), q0[None], z[None], "start_refused", str(e))
    except (NonFiniteError, IllPosedPolicyError) as e:
        status = "ill_posed" if isinstance(e, IllPosedPolicyError) else "diverged"
        msg = str(e)
        tr = rollout("return")
    seconds = time.perf_counter() - t0
    x, v = np.asarray(tr.x), np.asarray(tr.v)
    ok = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(v), axis=1)
    n = int(np.argmin(ok)) if not ok.all() else len(ok)
    if n < len(ok) and status == "ran":
        status, msg = "diverged", f"non-finite state at t = {n * dt:g} s"
    n = max(n, 1)
    return Rollout(np.asarray(tr.t)[:n], x[:n], v[:n], status, msg, seconds)


class ReachController:
    """The default controller (module docstring): ``ReachController(robot, design,
    framework)`` with ``framework`` ``"pbds"`` (``pbds.Policy``) or ``"rmpflow"``
    (``pbds.baselines.RMPflow`` on the same tasks)."""

    def __init__(
        self, robot: Any, design: ReachDesign | None = None, framework: str = "pbds"
    ) -> None:
        if framework not in ("pbds", "rmpflow"):
            raise DomainError(f"framework must be 'pbds' or 'rmpflow', got {framework!r}")
        self.name = framework
        self.framework = framework
        self.tree = _TaskTree(robot, design or ReachDesign())

    def policy(self, world: World, q_goal: Any, allowed: str | None = None) -> Any:
        """The policy for one world and goal (the same structure for every world)."""
        R7 = manifolds.Euclidean(self.tree.robot.dof)
        children = self.tree.children(world, q_goal, allowed)
        if self.framework == "rmpflow":
            from pbds.baselines import RMPflow

            return RMPflow(R7, children)
        return pbds.Policy(R7, children)

    def compile(self, duration: float, dt: float) -> float:
        """Compile the rollout (an empty world, start at the limits' centre); returns the
        compile time: the first call's wall time minus a second identical call's."""
        q = (self.tree.lower + self.tree.upper) / 2
        world = _empty_world()
        first = run_policy(self.policy(world, q), q, duration, dt).seconds
        again = run_policy(self.policy(world, q), q, duration, dt).seconds
        return max(first - again, 0.0)

    def rollout(
        self,
        q0: Any,
        world: World,
        q_goal: Any,
        duration: float,
        dt: float,
        allowed: str | None = None,
    ) -> Rollout:
        return run_policy(self.policy(world, q_goal, allowed), q0, duration, dt)


def _empty_world() -> World:
    z3, z33, z = np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0)
    return World((), z3, z33, z3, (), z3, z33, z, z)


class APFController(ReachController):
    """Khatib's potential field (``pbds.baselines.APF``) on the same distances: the
    arm-vs-world and self-collision families composed with the kinematics, and the padded
    joint limits, as FIRAS obstacles with influence ``rho0`` (default: the box activation
    distance 0.12 m) and gain ``eta`` (1e-4: one pair's repulsion, with a unit distance
    gradient, equals the attraction of a 1 rad error at 4 cm); joint-space attraction
    ``k_att`` = 1 and damping ``k_v`` = 2 (critical damping of the unit mass)."""

    def __init__(
        self,
        robot: Any,
        design: ReachDesign | None = None,
        k_att: float = 1.0,
        k_v: float = 2.0,
        eta: float = 1e-4,
        rho0: float | None = None,
    ) -> None:
        super().__init__(robot, design)
        self.name = "apf"
        self.k_att, self.k_v, self.eta = float(k_att), float(k_v), float(eta)
        self.rho0 = float(self.tree.design.beta_box if rho0 is None else rho0)

    def policy(self, world: World, q_goal: Any, allowed: str | None = None) -> Any:
        from pbds.baselines import APF

        kids = self.tree.children(world, q_goal, allowed)
        node = kids[3]
        obstacles = [maps.compose(t.map, node.map) for t in node.children]
        obstacles.append(kids[2].map)  # joint limits
        return APF(q_goal, obstacles, self.k_att, self.eta, self.rho0, self.k_v)


def make_controller(robot: Any, name: str = "pbds") -> Any:
    """The controller ``name`` for ``robot``: ``"pbds"`` the public reaching-scene builder
    (:mod:`pbds.bench.mbm.reach_controller`), ``"pbds-tree"`` the hand-built task tree of
    this module, ``"rmpflow"`` RMPflow on that tree's tasks, ``"apf"`` the potential field,
    ``"pbds-plan"`` the reach policy guided by OMPL plans
    (:mod:`pbds.bench.mbm.plan_controller`, needs ``pbds[plan]``), ``"rmpflow-plan"``
    RMPflow on the reach policy's tasks guided by the same planner."""
    if name == "apf":
        return APFController(robot)
    if name == "pbds":
        from pbds.bench.mbm.reach_controller import ReachSceneController

        return ReachSceneController(robot)
    if name in ("pbds-plan", "rmpflow-plan"):
        from pbds.bench.mbm.plan_controller import PlanController

        return PlanController(robot, framework=name.removesuffix("-plan"))
    return ReachController(robot, framework="pbds" if name == "pbds-tree" else name)
