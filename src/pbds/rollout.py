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

from pbds.errors import ConstraintViolationError, DomainError, IllPosedPolicyError, NonFiniteError
from pbds.policy import Node, validate_state

__all__ = [
    "Trajectory",
    "barrier_distances",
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


def _scheme(M: Any, charts: Any) -> int | None:
    """None for automatic switching, else a fixed chart index."""
    if charts in (None, "switch", "auto"):
        return None
    return M.chart_index(charts)


def _energy(policy: Any, c, q, qd):
    fn = getattr(policy, "chart_lyapunov", None)
    if fn is None:
        return jnp.nan, -jnp.inf
    return fn(c, q, qd)


@functools.partial(jax.jit, static_argnums=(3, 5, 6))
def _rollout_core(
    policy: Any, x0: Array, v0: Array, n: int, dt: float, fixed: int | None, log: bool = False
):
    M = policy.manifold

    def accel(c, q, qd):
        return policy.chart_acceleration(c, q, qd)

    c0 = M.choose_chart(x0) if fixed is None else jnp.asarray(fixed, jnp.int32)
    q0, qd0 = M.tangent_to_chart(c0 if fixed is None else fixed, x0, v0)

    def step(state, _):
        c, q, qd = state
        if fixed is None and M.num_charts > 1:
            x, v, _ = M.tangent_to_embedding(c, q, qd)
            c = M.choose_chart(x)
            q, qd = M.tangent_to_chart(c, x, v)
        cc = c if fixed is None else fixed
        x, v, _ = M.tangent_to_embedding(cc, q, qd)
        k1v, cond = accel(cc, q, qd)
        V, lb = _energy(policy, cc, q, qd)
        k1x = qd
        k2x = qd + 0.5 * dt * k1v
        k2v, _ = accel(cc, q + 0.5 * dt * k1x, k2x)
        k3x = qd + 0.5 * dt * k2v
        k3v, _ = accel(cc, q + 0.5 * dt * k2x, k3x)
        k4x = qd + dt * k3v
        k4v, _ = accel(cc, q + dt * k3x, k4x)
        q1 = q + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        qd1 = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out = (x, v, jnp.asarray(c, jnp.int32), V, lb, cond)
        if log:
            out = (*out, task_values(policy, x))
        return (jnp.asarray(c, jnp.int32), q1, qd1), out

    _, outs = jax.lax.scan(step, (jnp.asarray(c0, jnp.int32), q0, qd0), None, length=n)
    return outs


def _steps(duration: float, dt: float) -> int:
    if not (np.isfinite(duration) and np.isfinite(dt)) or dt <= 0 or duration <= 0:
        raise DomainError(f"need duration > 0 and dt > 0, got duration={duration}, dt={dt}")
    return max(1, round(duration / dt))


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


def _finish(policy: Any, outs: Any, n: int, dt: float, on_error: str) -> Trajectory:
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


def _check_start(policy: Any, x0: Any) -> None:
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
    """Integrate qdd = policy(q, qd) with RK4 at fixed dt (see module docstring).

    ``charts``: ``"switch"`` (the manifold's automatic choice before every step) or a chart
    name/index kept fixed. ``on_error="raise"`` raises NonFiniteError / IllPosedPolicyError
    when the trajectory becomes non-finite or (A2) fails; ``"return"`` returns it as is.
    ``log_tasks=True`` records every task's task-space point (``Trajectory.task_values``).
    """
    M = policy.manifold
    x0, v0 = validate_state(M, x0, v0)
    _check_start(policy, x0)
    n = _steps(duration, dt)
    outs = _rollout_core(policy, x0, v0, n, float(dt), _scheme(M, charts), bool(log_tasks))
    return _finish(policy, outs, n, float(dt), on_error)


def _batch_starts(policy: Any, x0: Any, v0: Any) -> tuple[Array, Array]:
    """Validated (B, d) start states of a batched rollout (on the manifold, outside every
    constraint)."""
    X0 = np.asarray(x0, dtype=np.float64)
    V0 = np.asarray(v0, dtype=np.float64)
    if X0.ndim != 2 or X0.shape != V0.shape:
        raise DomainError(f"rollout_batch needs x0, v0 of shape (B, d), got {X0.shape}, {V0.shape}")
    pairs = [validate_state(policy.manifold, a, b) for a, b in zip(X0, V0, strict=True)]
    for a, _ in pairs:
        _check_start(policy, a)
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
    X0, V0 = _batch_starts(policy, x0, v0)
    n = _steps(duration, dt)
    outs = _batch_core(policy, X0, V0, n, float(dt), _scheme(M, charts))
    return _finish(policy, outs, n, float(dt), on_error)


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
    n = _steps(duration, dt)
    outs = _policies_core(policies, X0, V0, n, float(dt), _scheme(M, charts))
    first = jax.tree.map(lambda a: a[0], policies)
    return _finish(first, outs, n, float(dt), on_error)


@functools.partial(jax.jit, static_argnums=(3, 5))
def _policies_core(policies, X0, V0, n, dt, fixed):
    return jax.vmap(lambda p, a, b: _rollout_core(p, a, b, n, dt, fixed))(policies, X0, V0)
