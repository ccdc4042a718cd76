r"""The plan-guided policy: a reaching-scene PBDS policy tracking a carrot along a global plan,
with every constraint task of the scene active, replanning when progress stalls or the world
invalidates the path.

The policy is a :func:`pbds.scenes.reach` policy for a *joint* goal; its goal is a runtime
input, so the carrot is new data for the one compiled program (no recompile per problem, per
plan or per step). Per control period k (dt), a discrete progress ``sigma_k`` along the path
(:class:`pbds.plan.path.JointPath`, arc length in rad) and the carrot ``q_c`` are updated
once (``pbds.integrate.fixed_step``'s ``update``)::

    sigma_k = max(sigma_{k-1}, proj_[sigma_{k-1}, sigma_{k-1} + window](q_k))
    q_c     = q(min(sigma_k + lookahead + lead(sigma_k), L))

with the extra lead ``lead(sigma) = extra * clip((c(sigma) - c_0) / (c_1 - c_0), 0, 1)``
where the path has room: ``c(sigma)`` the smallest robot-to-world distance of the sphere model
along the path over ``[sigma, sigma + lookahead + extra]`` (the stretch the carrot's line may
cut), ``c_0`` = 1.5 cm, ``c_1`` = 5 cm (computed on the host per path, sampled every
0.05 rad). The attractor's pull grows with the carrot's distance (a soft quadratic, stiffness
40 within 0.7 rad), so in free space the arm moves up to ~1.5x faster, and near the shelves
the carrot stays close to the path.

then the policy ``qdd = f(q, qd; world(t), JointGoal(q_c))`` is integrated (RK4) with the
carrot held. Near the end the carrot is the goal itself, and the policy is the plain reaching
policy: it converges to the goal (the scene's Lyapunov function with a fixed goal). On the
way the obstacle barriers, joint limits and self-collision stay in the tree: an obstacle that
moves onto the path after planning is avoided by the barriers (they do not depend on the
plan), and the progress simply waits while the arm is pushed off the path.

Supervision (:meth:`PlanGuided.execute`, every ``chunk`` seconds of simulated time, on the
host): the run *stalls* when the progress grew by less than ``stall_progress`` over the last
``stall_time`` seconds before the end of the path while the arm rests away from the goal
(farther than half the goal
relief's radius, :class:`TrackSettings`: nearer, the arm creeps on to the goal), and
the path is *invalidated* when a moving world puts the rest of the path inside a constraint
at the current time (validity with zero margin); either replans from the current state in the
world at that time (up to ``max_replans`` times). A plan that fails leaves the current path
(or, with none, the straight segment to the goal: the reactive policy alone, which replans
at its first stall); a failed replan ends the replanning.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import integrate
from pbds.baselines.rmpflow import RMPflow
from pbds.compile import BATCHED_COMPILE_OPTIONS, jit
from pbds.errors import DomainError, NonFiniteError
from pbds.plan.carrot import reach_path
from pbds.plan.path import JointPath
from pbds.plan.planner import Plan, PlannerSettings, plan
from pbds.plan.relief import goal_relief, with_radii
from pbds.plan.validity import Validity
from pbds.scenes.reach import ReachPolicy, _accelerate, fill
from pbds.scenes.reach_tasks import JointGoal
from pbds.world import World

__all__ = ["Execution", "PlanGuided", "TrackSettings", "advance", "carrot_acceleration"]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class TrackSettings:
    """Carrot and supervision settings (module docstring): ``lookahead``, ``extra`` (the
    largest extra lead where the path has room; 0: a fixed lookahead) and ``window`` (rad of
    arc length), ``chunk`` and ``stall_time`` (s), ``stall_progress`` (rad); a stall
    also needs the arm at rest (``|qd|_inf < rest_speed``, rad/s) away from the goal
    (``|q - q_goal|_inf > goal_tolerance``, rad); ``max_replans``, ``capacity`` the
    waypoints of a compiled path; ``substeps`` RK4 steps per period; ``adaptive``: instead,
    per period, Dormand-Prince 5(4) steps with error control (``integrate.interval``, rtol
    1e-6): a moving obstacle's barrier is stiff without bound (module docstring);
    ``relief`` (m): the goal-local relief's ``keep`` (:func:`pbds.plan.relief.goal_relief`:
    the self-collision pairs the start or goal bring closer than this, by at most 1 cm, for
    the whole run; 0: no relief at all) and ``relief_world`` its ``keep_world`` (the robot
    spheres that the goal brings closer than this to a static object shrink against its
    kind, by at most ``relief_most``, once the arm is within ``relief_radius`` rad of the
    goal; no stall replans within half of it; docs/plan.md has what it gains and costs);
    ``settle``: the run ends early once the path is done and the arm rests at the goal
    (``|q - q_goal|_inf`` and ``|qd|_inf`` both below it, rad and rad/s; 0: never)."""

    lookahead: float = 0.4
    extra: float = 0.4
    shortest: float = 0.1
    window: float = 1.0
    chunk: float = 0.5
    stall_time: float = 1.5
    stall_progress: float = 0.05
    rest_speed: float = 0.05
    goal_tolerance: float = 0.02
    max_replans: int = 4
    capacity: int = 64
    substeps: int = 1
    adaptive: bool = False
    relief: float = 0.005
    relief_radius: float = 0.3
    relief_most: float = 0.02
    relief_world: float = 0.001
    settle: float = 0.005

    def __post_init__(self) -> None:
        if not (np.isfinite(self.extra) and self.extra >= 0):
            raise DomainError(f"TrackSettings.extra must be finite and >= 0, got {self.extra}")
        for name in (
            "lookahead",
            "window",
            "chunk",
            "stall_time",
            "stall_progress",
            "rest_speed",
            "goal_tolerance",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise DomainError(f"TrackSettings.{name} must be finite and > 0, got {v}")
        for name in ("relief", "relief_most", "relief_world", "settle"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise DomainError(f"TrackSettings.{name} must be finite and >= 0, got {v}")
        if not (np.isfinite(self.relief_radius) and self.relief_radius > 0):
            raise DomainError("TrackSettings.relief_radius must be finite and > 0")
        if not (np.isfinite(self.shortest) and 0 < self.shortest <= self.lookahead):
            raise DomainError("TrackSettings.shortest must be in (0, lookahead]")
        if int(self.max_replans) < 0 or int(self.capacity) < 2:
            raise DomainError("TrackSettings needs max_replans >= 0 and capacity >= 2")


@dataclasses.dataclass(frozen=True)
class Execution:
    """An executed run: ``t`` (N,), ``q``, ``qd`` (N, n), ``progress`` (N,) sampled at dt from
    the start; ``plans`` every plan made (the first, then the replans), ``replans`` how many
    replaced the path, ``status`` ``"ran"`` or ``"diverged"`` (the samples up to the last
    finite one), ``message``, ``seconds`` of execution (wall, plans excluded) and
    ``planning_s`` (wall, all plans)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    progress: np.ndarray
    plans: list[Plan]
    replans: int
    status: str
    message: str
    seconds: float
    planning_s: float

    @property
    def path_length(self) -> float:
        """The executed joint-space path length (rad, Euclidean)."""
        return float(np.sum(np.linalg.norm(np.diff(self.q, axis=0), axis=1)))


def advance(
    path: JointPath, q: Array, sigma: Array, lookahead: float, window: float
) -> tuple[Array, Array]:
    """(sigma_k, q_c): the progress and the carrot of the module docstring for q (n,) and
    the previous progress (trace-safe)."""
    p, _ = path.project(q, sigma, sigma + window)
    sigma = jnp.maximum(sigma, p)
    ahead = sigma + jnp.maximum(lookahead + path.lead_at(sigma), 0.0)
    return sigma, path.point(jnp.minimum(ahead, path.length))


def carrot_acceleration(
    policy: ReachPolicy,
    world: World,
    q: Array,
    qd: Array,
    q_carrot: Array,
    framework: str,
    radii: dict | None = None,
) -> Array:
    """The policy's qdd (n,) at (q, qd) with the carrot ``q_carrot`` as its joint goal, the
    tree resolved by PBDS (with the policy's acceleration stage: its hardware limits) or
    (``framework="rmpflow"``) RMPflow (trace-safe; no stage); ``radii``: the collision tasks'
    radius leaves by task name (:func:`pbds.plan.relief.with_radii`; None: the policy's
    own)."""
    template = policy.template if radii is None else with_radii(policy, radii)
    tree = fill(template, world, JointGoal(q_carrot))
    if framework == "rmpflow":
        return RMPflow(tree.manifold, tree.children).chart_acceleration(0, q, qd)[0]
    return _accelerate(tree, q, qd, policy.stage)[0]  # the hardware-limit stage, if on


def _chunk_program(
    policy: ReachPolicy,
    n: int,
    lookahead: float,
    window: float,
    substeps: int,
    adaptive: bool,
    framework: str = "pbds",
):
    """The compiled ``(q, qd, sigma, on, t0, world, relief, path, dt) -> ((q, qd, sigma, on),
    (q_k, qd_k, sigma_k))`` of n periods (module docstring), kept on the policy; ``on`` the
    goal relief's latch (:class:`pbds.plan.relief.GoalRelief`: its ``near`` radii once the
    arm came within its radius of the path's end); ``framework`` ``"rmpflow"`` resolves the same
    tasks with ``pbds.baselines.RMPflow``."""
    calls = policy.__dict__.setdefault("_calls", {})
    key = ("track", n, float(lookahead), float(window), int(substeps), bool(adaptive), framework)
    if key in calls:
        return calls[key]

    def run(q0, qd0, sigma0, on0, t0, world, relief, path, dt):
        goal = path.point(path.length)

        def update(t, y, s):
            on = s[2] | (jnp.max(jnp.abs(y[0] - goal)) < relief.radius)
            return y, (*advance(path, y[0], s[0], lookahead, window), on)

        def field(t, y, s):
            r = jax.tree.map(lambda a, b: jnp.where(s[2], a, b), relief.near, relief.far)
            qdd = carrot_acceleration(policy, world.at(t0 + t), *y, s[1], framework, r)
            return (y[1], qdd), ()

        def observe(t, y, s, aux):
            return (y[0], y[1], s[0])

        s0 = (sigma0, path.point(sigma0), jnp.asarray(on0))
        if adaptive:

            def period(carry, k):
                y, s, h = carry
                t = k * dt
                y, s = update(t, y, s)
                out = observe(t, y, s, ())
                y, h, _ = integrate.interval(
                    integrate.DP5, lambda ti, yi: field(ti, yi, s), t, y, dt, h
                )
                return (y, s, h), out

            init = ((q0, qd0), s0, jnp.asarray(dt, jnp.float64))
            (y, s, _), outs = jax.lax.scan(period, init, jnp.arange(n))
            return (y[0], y[1], s[0], s[2]), outs
        (y, s), outs = integrate.fixed_step(
            integrate.RK4,
            field,
            (q0, qd0),
            s0,
            n,
            dt,
            update=update,
            observe=observe,
            substeps=substeps,
            scan_stages=True,
        )
        return (y[0], y[1], s[0], s[2]), outs

    calls[key] = jit(run, options=BATCHED_COMPILE_OPTIONS)
    return calls[key]


class PlanGuided:
    """A reach policy (joint goal) guided by OMPL plans (module docstring).

    ``policy``: a :func:`pbds.scenes.reach` policy built for a :class:`JointGoal` (its world
    capacity fixes the worlds it runs in); ``planner``: :class:`PlannerSettings`;
    ``settings``: :class:`TrackSettings`; ``framework``: ``"pbds"``, or ``"rmpflow"`` for the
    baseline (``pbds.baselines.RMPflow`` on the same tasks, the same carrot and supervision).
    """

    def __init__(
        self,
        policy: ReachPolicy,
        planner: PlannerSettings | None = None,
        settings: TrackSettings | None = None,
        framework: str = "pbds",
    ) -> None:
        if not isinstance(policy, ReachPolicy) or policy.goal.kind != "joint":
            raise DomainError("PlanGuided needs a pbds.scenes.reach policy with a joint goal")
        if framework not in ("pbds", "rmpflow"):
            raise DomainError(f"framework must be 'pbds' or 'rmpflow', got {framework!r}")
        self.framework = framework
        self.policy = policy
        self.planner = planner or PlannerSettings()
        self.settings = settings or TrackSettings()
        self.validity = Validity(policy, policy.world)

    def plan(self, q_start: Any, world: World, q_goal: Any, radius_sum: Any = None) -> Plan:
        """A plan in ``world`` (its objects where they are now) from q_start to q_goal;
        ``radius_sum`` (P,) the self-collision pairs' radius sums (None: the policy's)."""
        v = dataclasses.replace(self.validity, world=world, radius_sum=radius_sum)
        return plan(v, q_start, q_goal, self.planner)

    def execute(
        self,
        q0: Any,
        world: World,
        q_goal: Any,
        duration: float = 10.0,
        dt: float = 0.01,
        qd0: Any = None,
        first_plan: Plan | None = None,
    ) -> Execution:
        """Plan (or take ``first_plan``) and execute for ``duration`` s at dt from (q0, qd0 =
        0) in ``world`` (objects moving with their velocities) towards ``q_goal``, replanning
        as the module docstring says. The start is checked (ConstraintViolationError naming
        the constraint, as ``ReachPolicy.check_start``)."""
        bound = self.policy.with_inputs(world, q_goal)
        world, q_goal = bound.world, np.asarray(bound.goal.q_goal)
        S = self.settings
        n = self.policy.manifold.dim
        q = np.asarray(q0, np.float64)
        qd = np.zeros(n) if qd0 is None else np.asarray(qd0, np.float64)
        if (
            q.shape != (n,)
            or qd.shape != (n,)
            or not (np.isfinite(q).all() and np.isfinite(qd).all())
        ):
            raise NonFiniteError(f"q0 and qd0 must be finite ({n},) vectors")
        self.policy.check_start(q, world)
        relief = goal_relief(
            self.policy,
            world,
            q,
            q_goal,
            S.relief,
            S.relief_radius,
            S.relief_most,
            keep_world=S.relief_world,
        )
        pairs = relief.far.get("self_collision")
        pairs = None if pairs is None else np.asarray(pairs)  # one host model per run
        t_plan = time.perf_counter()
        first = first_plan or self.plan(q, world, q_goal, pairs)
        planning = time.perf_counter() - t_plan
        plans = [first]
        waypoints = first.path if first.ok else np.stack([q, q_goal])
        path = self.joint_path(waypoints, world)
        m = max(round(S.chunk / dt), 1)
        total = max(round(duration / dt), 1)
        program = _chunk_program(
            self.policy, m, S.lookahead, S.window, S.substeps, S.adaptive, self.framework
        )
        stall = max(round(S.stall_time / S.chunk), 1)
        ts, qs, qds, ps = [], [], [], []
        history: list[float] = []
        sigma, on, k, replans, status, message = 0.0, False, 0, 0, "ran", ""
        # a first plan that failed leaves the straight segment; a stall on it replans once
        t_exec, moving, gave_up = 0.0, bool(world.moving), False
        while k < total:
            t0 = time.perf_counter()
            (q1, qd1, s1, on), (Q, QD, P) = program(
                q, qd, sigma, on, k * dt, world, relief, path, dt
            )
            Q, QD, P = np.asarray(Q), np.asarray(QD), np.asarray(P)
            t_exec += time.perf_counter() - t0
            take = min(m, total - k)
            ok = np.isfinite(Q[:take]).all(1) & np.isfinite(QD[:take]).all(1)
            if not ok.all():
                j = max(int(np.argmin(ok)), 1)
                ts.append((k + np.arange(j)) * dt)
                qs.append(Q[:j]), qds.append(QD[:j]), ps.append(P[:j])
                status, message = "diverged", f"non-finite state at t = {(k + j) * dt:g} s"
                break
            ts.append((k + np.arange(take)) * dt)
            qs.append(Q[:take]), qds.append(QD[:take]), ps.append(P[:take])
            k += take
            q, qd, sigma = np.asarray(q1), np.asarray(qd1), float(s1)
            if k >= total or not np.isfinite(q).all():
                break
            if max(np.max(np.abs(q - q_goal)), np.max(np.abs(qd))) < S.settle:
                break  # at the goal and at rest: done
            on = bool(on) and not self._unrelieved(q, q_goal, world.at(k * dt))
            history.append(sigma)
            # near the goal (half the relief's radius) the arm creeps on to it: no replans
            creeping = np.max(np.abs(q - q_goal)) < 0.5 * S.relief_radius
            done = sigma >= float(path.length) - 1e-9
            if done or creeping or replans >= S.max_replans or gave_up:
                continue
            stalled = (
                len(history) > stall
                and history[-1] - history[-1 - stall] < S.stall_progress
                and np.max(np.abs(qd)) < S.rest_speed
                and np.max(np.abs(q - q_goal)) > S.goal_tolerance
            )
            invalid = moving and self._invalidated(path, sigma, world.at(k * dt), pairs)
            if stalled or invalid:
                tp = time.perf_counter()
                # the barriers let the arm overshoot a limit by at most their margin: plan
                # from the nearest configuration within the limits
                lo, hi = (np.asarray(x, np.float64) for x in self.policy.robot.joint_limits)
                new = self.plan(np.clip(q, lo, hi), world.at(k * dt), q_goal, pairs)
                planning += time.perf_counter() - tp
                plans.append(new)
                gave_up = not new.ok  # a plan that failed here fails again: stop replanning
                if new.ok:
                    path = self.joint_path(new.path, world.at(k * dt))
                    sigma, replans = 0.0, replans + 1
                    history = []
        return Execution(
            np.concatenate(ts),
            np.concatenate(qs),
            np.concatenate(qds),
            np.concatenate(ps),
            plans,
            replans,
            status,
            message,
            t_exec,
            planning,
        )

    def joint_path(self, waypoints: Any, world: World) -> JointPath:
        """The compiled path through ``waypoints`` with the carrot's reach as its lead
        (:func:`pbds.plan.carrot.reach_path`: longer where the path has room, shorter where
        the carrot's chord would cut a corner near the world)."""
        S = self.settings
        model = dataclasses.replace(self.validity, world=world).model()
        return reach_path(model, waypoints, S.capacity, S.lookahead, S.extra, S.shortest)

    def _unrelieved(self, q: np.ndarray, q_goal: np.ndarray, world: World) -> bool:
        """True when the goal relief may end (:mod:`pbds.plan.relief`): the arm is out of
        its ball and clear of every obstacle in the unrelieved sphere model."""
        if np.max(np.abs(q - q_goal)) <= self.settings.relief_radius:
            return False
        model = dataclasses.replace(self.validity, world=world).model()
        return bool(model.obstacle_clearance(q[None])[0] > 0)

    def _invalidated(self, path: JointPath, sigma: float, world: World, radius_sum: Any) -> bool:
        """True when the rest of the path (from sigma) has a sample inside a constraint of
        ``world`` (zero margin)."""
        W = path.waypoints()
        s = np.asarray(path.s)[np.r_[True, np.diff(np.asarray(path.s)) > 0]]
        rest = np.concatenate([np.asarray(path.point(sigma))[None], W[s > sigma]])
        if len(rest) < 2:
            return False
        v = dataclasses.replace(
            self.validity, world=world, margin=0.0, self_margin=0.0, radius_sum=radius_sum
        )
        return bool(np.min(v.for_query(rest[0], rest[-1]).path(rest)) <= 0)
