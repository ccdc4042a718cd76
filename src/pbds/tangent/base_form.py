r"""A tangent-bundle task on a Euclidean N as the equivalent base ``pbds.tasks.Task``.

A ``TangentTask`` contributes C^T w C and C^T w A to the sums of eq. 51-53, with
C = S J, S = I + L_v, A = acc - S Jdot qd - L_x xdot, acc = (G^-1)[:d, :d] (F_D - grad Phi)
(``pbds.tangent``). A base task (eq. 7-8) with identity metric, weight W' and force F'
contributes J^T W' J and J^T W' (F' - Jdot qd). They agree exactly when

    W' = S^T w S,      F' = S^-1 (acc - L_x xdot)

(then S^T w S (F' - Jdot qd) = S^T w (acc - L_x xdot - S Jdot qd) = S^T w A). So on a
Euclidean N a tangent-bundle task joins any ``pbds.Policy`` tree (nodes, families, the
stacked Gram product of diagonal weights, the compiled mug scene) as a ``Task`` whose weight
and force are evaluated at (x, xdot) from the tangent task's metric: no new engine code.
S is invertible for the velocity barriers of ``pbds.tangent.limits`` (det S >= 1).

What does not carry over: the energy of eq. 9. The base task reports the identity metric's
kinetic energy 1/2 |xdot|^2 (the tangent-bundle task's energy is the metric G on TN, which
has no eq. 9 counterpart); ``Policy.lyapunov`` of a tree with such a task is not the
tangent-bundle policy's Lyapunov function. On a curved N Appx. D solves its least squares in
the ambient R^d and the base policy in T_x N, so the equivalence needs N Euclidean
(``DomainError`` otherwise).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from pbds._pytree import pytree, static
from pbds.errors import DomainError
from pbds.tangent.task import TangentTask
from pbds.tasks.components import Force, IdentityMetric, Metric, Weight
from pbds.tasks.task import Task

__all__ = ["TangentFormForce", "TangentFormWeight", "base_form"]

Array = jax.Array


@pytree
class TangentFormWeight(Weight):
    """W' = S^T w S of a tangent task (see the module docstring)."""

    task: TangentTask
    coords: str = static(default="embedding")

    def __call__(self, x: Array, xdot: Array) -> Array:
        return self.task.metric.fibre_weight(x, xdot, self.task.weight_matrix(x, xdot))

    def is_diagonal(self, metric: Metric) -> bool:
        return False


@pytree
class TangentFormForce(Force):
    """F' = S^-1 (acc - L_x xdot) of a tangent task (see the module docstring)."""

    task: TangentTask
    coords: str = static(default="embedding")

    def __call__(self, x: Array, xdot: Array) -> Array:
        metric = self.task.metric
        F = self.task.forces(x, xdot)
        acc = jnp.zeros_like(x) if F is None else metric.solve_force(x, xdot, F)
        return metric.fibre_solve(x, xdot, acc - metric.base_term(x, xdot))


def base_form(task: TangentTask) -> Task:
    """The base ``Task`` that contributes to eq. 7 exactly what ``task`` contributes to
    eq. 51-53 (Euclidean N only; see the module docstring). Same map (families stay
    families), same name."""
    if not isinstance(task, TangentTask):
        raise DomainError(f"base_form needs a TangentTask, got {type(task).__name__}")
    if not task.manifold.is_euclidean:
        raise DomainError(
            f"base_form of task {task.name!r}: N = {task.manifold!r} is curved; the base "
            "policy solves its least squares in T_x N, Appx. D in the ambient space (use "
            "TangentPolicy)"
        )
    # no force, no potential and a metric of the velocity alone (the speed limits): F' = 0
    no_force = task.potential is None and task.dissipation is None
    force = None if no_force and task.metric.position_free else TangentFormForce(task)
    return Task(task.map, IdentityMetric(), None, force, TangentFormWeight(task), name=task.name)
