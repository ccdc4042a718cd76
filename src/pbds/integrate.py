r"""The integrator core: explicit Runge-Kutta methods as data, one stepping function.

A method is a Butcher tableau (:class:`Tableau`, static data: hashable, a valid static
argument of ``jax.jit``). One step of size h of ``y' = f(t, y)`` from (t, y) is

    k_i = f(t + c_i h, y + h sum_{j<i} a_ij k_j),      i = 1..s
    y_1 = y + (h / D) sum_i b_i k_i                     (D = ``b_denominator``)
    err = h sum_i e_i k_i                               (e = b - b_hat, embedded methods)

on a pytree state y (every leaf float64, any shape); the second-order systems of the
rollouts, ``qdd = a(t, q, qd)``, are the state ``y = (q, qd)`` with ``f = (qd, a)``
(:func:`second_order`). Two evaluation strategies give the same method:

- unrolled (default): the stages are written out, zero coefficients skipped and sums taken
  left to right, so classical RK4 is bit-for-bit the hand-written ``q + dt/6 (k1 + 2 k2 +
  2 k3 + k4)``; the vector field is traced s times;
- ``scan_stages=True``: the stages run in a ``lax.scan`` over the rows of the padded
  matrix A (``y + h A[i] . K``), so the vector field is traced once (measured 4x faster
  compilation for Dormand-Prince's seven stages; the sums are dot products, so the
  rounding differs from the unrolled form in the last bits).

:func:`fixed_step` is the fixed-step loop (one ``lax.scan`` over output samples) with a
controller hook: once per sample interval (a control period) ``update(t_k, y, s) -> (y,
s)`` may re-express the state (a chart switch) and advance a controller's discrete state
``s`` (a state machine's mode); the interval is then integrated in ``substeps`` steps of
``dt / substeps`` of ``y' = f(t, y, s)`` with s held. The adaptive safe rollout
(``pbds.safe``) drives :func:`rk_step` with :data:`DP5` from its own ``while_loop`` and
measures the error with :func:`error_norm`.

This module also holds the checks every rollout makes before any work: the sample count
(:func:`sample_count`), the output size (:func:`check_output_size`, limit
:data:`MAX_OUTPUT_BYTES`) and ``on_error`` (:func:`check_on_error`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import stack
from pbds.errors import DomainError

__all__ = [
    "DP5",
    "MAX_OUTPUT_BYTES",
    "MAX_SAMPLES",
    "ON_ERROR",
    "RK4",
    "RKStep",
    "Tableau",
    "check_on_error",
    "check_output_size",
    "error_norm",
    "fixed_step",
    "interval",
    "keep",
    "rk_step",
    "sample_count",
    "second_order",
]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class Tableau:
    """An explicit Runge-Kutta method (static data: tuples of Python floats).

    ``a``: the strictly lower triangle, row i holding a_i1..a_i,i-1 (row 0 empty); ``b``:
    the weights' numerators, y_1 = y + (h / ``b_denominator``) sum_i b_i k_i (classical RK4
    as (1, 2, 2, 1) / 6 keeps its textbook rounding); ``c``: the nodes; ``e``: the error
    weights b / D - b_hat of an embedded pair (None without one); ``order``: the order of
    y_1 (``error_order`` that of the embedded estimate, for step-size control);
    ``real_stability``: the method is stable for h lambda in (-real_stability, 0] on the
    real axis (linear test equation y' = lambda y).
    """

    name: str
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    order: int
    b_denominator: float = 1.0
    e: tuple[float, ...] | None = None
    error_order: int | None = None
    real_stability: float | None = None

    def __post_init__(self) -> None:
        s = len(self.b)
        ok = len(self.a) == s and len(self.c) == s
        ok = ok and all(len(row) == i for i, row in enumerate(self.a))
        if not ok or (self.e is not None and len(self.e) != s):
            raise DomainError(f"tableau {self.name!r}: a, b, c (and e) must describe {s} stages")

    @property
    def stages(self) -> int:
        return len(self.b)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(A (s, s) padded lower triangle, b / D (s,), c (s,), e (s,) or None) as arrays."""
        s = self.stages
        A = np.zeros((s, s))
        for i, row in enumerate(self.a):
            A[i, : len(row)] = row
        B = np.asarray(self.b) / self.b_denominator
        return A, B, np.asarray(self.c), None if self.e is None else np.asarray(self.e)


RK4 = Tableau(
    name="rk4",
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1.0, 2.0, 2.0, 1.0),
    b_denominator=6.0,
    c=(0.0, 0.5, 0.5, 1.0),
    order=4,
    real_stability=2.785,
)
"""Classical fourth-order Runge-Kutta (``pbds.rollout``'s method)."""

_DP5_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_DP5_B4 = (5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40)
DP5 = Tableau(
    name="dopri5",
    a=(
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        _DP5_B[:6],
    ),
    b=_DP5_B,
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    order=5,
    e=tuple(float(x) for x in np.asarray(_DP5_B) - np.asarray(_DP5_B4)),
    error_order=4,
    real_stability=3.3066,
)
"""Dormand-Prince 5(4) (FSAL; the fifth-order solution, the fourth-order one for the
error): ``pbds.safe.rollout``'s method."""


class RKStep(NamedTuple):
    """One step's result: ``y`` the new state (pytree like the input), ``error`` the
    embedded error estimate h sum_i e_i k_i (same pytree; None for a method without one),
    ``aux`` the vector field's auxiliary output at the first stage (t, y), ``stages`` the
    k_i stacked on a leading axis (s, ...) per leaf."""

    y: Any
    error: Any
    aux: Any
    stages: Any


def _axpy(y: Any, h: Array, terms: list[tuple[float, Any]]) -> Any:
    """y + h * sum_j coef_j k_j, zero coefficients skipped, unit ones not multiplied, the sum
    taken left to right (the hand-written form's rounding)."""
    terms = [(w, k) for w, k in terms if w != 0.0]
    if not terms:
        return y

    def leaf(y_, *ks):
        acc = None
        for (w, _), k in zip(terms, ks, strict=True):
            term = k if w == 1.0 else w * k
            acc = term if acc is None else acc + term
        return y_ + h * acc

    return jax.tree.map(leaf, y, *(k for _, k in terms))


def rk_step(
    tableau: Tableau,
    f: Callable[[Array, Any], tuple[Any, Any]],
    t: Any,
    y: Any,
    h: Any,
    *,
    scan_stages: bool = False,
) -> RKStep:
    """One explicit Runge-Kutta step of ``y' = f(t, y)`` (formulas: module docstring).

    ``f(t, y) -> (dy, aux)``: the derivative (pytree like y) and any auxiliary output (e.g.
    the policy's rcond; the one of the first stage is returned). ``t``, ``h`` scalars
    (traced or not). ``scan_stages``: evaluate the stages in a ``lax.scan`` (f traced once)
    instead of unrolled. Returns :class:`RKStep`.
    """
    h = jnp.asarray(h, jnp.float64)
    t = jnp.asarray(t, jnp.float64)
    if scan_stages:
        return _scanned_step(tableau, f, t, y, h)
    ks: list[Any] = []
    aux0 = None
    for i in range(tableau.stages):
        yi = _axpy(y, h, list(zip(tableau.a[i], ks, strict=True)))
        ti = t if tableau.c[i] == 0.0 else t + tableau.c[i] * h
        k, aux = f(ti, yi)
        if i == 0:
            aux0 = aux
        ks.append(k)
    y1 = _axpy(y, h / tableau.b_denominator, list(zip(tableau.b, ks, strict=True)))
    err = None
    if tableau.e is not None:
        zero = jax.tree.map(jnp.zeros_like, y)
        err = _axpy(zero, h, list(zip(tableau.e, ks, strict=True)))
    stages = stack(ks)
    return RKStep(y1, err, aux0, stages)


def _scanned_step(tableau: Tableau, f: Callable, t: Array, y: Any, h: Array) -> RKStep:
    A, B, C, E = (None if m is None else jnp.asarray(m) for m in tableau.matrices())
    s = tableau.stages
    K0 = jax.tree.map(lambda a: jnp.zeros((s, *jnp.shape(a)), jnp.float64), y)

    def comb(w, K):  # sum_j w_j K_j per leaf, as one dot product
        return jax.tree.map(lambda k: jnp.tensordot(w, k, axes=1), K)

    def stage(K, i):
        yi = jax.tree.map(lambda y_, d: y_ + h * d, y, comb(A[i], K))
        k, aux = f(t + C[i] * h, yi)
        return jax.tree.map(lambda K_, k_: K_.at[i].set(k_), K, k), aux

    K, auxs = jax.lax.scan(stage, K0, jnp.arange(s))
    y1 = jax.tree.map(lambda y_, d: y_ + h * d, y, comb(B, K))
    err = None if E is None else jax.tree.map(lambda d: h * d, comb(E, K))
    return RKStep(y1, err, jax.tree.map(lambda a: a[0], auxs), K)


def second_order(accel: Callable[..., tuple[Array, Any]]) -> Callable[..., tuple[Any, Any]]:
    """The first-order field of ``qdd = accel(t, q, qd, *args) -> (qdd, aux)`` on the state
    y = (q, qd): ``f(t, (q, qd), *args) = ((qd, qdd), aux)``."""

    def f(t, y, *args):
        q, qd = y
        qdd, aux = accel(t, q, qd, *args)
        return (qd, qdd), aux

    return f


def error_norm(err: Any, y0: Any, y1: Any, rtol: float, atol: float) -> Array:
    """max_i |err_i| / (atol + rtol max(|y0_i|, |y1_i|)) over every component of every
    leaf: <= 1 accepts a step (mixed absolute/relative tolerance, max norm)."""
    ratios = jax.tree.map(
        lambda e, a, b: jnp.max(jnp.abs(e) / (atol + rtol * jnp.maximum(jnp.abs(a), jnp.abs(b)))),
        err,
        y0,
        y1,
    )
    return jnp.max(jnp.stack(jax.tree.leaves(ratios)))


def interval(
    tableau: Tableau,
    f: Callable[[Array, Any], tuple[Any, Any]],
    t: Any,
    y: Any,
    dt: Any,
    h: Any,
    *,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 4000,
) -> tuple[Any, Array, Array]:
    """Integrate ``y' = f(t, y)`` (``f -> (dy, aux)``) over [t, t + dt] with error-controlled
    steps of an embedded ``tableau`` (e.g. :data:`DP5`), starting with step ``h``: a step is
    accepted when finite with :func:`error_norm` <= 1, the next is ``h clip(0.9 e^(-1 /
    (error_order + 1)), 0.2, 5)`` (0.25 after a non-finite one), the last truncated at t + dt.
    Returns (y(t + dt), the step to start the next interval with, ok); ``ok`` is False (and
    y NaN) when ``max_steps`` attempts did not reach t + dt. Trace-safe (one
    ``lax.while_loop``); the stages in a ``lax.scan``."""
    if tableau.e is None:
        raise DomainError("interval needs an embedded method (a tableau with error weights)")
    t = jnp.asarray(t, jnp.float64)
    dt = jnp.asarray(dt, jnp.float64)
    power = -1.0 / (tableau.error_order + 1)

    def body(c):
        tl, y, h, k, _ = c
        rest = dt - tl
        hh = jnp.minimum(h, rest)
        st = rk_step(tableau, f, t + tl, y, hh, scan_stages=True)
        en = error_norm(st.error, y, st.y, rtol, atol)
        finite = jnp.isfinite(en) & jnp.all(
            jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree.leaves(st.y)])
        )
        ok = finite & (en <= 1.0)
        fac = jnp.where(en > 0, 0.9 * jnp.where(finite, en, 1.0) ** power, 5.0)
        fac = jnp.where(finite, jnp.clip(fac, 0.2, 5.0), 0.25)
        y = jax.tree.map(lambda a, b: jnp.where(ok, a, b), st.y, y)
        tl = jnp.where(ok, jnp.where(hh >= rest, dt, tl + hh), tl)
        # keep the step the error allows (not the truncated last one) for the next interval
        h_next = jnp.where(ok & (hh >= rest) & (fac >= 1.0), jnp.maximum(h, hh * fac), hh * fac)
        return tl, y, jnp.minimum(h_next, dt), k + 1, tl >= dt

    def more(c):
        return ~c[4] & (c[3] < max_steps)

    zero = jnp.zeros((), jnp.float64)
    h0 = jnp.minimum(jnp.asarray(h, jnp.float64), dt)
    _, y1, h1, _, done = jax.lax.while_loop(
        more, body, (zero, y, h0, jnp.zeros((), jnp.int32), jnp.asarray(False))
    )
    y1 = jax.tree.map(lambda a: jnp.where(done, a, jnp.nan), y1)
    return y1, h1, done


def keep(t: Array, y: Any, s: Any) -> tuple[Any, Any]:
    """The default ``update`` of :func:`fixed_step`: nothing changes between periods."""
    return y, s


def fixed_step(
    tableau: Tableau,
    f: Callable[[Array, Any, Any], tuple[Any, Any]],
    y0: Any,
    s0: Any,
    n: int,
    dt: Any,
    *,
    substeps: int = 1,
    update: Callable[[Array, Any, Any], tuple[Any, Any]] = keep,
    observe: Callable[[Array, Any, Any, Any], Any] | None = None,
    scan_stages: bool = False,
) -> tuple[tuple[Any, Any], Any]:
    """n control periods of length dt in one ``lax.scan``; t_k = k dt, k = 0..n-1.

    Period k: ``y, s = update(t_k, y, s)`` (once per period: a chart switch, a controller's
    discrete state), then ``out_k = observe(t_k, y, s, aux)`` (the sample; ``aux`` is f's
    auxiliary output at (t_k, y)), then ``substeps`` steps of h = dt / substeps of
    ``y' = f(t, y, s)`` with s held (``f(t, y, s) -> (dy, aux)``, nodes t_k + j h + c_i h).
    ``n`` and ``substeps`` are static. Returns ((y_n, s_n), outs) with every leaf of outs
    stacked on a leading axis (n, ...); ``observe=None`` records (y, s).
    """
    dt = jnp.asarray(dt, jnp.float64)
    S = int(substeps)
    if S < 1:
        raise DomainError(f"substeps must be >= 1, got {substeps}")
    h = dt if S == 1 else dt / S
    obs = observe if observe is not None else (lambda t, y, s, aux: (y, s))

    def period(carry, k):
        y, s = carry
        t = k * dt
        y, s = update(t, y, s)

        def sub(y_, tj):
            r = rk_step(tableau, lambda ti, yi: f(ti, yi, s), tj, y_, h, scan_stages=scan_stages)
            return r.y, r.aux

        if S == 1:
            y1, aux = sub(y, t)
        else:
            y1, auxs = jax.lax.scan(lambda y_, j: sub(y_, t + j * h), y, jnp.arange(S) * 1.0)
            aux = jax.tree.map(lambda a: a[0], auxs)
        return (y1, s), obs(t, y, s, aux)

    return jax.lax.scan(period, (y0, s0), jnp.arange(n, dtype=jnp.float64))


# -- checks before any work -----------------------------------------------------------------------
ON_ERROR = ("raise", "return")
"""The accepted values of every rollout's ``on_error``."""

MAX_OUTPUT_BYTES = 2 * 1024**3
"""Largest output a rollout may allocate (2 GiB): samples x batch x (every recorded float
array's width) x 8 bytes, estimated before compiling; larger requests raise DomainError
(split the horizon, or sample more coarsely)."""

MAX_SAMPLES = np.iinfo(np.int32).max
"""Largest sample count (the loop counters are int32)."""


def check_on_error(on_error: Any) -> str:
    """``on_error`` itself if it is "raise" or "return", else DomainError."""
    if not isinstance(on_error, str) or on_error not in ON_ERROR:
        raise DomainError(f'on_error must be "raise" or "return", got {on_error!r}')
    return on_error


def sample_count(duration: Any, dt: Any) -> int:
    """N = max(1, round(duration / dt)) samples (DESIGN: t_k = k dt, k = 0..N-1); DomainError
    unless both are finite and > 0 or when N exceeds :data:`MAX_SAMPLES`."""
    try:
        duration, dt = float(duration), float(dt)
    except (TypeError, ValueError) as exc:
        raise DomainError(f"duration and dt must be numbers, got {duration!r}, {dt!r}") from exc
    if not (np.isfinite(duration) and np.isfinite(dt)) or dt <= 0 or duration <= 0:
        raise DomainError(f"need duration > 0 and dt > 0, got duration={duration}, dt={dt}")
    ratio = duration / dt
    if not ratio < MAX_SAMPLES:
        raise DomainError(
            f"duration / dt = {ratio:.3g} samples exceeds the limit {MAX_SAMPLES} "
            f"(duration={duration:g}, dt={dt:g}): use a larger dt or a shorter duration"
        )
    return max(1, round(ratio))


def check_output_size(n: int, floats_per_sample: int, batch: int = 1) -> None:
    """DomainError when n samples x batch x floats_per_sample x 8 bytes exceed
    :data:`MAX_OUTPUT_BYTES` (checked before anything is allocated)."""
    size = 8.0 * n * max(1, batch) * floats_per_sample
    if size > MAX_OUTPUT_BYTES:
        raise DomainError(
            f"the rollout's output would take {size / 1024**3:.3g} GiB ({n} samples x "
            f"{max(1, batch)} x {floats_per_sample} floats), above the limit of "
            f"{MAX_OUTPUT_BYTES / 1024**3:g} GiB (pbds.integrate.MAX_OUTPUT_BYTES): use a "
            "larger dt, a shorter duration or a smaller batch"
        )
