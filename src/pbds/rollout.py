"""Rollouts: classical RK4 at fixed dt in chart coordinates, charts switched between steps.

One jitted ``lax.scan`` per call; ``rollout_batch`` vmaps it over many initial states. A
rollout returns N = round(duration / dt) samples at t_k = k dt (k = 0..N-1), the first
being the initial state. Anything with ``manifold`` and ``chart_acceleration(chart, q, qd)
-> (qdd, rcond)`` can be rolled out (PBDS policies and the baselines).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import integrate
from pbds.errors import ConstraintViolationError, DomainError, IllPosedPolicyError, NonFiniteError
from pbds.policy import Node, validate_state

__all__ = [
    "TimeVaryingPolicy",
    "Trajectory",
    "acceleration_at",
    "barrier_distances",
    "batch_starts",
    "chart_scheme",
    "check_start",
    "energy_terms",
    "finish",
    "rollout",
    "rollout_batch",
    "rollout_policies",
    "task_values",
]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A rolled-out trajectory (leading batch axis on every array for ``rollout_batch``).

    ``t`` (N,), ``x`` and ``v`` (N, d) embedding coordinates, ``chart_index`` (N,) the chart
    of M used for the step from each sample, ``charts`` their names, ``V`` (N,) eq. 9 over
    the non-barrier tasks, ``log_barrier_energy`` (N,) log of the barrier tasks' kinetic
    energy (-inf when none moves), ``rcond`` (N,) of sum J^T W J at each sample.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    chart_index: np.ndarray
    chart_names: tuple[str, ...]
    V: np.ndarray
    log_barrier_energy: np.ndarray
    rcond: np.ndarray
    task_values: tuple[np.ndarray, ...] | None = None

    @property
    def charts(self) -> np.ndarray:
        return np.asarray(self.chart_names, dtype=object)[self.chart_index]

    def __len__(self) -> int:
        return int(self.t.shape[-1])


def chart_scheme(M: Any, charts: Any) -> int | None:
    """None for automatic switching (``"switch"``, ``"auto"``, None), else the fixed chart
    index of ``charts`` (a name or index of M; DomainError if M has no such chart)."""
    if charts in (None, "switch", "auto"):
        return None
    return M.chart_index(charts)


class TimeVaryingPolicy:
    """Base class of time-varying policies (moving obstacles), rolled out in time by both
    ``pbds.rollout`` and ``pbds.safe.rollout``.

    Subclasses provide ``manifold``, ``rcond``, ``chart_acceleration_at(chart, q, qd, t) ->
    (qdd, rcond)``, ``chart_barrier_distances(chart, q, t)`` (every constraint distance,
    flattened, for the barrier guard) and ``chart_lyapunov(chart, q, qd)`` (eq. 9's split, as
    ``Policy.chart_lyapunov``). ``chart_acceleration`` (time 0) makes them usable wherever a
    static policy is; ``speed_limit`` is the divergence monitor's speed limit (default: none,
    since moving obstacles feed energy in; a subclass that knows its obstacles' speeds may
    give one, e.g. 2 (sqrt(2 E(0)) + 2 max |cdot|)).
    """

    manifold: Any
    rcond: float

    def chart_acceleration_at(self, chart: Any, q: Array, qd: Array, t: Array):
        raise NotImplementedError

    def chart_barrier_distances(self, chart: Any, q: Array, t: Array) -> Array:
        raise NotImplementedError

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        raise NotImplementedError

    def chart_acceleration(self, chart: Any, q: Array, qd: Array):
        return self.chart_acceleration_at(chart, q, qd, jnp.zeros(()))

    def speed_limit(self, x0: Any, v0: Any) -> float:
        return float("inf")


def acceleration_at(policy: Any, chart: Any, q: Array, qd: Array, t: Array):
    """(qdd, rcond) of ``policy`` at chart state (q, qd) and time t: time-varying policies
    are evaluated at t, static ones ignore it (jit-able)."""
    if isinstance(policy, TimeVaryingPolicy):
        return policy.chart_acceleration_at(chart, q, qd, t)
    return policy.chart_acceleration(chart, q, qd)


def energy_terms(policy: Any, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
    """(V, log barrier kinetic energy) of ``policy.chart_lyapunov``; (NaN, -inf) for a
    policy without one (the ``Trajectory.V`` and ``log_barrier_energy`` samples)."""
    fn = getattr(policy, "chart_lyapunov", None)
    if fn is None:
        return jnp.asarray(jnp.nan), jnp.asarray(-jnp.inf)
    return fn(chart, q, qd)


@functools.partial(jax.jit, static_argnums=(3, 5, 6))
def _rollout_core(
    policy: Any, x0: Array, v0: Array, n: int, dt: float, fixed: int | None, log: bool = False
):
    """RK4 (``integrate.RK4``, unrolled: bit-for-bit the hand-written scheme) at fixed dt
    through ``integrate.fixed_step``: the chart is the carried discrete state, re-chosen
    before every step under automatic switching; time-varying policies see t. Outputs per
    sample: x, v (n, d), chart (n,), V, log barrier energy, rcond (n,) [, task values]."""
    M = policy.manifold
    switching = fixed is None and M.num_charts > 1
    c0 = M.choose_chart(x0) if fixed is None else jnp.asarray(fixed, jnp.int32)
    y0 = M.tangent_to_chart(c0 if fixed is None else fixed, x0, v0)

    def update(t, y, c):
        if not switching:
            return y, c
        x, v, _ = M.tangent_to_embedding(c, *y)
        c = jnp.asarray(M.choose_chart(x), jnp.int32)
        return M.tangent_to_chart(c, x, v), c

    def chart(c):
        return c if fixed is None else fixed

    def field(t, y, c):
        q, qd = y
        qdd, cond = acceleration_at(policy, chart(c), q, qd, t)
        return (qd, qdd), cond

    def observe(t, y, c, cond):
        x, v, _ = M.tangent_to_embedding(chart(c), *y)
        V, lb = energy_terms(policy, chart(c), *y)
        out = (x, v, c, V, lb, cond)
        return (*out, task_values(policy, x)) if log else out

    _, outs = integrate.fixed_step(
        integrate.RK4,
        field,
        y0,
        jnp.asarray(c0, jnp.int32),
        n,
        dt,
        update=update,
        observe=observe,
    )
    return outs


def barrier_distances(policy: Any, x: Any) -> np.ndarray:
    """Task values of every barrier-metric (constraint) task at the point x (flattened)."""
    out: list[np.ndarray] = []

    def visit(children, y):
        for child in children:
            if isinstance(child, Node):
                visit(child.children, child.map(y))
            elif child.metric.is_barrier:
                out.append(np.asarray(child.map(y)).reshape(-1))

    visit(getattr(policy, "children", ()), jnp.asarray(x))
    return np.concatenate(out) if out else np.zeros(0)


def task_values(policy: Any, x: Array) -> tuple[Array, ...]:
    """The embedding coordinates of every leaf task's point at x, depth first (jit-able)."""
    out: list[Array] = []

    def visit(children, y):
        for child in children:
            if isinstance(child, Node):
                visit(child.children, child.map(y))
            else:
                out.append(child.map(y))

    visit(getattr(policy, "children", ()), x)
    return tuple(out)


def finish(policy: Any, outs: Any, n: int, dt: float, on_error: str) -> Trajectory:
    """The Trajectory of a rollout's outputs ``(x, v, chart, V, log barrier energy, rcond[,
    task values])`` (leading batch axis allowed), after the ``on_error="raise"`` checks:
    NonFiniteError at the first non-finite sample, IllPosedPolicyError where (A2) fails."""
    x, v, c, V, lb, cond = (np.asarray(o) for o in outs[:6])
    logs = tuple(np.asarray(o) for o in outs[6]) if len(outs) > 6 else None
    if on_error == "raise":
        bad = ~(np.all(np.isfinite(x), axis=-1) & np.all(np.isfinite(v), axis=-1))
        if np.any(bad):
            k = int(np.argmax(bad.reshape(-1, n).any(0)))
            raise NonFiniteError(f"the rollout became non-finite at step {k} (t = {k * dt:g})")
        rank_limit = getattr(policy, "rcond", 0.0)
        if np.any(cond <= rank_limit):
            k = int(np.argmax((cond <= rank_limit).reshape(-1, n).any(0)))
            raise IllPosedPolicyError(
                f"(A2) fails during the rollout at step {k}: sum J^T W J is singular"
            )
    t = np.arange(n) * dt
    if x.ndim == 3:
        t = np.broadcast_to(t, x.shape[:2]).copy()
    return Trajectory(t, x, v, c, policy.manifold.chart_names, V, lb, cond, logs)


def check_start(policy: Any, x0: Any) -> None:
    """ConstraintViolationError when x0 lies on or inside a constraint (distance <= 0)."""
    d = barrier_distances(policy, x0)
    if d.size and np.min(d) <= 0:
        raise ConstraintViolationError(
            f"the start lies inside a constraint (smallest distance {np.min(d):.3g})"
        )


def rollout(
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "raise",
    log_tasks: bool = False,
) -> Trajectory:
    """Integrate qdd = policy(q, qd[, t]) with RK4 at fixed dt (see module docstring).

    ``charts``: ``"switch"`` (the manifold's automatic choice before every step) or a chart
    name/index kept fixed. ``on_error="raise"`` raises NonFiniteError / IllPosedPolicyError
    when the trajectory becomes non-finite or (A2) fails; ``"return"`` returns it as is.
    ``log_tasks=True`` records every task's task-space point (``Trajectory.task_values``).
    A :class:`TimeVaryingPolicy` is evaluated at each stage's time t_k + c_i dt.
    """
    M = policy.manifold
    x0, v0 = validate_state(M, x0, v0)
    check_start(policy, x0)
    n = integrate.sample_count(duration, dt)
    outs = _rollout_core(policy, x0, v0, n, float(dt), chart_scheme(M, charts), bool(log_tasks))
    return finish(policy, outs, n, float(dt), on_error)


def batch_starts(policy: Any, x0: Any, v0: Any) -> tuple[Array, Array]:
    """Validated (B, d) start states of a batched rollout (on the manifold, outside every
    constraint)."""
    X0 = np.asarray(x0, dtype=np.float64)
    V0 = np.asarray(v0, dtype=np.float64)
    if X0.ndim != 2 or X0.shape != V0.shape:
        raise DomainError(f"rollout_batch needs x0, v0 of shape (B, d), got {X0.shape}, {V0.shape}")
    pairs = [validate_state(policy.manifold, a, b) for a, b in zip(X0, V0, strict=True)]
    for a, _ in pairs:
        check_start(policy, a)
    return jnp.stack([p[0] for p in pairs]), jnp.stack([p[1] for p in pairs])


def rollout_batch(
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "raise",
) -> Trajectory:
    """``rollout`` of B initial states (x0, v0 of shape (B, d)) in one vmapped scan."""
    M = policy.manifold
    X0, V0 = batch_starts(policy, x0, v0)
    n = integrate.sample_count(duration, dt)
    outs = _batch_core(policy, X0, V0, n, float(dt), chart_scheme(M, charts))
    return finish(policy, outs, n, float(dt), on_error)


@functools.partial(jax.jit, static_argnums=(3, 5))
def _batch_core(policy, X0, V0, n, dt, fixed):
    return jax.vmap(lambda a, b: _rollout_core(policy, a, b, n, dt, fixed))(X0, V0)


def rollout_policies(
    policies: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "return",
) -> Trajectory:
    """Roll out B policies of one structure, stacked leaf-wise into one pytree (leading axis
    B on every array leaf, e.g. ``jax.tree.map(lambda *a: jnp.stack(a), *policies)``), each
    from its own state (x0, v0 of shape (B, d)), in one vmapped scan.

    Inputs are not validated here (the stacked policy is not a single valid policy); use it
    for benchmarks over many scenes sharing one compiled function.
    """
    M = policies.manifold
    X0 = jnp.asarray(x0, dtype=jnp.float64)
    V0 = jnp.asarray(v0, dtype=jnp.float64)
    n = integrate.sample_count(duration, dt)
    outs = _policies_core(policies, X0, V0, n, float(dt), chart_scheme(M, charts))
    first = jax.tree.map(lambda a: a[0], policies)
    return finish(first, outs, n, float(dt), on_error)


@functools.partial(jax.jit, static_argnums=(3, 5))
def _policies_core(policies, X0, V0, n, dt, fixed):
    return jax.vmap(lambda p, a, b: _rollout_core(p, a, b, n, dt, fixed))(policies, X0, V0)
