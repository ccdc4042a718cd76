"""Rollouts: classical RK4 at fixed dt in chart coordinates, charts switched between steps.

One jitted ``lax.scan`` per call (``pbds.integrate.fixed_step`` with ``integrate.RK4``);
``rollout_batch`` vmaps it over many initial states. A rollout returns N = round(duration /
dt) samples at t_k = k dt (k = 0..N-1), the first being the initial state. Time-varying
policies (:class:`TimeVaryingPolicy`) are evaluated at every stage's time.

Rollouts never fail silently: ``on_error`` is "raise" or "return" (else DomainError); sizes
are checked before anything is allocated; with ``on_error="raise"`` a divergence monitor
compares every sample's speed with ``DIVERGENCE_FACTOR`` times the policy's energy bound
sqrt(2 E(0)) (``pbds.energy``; computed in the same compiled program, checked on the
returned samples: no cost inside the loop) and raises DivergenceError naming the time and
the nearest constraint task, with the fixed step its approach needs (:func:`fixed_step_bound`).

Anything with ``manifold`` and ``chart_acceleration(chart, q, qd)
-> (qdd, rcond)`` can be rolled out (PBDS policies and the baselines).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import _validate, integrate
from pbds.energy import embedding_lyapunov
from pbds.errors import (
    ConstraintViolationError,
    DivergenceError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
)
from pbds.fold import barrier_values, values
from pbds.policy import Policy, validate_state
from pbds.tasks.components import STIFFNESS_REF, stiffness_reference

__all__ = [
    "DIVERGENCE_FACTOR",
    "FALLBACK_FACTOR",
    "RK4_STABILITY",
    "SPEED_FLOOR",
    "STARTS",
    "TimeVaryingPolicy",
    "Trajectory",
    "acceleration_at",
    "barrier_distances",
    "batch_size",
    "batch_starts",
    "begin",
    "chart_scheme",
    "check_start",
    "energy_terms",
    "finish",
    "first_policy",
    "fixed_step_bound",
    "over_starts",
    "prepare",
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


RK4_STABILITY = integrate.RK4.real_stability
"""Classical RK4 is stable for lambda dt in (-2.785, 0] on the real axis."""


def fixed_step_bound(
    barrier: tuple[float, float] = (2.0, 2.0),
    push: float = 10.0,
    other_weight: float = 2.0,
    speed: float = 0.0,
    clearance: float = np.inf,
    stiffness: float | None = STIFFNESS_REF,
) -> float:
    """Largest dt for which fixed-step RK4 is expected to stay stable near one barrier.

    Two limits, both from the linearised barrier term ``lambda = 2 G(x) |xdot|``:

    - creep into a corner under a normal push ``push`` (the attractor's gradient along the
      normal, e.g. 2 k d for Phi = k d^2 at goal distance d; ``other_weight`` the other
      tasks' weight along the normal, 2 for an attractor plus damping):
      ``lambda <= 2 sqrt(G_ref w_o p)`` with the stiffness-bounded weight (``stiffness=None``
      for the paper's weight: no bound, returns 0);
    - an approach at ``speed`` from ``clearance``: ``lambda`` peaks at
      ``speed * a x^-(b+1)`` if the start is inside the peak distance, at
      ``speed * a^(-1/b) (2 (b + 1))^((b+1)/b) e^(-(b+1)/b)`` otherwise, and a step must not
      cross the clearance: ``dt < clearance / speed``.

    A start at rest close to a surface with a push is an approach too (``speed`` = what one
    step gains, push * dt). Returns ``min(RK4_STABILITY / lambda_max, clearance / (2 speed))``.
    A rough guide, not a guarantee (several barriers couple, the weights share the normal);
    the safe :func:`rollout` needs no such choice.
    """
    a, b = (float(v) for v in barrier)
    bounds = []
    if stiffness is None:
        return 0.0
    g_ref = stiffness_reference(a, b, stiffness)
    if push > 0:
        bounds.append(RK4_STABILITY / (2.0 * np.sqrt(g_ref * other_weight * push)))
    if speed > 0:
        s_peak = 2.0 * (b + 1.0) / b
        x_peak = (a / (b * s_peak)) ** (1.0 / b)
        if clearance < x_peak:
            lam = speed * a / clearance ** (b + 1.0)
        else:
            lam = speed * a ** (-1.0 / b) * (b * s_peak) ** ((b + 1.0) / b) * np.exp(-s_peak / 2)
        bounds.append(RK4_STABILITY / lam)
        if np.isfinite(clearance):
            bounds.append(clearance / (2.0 * speed))
    return float(min(bounds)) if bounds else float("inf")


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


def _rollout_core(policy: Any, x0: Array, v0: Array, n: int, fixed: int | None, log: bool, dt):
    """RK4 (``integrate.RK4``, unrolled: bit-for-bit the hand-written scheme) at fixed dt
    through ``integrate.fixed_step``: the chart is the carried discrete state, re-chosen
    before every step under automatic switching; time-varying policies see t. Outputs per
    sample: x, v (n, d), chart (n,), V, log barrier energy, rcond (n,) [, task values].
    Static: n, fixed, log (run it through :func:`over_starts`)."""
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
    x = _validate.float_array(x, "barrier_distances: the point x", nonfinite=NonFiniteError)
    found = _barrier_values(getattr(policy, "children", ()), jnp.asarray(x))
    return np.concatenate([np.asarray(y).reshape(-1) for y in found]) if found else np.zeros(0)


# compiled once per tree structure: run op by op, the maps' conditionals (lax.cond) were
# compiled again at every call (examples call this hundreds of times)
_barrier_values = jax.jit(barrier_values)


def task_values(policy: Any, x: Array) -> tuple[Array, ...]:
    """The embedding coordinates of every leaf task's point at x, depth first (jit-able)."""
    return tuple(values(getattr(policy, "children", ()), x))


# -- the divergence monitor -----------------------------------------------------------------------
DIVERGENCE_FACTOR = 2.0
"""A PBDS policy's fixed-step rollout diverged once its speed exceeds this factor times
max(sqrt(2 E(0)), |v0|), E the weighted energy of ``pbds.energy`` (non-increasing along
solutions, E >= |v|^2 / 2 with a full damping task: the continuous speed never exceeds
sqrt(2 E(0)); the factor leaves room for the integrator and for policies outside the
derivation's conditions). Measured on the robustness suite: legitimate runs stay below
0.97 of the bound, blow-ups reach 140 to 1e151 times it."""

FALLBACK_FACTOR = 10.0
"""The same for policies without the weighted energy (the baselines): the factor times
max(sqrt(2 V(0)), |v0|), V their own ``chart_lyapunov`` (APF: the mechanical energy)."""

SPEED_FLOOR = 1e-3
"""The speed limit is never below this (a start at rest at the goal has E(0) = 0)."""


def _speed_limit(policy: Any, x0: Array, v0: Array) -> Array:
    """The divergence monitor's speed limit of a rollout from (x0, v0) (jit-able; +inf when
    the policy gives none: time-varying policies unless they override ``speed_limit``)."""
    if isinstance(policy, TimeVaryingPolicy):
        return jnp.asarray(policy.speed_limit(x0, v0), jnp.float64)
    if isinstance(policy, Policy):
        E0, factor = embedding_lyapunov(policy, x0, v0), DIVERGENCE_FACTOR
    else:
        M = policy.manifold
        c = M.choose_chart(x0)
        V, lb = energy_terms(policy, c, *M.tangent_to_chart(c, x0, v0))
        E0, factor = V + jnp.exp(lb), FALLBACK_FACTOR
    ref = jnp.maximum(jnp.sqrt(2.0 * jnp.maximum(E0, 0.0)), jnp.sqrt(jnp.sum(v0**2)))
    limit = jnp.maximum(factor * ref, SPEED_FLOOR)
    return jnp.where(jnp.isnan(limit), jnp.inf, limit)


def _first(mask: np.ndarray, n: int) -> int:
    """The first sample index where ``mask`` (n,) or (B, n) holds in any rollout, else n."""
    m = mask.reshape(-1, n).any(0)
    return int(np.argmax(m)) if m.any() else n


def _nearest_constraint(policy: Any, x: np.ndarray, v: np.ndarray, dt: float) -> str:
    """Which constraint task the state x (the last sample before a blow-up) is nearest to,
    its distance and the fixed step that approach needs (``fixed_step_bound``)."""
    leaves = getattr(policy, "tasks", None)
    if leaves is None:
        return ""
    values = task_values(policy, jnp.asarray(x))
    best = None
    for task, y in zip(leaves, values, strict=True):
        if task.metric.is_barrier:
            d = np.asarray(y).reshape(-1)
            j = int(np.argmin(d))
            if best is None or d[j] < best[2]:
                best = (task, j, float(d[j]))
    if best is None:
        return "; the policy has no constraint task"
    task, j, d = best
    msg = f"; nearest constraint: task {task.name!r} (member {j}) at distance {d:.3g}"
    a, b = getattr(task.metric, "a", None), getattr(task.metric, "b", None)
    speed = float(np.linalg.norm(v))
    if a is not None and b is not None and d > 0 and speed > 0:
        bound = fixed_step_bound((float(a), float(b)), push=0.0, speed=speed, clearance=d)
        msg += f", whose approach at speed {speed:.3g} needs dt <= {bound:.2g} (dt = {dt:g})"
    return msg


def _raise_on_failure(policy, x, v, V, cond, n: int, dt: float, limit: Any) -> None:
    """``on_error="raise"``: whichever failure came first, (A2) winning ties (its NaN are a
    consequence): IllPosedPolicyError, DivergenceError (speed above the monitor's limit,
    named with the time, the rollout of a batch and the nearest constraint task), or
    NonFiniteError (NaN/inf without a blow-up before it)."""
    finite = np.all(np.isfinite(x), axis=-1) & np.all(np.isfinite(v), axis=-1)
    speed = np.linalg.norm(np.where(finite[..., None], v, 0.0), axis=-1)
    # E(0) is computed (one more compiled function) only if some speed exceeds a cheap lower
    # bound of the limit: the factor times max(sqrt(2 V(0)), |v0|, floor), V the samples'
    # own eq. 9 energy of the non-barrier tasks (<= E(0) with the default weights)
    V0 = np.nan_to_num(np.asarray(V)[..., 0], nan=0.0)
    low = DIVERGENCE_FACTOR * np.maximum(np.sqrt(2 * np.maximum(V0, 0)), speed[..., 0])
    low = np.maximum(low, SPEED_FLOOR)
    suspect = limit is not None and np.any(speed > np.asarray(low)[..., None])
    lim = np.asarray(limit(), dtype=np.float64) if suspect else np.inf
    over = speed > (lim[..., None] if np.ndim(lim) else lim)
    k_nan, k_div = _first(~finite, n), _first(over, n)
    k_ill = _first(cond <= getattr(policy, "rcond", 0.0), n)
    if k_ill < n and k_ill <= min(k_nan, k_div):
        raise IllPosedPolicyError(
            f"(A2) fails during the rollout at step {k_ill} (t = {k_ill * dt:g}): "
            "sum J^T W J is singular"
        )
    if k_div < n and k_div <= k_nan:
        which = over.reshape(-1, n)[:, k_div]
        b = int(np.argmax(which))
        where = f" (rollout {b} of the batch)" if over.ndim > 1 else ""
        xs, vs = x.reshape(-1, n, x.shape[-1])[b], v.reshape(-1, n, v.shape[-1])[b]
        s = speed.reshape(-1, n)[b]
        lb = float(np.asarray(lim).reshape(-1)[b if np.ndim(lim) else 0])
        k0 = max(k_div - 1, 0)
        raise DivergenceError(
            f"the fixed-step rollout diverged at step {k_div} (t = {k_div * dt:g}){where}: "
            f"speed {s[k_div]:.3g} exceeds the limit {lb:.3g} (the policy's energy bound "
            f"times the margin of pbds.rollout.DIVERGENCE_FACTOR)"
            f"{_nearest_constraint(policy, xs[k0], vs[k0], dt)}; use a smaller dt or the "
            "adaptive pbds.safe.rollout"
        )
    if k_nan < n:
        b = int(np.argmax((~finite).reshape(-1, n)[:, k_nan]))
        where = f" (rollout {b} of the batch)" if finite.ndim > 1 else ""
        xs, vs = x.reshape(-1, n, x.shape[-1])[b], v.reshape(-1, n, v.shape[-1])[b]
        # the step from the last finite sample gave the NaN: name the task whose map fails
        # there or on the way (RK4's stage points lie near x + s dt v, s in [0, 1])
        k0 = max(k_nan - 1, 0)
        cause = ""
        if k_nan > 0 and np.all(np.isfinite(xs[k0])) and np.all(np.isfinite(vs[k0])):
            M = policy.manifold
            probes = [np.asarray(M.project(xs[k0] + s * dt * vs[k0])) for s in (0.5, 1.0)]
            cause = policy.nonfinite_cause(xs[k0], probes)
            cause = f"; at the last finite sample x={xs[k0]}{cause}"
        raise NonFiniteError(
            f"the rollout became non-finite at step {k_nan} (t = {k_nan * dt:g}){where}{cause}"
        )


def finish(
    policy: Any, outs: Any, n: int, dt: float, on_error: str, speed_limit: Any = None
) -> Trajectory:
    """The Trajectory of a rollout's outputs ``(x, v, chart, V, log barrier energy, rcond[,
    task values])`` (leading batch axis allowed), after the ``on_error="raise"`` checks
    (``speed_limit``: None, or a function returning the divergence monitor's limit per
    rollout, called only when a speed comes near it)."""
    x, v, c, V, lb, cond = (np.asarray(o) for o in outs[:6])
    logs = tuple(np.asarray(o) for o in outs[6]) if len(outs) > 6 else None
    if on_error == "raise":
        _raise_on_failure(policy, x, v, V, cond, n, dt, speed_limit)
    t = np.arange(n) * dt
    if x.ndim == 3:
        t = np.broadcast_to(t, x.shape[:2]).copy()
    return Trajectory(t, x, v, c, policy.manifold.chart_names, V, lb, cond, logs)


def prepare(
    policy: Any,
    x0: Any,
    duration: float,
    dt: float,
    on_error: str,
    extra: int = 0,
    batch: int = 1,
    log_tasks: bool = False,
) -> int:
    """The checks every rollout makes before any work: ``on_error``, the sample count N and
    the output size (x, v and 4 scalars per sample, plus ``extra`` floats, plus the task
    values with ``log_tasks``, times ``batch``). Returns N."""
    integrate.check_on_error(on_error)
    if batch < 1:
        raise DomainError("the batch is empty (B = 0): give at least one start state")
    n = integrate.sample_count(duration, dt)
    width = 2 * policy.manifold.embed_dim + 4 + int(extra)
    if log_tasks:
        shapes = jax.eval_shape(lambda x: task_values(policy, x), jnp.asarray(x0))
        width += sum(int(np.prod(s.shape)) for s in shapes)
    integrate.check_output_size(n, width, batch)
    return n


def check_start(policy: Any, x0: Any) -> None:
    """ConstraintViolationError when x0 lies on or inside a constraint (distance <= 0)."""
    d = barrier_distances(policy, x0)
    if d.size and np.min(d) <= 0:
        cause = policy.constraint_cause(np.asarray(x0), float(np.min(d)))
        raise ConstraintViolationError(f"the start is not a valid state: {cause}")


# -- the three ways a rollout's starts are given ------------------------------------------------
STARTS = ("one", "batch", "stacked")
"""``"one"``: one policy from one start (x0, v0 of shape (d,)); ``"batch"``: one policy from
B starts (B, d); ``"stacked"``: B policies of one structure stacked leaf-wise into one pytree,
each from its own start (B, d)."""


def begin(
    starts: str,
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    on_error: str,
    extra: int = 0,
    log_tasks: bool = False,
) -> tuple[int, Array, Array]:
    """The sample count N (:func:`prepare`) and the start states of a rollout of ``starts``
    (:data:`STARTS`): one start validated and outside every constraint, a batch validated by
    :func:`batch_starts`, stacked policies' starts as given (a stacked policy is not a single
    valid policy). Returns (N, x0, v0)."""
    batch = 1 if starts == "one" else batch_size(x0)
    n = prepare(policy, x0 if log_tasks else None, duration, dt, on_error, extra, batch, log_tasks)
    if starts == "one":
        x0, v0 = validate_state(policy.manifold, x0, v0)
        check_start(policy, x0)
        return n, x0, v0
    if starts == "batch":
        return (n, *batch_starts(policy, x0, v0))
    return n, jnp.asarray(x0, dtype=jnp.float64), jnp.asarray(v0, dtype=jnp.float64)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def over_starts(core: Any, starts: str, static: tuple, policy: Any, x0: Any, v0: Any, *args):
    """``core(policy, x0, v0, *static, *args)`` compiled for ``starts`` (:data:`STARTS`):
    once, vmapped over a batch of starts, or vmapped over stacked policies and their starts
    (leading axis B on every output). ``core`` and ``static`` (hashable) are compile-time."""
    if starts == "one":
        return core(policy, x0, v0, *static, *args)
    axis = 0 if starts == "stacked" else None
    return jax.vmap(lambda p, a, b: core(p, a, b, *static, *args), in_axes=(axis, 0, 0))(
        policy, x0, v0
    )


def first_policy(starts: str, policy: Any) -> Any:
    """The policy whose names and charts describe every rollout of ``starts``: the first of
    stacked policies, else the policy itself."""
    return jax.tree.map(lambda a: a[0], policy) if starts == "stacked" else policy


def _fixed_step(
    starts: str,
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: Any,
    on_error: str,
    log_tasks: bool = False,
) -> Trajectory:
    """:func:`rollout`, :func:`rollout_batch` and :func:`rollout_policies` (``starts``)."""
    _validate.rollout_arguments(policy, charts, log_tasks=log_tasks)
    log = bool(log_tasks)
    n, X0, V0 = begin(starts, policy, x0, v0, duration, dt, on_error, log_tasks=log)
    static = (n, chart_scheme(policy.manifold, charts), log)
    outs = over_starts(_rollout_core, starts, static, policy, X0, V0, float(dt))
    limit = lambda: over_starts(_speed_limit, starts, (), policy, X0, V0)  # noqa: E731
    return finish(first_policy(starts, policy), outs, n, float(dt), on_error, limit)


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
    name/index kept fixed. ``on_error``: ``"raise"`` (default) raises, at the first failing
    sample, IllPosedPolicyError where (A2) fails, DivergenceError (a NonFiniteError) where
    the speed leaves the policy's energy bound (``DIVERGENCE_FACTOR`` sqrt(2 E(0)); the
    message names the time and the nearest constraint task) and NonFiniteError at NaN/inf;
    ``"return"`` returns the trajectory as is; anything else is a DomainError.
    ``log_tasks=True`` records every task's task-space point (``Trajectory.task_values``).
    A :class:`TimeVaryingPolicy` is evaluated at each stage's time t_k + c_i dt (moving
    obstacles move as in ``pbds.safe.rollout``). DomainError before any work for a
    duration or dt that is not finite and > 0, above ``integrate.MAX_SAMPLES`` samples or
    an output above ``integrate.MAX_OUTPUT_BYTES``.
    """
    return _fixed_step("one", policy, x0, v0, duration, dt, charts, on_error, log_tasks)


def batch_starts(policy: Any, x0: Any, v0: Any) -> tuple[Array, Array]:
    """Validated (B, d) start states of a batched rollout (on the manifold, outside every
    constraint; B >= 1)."""
    X0 = np.asarray(x0, dtype=np.float64)
    V0 = np.asarray(v0, dtype=np.float64)
    if X0.ndim != 2 or X0.shape != V0.shape:
        raise DomainError(f"rollout_batch needs x0, v0 of shape (B, d), got {X0.shape}, {V0.shape}")
    if X0.shape[0] == 0:
        raise DomainError("the batch is empty (B = 0): give at least one start state")
    pairs = [validate_state(policy.manifold, a, b) for a, b in zip(X0, V0, strict=True)]
    for a, _ in pairs:
        check_start(policy, a)
    return jnp.stack([p[0] for p in pairs]), jnp.stack([p[1] for p in pairs])


def batch_size(x0: Any) -> int:
    """B of a batch of start states x0 (B, d) (1 for another shape: refused later, by shape)."""
    shape = np.shape(x0)
    return int(shape[0]) if len(shape) == 2 else 1


def rollout_batch(
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "raise",
) -> Trajectory:
    """``rollout`` of B >= 1 initial states (x0, v0 of shape (B, d)) in one vmapped scan."""
    return _fixed_step("batch", policy, x0, v0, duration, dt, charts, on_error)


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
    return _fixed_step("stacked", policies, x0, v0, duration, dt, charts, on_error)
