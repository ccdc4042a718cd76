r"""State and motion validity from a reaching scene's own collision model, batched over states.

A configuration q is *valid* for a :class:`pbds.scenes.reach.ReachPolicy` and a world when
every constraint task of the policy's tree keeps a clearance::

    c(q) = min( min_rows d_obstacle(q) - m(q),  min_pairs d_self(q) - m_self,
                min_joints d_limit(q) )  >  0

with ``d_obstacle`` the robot-sphere-vs-slot distances of every ``arm_vs_<kind>`` family
(masked rows and allowed contacts report ``INACTIVE_DISTANCE``), ``d_self`` the
self-collision pairs and ``d_limit`` the distances to the widened joint limits: exactly the
barrier tasks' values (``pbds.fold.barrier_values``) of the tree the policy executes, so the
planner and the policy agree on what is free. The obstacle margin ramps down towards the
planning query's endpoints q_e, to a floor ``f_e = clip(keep c_0(q_e), 0, margin)`` (c_0 the
clearance without margin, ``keep`` = 1/2)::

    m(q) = min(margin, min_e f_e + margin |q - q_e| / ramp)

so a start or goal that touches an obstacle within the margin (a grasp in a shelf) stays
valid while the path keeps ``margin`` away from the obstacles except near it, and half the
endpoint's own clearance even there: the policy's barriers hold the arm a few mm off any
surface (their metric grows as ``exp((L / x)^2)``), so a path that grazes the obstacles on
the way into a goal pocket is one it cannot follow. An endpoint that the sphere model
itself puts inside a constraint (a goal the conservative spheres overlap by a few mm) gets a
slack ``s_e = max(0, -c(q_e)) + 1e-4`` added within ``ramp`` of it,
``s_e max(0, 1 - |q - q_e| / ramp)``: the plan may end there (the policy's barriers then stop
the arm at the boundary, as close as its model allows). :class:`Validity` evaluates c on a
batch (B, n): by default on the host (:class:`pbds.plan.host.HostClearance`: NumPy kinematics
and distances with a broad phase, values at or above its cap reported as the cap; ~10x the
compiled call's states per second on the MotionBenchMaker scenes), or (``host=False``, the
reference) in one compiled call of the policy's own tree (one program per policy structure and
batch size, shared by every world of the capacity). :meth:`Validity.motion` checks a straight
joint-space segment at a joint resolution ``resolution`` (rad, max norm) in batches of
``batch`` samples.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import fold
from pbds.compile import BATCHED_COMPILE_OPTIONS, jit
from pbds.errors import DomainError
from pbds.plan.host import HostClearance
from pbds.plan.relief import radii, with_radii
from pbds.scenes.reach import ReachPolicy, fill
from pbds.world import World

__all__ = ["Validity", "clearances", "ramped"]

Array = jax.Array


def _barrier_names(policy: ReachPolicy) -> tuple[str, ...]:
    return tuple(t.name for t in policy.template.tasks if t.metric.is_barrier)


def clearances(
    policy: ReachPolicy,
    Q: Array,
    world: World,
    ends: Array,
    floor: Array,
    slack: Array,
    margin: Array,
    ramp: Array,
    self_margin: Array,
    radius_sum: Array,
) -> Array:
    """c(q) (B,) of the module docstring for the configurations ``Q`` (B, n) (trace-safe);
    ``ends`` (2, n) the query's endpoints of the margin ramp, ``floor`` and ``slack`` (2,)
    theirs; ``radius_sum`` (P,) the self-collision pairs' radius sums."""
    template = policy.template
    if radius_sum.size:
        template = with_radii(policy, {"self_collision": radius_sum})
    tree = fill(template, world, policy.goal)
    names = _barrier_names(policy)

    def one(q):
        m, relief = ramped(jnp, q[None], ends, floor, slack, margin, ramp)
        m, relief = m[0], relief[0]
        out = []
        for name, v in zip(names, fold.barrier_values(tree.children, q), strict=True):
            v = jnp.min(jnp.reshape(v, -1))
            if name.startswith("arm_vs_"):
                v = v - m
            elif name == "self_collision":
                v = v - self_margin
            out.append(v)
        return jnp.min(jnp.stack(out)) + relief

    return jax.vmap(one)(Q)


def ramped(xp: Any, Q: Any, ends: Any, floor: Any, slack: Any, margin: Any, ramp: Any):
    """(m(q), relief(q)) (B,) of the module docstring for Q (B, n), in ``xp`` (numpy or
    jax.numpy)."""
    de = xp.sqrt(xp.sum((Q[:, None] - ends[None]) ** 2, -1))  # (B, 2)
    m = xp.minimum(margin, xp.min(floor[None] + margin * de / ramp, 1))
    relief = xp.sum(slack[None] * xp.maximum(0.0, 1.0 - de / ramp), 1)
    return m, relief


def _program(policy: ReachPolicy):
    """The compiled ``(Q, world, ends, floor, slack, margin, ramp, self_margin, radius_sum) ->
    c`` with this
    policy's template bound (its arrays constants: no pytree to flatten per call), kept on
    the policy (one compile per policy and batch size)."""
    calls = policy.__dict__.setdefault("_calls", {})
    if "validity" not in calls:
        calls["validity"] = jit(
            functools.partial(clearances, policy), options=BATCHED_COMPILE_OPTIONS
        )
    return calls["validity"]


@dataclasses.dataclass
class Validity:
    """Validity of states and segments for ``policy`` in ``world`` (module docstring).

    ``margin`` (m) and ``ramp`` (rad): the obstacle margin and its ramp at ``ends`` (set per
    query with :meth:`for_query`); ``self_margin`` (m) on the self-collision pairs;
    ``resolution`` (rad): the largest joint step between checked samples of a segment;
    ``batch``: samples per call, ``first`` those of a segment's first call; ``host``:
    evaluate on the host (module docstring), else with the compiled tree program;
    ``radius_sum`` (P,): the self-collision pairs' radius sums (None: the policy's own;
    :func:`pbds.plan.relief.goal_relief`). ``calls`` counts calls, ``states`` the states
    checked.
    """

    policy: ReachPolicy
    world: World
    margin: float = 0.01
    ramp: float = 0.2
    self_margin: float = 0.0
    resolution: float = 0.03
    batch: int = 32
    first: int = 6
    ends: np.ndarray | None = None
    floor: np.ndarray | None = None
    slack: np.ndarray | None = None
    host: bool = True
    radius_sum: np.ndarray | None = None
    calls: int = 0
    states: int = 0
    _model: tuple[World, Any, HostClearance] | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.policy, ReachPolicy):
            raise DomainError(f"policy must be a ReachPolicy, got {type(self.policy).__name__}")
        for name in ("margin", "self_margin"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise DomainError(f"Validity.{name} must be finite and >= 0")
        for name in ("ramp", "resolution"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise DomainError(f"Validity.{name} must be finite and > 0")
        self.policy.with_inputs(self.world)  # validated: capacity and values
        n = self.policy.manifold.dim
        if self.ends is None:
            self.ends = np.full((2, n), 1e3)
        if self.slack is None:
            self.slack = np.zeros(2)
        if self.floor is None:
            self.floor = np.zeros(2)
        own = radii(self.policy).get("self_collision", np.zeros(0))
        if self.radius_sum is None:
            self.radius_sum = own
        self.radius_sum = np.asarray(self.radius_sum, np.float64)
        if self.radius_sum.shape != own.shape or not np.isfinite(self.radius_sum).all():
            raise DomainError(f"Validity.radius_sum must be finite with shape {own.shape}")

    @property
    def dim(self) -> int:
        return self.policy.manifold.dim

    def for_query(self, q_a: Any, q_b: Any, world: World | None = None) -> Validity:
        """This checker with the margin ramp at ``q_a`` and ``q_b`` (and another world), and
        the endpoints' slack (module docstring)."""
        ends = np.stack([np.asarray(q_a, np.float64), np.asarray(q_b, np.float64)])
        w = self.world if world is None else world
        out = dataclasses.replace(
            self, world=w, ends=ends, floor=np.zeros(2), slack=np.zeros(2), calls=0, states=0
        )
        c = out.clearance(ends)  # m = 0 at the ends
        out.slack = np.maximum(0.0, -c) + np.where(c <= 0, 1e-4, 0.0)
        out.floor = np.clip(0.5 * c, 0.0, self.margin)
        return out

    def model(self) -> HostClearance:
        """The host model of this checker's world (built once per world)."""
        if (
            self._model is None
            or self._model[0] is not self.world
            or self._model[1] is not self.radius_sum
        ):
            model = HostClearance.of(self.policy, self.world, radius_sum=self.radius_sum)
            self._model = (self.world, self.radius_sum, model)
        return self._model[2]

    def clearance(self, Q: Any) -> np.ndarray:
        """c(q) (B,) for configurations Q (B, n) or (n,) -> (1,); on the host, or in padded
        batches of the compiled program (``host=False``)."""
        Q = np.atleast_2d(np.asarray(Q, np.float64))
        if self.host:
            m, relief = ramped(np, Q, self.ends, self.floor, self.slack, self.margin, self.ramp)
            self.calls += 1
            self.states += len(Q)
            return self.model().clearance(Q, m, self.self_margin) + relief
        out = []
        for k in range(0, len(Q), self.batch):
            chunk = Q[k : k + self.batch]
            size = 1 if len(chunk) == 1 else self.batch
            pad = np.concatenate([chunk, np.repeat(chunk[-1:], size - len(chunk), 0)])
            c = _program(self.policy)(
                pad,
                self.world,
                self.ends,
                self.floor,
                self.slack,
                float(self.margin),
                float(self.ramp),
                float(self.self_margin),
                self.radius_sum,
            )
            out.append(np.asarray(c)[: len(chunk)])
            self.calls += 1
            self.states += len(chunk)
        return np.concatenate(out) if out else np.zeros(0)

    def valid(self, q: Any) -> bool:
        """True when c(q) > 0 for one configuration q (n,)."""
        return bool(self.clearance(q)[0] > 0)

    def segment(self, q_a: Any, q_b: Any) -> np.ndarray:
        """The samples (m, n) of the segment q_a -> q_b at the resolution, endpoints included."""
        a, b = np.asarray(q_a, np.float64), np.asarray(q_b, np.float64)
        m = max(int(np.ceil(np.max(np.abs(b - a)) / self.resolution)), 1)
        s = np.linspace(0.0, 1.0, m + 1)[:, None]
        return a + s * (b - a)

    def motion(self, q_a: Any, q_b: Any) -> bool:
        """True when every sample of the segment q_a -> q_b, both ends included, is valid
        (OMPL's trees check a new state through the segment that reaches it, from either end);
        checked in a coarse-to-fine order, ``first`` samples, then a batch at a time,
        stopping at the first invalid batch (most rejected segments stop at the first)."""
        S = self.segment(q_a, q_b)
        order = np.argsort(_van_der_corput(len(S)), kind="stable")
        cuts = [0, *range(min(self.first, len(S)), len(S), self.batch), len(S)]
        for a, b in itertools.pairwise(cuts):
            if b > a and not np.all(self.clearance(S[order[a:b]]) > 0):
                return False
        return True

    def path(self, path: Any) -> np.ndarray:
        """c at every sample of a piecewise-linear path (P, n) at the resolution: the
        minimum per segment (P - 1,)."""
        P = np.asarray(path, np.float64)
        segs = [self.segment(P[i], P[i + 1]) for i in range(len(P) - 1)]
        if not segs:
            return np.zeros(0)
        c = self.clearance(np.concatenate(segs))
        ends = np.cumsum([len(s) for s in segs])
        return np.array([c[a:b].min() for a, b in zip(np.r_[0, ends[:-1]], ends, strict=True)])


def _van_der_corput(n: int) -> np.ndarray:
    """The base-2 radical inverse of 0..n-1 (n,): a coarse-to-fine order of n samples."""
    i = np.arange(n)
    out = np.zeros(n)
    f = 0.5
    while np.any(i):
        out += f * (i & 1)
        i >>= 1
        f *= 0.5
    return out
