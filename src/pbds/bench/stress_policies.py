"""The stress suite's policies (``pbds.bench.stress_scenes``): one PBDS policy per scene,
and the time-varying wrapper for moving obstacles."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import manifolds, maps, tasks
from pbds._pytree import pytree, static
from pbds.bench.stress_layouts import _FAR, BETA
from pbds.policy import Policy, pinv_solve, push_jet
from pbds.safe import TimeVaryingPolicy, static_barrier_distances
from pbds.tasks.components import Potential

__all__ = ["MovingObstaclePolicy", "ScaledSquare", "build_policy"]


# -- policies -------------------------------------------------------------------------------------
@pytree
class ScaledSquare(Potential):
    """Phi = k y_0^2 with the gain k a pytree leaf (so scenes of different gains stack)."""

    k: jax.Array = 1.0

    def __call__(self, y: jax.Array) -> jax.Array:
        return jnp.asarray(self.k * y[0] ** 2).reshape(())


def _obstacle(map_, barrier, formulation: str):
    if formulation == "paper":  # exactly eq. 13 (w = 1 while approaching)
        return tasks.Obstacle(map_, barrier=barrier, beta=BETA, stiffness=np.inf)
    if formulation == "fixed":  # the engine's default, the stiffness-bounded weight
        return tasks.Obstacle(map_, barrier=barrier, beta=BETA)
    raise ValueError(f"formulation must be 'paper' or 'fixed', got {formulation!r}")


def build_policy(scene: Any, formulation: str = "fixed", moving_slots: int = 0) -> Any:
    """The scene's policy: attractor Phi = k y^2 on the (smoothed) goal distance, damping on
    the whole manifold (absent for ``degenerate``), one constraint task per family (circles,
    walls, moving circles); ``formulation="paper"`` uses eq. 13's weight, ``"fixed"`` the
    stiffness-bounded weight (the default of ``tasks.Obstacle``); both with beta = ``BETA``.

    ``moving_slots=K`` wraps a static scene's policy into a :class:`MovingObstaclePolicy` with
    K still balls parked 1000 away (beyond ``BETA``: their weight is exactly 0, the
    acceleration unchanged), so that static and moving scenes stack into one pytree.
    """
    M = manifolds.Euclidean(2) if scene.manifold == "R2" else manifolds.Sphere(2)
    ts: list[Any] = [
        tasks.Attractor(
            maps.DistanceToPoint(scene.goal),
            potential=ScaledSquare(None, "embedding", jnp.asarray(float(scene.gain))),
        )
    ]
    if not scene.degenerate:
        ts.append(tasks.Damping(maps.Identity(M), gain=float(scene.damping)))
    ts.append(
        _obstacle(maps.DistanceToSphere(scene.centres, scene.radii), scene.barrier, formulation)
    )
    ts.append(
        _obstacle(
            maps.DistanceToBox(scene.box_centres, scene.box_half, scene.box_rot),
            scene.barrier,
            formulation,
        )
    )
    base = Policy(M, ts)
    if scene.moving:
        p0, p1, om = scene.moving_p0, scene.moving_p1, scene.moving_omega
        rad, tau = scene.moving_radii, scene.moving_tau
    elif moving_slots:
        k, d = int(moving_slots), scene.dim
        p0 = _FAR * (np.ones((k, d)) + np.arange(k)[:, None] * np.eye(d)[0])
        p1, om, rad, tau = np.zeros((k, d)), np.zeros(k), np.full(k, 0.5), np.ones(k)
    else:
        return base
    moving = _obstacle(maps.DistanceToSphere(p0, rad), scene.barrier, formulation)
    return MovingObstaclePolicy(
        base,
        moving,
        *(jnp.asarray(a) for a in (p0, p1, om, rad, tau)),
        circular=bool(scene.manifold == "S2"),
    )


@pytree
class MovingObstaclePolicy(TimeVaryingPolicy):
    """A PBDS policy plus a family of moving balls (time-varying constraint tasks).

    Ball j has centre ``p0 + s p1`` (``circular=False``) or ``p0 cos(w s) + p1 sin(w s)``
    (``circular=True``: a great circle of the unit sphere), s = tau (1 - exp(-t / tau)), so
    that it starts at speed |p1| (or w) and stops after travelling tau |p1|. Its constraint
    task is the
    distance d_j(x, t) = |x - c_j(t)| - r_j with the weight and metric of ``task`` (a
    constraint ``Task`` whose map is only a template); the jet of d_j includes the ball's
    motion (ydot = n . (xdot - cdot), and the second-order term of t), obtained by pushing the
    augmented jet of (x, t) with tdot = 1 through d. Implements the time-varying protocol of
    ``pbds.safe.rollout`` (:class:`pbds.safe.TimeVaryingPolicy`).
    """

    base: Policy
    task: Any
    p0: jax.Array
    p1: jax.Array
    omega: jax.Array
    radii: jax.Array
    tau: jax.Array
    circular: bool = static(default=False)

    @property
    def manifold(self):
        return self.base.manifold

    @property
    def rcond(self):
        return self.base.rcond

    @property
    def children(self):
        return self.base.children

    def centres(self, t):
        s = (self.tau * -jnp.expm1(-t / self.tau))[:, None]
        if self.circular:
            w = self.omega[:, None] * s
            return self.p0 * jnp.cos(w) + self.p1 * jnp.sin(w)
        return self.p0 + self.p1 * s

    def _moving_terms(self, chart, q, qd, t):
        x, xd, k, J = self.base.array_root_jet(chart, q, qd)
        z = (
            jnp.concatenate([x, t[None]]),
            jnp.concatenate([xd, jnp.ones(1)]),
            jnp.concatenate([k, jnp.zeros(1)]),
            jnp.concatenate([J, jnp.zeros((1, J.shape[1]))]),
        )

        def one(idx):
            def dist(zz):
                c = self.centres(zz[-1])[idx]
                diff = zz[:-1] - c
                rho = jnp.sqrt(jnp.sum(diff**2) + 1e-300)
                return (rho - self.radii[idx])[None]

            y, u, kk, Jd = push_jet(dist, z)
            W = self.task.weight(y, u)
            a = -self.task.metric.geodesic(y, u)
            WJ = W @ Jd
            return Jd.T @ WJ, WJ.T @ (a - kk)

        P, r = jax.vmap(one)(jnp.arange(self.radii.shape[0]))
        return jnp.sum(P, 0), jnp.sum(r, 0)

    def chart_acceleration_at(self, chart, q, qd, t):
        P, r = self.base.chart_terms(chart, q, qd)
        Pm, rm = self._moving_terms(chart, q, qd, jnp.asarray(t, jnp.float64))
        return pinv_solve(P + Pm, r + rm)

    def chart_barrier_distances(self, chart, q, t):
        static = static_barrier_distances(self.base, chart, q)
        M = self.manifold
        x = q if M.is_euclidean else M.chart_to_embedding(chart, q)
        c = self.centres(t)
        dm = jnp.sqrt(jnp.sum((x - c) ** 2, -1)) - self.radii
        return jnp.concatenate([static, dm])

    def chart_lyapunov(self, chart, q, qd):
        return self.base.chart_lyapunov(chart, q, qd)
