"""The multi-task PBDS policy (eq. 7-8) evaluated over a tree of task maps (Appx. B).

In a chart q of the robot manifold M, with task coordinates y_i = f_i(q),

    qdd = (sum_i J_i^T W_i J_i)^+ sum_i J_i^T W_i A_i,
    A_i = g_i^-1 (F_D,i - grad Phi_i) - (Jdot_i + Xi_i) qd,   Xi_i qd = Gamma_i(ydot_i, ydot_i).

The sign of Xi is that of the derivation (Appx. C-III, Sec. IV-C): the task-space geodesic
acceleration is subtracted; eq. 8 as printed has ``- Xi``.

Kinematics are shared through the tree: every node carries the second-order jet of its
coordinates along the robot's motion, (y, ydot, Jdot qd, J) with J = dy/dq, pushed through
each edge map once with nested ``jax.jvp`` (J by one batched jvp over the m columns). A leaf
task then adds J^T W J and J^T W A to the sums. This is forward accumulation of the same
quantities that eq. 16-19 pull up the tree (see ``pbds.tree`` for the pull-up form); both
equal the flat policy, in which every task's map is composed down to the root.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import (
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    OffManifoldError,
    ShapeError,
)
from pbds.manifolds import Manifold
from pbds.maps.base import Map
from pbds.tasks.task import Task

__all__ = [
    "ARM_COMPILE_OPTIONS",
    "BATCHED_COMPILE_OPTIONS",
    "CPU_COMPILE_OPTIONS",
    "LOOP_EMITTERS",
    "NO_YNN_FUSION",
    "SEQUENTIAL_SCHEDULE",
    "Jet",
    "Node",
    "Policy",
    "PolicyBase",
    "TaskTree",
    "compile_options",
    "jit",
    "pinv_solve",
    "push",
    "push_jet",
]

Array = jax.Array
Jet = tuple[Array, Array, Array, Array]
"""(y, ydot, Jdot qd, J): position, velocity, second-order term and Jacobian w.r.t. q."""

MANIFOLD_TOL = 1e-6
"""Largest accepted distance of an input point from the manifold (and relative tangent error)."""


SEQUENTIAL_SCHEDULE = {"xla_cpu_scheduler_type": "CPU_SCHEDULER_TYPE_MEMORY_OPTIMIZED"}
"""XLA's memory-optimised CPU schedule. XLA's default CPU schedule orders a program for
concurrency and its thunk executor then runs independent kernels on several threads; a policy
call is a few hundred kernels of a microsecond each, for which the hand-offs between threads
cost more than they overlap on this 2-core machine. Measured (same run, interleaved): the
Panda small scene of ``pbds bench perf`` 130 -> 48 us, the mug-scene call 222 -> 164 us (first
scene version) and 251 -> 226 us (current), the S^2 and planar calls unchanged (16, 13 us).
With it, XLA 0.10.2's CPU runtime deadlocked (every thread waiting, reproducibly) on a vmapped
call of 4096 Panda states x 100 tasks; never seen on single-state calls. Hence it applies to
single-state calls only (:func:`jit`); batched calls and rollout scans use XLA's defaults."""

NO_YNN_FUSION = {"xla_cpu_experimental_ynn_fusion_type": ""}
"""XLA 0.10's CPU backend hands some small fusions (reductions over a length-3 axis, tiny
dots) to its YNN library; for policy calls these run slower than XLA's own loops. Measured
on the 1024-state mug batch (same run, A/B): 137 -> 110 ms CPU time, 86 -> 70 ms wall; single
calls: see ``CPU_COMPILE_OPTIONS``."""

LOOP_EMITTERS = {"xla_cpu_use_fusion_emitters": False}
"""XLA's CPU loop emitters instead of its newer fusion emitters: fewer, larger kernels for the
mug scene's fusions, more time for other policies. Measured (same run, interleaved, one CPU),
on top of ``SEQUENTIAL_SCHEDULE`` and ``NO_YNN_FUSION``: the mug-scene call 148 -> 126 us back
to back and 271 -> 242 us with the process asleep 0.5 ms between calls (1024-state batch 4%
faster); the Panda scaling policy (a ``FunctionMap`` kinematics node) 33 -> 45 us at 1 task,
332 -> 176 us at 1000 tasks (no gain there over ``NO_YNN_FUSION`` alone). Hence it is in
``ARM_COMPILE_OPTIONS`` and ``BATCHED_COMPILE_OPTIONS``, not in the engine's default."""

CPU_COMPILE_OPTIONS: dict[str, Any] = {**SEQUENTIAL_SCHEDULE, **NO_YNN_FUSION}
"""XLA options of the single-state calls compiled by :func:`jit` on the CPU (``clear()`` it
before the first call of a policy to get XLA's defaults). ``NO_YNN_FUSION`` measured on the
Panda scaling policy (same run, one CPU): 323 -> 99 us at 1000 tasks, 45 -> 42 us at 100,
unchanged at 1; on the mug-scene call 186 -> 148 us."""

ARM_COMPILE_OPTIONS: dict[str, Any] = {**CPU_COMPILE_OPTIONS, **LOOP_EMITTERS}
"""XLA options of the mug scene's single-state call (``scene.acceleration``): measured best
there (see ``LOOP_EMITTERS``). A copy, not a view: ``clear()`` it too for XLA's defaults."""

BATCHED_COMPILE_OPTIONS: dict[str, Any] = {**LOOP_EMITTERS, **NO_YNN_FUSION}
"""XLA options of the batched calls compiled with ``jit(fn, options=BATCHED_COMPILE_OPTIONS)``
(the mug scene's ``batched_acceleration``; no ``SEQUENTIAL_SCHEDULE``, see there)."""


def compile_options(options: dict[str, Any] | None = None) -> dict[str, Any]:
    """``options`` (default ``CPU_COMPILE_OPTIONS``) when there are any, the default backend
    is the CPU and this XLA accepts them, else ``{}``."""
    opts = dict(CPU_COMPILE_OPTIONS if options is None else options)
    if not opts:
        return {}
    key = tuple(sorted(opts.items()))
    if key not in _ACCEPTED:
        try:
            ok = jax.default_backend() == "cpu"
            if ok:
                jax.jit(lambda x: x + 1.0, compiler_options=opts).lower(1.0).compile()
        except Exception:  # an XLA without these options: keep its defaults
            ok = False
        _ACCEPTED[key] = ok
    return opts if _ACCEPTED[key] else {}


_ACCEPTED: dict[tuple, bool] = {}


def _top_level() -> bool:
    """True outside any JAX trace (jit, vmap, grad, ...)."""
    try:
        from jax._src.core import trace_state_clean

        return bool(trace_state_clean())
    except Exception:  # pragma: no cover - a JAX without it: never use the options
        return False


class _Jit:
    """``jax.jit(fn)`` compiled with :func:`compile_options` when called at the top level
    (XLA options may only be given to a top-level computation); inside another trace (a
    user's ``jit`` or ``vmap`` of it) the same function without them. The options are looked
    up at the first top-level call, so importing pbds does not start a backend."""

    def __init__(self, fn: Any, kwargs: dict[str, Any], options: dict[str, Any]) -> None:
        # Name and docstring only: merging fn.__dict__ would copy the attributes of a wrapped
        # _Jit (e.g. under jax.vmap) over this one's.
        functools.update_wrapper(self, fn, updated=())
        self._fn, self._kwargs, self._options = fn, kwargs, options
        self._plain = jax.jit(fn, **kwargs)
        self._fast: Any = None

    def _top(self) -> Any:
        if self._fast is None:
            opts = compile_options(self._options)
            self._fast = (
                jax.jit(self._fn, compiler_options=opts, **self._kwargs) if opts else self._plain
            )
        return self._fast

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if _top_level():
            return self._top()(*args, **kwargs)
        return self._plain(*args, **kwargs)

    def lower(self, *args: Any, **kwargs: Any) -> Any:
        return (self._top() if _top_level() else self._plain).lower(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plain, name)


def jit(fn: Any = None, *, options: dict[str, Any] | None = None, **kwargs: Any) -> Any:
    """``jax.jit`` with :func:`compile_options` of ``options`` (default
    ``CPU_COMPILE_OPTIONS``, read at the first call) at the top level (see ``_Jit``); usable
    as a decorator, with or without ``jax.jit``'s keyword arguments."""
    if fn is None:
        return functools.partial(jit, options=options, **kwargs)
    return _Jit(fn, kwargs, CPU_COMPILE_OPTIONS if options is None else options)


def push(f: Any, jet: Any) -> Jet:
    """Push a jet through the map f: its own closed form ``f.jet(jet)`` where it has one
    (e.g. ``pbds.maps.robot.ArmKinematics`` and the sphere-distance families: analytic
    kinematics instead of nested forward-mode differentiation), else :func:`push_jet`.
    ``jet[3]`` None stands for the identity Jacobian (the root of a Euclidean robot), which
    a closed form skips and :func:`push_jet` materialises."""
    if hasattr(f, "jet"):
        y, u, k, J = f.jet(jet)
        if J is None:
            J = jnp.eye(jnp.shape(y)[-1], dtype=jnp.result_type(y))
        return y, u, k, J
    y, u, k, J = jet
    if J is None:
        J = jnp.eye(y.shape[0], dtype=y.dtype)
    return push_jet(f, (y, u, k, J))


def push_jet(f: Any, jet: Jet) -> Jet:
    """Push a jet through f by nested forward-mode differentiation (the reference form).

    y' = f(y), y'dot = Df ydot, k' = Df k + D^2 f(ydot, ydot), J' = Df J.
    """
    y, u, k, J = jet

    def f_dot(y_, u_):
        return jax.jvp(f, (y_,), (u_,))

    (y1, u1), (_, k1) = jax.jvp(f_dot, (y, u), (u, k))
    J1 = jax.vmap(lambda t: jax.jvp(f, (y,), (t,))[1], in_axes=-1, out_axes=-1)(J)
    return y1, u1, k1, J1


def pinv_solve(P: Array, r: Array, rcond: float = 1e-12) -> tuple[Array, Array]:
    """P^+ r for symmetric PSD P (eq. 7), and an estimate of lambda_min / lambda_max.

    The common, well-posed case is a Cholesky solve (3x cheaper than an eigendecomposition
    here); rcond is then estimated as (min diag L / max diag L)^2. When P is singular or
    nearly so, the eigendecomposition gives the pseudo-inverse and the exact rcond.
    """
    L = jnp.linalg.cholesky(P)
    d = jnp.diagonal(L)
    dmax = jnp.max(d)
    ok = jnp.all(jnp.isfinite(L)) & (jnp.min(d) > 1e-6 * dmax)

    def cholesky_branch(_):
        qdd = jax.scipy.linalg.cho_solve((L, True), r)
        return qdd, (jnp.min(d) / dmax) ** 2

    def eigen_branch(_):
        lam, V = jnp.linalg.eigh(P)
        lam_max = jnp.maximum(lam[-1], 0.0)
        keep = lam > rcond * lam_max
        inv = jnp.where(keep, 1.0 / jnp.where(keep, lam, 1.0), 0.0)
        pos = lam_max > 0
        cond = jnp.where(pos, jnp.maximum(lam[0], 0.0) / jnp.where(pos, lam_max, 1.0), 0.0)
        return V @ (inv * (V.T @ r)), cond

    return jax.lax.cond(ok, cholesky_branch, eigen_branch, None)


@pytree
class Node:
    """An intermediate node of a task tree: an edge map from its parent and its children.

    Intermediate coordinates are the embedding coordinates of ``map.codomain`` (no metric
    lives there), e.g. the stacked collision-sphere centres of a robot from one kinematics
    pass feeding many obstacle tasks.
    """

    map: Map
    children: tuple[Any, ...]
    name: str = static(default="node")

    def __init__(self, map: Map, children: Sequence[Any], name: str = "node") -> None:
        if map.batch is not None:
            raise DomainError("an intermediate node's map must not be a family")
        children = tuple(children)
        _check_children(children, map.codomain.embed_dim, name)
        object.__setattr__(self, "map", map)
        object.__setattr__(self, "children", children)
        object.__setattr__(self, "name", name)


def _check_children(children: tuple[Any, ...], embed_dim: int, where: str) -> None:
    if not children:
        raise DomainError(f"{where}: the task list is empty")
    for c in children:
        if isinstance(c, Task):
            c.map.check_domain(embed_dim, where)
        elif isinstance(c, Node):
            c.map.check_domain(embed_dim, where)
        else:
            raise DomainError(f"{where}: children must be Task or Node, got {type(c).__name__}")


def _leaves(children: tuple[Any, ...]) -> list[Task]:
    out: list[Task] = []
    for c in children:
        out.extend([c] if isinstance(c, Task) else _leaves(c.children))
    return out


def _leaf_chart_jet(task: Task, jet: Jet, chart: Any) -> tuple[Any, Jet]:
    """Chart of N (forced or chosen at y) and the jet in that chart, for one task."""
    N = task.manifold
    if N.is_euclidean:
        return 0, jet
    c = N.choose_chart(jet[0]) if chart is None else chart
    return c, push_jet(lambda z: N.embedding_to_chart(c, z), jet)


def _leaf_contribution(task: Task, jet: Jet, chart: Any) -> tuple[Array, Array, Array, Array]:
    """(J^T W J, J^T W A, kinetic, potential) summed over a task (family)."""

    def one(jet_):
        if task.extrinsic and chart is None:
            x, xd, k, J = jet_
            P, r = task.extrinsic_terms(x, xd, k, J)
            kin = task.metric.kinetic(x, xd)
            pot = jnp.zeros(()) if task.potential is None else task.potential(x)
            return P, r, kin, pot
        c, (y, u, k, J) = _leaf_chart_jet(task, jet_, chart)
        W, a = task.terms(c, y, u)
        WJ = W @ J
        kin, pot = task.energy(c, y, u)
        return J.T @ WJ, WJ.T @ (a - k), kin, pot

    y, u, k, J = push(task.map, jet)
    if task.batch is None:
        return one((y, u, k, J))
    P, r, kin, pot = jax.vmap(one)((y, u, k, J))
    if task.metric.is_barrier:
        kin = jax.scipy.special.logsumexp(kin)
    else:
        kin = jnp.sum(kin)
    return jnp.sum(P, 0), jnp.sum(r, 0), kin, jnp.sum(pot)


class PolicyBase:
    """The interface shared by PBDS policies and the baselines: subclasses provide
    ``manifold``, ``rcond`` and ``chart_acceleration(chart, q, qd[, task_charts])``; this
    gives the root jet, the embedding-coordinate acceleration, the validated public call
    and a compiled closure.
    """

    manifold: Manifold
    rcond: float
    ill_posed_hint = "add a damping task on the whole manifold to regularise the policy"

    def root_jet(self, chart: Any, q: Array, qd: Array) -> Jet:
        """The jet of the robot's embedding coordinates along (q, qd) in chart ``chart``."""
        m = self.manifold.dim
        jet = (q, qd, jnp.zeros_like(q), jnp.eye(m, dtype=q.dtype))
        if self.manifold.is_euclidean:
            return jet
        return push_jet(lambda p: self.manifold.chart_to_embedding(chart, p), jet)

    def chart_acceleration(self, chart: Any, q: Array, qd: Array, task_charts: Any = None):
        raise NotImplementedError

    def embedding_acceleration(
        self, x: Array, v: Array, chart: Any = None, task_charts: Any = None
    ) -> tuple[Array, Array]:
        """(a, rcond): the acceleration in embedding coordinates of M at (x, v)."""
        M = self.manifold
        c = M.choose_chart(x) if chart is None else chart
        q, qd = M.tangent_to_chart(c, x, v)
        if task_charts is None:
            qdd, cond = self.chart_acceleration(c, q, qd)
        else:
            qdd, cond = self.chart_acceleration(c, q, qd, task_charts)
        if M.is_euclidean:
            return qdd, cond
        return M.tangent_to_embedding(c, q, qd, qdd)[2], cond

    def acceleration(
        self, x: Any, v: Any, chart: int | str | None = None, task_charts: Any = None
    ) -> np.ndarray:
        """The acceleration at (x, v), embedding coordinates in and out.

        ``chart`` forces the robot's chart (default: the manifold's choice at x);
        ``task_charts`` forces task charts (one entry per leaf task, None for automatic).
        Raises ShapeError / OffManifoldError / NonFiniteError on bad input,
        IllPosedPolicyError when (A2) fails (the summed metric is singular).
        """
        x, v = validate_state(self.manifold, x, v)
        c = None if chart is None else self.manifold.chart_index(chart)
        tc = (
            task_charts
            if task_charts is None or isinstance(task_charts, (str, int))
            else tuple(task_charts)
        )
        a, cond = _jit_embedding_acceleration(self, x, v, c, tc)
        a, cond = np.asarray(a), float(cond)
        if not cond > self.rcond:
            raise IllPosedPolicyError(
                f"(A2) fails at x={np.asarray(x)}: the summed metric is singular "
                f"(rcond={cond:.2e}); {self.ill_posed_hint}"
            )
        if not np.all(np.isfinite(a)):
            raise NonFiniteError(f"non-finite acceleration at x={np.asarray(x)}")
        return a

    def jit(self, chart: int | str | None = None):
        """A compiled ``(x, v) -> a`` closure for control loops (no validation)."""
        c = None if chart is None else self.manifold.chart_index(chart)
        return jit(lambda x, v: self.embedding_acceleration(x, v, c)[0])


@pytree
class Policy(PolicyBase):
    """A multi-task PBDS policy on ``manifold`` (eq. 7-8).

    ``tasks`` is a list of ``Task`` (a flat policy) and/or ``Node`` (a computational tree,
    Appx. B); each child's map takes the embedding coordinates of its parent. Points and
    velocities cross the public methods in embedding coordinates of M.
    """

    manifold: Manifold = static()
    children: tuple[Any, ...]
    rcond: float = static(default=1e-10)

    def __init__(self, manifold: Manifold, tasks: Sequence[Any], rcond: float = 1e-10) -> None:
        if not isinstance(manifold, Manifold):
            raise DomainError(f"Policy needs a Manifold, got {type(manifold).__name__}")
        if isinstance(tasks, (Task, Node)):
            tasks = [tasks]
        children = tuple(tasks)
        _check_children(children, manifold.embed_dim, f"Policy on {manifold!r}")
        object.__setattr__(self, "manifold", manifold)
        object.__setattr__(self, "children", children)
        object.__setattr__(self, "rcond", float(rcond))

    @property
    def tasks(self) -> list[Task]:
        """The leaf tasks, depth first."""
        return _leaves(self.children)

    # -- pure, jit-able core (chart coordinates) -------------------------------------------
    def _accumulate(self, chart: Any, q: Array, qd: Array, task_charts: Any = None):
        leaves = self.tasks
        if task_charts is None:
            task_charts = (None,) * len(leaves)
        elif len(task_charts) != len(leaves):
            raise DomainError(f"task_charts needs {len(leaves)} entries")
        charts = iter(task_charts)
        m = self.manifold.dim
        P = jnp.zeros((m, m))
        r = jnp.zeros(m)
        kin_regular = jnp.zeros(())
        kin_barrier = []
        pot = jnp.zeros(())

        def visit(children, jet):
            nonlocal P, r, kin_regular, pot
            for child in children:
                if isinstance(child, Node):
                    visit(child.children, push(child.map, jet))
                    continue
                dP, dr, kin, phi = _leaf_contribution(child, jet, next(charts))
                P, r, pot = P + dP, r + dr, pot + phi
                if child.metric.is_barrier:
                    kin_barrier.append(kin)
                else:
                    kin_regular = kin_regular + kin

        root = self.root_jet(chart, q, qd)
        if self.manifold.is_euclidean:  # identity Jacobian: skipped by closed-form jets
            root = (*root[:3], None)
        visit(self.children, root)
        log_barrier = (
            jax.scipy.special.logsumexp(jnp.stack(kin_barrier)) if kin_barrier else -jnp.inf
        )
        return P, r, kin_regular + pot, jnp.asarray(log_barrier)

    def chart_terms(self, chart: Any, q: Array, qd: Array, task_charts: Any = None):
        """(P, r) = (sum J^T W J, sum J^T W A) in chart ``chart`` of M."""
        P, r, _, _ = self._accumulate(chart, q, qd, task_charts)
        return P, r

    def chart_acceleration(
        self, chart: Any, q: Array, qd: Array, task_charts: Any = None
    ) -> tuple[Array, Array]:
        """(qdd, rcond) in chart coordinates; rcond = lambda_min / lambda_max of P."""
        P, r = self.chart_terms(chart, q, qd, task_charts)
        return pinv_solve(P, r)

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """Eq. 9 split as (V of all non-barrier tasks, log of the barrier tasks' kinetic energy)."""
        _, _, V, log_barrier = self._accumulate(chart, q, qd)
        return V, log_barrier

    # -- validated public API --------------------------------------------------------------
    def lyapunov(self, x: Any, v: Any, chart: int | str | None = None) -> tuple[float, float]:
        """(V, log_barrier) of eq. 9 at (x, v); see ``chart_lyapunov``."""
        x, v = validate_state(self.manifold, x, v)
        M = self.manifold
        c = M.choose_chart(x) if chart is None else M.chart_index(chart)
        q, qd = M.tangent_to_chart(c, x, v)
        V, lb = _jit_lyapunov(self, c, q, qd)
        return float(V), float(lb)


def TaskTree(manifold: Manifold, children: Sequence[Any], rcond: float = 1e-10) -> Policy:
    """A policy whose children include intermediate ``Node``s (Appx. B computational tree)."""
    return Policy(manifold, children, rcond)


@jit(static_argnums=(3, 4))
def _jit_embedding_acceleration(policy: PolicyBase, x, v, chart, task_charts):
    return policy.embedding_acceleration(x, v, chart, task_charts)


@jit
def _jit_lyapunov(policy: Policy, chart, q, qd):
    return policy.chart_lyapunov(chart, q, qd)


def validate_state(M: Manifold, x: Any, v: Any) -> tuple[Array, Array]:
    """Check shape, finiteness and manifold membership; return projected (x, v) arrays."""
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    d = M.embed_dim
    if x.shape != (d,) or v.shape != (d,):
        raise ShapeError(f"{M!r} expects x and v of shape ({d},), got {x.shape} and {v.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise NonFiniteError(f"non-finite state: x={x}, v={v}")
    dist = float(M.distance_to_manifold(jnp.asarray(x)))
    if dist > MANIFOLD_TOL:
        raise OffManifoldError(f"x={x} is {dist:.2e} from {M!r} (tolerance {MANIFOLD_TOL:g})")
    xp = M.project(jnp.asarray(x))
    res = float(M.tangent_residual(xp, jnp.asarray(v)))
    if res > MANIFOLD_TOL:
        raise OffManifoldError(f"v={v} is not tangent to {M!r} at x (relative error {res:.2e})")
    return xp, M.project_tangent(xp, jnp.asarray(v))
