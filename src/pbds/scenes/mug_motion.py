"""Mug trajectories p_mug(t) as pytrees, evaluable on the host (numpy) and inside ``jit``.

- :class:`SplineMug`: the scene file's warped quadratic ``spline2(s(t))`` (scenarios 3-5) and,
  with zero slope and p2 = p1, a fixed mug (scenarios 1-2, fixed custom placements). All
  scenarios share one pytree structure, hence one compiled policy and rollout.
- :class:`FunctionMug`: a user function of time that JAX can trace (used exactly).
- :class:`TableMug`: any other user function, sampled on a grid and interpolated linearly
  (positions) / by finite differences (velocities) inside ``jit``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import DomainError, NonFiniteError, ShapeError

__all__ = ["FunctionMug", "SplineMug", "TableMug", "as_mug_motion", "warp_parameters"]

Array = jax.Array


def warp_parameters(t_min: float, t_max: float, s_min: float, s_max: float, eps: float = 0.01):
    """(k, t0) of s(t) = s_min + (s_max - s_min) / (1 + exp(-k (t - t0))) with
    s(t_min) = s_min + eps and s(t_max) = s_max - eps."""
    ds = s_max - s_min
    if not (t_max > t_min and ds > 2 * eps > 0):
        raise DomainError("warp needs t_max > t_min and s_max - s_min > 2 eps > 0")
    k = 2.0 * np.log((ds - eps) / eps) / (t_max - t_min)
    return float(k), 0.5 * (t_min + t_max)


@pytree
class SplineMug:
    """p(t) = p1 + p1dot u + c u^2, u = s(t) - s1, c = (p2 - p1 - p1dot (s2 - s1)) / (s2 - s1)^2.

    s(t) is the logistic warp of :func:`warp_parameters`. ``SplineMug.fixed(p)`` is a mug at
    rest at p (p1dot = 0, p2 = p1). The parameters live in one leaf ``params`` (15,) =
    (p1, p1dot, c, s1, s_min, s_max, k, t0, 0) so that a compiled call takes one argument.
    """

    params: Array

    @classmethod
    def fixed(cls, p: Any) -> SplineMug:
        p = np.asarray(p, dtype=np.float64).reshape(3)
        return cls(np.concatenate([p, np.zeros(6), [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]]))

    @classmethod
    def warped(cls, s12, p1, p1dot, p2, t_range, s_range, eps: float = 0.01) -> SplineMug:
        k, t0 = warp_parameters(*t_range, *s_range, eps=eps)
        p1 = np.asarray(p1, dtype=np.float64).reshape(3)
        p1dot = np.asarray(p1dot, dtype=np.float64).reshape(3)
        p2 = np.asarray(p2, dtype=np.float64).reshape(3)
        h = float(s12[1]) - float(s12[0])
        if not h > 0:
            raise DomainError("spline2 needs s2 > s1")
        c = (p2 - p1 - p1dot * h) / h**2
        rest = [float(s12[0]), float(s_range[0]), float(s_range[1]), k, t0, 0.0]
        return cls(np.concatenate([p1, p1dot, c, rest]))

    def _parts(self):
        a = self.params
        return a[0:3], a[3:6], a[6:9], a[9], a[10], a[11], a[12], a[13]

    def _s(self, t: Any, xp: Any) -> Any:
        _, _, _, _, s_min, s_max, k, t0 = self._parts()
        return s_min + (s_max - s_min) / (1.0 + xp.exp(-k * (t - t0)))

    def position(self, t: Any, xp: Any = jnp) -> Any:
        p1, p1dot, c, s1, *_ = self._parts()
        u = self._s(t, xp) - s1
        return p1 + p1dot * u + c * u * u

    def velocity(self, t: Any, xp: Any = jnp) -> Any:
        _, p1dot, c, s1, s_min, s_max, k, _ = self._parts()
        s = self._s(t, xp)
        ds = k * (s - s_min) * (s_max - s) / (s_max - s_min)
        return (p1dot + 2.0 * c * (s - s1)) * ds


@pytree
class FunctionMug:
    """A JAX-traceable user function t -> (3,) (velocity by forward-mode differentiation)."""

    fn: Callable[[Any], Any] = static()

    def position(self, t: Any, xp: Any = jnp) -> Any:
        if xp is np:
            return np.asarray(self.fn(float(t)), dtype=np.float64).reshape(3)
        return jnp.asarray(self.fn(t), dtype=jnp.float64).reshape(3)

    def velocity(self, t: Any, xp: Any = jnp) -> Any:
        if xp is np:
            _, v = jax.jvp(lambda s: jnp.asarray(self.fn(s)).reshape(3), (float(t),), (1.0,))
            return np.asarray(v)
        t = jnp.asarray(t, dtype=jnp.float64)
        return jax.jvp(lambda s: jnp.asarray(self.fn(s), jnp.float64).reshape(3), (t,), (1.0,))[1]


@pytree
class TableMug:
    """A sampled trajectory: positions ``p`` (M, 3) at times ``times`` (M,) (uniform),
    linear interpolation, clamped outside the table."""

    times: Array
    p: Array
    fn: Callable[[Any], Any] = static()

    def position(self, t: Any, xp: Any = jnp) -> Any:
        if xp is np:
            return np.asarray(self.fn(float(t)), dtype=np.float64).reshape(3)
        ts, p = self.times, self.p
        h = ts[1] - ts[0]
        u = jnp.clip((t - ts[0]) / h, 0.0, ts.shape[0] - 1.000001)
        i = jnp.floor(u).astype(jnp.int32)
        f = u - i
        return p[i] * (1.0 - f) + p[i + 1] * f

    def velocity(self, t: Any, xp: Any = jnp) -> Any:
        ts, p = self.times, self.p
        h = ts[1] - ts[0]
        if xp is np:
            return (self.position(t + 0.5 * h, np) - self.position(t - 0.5 * h, np)) / h
        u = jnp.clip((t - ts[0]) / h, 0.0, ts.shape[0] - 1.000001)
        i = jnp.floor(u).astype(jnp.int32)
        return (p[i + 1] - p[i]) / h


def _check_samples(fn: Callable[[float], Any], duration: float, dt: float) -> np.ndarray:
    ts = np.arange(0.0, duration + 2 * dt, dt)
    out = []
    for t in ts:
        p = np.asarray(fn(float(t)), dtype=np.float64)
        if p.shape != (3,):
            raise ShapeError(f"mug_position(t) must return shape (3,), got {p.shape} at t={t:g}")
        if not np.all(np.isfinite(p)):
            raise NonFiniteError(f"mug_position(t) returned a non-finite value {p} at t = {t:g}")
        out.append(p)
    return np.asarray(out)


def as_mug_motion(mug_position: Any, duration: float, dt: float) -> Any:
    """A mug-motion pytree from a fixed (3,) point, a motion object or a function of time.

    Functions are sampled every ``dt / 2`` over the run (raising NonFiniteError /
    ShapeError on bad values); JAX-traceable ones are then used exactly, others through the
    sampled table.
    """
    if isinstance(mug_position, (SplineMug, FunctionMug, TableMug)):
        return mug_position
    if not callable(mug_position):
        p = np.asarray(mug_position, dtype=np.float64)
        if p.shape != (3,):
            raise ShapeError(f"mug_position must be a (3,) point or a function, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise NonFiniteError(f"mug_position is not finite: {p}")
        return SplineMug.fixed(p)
    samples = _check_samples(mug_position, duration, dt / 2)
    try:
        out = jax.eval_shape(lambda t: jnp.asarray(mug_position(t)), jnp.zeros(()))
        traceable = out.shape == (3,)
    except Exception:
        traceable = False
    if traceable:
        return FunctionMug(mug_position)
    times = np.arange(len(samples)) * (dt / 2)
    return TableMug(jnp.asarray(times), jnp.asarray(samples), mug_position)
