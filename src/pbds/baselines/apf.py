r"""Artificial potential field (Khatib 1986) on R^n: the classical baseline PBDS improves upon.

Unit point mass, acceleration = force:

    qdd = -k_att (q - goal) + sum_k F_rep,k(q) - k_v qd,

- attractive potential U_att = 1/2 k_att |q - goal|^2 (Khatib's quadratic well). The default
  k_att = 2 is the PBDS attractor Phi = y^2 on y = |q - goal| of the benchmarks.
- FIRAS repulsive potential of each obstacle with distance rho(q) (Khatib's "force inducing an
  artificial repulsion from the surface"), active inside the influence distance rho0:

      U_rep = 1/2 eta (1/rho - 1/rho0)^2   (rho <= rho0),   0 otherwise,
      F_rep = eta (1/rho - 1/rho0) / rho^2 grad rho.

  rho is clamped to ``rho_min`` from below, so that a state inside an obstacle (where FIRAS is
  undefined) still gets a finite, outward force instead of NaN.
- viscous damping -k_v qd (default k_v = 3, the damping gain of the PBDS benchmark policy).

Defaults: k_att = 2, eta = 1, rho0 = 1, k_v = 3, rho_min = 1e-6. No velocity limiting and no
tuning against the benchmark: these are the textbook forms with unit gains.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import DomainError, NonFiniteError
from pbds.manifolds import Euclidean, Manifold
from pbds.maps import DistanceToSphere
from pbds.maps.base import Map
from pbds.policy import PolicyBase, validate_state
from pbds.tasks.components import BarrierMetric, ConstantWeight
from pbds.tasks.task import Task

__all__ = ["APF"]

Array = jax.Array


@pytree
class APF(PolicyBase):
    """Khatib attractive + FIRAS repulsive potential field with viscous damping on R^n.

    ``goal`` (n,); ``obstacles``: a distance map (single or family, e.g.
    ``maps.DistanceToSphere(centres, radii)``), a sequence of such maps, or ``None``. Parameters
    and defaults as in the module docstring. Usable by ``pbds.rollout`` like a ``Policy``
    (the :class:`pbds.PolicyBase` interface: a start inside an obstacle is a
    ``ConstraintViolationError``, not an AttributeError).
    """

    goal: Array
    obstacles: tuple[Map, ...]
    k_att: Array
    eta: Array
    rho0: Array
    k_v: Array
    rho_min: float = static(default=1e-6)
    rcond: float = static(default=0.0)

    def __init__(
        self,
        goal: Any,
        obstacles: Map | Sequence[Map] | None = None,
        k_att: float = 2.0,
        eta: float = 1.0,
        rho0: float = 1.0,
        k_v: float = 3.0,
        rho_min: float = 1e-6,
    ) -> None:
        g = np.asarray(goal, dtype=np.float64)
        if g.ndim != 1 or not np.all(np.isfinite(g)):
            raise DomainError(f"APF goal must be a finite (n,) point, got {goal!r}")
        if obstacles is None:
            obs: tuple[Map, ...] = ()
        elif isinstance(obstacles, Map):
            obs = (obstacles,)
        else:
            obs = tuple(obstacles)
        for o in obs:
            if not isinstance(o, Map) or o.codomain.dim != 1:
                raise DomainError("APF obstacles must be distance maps (1-D codomain)")
            o.check_domain(g.shape[0], "the APF goal")
        for name, val in (("k_att", k_att), ("eta", eta), ("rho0", rho0), ("k_v", k_v)):
            if not (np.isfinite(val) and val >= 0):
                raise DomainError(f"APF {name} must be finite and >= 0, got {val}")
        if not rho0 > 0 or not rho_min > 0:
            raise DomainError("APF needs rho0 > 0 and rho_min > 0")
        object.__setattr__(self, "goal", jnp.asarray(g))
        object.__setattr__(self, "obstacles", obs)
        for name, val in (("k_att", k_att), ("eta", eta), ("rho0", rho0), ("k_v", k_v)):
            object.__setattr__(self, name, jnp.asarray(float(val)))
        object.__setattr__(self, "rho_min", float(rho_min))
        object.__setattr__(self, "rcond", 0.0)

    @classmethod
    def circles(cls, goal: Any, centres: Any, radii: Any, **params: Any) -> APF:
        """An APF among circles (spheres) given by centres (K, n) and radii (K,)."""
        return cls(goal, DistanceToSphere(np.asarray(centres), np.asarray(radii)), **params)

    @property
    def manifold(self) -> Manifold:
        return Euclidean(int(self.goal.shape[0]))

    @property
    def children(self) -> tuple[Task, ...]:
        """The obstacles as (inert) constraint tasks, for ``pbds.rollout``'s start check."""
        return tuple(
            Task(o, BarrierMetric(1.0, 2.0), weight=ConstantWeight(0.0), name="apf_obstacle")
            for o in self.obstacles
        )

    # -- potentials and forces -------------------------------------------------------------
    def _distances(self, q: Array) -> Array:
        if not self.obstacles:
            return jnp.zeros(0)
        return jnp.concatenate([o(q).reshape(-1) for o in self.obstacles])

    def potential(self, q: Array) -> Array:
        """U_att + sum U_rep at q (rho clamped to rho_min)."""
        q = jnp.asarray(q, dtype=jnp.float64)
        d = q - self.goal
        U = 0.5 * self.k_att * d @ d
        rho = jnp.maximum(self._distances(q), self.rho_min)
        rep = jnp.where(rho < self.rho0, 0.5 * self.eta * (1.0 / rho - 1.0 / self.rho0) ** 2, 0.0)
        return U + jnp.sum(rep)

    def force(self, q: Array) -> Array:
        """-grad (U_att + U_rep): the conservative part of the acceleration."""
        f = -self.k_att * (q - self.goal)
        if not self.obstacles:
            return f
        grads = jax.jacfwd(self._distances)(q)  # (K, n)
        rho = jnp.maximum(self._distances(q), self.rho_min)
        mag = jnp.where(rho < self.rho0, self.eta * (1.0 / rho - 1.0 / self.rho0) / rho**2, 0.0)
        return f + mag @ grads

    def chart_acceleration(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """(qdd, 1.0): the APF has a unit mass, it is never ill-posed."""
        return self.force(q) - self.k_v * qd, jnp.ones(())

    def chart_lyapunov(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """(1/2 |qd|^2 + U, -inf): the mechanical energy, non-increasing for the APF."""
        return 0.5 * qd @ qd + self.potential(q), jnp.asarray(-jnp.inf)

    def embedding_acceleration(self, x: Array, v: Array, chart: Any = None, task_charts=None):
        return self.chart_acceleration(0, x, v)

    def acceleration(self, x: Any, v: Any) -> np.ndarray:
        """The APF acceleration at (x, v) (validated)."""
        x, v = validate_state(self.manifold, x, v)
        a = np.asarray(_jit_acc(self, x, v))
        if not np.all(np.isfinite(a)):
            raise NonFiniteError(f"the APF produced a non-finite acceleration at x={x}")
        return a

    def jit(self, chart: Any = None):
        return jax.jit(lambda x, v: self.chart_acceleration(0, x, v)[0])


@jax.jit
def _jit_acc(apf: APF, x, v):
    return apf.chart_acceleration(0, x, v)[0]
