"""Task components of the mug policy: attractor potentials, distance-toggled and gated
weights (Appx. A-III), and the barrier metrics for a moving obstacle and a toggled floor.

All are pytrees with array leaves, so the state machine can replace gates and parameters on
traced values (``pbds.scenes.mug_tasks.set_inputs``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds._pytree import pytree, static
from pbds.tasks.components import BarrierWeight, Metric, Weight, power, smooth_step

__all__ = [
    "GatedBarrierWeight",
    "GatedToggleWeight",
    "MovingBarrierMetric",
    "MovingToggleWeight",
    "ScaledToggleWeight",
    "ToggledBarrierMetric",
    "axis_potential",
    "closing_potential",
    "gated_weight",
    "soft_quadratic",
    "soft_quadratic_norm",
]

Array = jax.Array


def soft_quadratic(k: float, delta: float):
    """Phi(d) = k delta^2 (sqrt(1 + (d / delta)^2) - 1): k d^2 / 2 near 0, k delta d far."""

    def phi(y):
        d = y[0]
        return k * delta**2 * (jnp.sqrt(1.0 + (d / delta) ** 2) - 1.0)

    return phi


def soft_quadratic_norm(k: float, delta: float, eps: float):
    """soft_quadratic of the smoothed norm sqrt(|y[:-1]|^2 + eps^2) (toggle coordinate last)."""
    phi = soft_quadratic(k, delta)

    def fn(y):
        return phi(geometry.smooth_norm(y[:-1], eps)[None])

    return fn


def axis_potential(k: float):
    """Phi(z) = k (1 + z_3) = k/2 |z + e_3|^2 on unit z: 0 when z points straight down."""

    def phi(y):
        return k * (1.0 + y[2])

    return phi


def closing_potential(k: float):
    """Phi(y) = k/2 (1 - y_1^2) on unit y: 0 when y is +-radial (y_1 = +-1)."""

    def phi(y):
        return 0.5 * k * (1.0 - y[0] ** 2)

    return phi


# -- weights -------------------------------------------------------------------------------
@pytree
class GatedToggleWeight(Weight):
    """w = gate * s((beta - d) / width) * (length + l)^power * diag(mask), embedding coords.

    ``d = y[toggle]`` is the toggle distance of a distance-toggled task (Appx. A-III),
    ``l = y[scaled]`` (default: the toggle) a length, s the C1 smooth step (1 below
    beta - width, 0 above beta; 1 everywhere when beta is inf);
    ``gate`` (0 or 1) is set by the state machine for the tasks of ``group`` ("above" in
    mode 0, "grasp" in mode 1, "always" never gated); ``(length + d)^power`` rescales angular
    task spaces to hand-space units (power 2 on S^2/S^1, so their weight is about that of a
    hand velocity). ``mask`` holds the weight of each coordinate (the toggle coordinate
    itself carries none; a scale > 1 gives a task priority in the least-squares fusion).
    """

    gate: Array
    beta: Array
    width: Array
    length: Array
    mask: Array
    toggle: int = static()
    scaled: int = static(default=-1)
    power: int = static(default=0)
    group: str = static(default="always")
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        d = y[self.toggle]
        finite = jnp.isfinite(self.beta)
        s = jnp.where(
            finite, smooth_step((jnp.where(finite, self.beta, 0.0) - d) / self.width), 1.0
        )
        w = self.gate * s
        if self.power:
            ell = d if self.scaled < 0 else y[self.scaled]
            w = w * (self.length + ell) ** self.power
        return w * jnp.diag(self.mask)

    def is_diagonal(self, metric: Metric) -> bool:
        return True


def gated_weight(
    n: int,
    toggle: int,
    beta: float,
    width: float,
    group: str,
    *,
    length=0.0,
    power=0,
    scale=1.0,
    scaled=-1,
):
    mask = np.full(n, float(scale))
    mask[toggle] = 0.0
    if scaled >= 0:
        mask[scaled] = 0.0
    return GatedToggleWeight(
        gate=jnp.asarray(1.0),
        beta=jnp.asarray(float(beta)),
        width=jnp.asarray(float(width)),
        length=jnp.asarray(float(length)),
        mask=jnp.asarray(mask),
        toggle=int(toggle),
        scaled=int(scaled),
        power=int(power),
        group=group,
    )


# -- moving-obstacle barrier ----------------------------------------------------------------
@pytree
class _FirstCoordinateBarrier(Metric):
    """Eq. 12 on the first coordinate of y in R^2, unit metric on the second:
    g = diag(exp(a / (b x^b)), 1), Gamma(ydot, ydot) = (-a / (2 x^(b+1)) r^2, 0) with r the
    barrier's rate (:meth:`_rate`), x floored at ``x_min`` so a violated constraint stays
    finite. Subclasses define the rate."""

    a: Array
    b: Array
    x_min: float = static(default=1e-4)
    coords: str = static(default="embedding")

    def _rate(self, y: Array, ydot: Array) -> Array:
        raise NotImplementedError

    def _l(self, y: Array) -> Array:
        x = jnp.maximum(y[0], self.x_min)
        return self.a / (self.b * power(x, self.b))

    def matrix(self, y: Array) -> Array:
        return jnp.diag(jnp.stack([jnp.exp(jnp.minimum(self._l(y), 700.0)), jnp.ones(())]))

    def solve(self, y: Array, f: Array) -> Array:
        return f * jnp.stack([jnp.exp(-self._l(y)), jnp.ones(())])

    def geodesic(self, y: Array, ydot: Array) -> Array:
        x = jnp.maximum(y[0], self.x_min)
        r = self._rate(y, ydot)
        return jnp.stack([-0.5 * self.a / power(x, self.b + 1.0) * r**2, jnp.zeros(())])

    def kinetic(self, y: Array, ydot: Array) -> Array:
        return 0.5 * jnp.exp(jnp.minimum(self._l(y), 700.0)) * self._rate(y, ydot) ** 2


@pytree
class MovingBarrierMetric(_FirstCoordinateBarrier):
    """Eq. 12 for a distance to a *moving* obstacle, on R^2 = (x, s) (``SphereCupDistances``
    with ``moving=True``: s = dx/dt due to the obstacle's own motion).

    The barrier acts on the obstacle-relative rate xdot_rel = xdot + s: Gamma(ydot, ydot) =
    (-a / (2 x^(b+1)) xdot_rel^2, 0), i.e. eq. 12's geodesic term evaluated with the relative
    velocity (the time-varying task map's extra terms -n . a_obstacle and the change of n
    along the obstacle's motion are neglected). A static arm approached by the obstacle is
    thus pushed away (xdot_rel = s < 0), which a metric on x alone cannot do: its geodesic
    term vanishes at rest. The s coordinate carries unit metric and no weight. Distances are
    floored at ``x_min`` (0.1 mm) so that a violated constraint stays finite.
    """

    def _rate(self, y: Array, ydot: Array) -> Array:
        return ydot[0] + y[1]


@pytree
class MovingToggleWeight(Weight):
    """Eq. 13 on the obstacle-relative rate, stiffness-bounded: w = diag(scale f(x), 0) while
    xdot + s < 0 and x < beta, else 0, with f the factor of ``tasks.BarrierWeight``
    (``barrier`` holds a, b, g_ref, max_weight; its own beta and toggle are not used)."""

    beta: Array
    scale: Array
    barrier: BarrierWeight

    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = ((ydot[0] + y[1]) < 0.0) & (y[0] < self.beta)
        w = jnp.where(on, self.scale * self.barrier.factor(y[0]), 0.0)
        return jnp.diag(jnp.stack([w, jnp.zeros(())]))

    def is_diagonal(self, metric: Metric) -> bool:
        return True


@pytree
class ScaledToggleWeight(Weight):
    """A constant times the engine's stiffness-bounded weight: w = scale * f(x) while xdot < 0
    and x < beta, else 0, f = min(1 + G(x)/g_ref, max_weight) (``tasks.BarrierWeight``).

    The scale gives the constraint tasks priority in the least-squares fusion over the
    attractors (whose weights are raised for precision); ``barrier.g_ref = inf`` and scale 1
    is eq. 13 itself. Without the factor an arm pressed against a box or a joint limit by
    the attractors creeps on with a stiffness that outgrows the control step (the notch
    blow-up of ``pbds.safe``; 6 of 12 random starts in ``tests/test_mug_robustness.py``).
    """

    barrier: BarrierWeight
    scale: Array
    coords: str = static(default="embedding")

    @property
    def beta(self) -> Array:
        return self.barrier.beta

    def __call__(self, y: Array, ydot: Array) -> Array:
        return self.scale * self.barrier(y, ydot)

    def is_diagonal(self, metric: Metric) -> bool:
        return True


@pytree
class ToggledBarrierMetric(_FirstCoordinateBarrier):
    """Eq. 12 on the first coordinate of (x, d) in R^2, unit metric on the toggle distance d:
    Gamma(ydot, ydot) = (-a / (2 x^(b+1)) xdot^2, 0) (x floored at ``x_min``)."""

    def _rate(self, y: Array, ydot: Array) -> Array:
        return ydot[0]


@pytree
class GatedBarrierWeight(Weight):
    """w = diag(gate * scale * s((beta_d - d) / width), 0) while xdot < 0 and 0 < x < beta
    (eq. 13 on x, distance-toggled by d, gated by the state machine's ``group``; off where
    the constraint is already violated, x <= 0, which the toggle may enter)."""

    gate: Array
    beta: Array
    beta_d: Array
    width: Array
    scale: Array
    group: str = static(default="above")
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = (ydot[0] < 0.0) & (y[0] < self.beta) & (y[0] > 0.0)
        s = smooth_step((self.beta_d - y[1]) / self.width)
        w = jnp.where(on, self.gate * self.scale * s, 0.0)
        return jnp.diag(jnp.stack([w, jnp.zeros(())]))

    def is_diagonal(self, metric: Metric) -> bool:
        return True
