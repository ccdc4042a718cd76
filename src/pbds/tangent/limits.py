r"""Speed limits as tangent-bundle PBDS tasks (Sec. IV-B, Appx. D): joint velocities, hand speed.

A speed limit |xdot| < vmax on a task map f: M -> R^d is the tangent-bundle task with the
velocity-barrier metric of ``VelocityBarrierMetric`` (conformal, G = e^l blockdiag(I, I),
l = a / (b s^b) - a / b, s = 1 - |xdot|^2 / vmax^2), no potential and no force. Its only
effect is the velocity-fibre ("mass") term of Appx. D: with L_v = 1/2 xdot (d_xdot l)^T,

    C = (I + L_v) J = S J,    A = -S Jdot qd,     S = I + a xdot xdot^T / (vmax^2 s^(b+1)),

i.e. the task asks for zero task acceleration with weight S^T w S, which grows like s^(-2b-2)
as the speed approaches vmax: the task's speed can approach the limit but not reach it in
continuous time (d s / dt = O(s^(2b+2)) near it). Its weight ``w`` is the smooth step
``SpeedActivationWeight`` of |xdot| / vmax (0 below ``activation``, 1 from (1 + activation) / 2
on): below the activation speed the task is off and the policy is the paper's.

The price is Sec. IV-B's "high inertia": near the limit the task resists *every* change of its
speed, braking included, since a metric is a quadratic form (it cannot tell speeding up from
slowing down). The joint limits of the mug scene measure what this costs (docs/robot.md).
A ``damping`` c > 0 (``FibreDamping``: F_D = -c G S xdot, dissipative) makes the task ask for
the deceleration -c xdot instead of none: near the limit its heavy weight then brakes the
motion rather than resisting the braking (the reaching builder's default, docs/reach.md).

``joint_velocity_limit(vmax)`` is a family of n one-dimensional tasks on y_i = q_i / vmax_i
(limit 1 each: one compiled member, diagonal weight rows); ``speed_limit(map, vmax)`` one task
on a map to R^d (the hand centre: a Cartesian speed limit, the Euclidean norm of its velocity).
Both are ``TangentTask`` objects (``TangentPolicy``); ``pbds.tangent.base_form`` turns them into
the equivalent base ``Task`` for a ``pbds.Policy`` tree.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.manifolds import Euclidean, Manifold
from pbds.maps.base import Map
from pbds.maps.jacobian import Dense
from pbds.tangent.metrics import VelocityBarrierMetric, _ConformalBase
from pbds.tangent.task import TangentTask
from pbds.tasks.components import Force, Metric, Weight, power, smooth_step

__all__ = [
    "BrakingActivationWeight",
    "BrakingBarrierMetric",
    "FibreDamping",
    "ScaledCoordinates",
    "SpeedActivationWeight",
    "braking_limit",
    "joint_velocity_limit",
    "speed_limit",
]

Array = jax.Array


def _positive_vector(value: Any, name: str) -> np.ndarray:
    try:
        v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be numbers, got {value!r}") from exc
    if v.ndim != 1 or v.size == 0:
        raise ShapeError(f"{name} must be a number or a (n,) vector, got shape {v.shape}")
    if np.any(np.isnan(v)):
        raise NonFiniteError(f"{name} has NaN entries: {v}")
    if not np.all((v > 0) & np.isfinite(v)):
        raise DomainError(f"{name} must be finite and > 0, got {v}")
    return v


@pytree
class ScaledCoordinates(Map):
    """q -> (q_i * scale_i)_i: a family of n maps R^n -> R^1 (closed-form jet)."""

    scale: Array

    def __init__(self, scale: Any) -> None:
        object.__setattr__(self, "scale", jnp.asarray(_positive_vector(scale, "scale")))

    @property
    def codomain(self) -> Manifold:
        return Euclidean(1)

    @property
    def domain_dim(self) -> int:
        return int(self.scale.shape[0])

    @property
    def batch(self) -> int:
        return int(self.scale.shape[0])

    def __call__(self, x: Array) -> Array:
        return (x * self.scale)[:, None]

    def jet(self, jet: Any) -> Any:
        y, u, k, J = jet
        s = self.scale
        rows = (s[:, None] * J.dense())[:, None, :]
        return (y * s)[:, None], (u * s)[:, None], (k * s)[:, None], Dense(rows)


@pytree
class SpeedActivationWeight(Weight):
    """w = scale * step((|xdot| / vmax - activation) / width) I_d, step(t) = 3t^2 - 2t^3 on
    [0, 1] (0 below, 1 above), width = (1 - activation) / 2: C1 in xdot, zero below the
    activation speed, full from halfway between it and the limit."""

    vmax: Array
    activation: Array
    scale: Array
    coords: str = static(default="embedding")

    def __call__(self, x: Array, xdot: Array) -> Array:
        speed = jnp.sqrt(xdot @ xdot + 1e-300) / self.vmax
        s = smooth_step((speed - self.activation) / (0.5 * (1.0 - self.activation)))
        return self.scale * s * jnp.eye(xdot.shape[-1])

    def is_diagonal(self, metric: Metric) -> bool:
        return True


@pytree
class FibreDamping(Force):
    r"""F_D = -c G S xdot (G = e^l G0's position block, S = I + L_v): the damping that makes
    a speed-limit task ask for the task acceleration -c xdot instead of 0 (its base form's
    force is F' = S^-1 e^-l G0^-1 F_D = -c xdot). Dissipative: xdot^T F_D = -c e^l
    |xdot|^2_G0 (1 + 1/2 d_xdot l . xdot) <= 0. Near the limit the task's weight S^T w S
    dominates, so the task no longer resists braking (Sec. IV-B's "high inertia"): it brakes.
    e^l is capped at e^600 (beyond, the damping fades instead of overflowing)."""

    metric: VelocityBarrierMetric
    gain: Array
    coords: str = static(default="embedding")

    def __call__(self, x: Array, xdot: Array) -> Array:
        m = self.metric
        gv = m.log_factor_grads(x, xdot)[1]
        Sx = xdot * (1.0 + 0.5 * jnp.sum(gv * xdot))
        Gx = Sx if m.G0 is None else m.G0 @ Sx
        return -self.gain * jnp.exp(jnp.minimum(m.log_factor(x, xdot), 600.0)) * Gx


def joint_velocity_limit(
    vmax: Any,
    barrier: tuple[float, float] = (1.0, 1.0),
    activation: float = 0.5,
    weight: float = 1.0,
    name: str = "joint_velocity_limits",
    damping: float = 0.0,
) -> TangentTask:
    """|qd_i| < vmax_i for every joint of M = R^n (see the module docstring).

    ``vmax`` (n,) rad/s (or m/s); ``barrier`` (a, b) of the velocity barrier; ``activation``
    the fraction of vmax below which the task is off; ``weight`` its scale. The task map is
    y_i = q_i / vmax_i, so one barrier with limit 1 serves every joint.
    """
    v = _positive_vector(vmax, f"{name}: vmax")
    return speed_limit(ScaledCoordinates(1.0 / v), 1.0, barrier, activation, weight, name, damping)


def speed_limit(
    map: Map,
    vmax: float,
    barrier: tuple[float, float] = (1.0, 1.0),
    activation: float = 0.5,
    weight: float = 1.0,
    name: str = "speed_limit",
    damping: float = 0.0,
) -> TangentTask:
    """|d/dt f(q)| < vmax for a map f to a parallelizable N in R^d (e.g. the hand centre: a
    Cartesian speed limit; SO(3) in R^9: |Rdot|_F = sqrt(2) |omega|); the speed is the
    Euclidean norm of the embedded task velocity."""
    if not isinstance(map, Map):
        raise DomainError(f"{name}: speed_limit needs a pbds map, got {type(map).__name__}")
    v = _positive_vector(vmax, f"{name}: vmax")
    if v.size != 1:
        raise ShapeError(f"{name}: vmax must be a scalar, got shape {v.shape}")
    limit = float(v[0])
    act = float(activation)
    if not (np.isfinite(act) and 0.0 <= act < 1.0):
        raise DomainError(f"{name}: activation must be in [0, 1), got {activation}")
    w = _positive_vector(weight, f"{name}: weight")
    if w.size != 1:
        raise ShapeError(f"{name}: weight must be a scalar, got shape {w.shape}")
    metric = VelocityBarrierMetric(limit, tuple(float(b) for b in barrier))
    wt = SpeedActivationWeight(jnp.asarray(limit), jnp.asarray(act), jnp.asarray(float(w[0])))
    c = float(damping)
    if not (np.isfinite(c) and c >= 0):
        raise DomainError(f"{name}: damping must be finite and >= 0, got {damping}")
    diss = FibreDamping(metric, jnp.asarray(c)) if c > 0 else None
    return TangentTask(map, metric, weight=wt, dissipation=diss, name=name)


# -- braking barriers on distances -----------------------------------------------------------
@pytree
class BrakingBarrierMetric(_ConformalBase):
    r"""A barrier on the approach rate of a distance x = y[0] >= 0: x' > -sqrt(2 alpha x).

    G = e^l(x, xdot) I (natural order, both blocks), l = a / (b s^b) - a / b with

        s = 1 - min(xdot_0, 0)^2 / (2 alpha max(x_0, x_min)),

    so l = 0 while the distance grows and l -> infinity on the braking curve xdot^2 = 2 alpha x
    (the states from which a task deceleration alpha just stops at contact). Position and
    velocity dependent: on the curve the base form's force (``pbds.tangent.base_form``)
    tends to a task deceleration alpha (F' = -1/2 (d_x l) xdot^2 / S with S = 1 + 1/2 xdot
    d_xdot l -> xdot^2 / (2 x) = alpha) with weight S^2 -> infinity: the approach is braked
    before the obstacle's own barrier (eq. 12) has to do it with accelerations the hardware
    does not have. One-dimensional (``braking_limit`` refuses other maps): a conformal factor
    on extra coordinates would couple their velocities into the distance's geodesic term.
    """

    alpha: Array
    a: Array
    b: Array
    G0: Array | None = None
    x_min: float = static(default=1e-4)
    s_min: float = static(default=1e-12)

    def slack(self, x: Array, xdot: Array) -> Array:
        v = jnp.minimum(xdot[0], 0.0)
        d = jnp.maximum(x[0], self.x_min)
        return jnp.maximum(1.0 - v * v / (2.0 * self.alpha * d), self.s_min)

    def log_factor(self, x: Array, xdot: Array) -> Array:
        s = self.slack(x, xdot)
        return self.a / (self.b * power(s, self.b)) - self.a / self.b

    def log_factor_grads(self, x: Array, xdot: Array) -> tuple[Array, Array]:
        """Closed forms: with u = min(xdot_0, 0), D = max(x_0, x_min), raw s = 1 - u^2 / (2
        alpha D) and dl/ds = -a / s^(b+1) (0 where s is clamped), d_x0 l = dl/ds u^2 /
        (2 alpha D^2) (0 where D is clamped), d_xdot0 l = -dl/ds u / (alpha D)."""
        u = jnp.minimum(xdot[0], 0.0)
        D = jnp.maximum(x[0], self.x_min)
        raw = 1.0 - u * u / (2.0 * self.alpha * D)
        s = jnp.maximum(raw, self.s_min)
        dl_ds = jnp.where(raw > self.s_min, -self.a / power(s, self.b + 1.0), 0.0)
        gx0 = jnp.where(x[0] > self.x_min, dl_ds * u * u / (2.0 * self.alpha * D * D), 0.0)
        gv0 = -dl_ds * u / (self.alpha * D)
        e0 = jnp.zeros_like(x).at[0].set(1.0)
        return gx0 * e0, gv0 * e0

    @property
    def overflows(self) -> bool:
        return True


@pytree
class BrakingActivationWeight(Weight):
    """w = scale * step((1 - s - activation) / width) on y[0] only (diag(w, 0, ...)), s the
    slack of ``metric`` (``BrakingBarrierMetric``), width = (1 - activation) / 2."""

    metric: BrakingBarrierMetric
    activation: Array
    scale: Array
    coords: str = static(default="embedding")

    def __call__(self, x: Array, xdot: Array) -> Array:
        u = 1.0 - self.metric.slack(x, xdot)
        w = self.scale * smooth_step((u - self.activation) / (0.5 * (1.0 - self.activation)))
        d = x.shape[-1]
        first = np.zeros((d, d))
        first[0, 0] = 1.0
        return w * first

    def is_diagonal(self, metric: Metric) -> bool:
        return True


def braking_limit(
    map: Map,
    deceleration: float,
    barrier: tuple[float, float] = (1.0, 1.0),
    activation: float = 0.5,
    weight: float = 1.0,
    name: str = "braking_limit",
) -> TangentTask:
    """The approach of the distance(s) y[0] of ``map`` (a family of distances, e.g. arm
    spheres to boxes) limited to what a task deceleration ``deceleration`` (m/s^2) can stop:
    ydot_0 > -sqrt(2 alpha y_0) (``BrakingBarrierMetric``)."""
    if not isinstance(map, Map):
        raise DomainError(f"{name}: braking_limit needs a pbds map, got {type(map).__name__}")
    if not (map.codomain.is_euclidean and map.codomain.embed_dim == 1):
        raise DomainError(f"{name}: braking_limit needs distances in R^1, got {map.codomain!r}")
    alpha = _positive_vector(deceleration, f"{name}: deceleration")
    act = float(activation)
    if alpha.size != 1 or not (np.isfinite(act) and 0.0 <= act < 1.0):
        raise DomainError(f"{name}: a scalar deceleration and an activation in [0, 1) needed")
    a, b = (float(v) for v in barrier)
    if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
        raise DomainError(f"{name}: barrier needs a > 0 and b > 0, got {barrier}")
    w = _positive_vector(weight, f"{name}: weight")
    metric = BrakingBarrierMetric(
        jnp.asarray(float(alpha[0])), jnp.asarray(a), jnp.asarray(b), None
    )
    wt = BrakingActivationWeight(metric, jnp.asarray(act), jnp.asarray(float(w[0])))
    return TangentTask(map, metric, weight=wt, name=name)
