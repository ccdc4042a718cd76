r"""The safe rollout mode, and why the engine's constraint weight is stiffness-bounded.

Which mode to pick
------------------
- ``pbds.rollout`` (fixed-step RK4, 5 policy evaluations per sample) is the default. It is
  safe when ``dt`` resolves the barrier's stiffness ``lambda = 2 |Gamma(x)| |xdot|``
  (RK4 is stable for ``lambda dt < 2.78``) and no step crosses the remaining clearance; see
  :func:`fixed_step_bound`. With the engine's default stiffness-bounded weight
  (``tasks.BarrierWeight``, explained below), a robot pressed into a
  notch, pocket or wedge stays integrable at every dt that resolves ``2 sqrt(G_ref w_o p)``
  (p the attractor's push, e.g. dt <= 0.03 for a goal 15 away with Phi = d^2). Fast
  approaches (say 5 cm at 8 m/s: dt < 1e-3), starts or disturbances close to a surface with
  a push, very stiff barriers (small a, large b), huge gains and moving obstacles are not
  covered by any fixed step chosen in advance: measured on the 1,008 scenes of
  ``pbds.bench.robustness`` at dt = 0.02, the fixed step leaves 31 runs non-finite, 3 runs
  inside an obstacle and 59 above the speed bound (docs/BENCHMARKS.md).
- :func:`rollout` here is the mode to pick for anything run unattended and whenever dt was
  chosen for the output rather than from the bound: same interface and output grid, inside
  adaptive Dormand-Prince 5(4) with error control and a barrier guard. A sub-step is never
  accepted if it is non-finite or shrinks any constraint distance below ``guard`` times its
  value at the sub-step's start, so no accepted state lies inside an obstacle. Cost: 7 stage
  evaluations plus the sample's diagnostics (energy, distances) per sub-step, against RK4's
  4 + 1 per sample; in free space one sub-step per sample (1.6x the default), more only
  where the dynamics need it. On the same 1,008 scenes, sampled every 0.05 s: 1.07 sub-steps
  per sample on average (at most 499 in one sample interval), 85 s against 61 s for the
  fixed step at 0.02 (both including compilation), and zero failures.
- A start inside an obstacle raises ``ConstraintViolationError``; an ill-posed policy
  ((A2) fails) stops the run at the first such sub-step (the state is NaN from the next
  sample on) and raises ``IllPosedPolicyError`` naming that sample; an exhausted sub-step
  budget raises ``NonFiniteError`` (``on_error="raise"``; ``"return"`` returns the NaNs).

The policy fix (why the paper's weight blows up in notches)
-----------------------------------------------------------
With the weight of eq. 13 (``w = 1`` while the distance x decreases) the constraint task
only brakes: its desired acceleration ``-Gamma(x) xdot^2 = a xdot^2 / (2 x^(b+1))`` is
quadratic in the approach speed and the other tasks pull with a fixed authority. Pressed
into a concave corner by the attractor (a push p along the normal) the robot cannot slide
away and creeps on towards the surface: ``w G xdot^2 ~ w_o p`` (G = -Gamma, w_o the other
tasks' weight along the normal) gives ``xdot ~ -sqrt(2 w_o p / a) x^((b+1)/2)``, i.e.
``x ~ 2 a / (w_o p t^2)`` for b = 2. The continuous dynamics stay bounded (see
:func:`lyapunov`), but their stiffness along that solution, ``2 G |xdot| ~ sqrt(2 a w_o p)
x^(-3/2)``, grows without bound, so every fixed step size eventually leaves RK4's stability
interval: the notch blow-up happens at a clearance proportional to ``dt^(2/3)``, i.e. at every
dt, only later for smaller dt. Measured (two unit circles 1.6 apart, a 74-degree notch, the
goal 5.6 behind it, start 3.4 in front): blow-up at t = 6.2, 8.4, 9.0, 11.1 s for dt = 2e-3,
1e-3, 5e-4, 2.5e-4, at clearances 0.0144, 0.0094, 0.0061, 0.0039 (ratio 0.65 per halving;
2^(-2/3) = 0.63);
followed by this module's adaptive integrator the continuous solution reaches 4.8e-3,
1.1e-3, 5.0e-4 at t = 10, 20, 30 s (the 1/t^2 law) at a cost of 700,000 sub-steps for 30 s.
In the wider notches tried (normals' inner product 0.28 and 0.68 instead of -0.28) RK4
parks at a discrete pseudo-equilibrium at clearance ~ dt^(2/3) (0.032 at dt = 0.01, 0.011
at 0.002) that the continuous dynamics do not have: they creep on as above.

``tasks.BarrierWeight`` (the default of ``tasks.Obstacle`` and ``tasks.JointLimit``;
``stiffness=np.inf`` restores eq. 13) weights an active constraint by
``w = 1 + G(x) / G_ref`` (capped at ``max_weight`` for conditioning) instead of 1: the same
as eq. 13 where ``G << G_ref`` (far from the surface, where the paper's behaviour is kept),
growing in proportion to the barrier's own Christoffel symbol near it. The creep stiffness
is then bounded at every distance by ``2 sqrt(G_ref w_o p)``, and the creep itself slows to
``x ~ t^(-1/b)`` (same notch: clearance 0.060, 0.041, 0.033 at t = 10, 20, 30 s, 716
sub-steps for 30 s; fixed-step RK4 stable at every dt tried from 0.002 to 0.05). Fig. 5c and
the local-minima benchmark keep their results (50/50 and 200/200 plus the four traps). The
weighted energy E of ``pbds.energy`` is non-increasing with either weight, which gives the
speed bound ``sqrt(2 E(0))`` (:func:`speed_bound`) the stress suite checks.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import _validate, integrate
from pbds.energy import chart_lyapunov, embedding_lyapunov, lyapunov, speed_bound
from pbds.errors import DomainError, IllPosedPolicyError, NonFiniteError
from pbds.fold import barrier_values
from pbds.policy import PolicyBase
from pbds.rollout import (
    RK4_STABILITY,
    TimeVaryingPolicy,
    Trajectory,
    acceleration_at,
    begin,
    chart_scheme,
    energy_terms,
    finish,
    first_policy,
    fixed_step_bound,
    over_starts,
    task_values,
)
from pbds.tasks.components import MAX_WEIGHT, STIFFNESS_REF, BarrierWeight, stiffness_reference

__all__ = [
    "MAX_WEIGHT",
    "RK4_STABILITY",
    "STIFFNESS_REF",
    "BarrierWeight",
    "TimeVaryingPolicy",
    "chart_lyapunov",
    "embedding_lyapunov",
    "fixed_step_bound",
    "lyapunov",
    "rollout",
    "rollout_batch",
    "rollout_policies",
    "speed_bound",
    "static_barrier_distances",
    "stiffness_reference",
]

Array = jax.Array


# -- the safe rollout ---------------------------------------------------------------------------
def static_barrier_distances(policy: Any, chart: Any, q: Array) -> Array:
    """Every barrier-metric task's distance at chart point q of a static policy (jit-able;
    a single +inf when there is none)."""
    M = policy.manifold
    x = q if M.is_euclidean else M.chart_to_embedding(chart, q)
    children = policy.children if isinstance(policy, PolicyBase) else ()
    out = [jnp.reshape(y, (-1,)) for y in barrier_values(children, x)]
    return jnp.concatenate(out) if out else jnp.full((1,), jnp.inf)


def _barrier_values(policy: Any, chart: Any, q: Array, t: Array) -> Array:
    """Every constraint distance at chart point q (and time t for time-varying policies)."""
    if isinstance(policy, TimeVaryingPolicy):
        return policy.chart_barrier_distances(chart, q, t)
    return static_barrier_distances(policy, chart, q)


def _safe_core(
    policy: Any,
    x0: Array,
    v0: Array,
    n: int,
    log: bool,
    dt: Array,
    scheme: Array,
    rtol: float,
    atol: float,
    guard: float,
    max_substeps: int,
):
    """The safe integrator: one ``while_loop`` over sub-step attempts for the whole rollout.

    Each rollout advances at its own pace and writes a sample whenever it reaches a grid
    point, so under ``vmap`` the cost is the largest total number of attempts in the batch
    (not the sum over samples of the batch's largest count). ``scheme``: -1 to switch charts
    automatically, else a fixed chart index (traced: all chart schemes share one compile).
    Static: n, log (run it through ``pbds.rollout.over_starts``).
    """
    M = policy.manifold
    switching = M.num_charts > 1
    scheme = jnp.asarray(scheme, jnp.int32)
    dt = jnp.asarray(dt, jnp.float64)
    h_min = dt * 1e-12
    d = x0.shape[0]

    def pick(x):
        if not switching:
            return jnp.zeros((), jnp.int32)
        return jnp.where(scheme < 0, M.choose_chart(x), scheme).astype(jnp.int32)

    def rechart(c, q, qd):
        if not switching:
            return c, q, qd
        x, v, _ = M.tangent_to_embedding(c, q, qd)
        c = pick(x)
        q, qd = M.tangent_to_chart(c, x, v)
        return c, q, qd

    def field(c):
        return integrate.second_order(lambda t, q, qd: acceleration_at(policy, c, q, qd, t))

    def body(carry):
        k, tl, c, q, qd, h, nacc, nrej, fail, dmin, smax, buf = carry
        c, q, qd = rechart(c, q, qd)
        t = k * dt + tl
        rest = dt - tl
        truncated = h >= rest
        hh = jnp.where(truncated, rest, h)
        # one Dormand-Prince step, its seven stages in a lax.scan (the policy traced once:
        # 4x faster compilation than unrolled stages)
        st = integrate.rk_step(integrate.DP5, field(c), t, (q, qd), hh, scan_stages=True)
        (q1, qd1), err, cond = st.y, st.error, st.aux
        # the sample at grid point k (written when the attempt starts there; idempotent)
        at_grid = tl == 0.0
        x, v, _ = M.tangent_to_embedding(c, q, qd)
        V, lb = energy_terms(policy, c, q, qd)
        sample = (x, v, c, V, lb, cond)
        if log:
            sample = (*sample, task_values(policy, x))
        bx = jax.tree.map(
            lambda b_, s_: b_.at[k].set(jnp.where(at_grid, s_, b_[k])), buf[0], sample
        )
        last = k == n - 1
        # error control and the barrier guard
        enorm = integrate.error_norm(err, (q, qd), (q1, qd1), rtol, atol)
        finite = jnp.all(jnp.isfinite(q1)) & jnp.all(jnp.isfinite(qd1)) & jnp.isfinite(enorm)
        pts = jnp.stack([q, jnp.where(finite, q1, q)])
        dist = jax.vmap(lambda p_, s_: _barrier_values(policy, c, p_, s_))(
            pts, jnp.stack([t, t + hh])
        )
        guarded = jnp.all((dist[1] > guard * dist[0]) | (dist[0] == jnp.inf))
        dead = ~(jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(qd))) | fail
        # (A2) fails at the sub-step's start: the policy is undefined there, stop loudly
        ill = cond <= policy.rcond
        ok = finite & (enorm <= 1.0) & guarded & ~last & ~dead & ~ill
        # every accepted sub-step's endpoint: smallest constraint distance and largest speed
        v1 = M.tangent_to_embedding(c, jnp.where(finite, q1, q), jnp.where(finite, qd1, qd))[1]
        dmin = jnp.minimum(dmin, jnp.where(ok, jnp.min(dist[1]), jnp.inf))
        smax = jnp.maximum(smax, jnp.where(ok, jnp.sqrt(jnp.sum(v1**2)), 0.0))
        fac = jnp.where(enorm > 0, 0.9 * jnp.where(finite, enorm, 1.0) ** -0.2, 5.0)
        fac = jnp.clip(fac, 0.2, 5.0)
        fac = jnp.where(finite & guarded, fac, 0.25)
        h_next = jnp.where(ok & truncated & (fac >= 1.0), jnp.maximum(h, hh * fac), hh * fac)
        h_next = jnp.minimum(h_next, dt)
        arrived = ok & truncated
        nacc1 = nacc + ok
        nrej1 = nrej + (~ok & ~last & ~dead)
        exhausted = (~ok & (hh <= h_min)) | (nacc1 + nrej1 >= max_substeps)
        broke = ~dead & ~last & ~arrived & (exhausted | ill)
        # an interval ends on arrival, on failure, or (dead state) at once
        done = arrived | broke | dead | last
        stats = (nacc1, nrej1, broke | dead, dmin, smax)
        bs = jax.tree.map(
            lambda b_, s_: b_.at[k].set(jnp.where(done & ~last, s_, b_[k])), buf[1], stats
        )
        q = jnp.where(ok, q1, q)
        qd = jnp.where(ok, qd1, qd)
        nan = broke | dead
        q = jnp.where(nan, jnp.nan, q)
        qd = jnp.where(nan, jnp.nan, qd)
        tl = jnp.where(done, 0.0, jnp.where(ok, tl + hh, tl))
        k = jnp.where(done, k + 1, k)
        zero = jnp.zeros((), jnp.int32)
        nacc = jnp.where(done, zero, nacc1)
        nrej = jnp.where(done, zero, nrej1)
        dmin = jnp.where(done, jnp.inf, dmin)
        smax = jnp.where(done, 0.0, smax)
        return k, tl, c, q, qd, h_next, nacc, nrej, nan, dmin, smax, (bx, bs)

    def more(carry):
        return carry[0] < n

    c0 = pick(x0)
    q0, qd0 = M.tangent_to_chart(c0, x0, v0)
    m = q0.shape[0]
    template = (
        jnp.zeros(d),
        jnp.zeros(d),
        jnp.zeros((), jnp.int32),
        jnp.zeros(()),
        jnp.zeros(()),
        jnp.zeros(()),
    )
    if log:
        template = (*template, task_values(policy, x0))
    bx = jax.tree.map(lambda a: jnp.zeros((n, *jnp.shape(a)), jnp.asarray(a).dtype), template)
    bs = (
        jnp.zeros(n, jnp.int32),
        jnp.zeros(n, jnp.int32),
        jnp.zeros(n, bool),
        jnp.full(n, jnp.inf),
        jnp.zeros(n),
    )
    zero = jnp.zeros((), jnp.int32)
    inf, nil = jnp.asarray(jnp.inf), jnp.zeros(())
    init = (zero, nil, c0, q0, qd0, dt, zero, zero, jnp.asarray(False), inf, nil, (bx, bs))
    del m
    out = jax.lax.while_loop(more, body, init)
    bx, bs = out[-1]
    return (*bx[:6], *bs, *bx[6:])


_STATS = 5
"""Per-sample statistics the safe rollout records besides the Trajectory (see ``_split``)."""

_SAFE_DEFAULTS = {"rtol": 1e-6, "atol": 1e-8, "guard": 0.5, "max_substeps": 20_000}


def _scheme_index(M: Any, charts: Any) -> int:
    s = chart_scheme(M, charts)
    return -1 if s is None else int(s)


def _options(rtol, atol, guard, max_substeps) -> tuple[float, float, float, int]:
    if not (rtol > 0 and atol > 0):
        raise DomainError(f"rtol and atol must be > 0, got {rtol}, {atol}")
    if not 0 < guard < 1:
        raise DomainError(f"guard must lie in (0, 1), got {guard}")
    if int(max_substeps) < 1:
        raise DomainError(f"max_substeps must be >= 1, got {max_substeps}")
    return float(rtol), float(atol), float(guard), int(max_substeps)


def _finish_safe(policy: Any, main: Any, n: int, dt: float, on_error: str) -> Trajectory:
    """``pbds.rollout``'s checks, reporting whichever failure came first: an (A2) failure
    makes the safe integrator exhaust its budget and leave NaN behind, and the cause is the
    ill-posed policy, not the NaN."""
    if on_error == "raise":
        x, v, cond = (np.asarray(main[i]) for i in (0, 1, 5))
        bad = ~(np.all(np.isfinite(x), axis=-1) & np.all(np.isfinite(v), axis=-1))
        ill = cond <= policy.rcond
        kb = int(np.argmax(bad.reshape(-1, n).any(0))) if bad.any() else n
        ki = int(np.argmax(ill.reshape(-1, n).any(0))) if ill.any() else n
        if ki < n and ki <= kb:
            raise IllPosedPolicyError(
                f"(A2) fails during the rollout at step {ki}: sum J^T W J is singular; "
                "add a damping task on the whole manifold to regularise the policy"
            )
        if kb < n:
            raise NonFiniteError(
                f"the safe rollout failed at step {kb} (t = {kb * dt:g}): no acceptable "
                "sub-step (non-finite dynamics, or the sub-step budget was exhausted)"
            )
    return finish(policy, main, n, dt, "return")


def _split(outs):
    main = outs[:6] if len(outs) == 11 else (*outs[:6], outs[11])
    names = ("accepted", "rejected", "failed", "min_distance", "max_speed")
    return main, {k: np.asarray(outs[6 + i]) for i, k in enumerate(names)}


def _adaptive(
    starts: str,
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: Any,
    on_error: str,
    options: dict[str, Any],
    return_stats: bool,
    log_tasks: bool = False,
) -> Trajectory | tuple[Trajectory, dict[str, np.ndarray]]:
    """:func:`rollout`, :func:`rollout_batch` and :func:`rollout_policies` (``starts``: see
    ``pbds.rollout.STARTS``); ``options`` the adaptive ones given (``_SAFE_DEFAULTS``)."""
    _validate.rollout_arguments(
        policy, charts, log_tasks=log_tasks, return_stats=return_stats, adaptive=options
    )
    opts = _options(**{**_SAFE_DEFAULTS, **options})
    log = bool(log_tasks)
    n, X0, V0 = begin(starts, policy, x0, v0, duration, dt, on_error, _STATS, log)
    scheme = _scheme_index(policy.manifold, charts)
    outs = over_starts(_safe_core, starts, (n, log), policy, X0, V0, float(dt), scheme, *opts)
    main, stats = _split(outs)
    traj = _finish_safe(first_policy(starts, policy), main, n, float(dt), on_error)
    return (traj, stats) if return_stats else traj


def rollout(
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "raise",
    rtol: float = _SAFE_DEFAULTS["rtol"],
    atol: float = _SAFE_DEFAULTS["atol"],
    guard: float = _SAFE_DEFAULTS["guard"],
    max_substeps: int = _SAFE_DEFAULTS["max_substeps"],
    return_stats: bool = False,
    log_tasks: bool = False,
) -> Trajectory | tuple[Trajectory, dict[str, np.ndarray]]:
    """The safe rollout mode: ``pbds.rollout``'s interface and output grid, adaptive inside.

    Samples at t_k = k dt, k = 0..N-1 (N = round(duration / dt)), the first the initial
    state, as ``pbds.rollout``. Between samples: Dormand-Prince 5(4) sub-steps with error
    control (per component, ``|err| <= atol + rtol |y|`` in chart coordinates), a barrier
    guard (a sub-step is rejected, and the step size quartered, if it is non-finite or
    shrinks any constraint distance below ``guard`` times its start value), and chart
    switching before every sub-step under ``charts="switch"``. A sample interval that
    needs more than ``max_substeps`` attempts, or a step below 1e-12 dt, is reported as a
    failure: the state becomes NaN from there (``on_error="raise"`` raises NonFiniteError).

    ``return_stats=True`` also returns, per sample interval, the sub-steps ``accepted`` and
    ``rejected``, ``failed``, and over the endpoints of its accepted sub-steps the smallest
    constraint distance ``min_distance`` and the largest speed ``max_speed`` (what happens
    between samples); ``log_tasks=True`` fills ``Trajectory.task_values`` as ``pbds.rollout``
    does. Cost and when to use it: module docstring. Time-varying policies: subclasses of
    :class:`TimeVaryingPolicy`.
    """
    options = dict(rtol=rtol, atol=atol, guard=guard, max_substeps=max_substeps)
    return _adaptive(
        "one", policy, x0, v0, duration, dt, charts, on_error, options, return_stats, log_tasks
    )


def rollout_batch(
    policy: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "raise",
    return_stats: bool = False,
    **options: Any,
) -> Trajectory | tuple[Trajectory, dict[str, np.ndarray]]:
    """:func:`rollout` of B initial states (x0, v0 of shape (B, d)) in one vmapped scan."""
    return _adaptive("batch", policy, x0, v0, duration, dt, charts, on_error, options, return_stats)


def rollout_policies(
    policies: Any,
    x0: Any,
    v0: Any,
    duration: float,
    dt: float,
    charts: int | str | None = "switch",
    on_error: str = "return",
    return_stats: bool = False,
    **options: Any,
) -> Trajectory | tuple[Trajectory, dict[str, np.ndarray]]:
    """:func:`rollout` of B stacked policies of one structure (see ``pbds.rollout_policies``)."""
    return _adaptive(
        "stacked", policies, x0, v0, duration, dt, charts, on_error, options, return_stats
    )
