"""Task components: behaviour metrics, potentials, dissipative forces, weight pseudometrics.

Each component is given either in *embedding* coordinates of the task manifold N (the
default: e.g. the identity of R^3 for the round metric of S^2) or in *chart* coordinates
(``coords="chart"``). The policy evaluates everything in a chart of N; components given in
embedding coordinates are pulled back through the chart's parametrisation psi: chart -> R^d
(eq. 15): g = Jpsi^T gbar Jpsi, F = Jpsi^T Fbar, w = Jpsi^T wbar Jpsi, Phi = Phibar o psi.
On Euclidean task manifolds the two coincide and no pullback is computed.

Christoffel convention: ``Gamma[k, i, j]`` = Gamma^k_ij = 1/2 g^kh (d_i g_jh + d_j g_ih - d_h g_ij)
(eq. 20); the geodesic term used by the policy is Gamma(ydot, ydot)^k = Gamma^k_ij ydot^i ydot^j,
which equals (Xi qdot)^k of eq. 8.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import float_array, real_scalar
from pbds.errors import DomainError, ShapeError

__all__ = [
    "MAX_WEIGHT",
    "STIFFNESS_REF",
    "BarrierMetric",
    "BarrierWeight",
    "ConstantMetric",
    "ConstantWeight",
    "Dissipation",
    "Force",
    "FunctionMetric",
    "FunctionWeight",
    "IdentityMetric",
    "LinearDamping",
    "Metric",
    "MetricWeight",
    "Potential",
    "SmoothToggleWeight",
    "StateFunction",
    "ToggleWeight",
    "Weight",
    "christoffel",
    "geodesic_term",
    "power",
    "smooth_step",
    "stiffness_reference",
]

Array = jax.Array


def smooth_step(t: Array) -> Array:
    """The C1 step s(t) = 0 for t <= 0, 3 t^2 - 2 t^3 on (0, 1), 1 for t >= 1 (the smooth
    toggles and activation weights)."""
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def power(x: Array, e: Any) -> Array:
    """``x ** e``; as products (``lax.integer_pow``) when e is known at trace time to be a
    small integer (a barrier's exponent folded into a compiled policy): XLA keeps a general
    ``pow`` (exp and log) for a constant exponent such as -3."""
    try:
        v = float(e)
    except (TypeError, jax.errors.ConcretizationTypeError):  # traced: the general power
        return x**e
    if v.is_integer() and abs(v) <= 8:
        return jax.lax.integer_pow(x, int(v))
    return x**v


Coords = str  # "embedding" | "chart"


def _check_coords(coords: str) -> str:
    if coords not in ("embedding", "chart"):
        raise DomainError(f"coords must be 'embedding' or 'chart', got {coords!r}")
    return coords


def christoffel(metric_fn: Callable[[Array], Array], y: Array) -> Array:
    """Gamma[k, i, j] of the Levi-Civita connection of ``metric_fn`` at y (eq. 20)."""
    g = metric_fn(y)
    dg = jax.jacfwd(metric_fn)(y)  # dg[a, b, c] = d_c g_ab
    first = 0.5 * (
        jnp.einsum("jhi->hij", dg) + jnp.einsum("ihj->hij", dg) - jnp.einsum("ijh->hij", dg)
    )
    return jnp.linalg.solve(g, first.reshape(g.shape[0], -1)).reshape(first.shape)


def geodesic_term(metric_fn: Callable[[Array], Array], y: Array, ydot: Array) -> Array:
    """Gamma(ydot, ydot) = g^-1 (dg[ydot] ydot - 1/2 grad_y (ydot^T g ydot)) without the tensor."""
    g, dg = jax.jvp(metric_fn, (y,), (ydot,))
    grad = jax.grad(lambda z: ydot @ metric_fn(z) @ ydot)(y)
    return jnp.linalg.solve(g, dg @ ydot - 0.5 * grad)


# -- metrics -------------------------------------------------------------------------------
class Metric:
    """A Riemannian behaviour metric g on the task manifold, in ``coords`` coordinates."""

    coords: Coords

    def matrix(self, y: Array) -> Array:
        raise NotImplementedError

    def solve(self, y: Array, f: Array) -> Array:
        """g(y)^-1 f."""
        return jnp.linalg.solve(self.matrix(y), f)

    def geodesic(self, y: Array, ydot: Array) -> Array:
        """Gamma(ydot, ydot) at y."""
        return geodesic_term(self.matrix, y, ydot)

    def kinetic(self, y: Array, ydot: Array) -> Array:
        """1/2 ydot^T g ydot."""
        return 0.5 * ydot @ self.matrix(y) @ ydot

    @property
    def is_constant(self) -> bool:
        return False

    @property
    def is_barrier(self) -> bool:
        return False

    @property
    def is_diagonal(self) -> bool:
        """True when g(y) is diagonal at every y (then so is a weight equal to it)."""
        return False

    @property
    def is_identity(self) -> bool:
        """True when g = I (the Euclidean metric, or the round metric in embedding coords)."""
        return False


@pytree
class IdentityMetric(Metric):
    """g = I (Euclidean metric of R^n, or the round metric when given in embedding coords)."""

    coords: Coords = static(default="embedding")

    def matrix(self, y: Array) -> Array:
        return jnp.eye(y.shape[-1])

    def solve(self, y: Array, f: Array) -> Array:
        return f

    def geodesic(self, y: Array, ydot: Array) -> Array:
        return jnp.zeros_like(ydot)

    def kinetic(self, y: Array, ydot: Array) -> Array:
        return 0.5 * ydot @ ydot

    @property
    def is_constant(self) -> bool:
        return True

    @property
    def is_diagonal(self) -> bool:
        return True

    @property
    def is_identity(self) -> bool:
        return True


@pytree
class ConstantMetric(Metric):
    """g = G, a constant symmetric positive-definite matrix."""

    G: Array
    coords: Coords = static(default="embedding")

    def __init__(self, G: Array, coords: Coords = "embedding") -> None:
        G = _spd_matrix(G, "ConstantMetric G", definite=True, allow_scalar=False)
        object.__setattr__(self, "G", jnp.asarray(G))
        object.__setattr__(self, "coords", _check_coords(coords))

    def matrix(self, y: Array) -> Array:
        return self.G

    def geodesic(self, y: Array, ydot: Array) -> Array:
        return jnp.zeros_like(ydot)

    @property
    def is_constant(self) -> bool:
        return True


@pytree
class FunctionMetric(Metric):
    """g = fn(y), any smooth SPD-valued jax function; Christoffel symbols by autodiff."""

    fn: Callable[[Array], Array] = static()
    coords: Coords = static(default="embedding")

    def matrix(self, y: Array) -> Array:
        return self.fn(y)


@pytree
class BarrierMetric(Metric):
    """The constraint metric of eq. 12 on R: g(x) = exp(a / (b x^b)), in log form.

    ``barrier=(2, 2)`` is exp(1/x^2) (Sec. IV-C); Table I's exp(1/(2 x^2)) is (1, 2). g itself
    overflows float64 for small x, so it is never formed: with l(x) = log g = a / (b x^b),
    Gamma = 1/2 l'(x) = -a / (2 x^(b+1)), g^-1 f = exp(-l) f (underflows to 0 safely) and the
    kinetic energy is reported as its logarithm ``log_kinetic``. Distances x <= 0 (inside the
    constraint) are clamped to ``x_min`` so that values stay finite.
    """

    a: Array
    b: Array
    x_min: float = static(default=1e-12)
    coords: Coords = static(default="embedding")

    def __init__(self, a: float, b: float, x_min: float = 1e-12) -> None:
        a, b = _barrier_params(a, b)
        x_min = real_scalar(x_min, "BarrierMetric x_min", high=1e-3)
        object.__setattr__(self, "a", jnp.asarray(float(a)))
        object.__setattr__(self, "b", np.asarray(float(b)))  # NumPy: folds (see power)
        object.__setattr__(self, "x_min", float(x_min))
        object.__setattr__(self, "coords", "embedding")

    def _x(self, y: Array) -> Array:
        return jnp.maximum(y[0], self.x_min)

    def log_metric(self, y: Array) -> Array:
        x = self._x(y)
        return self.a / (self.b * power(x, self.b))

    def matrix(self, y: Array) -> Array:
        return jnp.exp(self.log_metric(y)).reshape(1, 1)

    def solve(self, y: Array, f: Array) -> Array:
        return jnp.exp(-self.log_metric(y)) * f

    def geodesic(self, y: Array, ydot: Array) -> Array:
        x = self._x(y)
        return -0.5 * self.a / power(x, self.b + 1.0) * ydot**2

    def kinetic(self, y: Array, ydot: Array) -> Array:
        return jnp.exp(self.log_kinetic(y, ydot))

    def log_kinetic(self, y: Array, ydot: Array) -> Array:
        """log(1/2 g xdot^2) (-inf at rest)."""
        v2 = ydot[0] ** 2
        safe = jnp.where(v2 > 0, v2, 1.0)
        return jnp.where(v2 > 0, self.log_metric(y) + jnp.log(0.5 * safe), -jnp.inf)

    @property
    def is_barrier(self) -> bool:
        return True

    @property
    def is_diagonal(self) -> bool:
        return True


# -- potentials and forces -----------------------------------------------------------------
@pytree
class Potential:
    """A potential Phi(y) (scalar-valued jax function) in ``coords`` coordinates."""

    fn: Callable[[Array], Array] = static()
    coords: Coords = static(default="embedding")

    def __call__(self, y: Array) -> Array:
        return jnp.asarray(self.fn(y)).reshape(())


class Force:
    """Dissipative forces F_D(y, ydot) -> covector (n,), in ``coords`` coordinates."""

    coords: Coords

    def __call__(self, y: Array, ydot: Array) -> Array:
        raise NotImplementedError


@pytree
class StateFunction:
    """A component given as any jax function ``fn(y, ydot)`` of the task state, in
    ``coords`` coordinates (the base of ``Dissipation`` and ``FunctionWeight``)."""

    fn: Callable[[Array, Array], Array] = static()
    coords: Coords = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        return self.fn(y, ydot)


@pytree
class Dissipation(StateFunction, Force):
    """Dissipative forces F_D(y, ydot) (a covector), any jax function, in ``coords``."""


@pytree
class LinearDamping(Force):
    """F_D = -K ydot with K a positive scalar, a (n,) diagonal or an (n, n) matrix."""

    gain: Array
    coords: Coords = static(default="embedding")

    def __init__(self, gain: Any, coords: Coords = "embedding") -> None:
        K = _gain(gain, "damping gain", definite=False)
        object.__setattr__(self, "gain", jnp.asarray(K))
        object.__setattr__(self, "coords", _check_coords(coords))

    def __call__(self, y: Array, ydot: Array) -> Array:
        if self.gain.ndim == 2:
            return -self.gain @ ydot
        return -self.gain * ydot


# -- weights -------------------------------------------------------------------------------
class Weight:
    """Operative block w^a(y, ydot) of a weight pseudometric (assumption A1)."""

    coords: Coords

    def is_diagonal(self, metric: Metric) -> bool:
        """True when w^a(y, ydot) is diagonal at every state, for a task with ``metric``.
        The engine then stacks the task's Jacobian rows with every other such task's into
        one Gram product (``pbds.policy``); override it in a weight that is."""
        return False


@pytree
class MetricWeight(Weight):
    """w^a = g (the task's own behaviour metric): the default of Appx. A-IV."""

    coords: Coords = static(default="embedding")

    def is_diagonal(self, metric: Metric) -> bool:
        return metric.is_diagonal


@pytree
class ConstantWeight(Weight):
    """w^a = scale * I or a constant PSD matrix."""

    W: Array
    coords: Coords = static(default="embedding")

    def __init__(self, W: Any = 1.0, coords: Coords = "embedding") -> None:
        arr = _spd_matrix(W, "ConstantWeight W", definite=False, allow_scalar=True)
        object.__setattr__(self, "W", jnp.asarray(arr))
        object.__setattr__(self, "coords", _check_coords(coords))

    def __call__(self, y: Array, ydot: Array) -> Array:
        n = ydot.shape[-1]
        return self.W * jnp.eye(n) if self.W.ndim == 0 else self.W

    def is_diagonal(self, metric: Metric) -> bool:
        return self.W.ndim == 0


@pytree
class FunctionWeight(StateFunction, Weight):
    """w^a = fn(y, ydot), any jax function returning an (n, n) PSD matrix."""


@pytree
class ToggleWeight(Weight):
    """Eq. 13 (with the text's sign): w = 1 while the distance decreases (xdot < 0) and
    x < beta, else 0. Discontinuous; see ``SmoothToggleWeight``."""

    beta: Array
    coords: Coords = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = (ydot[0] < 0.0) & (y[0] < self.beta)
        return jnp.where(on, 1.0, 0.0).reshape(1, 1)

    def is_diagonal(self, metric: Metric) -> bool:
        return True


@pytree
class SmoothToggleWeight(Weight):
    """A C1 version of eq. 13: w = s(-xdot / v_width) * s((beta - x) / x_width), with
    s(t) = 0 for t <= 0, 3t^2 - 2t^3 on (0, 1), 1 for t >= 1 (``x_width`` ignored when beta
    is infinite)."""

    beta: Array
    v_width: Array
    x_width: Array
    coords: Coords = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        sv = smooth_step(-ydot[0] / self.v_width)
        finite = jnp.isfinite(self.beta)
        sx = jnp.where(
            finite, smooth_step((jnp.where(finite, self.beta, 0.0) - y[0]) / self.x_width), 1.0
        )
        return (sv * sx).reshape(1, 1)

    def is_diagonal(self, metric: Metric) -> bool:
        return True


# -- the stiffness-bounded constraint weight (the default of ``tasks.Obstacle``) --------------
STIFFNESS_REF = 30.0
"""Default G_ref of :class:`BarrierWeight`: an active constraint weighs 1 + G(x)/G_ref.

G = a / (2 x^(b+1)) = -Gamma of the barrier metric. For the (2, 2) barrier w = 2 at x = 0.32
and w = 1.03 at x = 1. Chosen so that the paper's Fig. 5c and the local-minima benchmark keep
their results (G_ref = 3 and 10 cost Fig. 5c its acceptance or changed routes markedly, 100
halves the admissible step) while the creep stiffness 2 sqrt(G_ref w_o p) admits dt = 0.02 for
pushes p up to ~80 (a goal ~40 away with Phi = d^2). See ``pbds.safe`` for the derivation."""

MAX_WEIGHT = 1e8
"""Cap of the constraint weight: keeps sum J^T W J well inside the rcond limits (1e-10)."""


def stiffness_reference(a: float, b: float, stiffness: float = STIFFNESS_REF) -> float:
    """The G_ref actually used: ``max(stiffness, b / (2 a^(1/b)))``.

    Below ``b / (2 a^(1/b))`` the weight's log-derivative would exceed the metric's somewhere
    and the weighted energy of ``pbds.energy`` would no longer be non-increasing.
    """
    stiffness = real_scalar(stiffness, "stiffness")
    a, b = _barrier_params(a, b)
    return float(max(stiffness, b / (2.0 * a ** (1.0 / b))))


@pytree
class BarrierWeight(Weight):
    """Eq. 13's toggle times ``min(1 + G(x) / g_ref, max_weight)``, G = a / (2 x^(b+1)).

    The default weight of ``tasks.Obstacle`` and ``tasks.JointLimit``. ``smooth=False``: on
    while xdot < 0 and x < beta (eq. 13). ``smooth=True``: the C1 toggle of
    :class:`SmoothToggleWeight` (widths ``v_width``, ``x_width``). ``g_ref = inf`` gives eq. 13
    exactly. Why the factor: with eq. 13's unit weight a robot pressed into a concave corner
    (a notch) creeps towards the surface with a stiffness that outgrows every fixed step (the
    notch blow-up); weighting by the barrier's own Christoffel symbol bounds that stiffness by
    ``2 sqrt(g_ref w_o p)`` (p the push along the normal, w_o the other tasks' weight there)
    while leaving the weight ~1 far from the surface. Derivation and measurements:
    ``pbds.safe``.
    """

    a: Array
    b: Array
    beta: Array
    g_ref: Array
    max_weight: Array
    v_width: Array
    x_width: Array
    smooth: bool = static(default=False)
    x_min: float = static(default=1e-12)
    coords: Coords = static(default="embedding")

    def factor(self, x: Array) -> Array:
        """The distance-dependent factor ``min(1 + G(x)/g_ref, max_weight)``."""
        x = jnp.maximum(x, self.x_min)
        G = 0.5 * self.a / power(x, self.b + 1.0)
        ratio = jnp.where(jnp.isinf(self.g_ref), 0.0, G / self.g_ref)  # g_ref = inf: eq. 13
        return jnp.minimum(1.0 + ratio, self.max_weight)

    def toggle(self, y: Array, ydot: Array) -> Array:
        """The on/off part: eq. 13 (``smooth=False``) or its C1 variant."""
        if not self.smooth:
            return jnp.where((ydot[0] < 0.0) & (y[0] < self.beta), 1.0, 0.0)
        finite = jnp.isfinite(self.beta)
        sx = jnp.where(
            finite,
            smooth_step((jnp.where(finite, self.beta, 0.0) - y[0]) / self.x_width),
            1.0,
        )
        return smooth_step(-ydot[0] / self.v_width) * sx

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = self.toggle(y, ydot)
        # where() keeps the (possibly huge) factor out of switched-off tasks entirely
        return jnp.where(on > 0.0, on * self.factor(y[0]), 0.0).reshape(1, 1)

    def is_diagonal(self, metric: Metric) -> bool:
        return True


# -- construction-time validation helpers ---------------------------------------------------
BARRIER_A_RANGE = (1e-6, 1e6)
BARRIER_B_RANGE = (0.1, 16.0)
"""Accepted ranges of the barrier parameters (a, b) of g = exp(a / (b x^b)).

Everything is evaluated in log form, but the geodesic term a / (2 x^(b+1)) and the weight
factor are not: at the clamp x_min = 1e-12, x^(b+1) >= 1e-204 for b <= 16 (float64's smallest
normal is 2.2e-308; b = 25 is already subnormal there, b = 30 underflows to 0 and the terms to
inf), and with a <= 1e6 the Christoffel symbol stays <= 5e209, so squared with a speed <= 1e49
it remains finite. The lower limits keep ``stiffness_reference``'s a^(1/b) inside float64
(a in [1e-6, 1e6], b >= 0.1: a^(1/b) in [1e-60, 1e60]; b -> 0 or a -> 0 overflows or
underflows it). Every barrier of the paper and of this package ((0.1, 2) ... (20, 2)) is well
inside."""


MAX_GAIN = 1e12
"""Largest entry accepted in a damping gain, a constant metric or a constant weight: a gain of
1e200 turns any velocity into an overflowing force (and its square, in energies, into inf);
1e12 is far beyond any useful value (this package uses O(0.1 - 100)) and leaves float64
headroom for the products with velocities, Jacobians and weights."""


def _barrier_params(a: Any, b: Any) -> tuple[float, float]:
    """(a, b) as floats within ``BARRIER_A_RANGE`` x ``BARRIER_B_RANGE`` (DomainError)."""
    a = real_scalar(a, "barrier a")
    b = real_scalar(b, "barrier b")
    (alo, ahi), (blo, bhi) = BARRIER_A_RANGE, BARRIER_B_RANGE
    if not (alo <= a <= ahi and blo <= b <= bhi):
        raise DomainError(
            f"barrier (a, b) = ({a:g}, {b:g}) out of range: need {alo:g} <= a <= {ahi:g} and "
            f"{blo:g} <= b <= {bhi:g} (beyond, the barrier's terms overflow float64; see "
            "pbds.tasks.components.BARRIER_A_RANGE)"
        )
    return a, b


def _spd_matrix(value: Any, name: str, *, definite: bool, allow_scalar: bool) -> np.ndarray:
    """A finite symmetric positive (semi-)definite matrix, or a scalar > 0 (>= 0)."""
    arr = float_array(value, name, ndim=(0, 1, 2) if not allow_scalar else (0, 2))
    _check_magnitude(arr, name)
    if arr.ndim == 0:
        if not allow_scalar:
            arr = arr.reshape(1, 1)
        elif not (arr > 0 or (not definite and arr == 0)):
            raise DomainError(f"{name} must be {'> 0' if definite else '>= 0'}, got {float(arr)}")
        else:
            return arr
    if arr.ndim == 1:
        raise ShapeError(f"{name} must be a square matrix, got shape {arr.shape}")
    if arr.shape[0] != arr.shape[1]:
        raise ShapeError(f"{name} must be a square matrix, got shape {arr.shape}")
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * scale):
        raise DomainError(f"{name} must be symmetric, got {arr.tolist()}")
    lo = float(np.linalg.eigvalsh(0.5 * (arr + arr.T)).min())
    if definite and lo <= 0:
        raise DomainError(f"{name} must be positive definite, smallest eigenvalue {lo:.3g}")
    if not definite and lo < -1e-12 * scale:
        raise DomainError(f"{name} must be positive semi-definite, smallest eigenvalue {lo:.3g}")
    return arr


def _gain(value: Any, name: str, *, definite: bool) -> np.ndarray:
    """A gain K: a scalar, a (n,) diagonal or a symmetric (n, n) matrix, finite and > 0
    (``definite``) or >= 0 (positive semi-definite for matrices)."""
    K = float_array(value, name, ndim=(0, 1, 2))
    _check_magnitude(K, name)
    if K.ndim == 2:
        return _spd_matrix(K, name, definite=definite, allow_scalar=False)
    bad = (K <= 0) if definite else (K < 0)
    if np.any(bad):
        raise DomainError(f"{name} must be {'> 0' if definite else '>= 0'}, got {K.tolist()}")
    return K


def _check_magnitude(arr: np.ndarray, name: str) -> None:
    if arr.size and float(np.max(np.abs(arr))) > MAX_GAIN:
        raise DomainError(
            f"{name} has an entry of magnitude {float(np.max(np.abs(arr))):.3g} > {MAX_GAIN:g} "
            "(see pbds.tasks.components.MAX_GAIN)"
        )
