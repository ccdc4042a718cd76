r"""The weighted energy E of a PBDS policy and the speed bound it gives.

Eq. 9's Lyapunov function bounds nothing once barrier weights toggle: the energy
1/2 g xdot^2 of a switched-off barrier grows as the robot moves away, and exp(1/x^2)
overflows for x < 0.038. The *weighted* energy

    E = sum_i 1/2 w_i |ydot_i|^2 + sum_i Phi_i

(eq. 9 with each task's weight in place of its metric) does: along solutions

    dE/dt = sum_i <F_D,i, ydot_i> + sum_barriers 1/2 xdot^3 w (d log w/dx - d log g/dx),

which is <= 0 whenever ``d log w/dx >= d log g/dx`` on each barrier: true for eq. 13's
w = 1 and for the stiffness-bounded ``w = 1 + G/G_ref`` of ``tasks.BarrierWeight`` as long
as ``G_ref >= b / (2 a^(1/b))`` (enforced by ``tasks.stiffness_reference``). A barrier with
beta = infinity switches on and off only at ``xdot = 0``, where its term of E vanishes, so E
never jumps. With a Damping task on the whole manifold (identity metric and weight),
``E >= |v|^2 / 2``, hence the speed bound ``|v(t)| <= sqrt(2 E(0))`` (:func:`speed_bound`).
This is a bound on the continuous dynamics; an integrator keeps it as long as it resolves
them (``pbds.safe``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds.fold import fold, jet_edge
from pbds.policy import _leaf_chart_jet, push_jet, validate_state
from pbds.tasks.task import Task

__all__ = ["chart_lyapunov", "embedding_lyapunov", "lyapunov", "speed_bound"]

Array = jax.Array


def _task_energy(task: Task, jet: Any) -> tuple[Array, Array]:
    def one(jet_):
        c, (y, u, _, _) = _leaf_chart_jet(task, jet_, None)
        W, _ = task.terms(c, y, u)
        kin = 0.5 * u @ W @ u
        return kin, task.energy(c, y, u)[1]

    y, u, k, J = push_jet(task.map, jet)
    if task.batch is None:
        return one((y, u, k, J))
    kin, pot = jax.vmap(one)((y, u, k, J))
    return jnp.sum(kin), jnp.sum(pot)


def chart_lyapunov(policy: Any, chart: Any, q: Array, qd: Array) -> Array:
    """E = sum_i 1/2 ydot_i^T W_i ydot_i + Phi_i at chart state (q, qd) (jit-able): one
    :func:`pbds.fold.fold` pushing the array jet of the robot's coordinates through the
    tree (nested forward mode, ``push_jet``)."""
    terms = fold(policy.children, policy.array_root_jet(chart, q, qd), jet_edge, _task_energy)
    total = jnp.zeros(())
    for kin, pot in terms:
        total = total + kin + pot
    return total


@jax.jit
def embedding_lyapunov(policy: Any, x: Array, v: Array) -> Array:
    """E at the embedding state (x, v), unvalidated and jitted (vmap it over states, or over
    stacked policies)."""
    M = policy.manifold
    c = M.choose_chart(x)
    q, qd = M.tangent_to_chart(c, x, v)
    return chart_lyapunov(policy, c, q, qd)


def lyapunov(policy: Any, x: Any, v: Any) -> float:
    """The weighted energy E of the module docstring at (x, v), embedding coordinates.

    Non-increasing along solutions when every non-constraint task's weight equals its
    metric (the defaults of ``Attractor`` and ``Damping``) and every constraint uses eq. 13
    or ``tasks.BarrierWeight`` with beta = infinity.
    """
    x, v = validate_state(policy.manifold, x, v)
    return float(embedding_lyapunov(policy, x, v))


def speed_bound(policy: Any, x0: Any, v0: Any) -> float:
    """``sqrt(2 E(0))``: a bound on |v(t)| for all t >= 0 (continuous time).

    Valid when ``policy`` has a Damping task on the identity map with the identity metric
    and weight (so that E >= |v|^2 / 2), every other task's weight is its metric, and
    every constraint has beta = infinity (a constraint switched on at x = beta while
    approaching adds 1/2 w(beta) xdot^2 to E at that moment).
    """
    return float(np.sqrt(2.0 * lyapunov(policy, x0, v0)))
