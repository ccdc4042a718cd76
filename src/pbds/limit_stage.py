r"""The final stage of a hardware-safe policy: joint acceleration and jerk limits.

Why a final stage. A PBDS policy is a second-order system qdd = pi(q, qd) (eq. 7): its tasks
see positions and velocities (the tangent-bundle tasks of Appx. D, velocities too), never the
acceleration they produce, so a metric, potential, force or weight cannot bound qdd or its
rate. An acceleration limit would need tasks on the second tangent bundle (state (q, qd, qdd),
output the jerk): a third-order system, not the paper's. What *is* expressible as PBDS tasks
is done there (joint and hand speed: ``pbds.tangent.limits``); acceleration and jerk are
limited here, on the least-squares solution.

Two stages for the acceleration box |qdd_i| <= amax_i (``AccelerationLimit.mode``):

- ``"qp"`` (default): the box-constrained least squares of eq. 7 itself,

      qdd = argmin_{|a_i| <= amax_i} 1/2 a^T P a - r^T a      (P, r = sum J^T W J, J^T W b),

  i.e. the tasks' weighted residuals with the box as bounds: inside the box it is eq. 7's
  solution P^-1 r unchanged; on the box the heavily weighted tasks (barriers, limits) keep
  their accuracy before the light ones (attractors). Solved by a primal-dual active-set
  method (Hintermueller, Ito, Kunisch 2002) on the 7 unknowns: each iteration one Cholesky
  solve on the free set; at most ``iterations``, then the iterate is projected on the box
  (always feasible; optimal once the active set has converged: within 20 iterations on 200
  random SPD problems with 7 unknowns, which is the default cap).
- ``"scale"``: uniform time scaling of the acceleration, qdd = alpha P^-1 r with the largest
  alpha <= 1 inside the box: the direction of eq. 7's solution is kept.

What it does to the paper's properties. Along eq. 7 the energy V of eq. 9 satisfies
dV/dt = qd^T (P qdd - r) + (dissipation <= 0), and P qdd = r makes the first term vanish
(Theorem 1, Lyapunov stability; Theorem 2's barrier invariance rests on the same identity).
With the box the first term becomes -qd^T lambda (the multipliers of the active bounds;
``"scale"``: (alpha - 1) qd^T r), of no fixed sign: where no bound is active nothing changes,
where one is the energy can rise (the arm cannot brake as hard as the policy asks), so
stability and the barriers' invariance hold only as long as the limits leave enough
authority (measured: docs/BENCHMARKS.md, hardware limits). The velocity limits bound the
kinetic energy, which bounds the braking distance at amax.

Jerk ``|d qdd_i / dt| <= jmax_i`` is a rate limit on the command stream, so it needs the
previous command: ``rate_limit`` clips qdd_k to [qdd_k-1 - jmax dt, qdd_k-1 + jmax dt]
(intersected with the acceleration box), dt the control period. For the Panda jmax = 500 amax
for every joint, so in the kinematic rollout (10 ms samples) the box alone keeps the jerk
below 2 amax / 10 ms = 0.4 jmax; at 1 kHz (MuJoCo) ``rate_limit`` runs in the loop.

Why not ``ruckig``: it generates time-optimal jerk-limited trajectories to a *target state*
(position / velocity), so it would replace the policy's acceleration with its own profile
rather than bound it, it runs on the host (no ``jit``, ``vmap`` or ``lax.scan``: the compiled
kinematic rollout and the batched calls could not use it), and what it adds here (ramping the
acceleration down before a velocity limit) is done by the velocity-limit tasks. The two
stages here are a few array operations in the compiled call.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds.errors import DomainError, NonFiniteError, ShapeError

__all__ = ["MODES", "AccelerationLimit", "box_qp", "rate_limit", "scale_into_box"]

Array = jax.Array

MODES = ("qp", "scale")


def scale_into_box(a: Array, amax: Array) -> Array:
    """alpha a with alpha = min(1, min_i amax_i / |a_i|): the direction of a is kept."""
    alpha = jnp.minimum(1.0, jnp.min(amax / jnp.maximum(jnp.abs(a), 1e-300)))
    return alpha * a


def box_qp(P: Array, r: Array, lo: Array, hi: Array, x0: Array, iterations: int = 20) -> Array:
    """argmin_{lo <= x <= hi} 1/2 x^T P x - r^T x for SPD P (n, n), starting from the
    unconstrained minimiser x0 = P^-1 r (primal-dual active set; result projected on the box).

    Optimality (KKT): g = P x - r, with g_i = 0 where lo_i < x_i < hi_i, g_i <= 0 at hi_i,
    g_i >= 0 at lo_i. The active sets are predicted from x - g / diag(P) (the multiplier
    scaled to the units of x)."""
    n = x0.shape[-1]
    dP = jnp.diagonal(P)

    def predict(x, g):
        z = x - g / dP
        return z > hi, z < lo

    def step(carry):
        x, g, up, down, k, _ = carry
        free = ~(up | down)
        xa = jnp.where(up, hi, jnp.where(down, lo, 0.0))
        M = jnp.where(free[:, None] & free[None, :], P, 0.0) + jnp.diag(jnp.where(free, 0.0, 1.0))
        rhs = jnp.where(free, r - P @ xa, xa)
        L = jnp.linalg.cholesky(M)
        x = jax.scipy.linalg.cho_solve((L, True), rhs)
        g = jnp.where(free, 0.0, P @ x - r)
        up2, down2 = predict(x, g)
        same = jnp.all(up2 == up) & jnp.all(down2 == down)
        return x, g, up2, down2, k + 1, same

    def cont(carry):
        return (~carry[5]) & (carry[4] < iterations)

    up0, down0 = predict(x0, jnp.zeros(n))
    carry = (x0, jnp.zeros(n), up0, down0, jnp.asarray(0), jnp.asarray(False))
    x = jax.lax.while_loop(cont, step, carry)[0]
    return jnp.clip(x, lo, hi)


def rate_limit(a: Any, a_prev: Any, jerk: Any, dt: float, amax: Any = None, xp: Any = np) -> Any:
    """a clipped to [a_prev - jerk dt, a_prev + jerk dt] (and to the box |a| <= amax when
    given and a_prev is inside it): the command stream's jerk is then <= jerk."""
    lo, hi = a_prev - jerk * dt, a_prev + jerk * dt
    if amax is not None:
        lo, hi = xp.maximum(lo, -amax), xp.minimum(hi, amax)
    return xp.clip(a, lo, xp.maximum(lo, hi))


def _limit_vector(value: Any, name: str, n: int | None = None) -> np.ndarray:
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if v.ndim != 1 or (n is not None and v.shape != (n,)):
        raise ShapeError(f"{name} must be a (n,) vector, got shape {v.shape}")
    if np.any(np.isnan(v)):
        raise NonFiniteError(f"{name} has NaN entries: {v}")
    if not np.all(v > 0):
        raise DomainError(f"{name} must be > 0, got {v}")
    return v


@pytree
class AccelerationLimit:
    """The acceleration stage: ``AccelerationLimit(amax (n,), mode="qp", iterations=20)``.

    ``solve(P, r)`` returns eq. 7's qdd limited to |qdd_i| <= amax_i (see the module
    docstring for the two modes); ``amax`` entries may be +inf (no limit on that joint).
    """

    amax: Array
    mode: str = static(default="qp")
    iterations: int = static(default=20)

    def __init__(self, amax: Any, mode: str = "qp", iterations: int = 20) -> None:
        if mode not in MODES:
            raise DomainError(f"AccelerationLimit mode must be one of {MODES}, got {mode!r}")
        if int(iterations) != iterations or iterations < 1:
            raise DomainError(f"iterations must be a positive integer, got {iterations}")
        object.__setattr__(self, "amax", jnp.asarray(_limit_vector(amax, "amax")))
        object.__setattr__(self, "mode", mode)
        object.__setattr__(self, "iterations", int(iterations))

    def solve(self, P: Array, r: Array) -> Array:
        """qdd (n,) for the sums (P (n, n) SPD, r (n,)) of eq. 7."""
        L = jnp.linalg.cholesky(P)
        x0 = jax.scipy.linalg.cho_solve((L, True), r)
        return self.limit(P, r, x0)

    def limit(self, P: Array, r: Array, x0: Array) -> Array:
        """The stage applied to eq. 7's solution x0 = P^-1 r."""
        amax = self.amax
        if self.mode == "scale":
            return scale_into_box(x0, amax)
        inside = jnp.all(jnp.abs(x0) <= amax)
        return jax.lax.cond(
            inside,
            lambda _: x0,
            lambda _: box_qp(P, r, -amax, amax, x0, self.iterations),
            None,
        )
