"""Tangent-bundle tasks F: TM -> TN on parallelizable embedded task manifolds (Appx. D).

A ``TangentTask`` carries a task map f: M -> N (a ``pbds`` map, embedding coordinates in and
out), a metric G(x, xdot) on R^{2d} (``pbds.tangent.metrics``, natural order (x, xdot)), a
potential Phi(x), dissipative forces F_D(x, xdot) and the operative block w^a(x, xdot) of the
weight pseudometric, all in embedding coordinates of N (Appx. D evaluates the weight and the
forces at base points of T R^{2d}, i.e. at (x, xdot)).

Its contribution to the policy, with the jet (x, xdot, Jdot qd, J) of f in a chart q of M:

    (L_x, L_v) = metric.connection(x, xdot),
    Xi^v    = L_v J                      (d, m)   the velocity-fibre ("mass") term,
    Xi^a qd = L_x xdot + L_v Jdot qd     (d,)     the base term,
    C = J + Xi^v,
    A = (G^-1)[:d, :d] (F_D - grad Phi) - (Jdot qd + Xi^a qd).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from pbds._pytree import pytree, static
from pbds.errors import DomainError, ShapeError
from pbds.manifolds import SO3, Euclidean, Manifold, Product, Sphere
from pbds.tangent.metrics import (
    FunctionTangentMetric,
    IdentityTangentMetric,
    TangentMetric,
    lift_metric,
)
from pbds.tasks.components import (
    Metric,
    MetricWeight,
    Weight,
)
from pbds.tasks.task import Task, TaskFields, as_dissipation, as_potential, as_weight

__all__ = ["TangentMetricWeight", "TangentTask", "is_parallelizable", "lift"]

Array = jax.Array

_PARALLELIZABLE_SPHERES = (1, 3, 7)


def _factor_kind(N: Manifold) -> str:
    """'p' (parallelizable, dim > 0), 's' (a sphere that is not), '?' (unknown)."""
    if isinstance(N, Euclidean) or isinstance(N, SO3):
        return "p"
    if isinstance(N, Sphere):
        return "p" if N.n in _PARALLELIZABLE_SPHERES else "s"
    declared = getattr(N, "is_parallelizable", None)
    if declared is not None:
        return "p" if declared else "?"
    return "?"


def is_parallelizable(N: Manifold) -> bool:
    """Whether TN is trivial, so the permuted map sigma_TN of Appx. D-I is globally defined.

    R^n, S^1, S^3, S^7 and SO(3) are (Lie groups and the unit octonions); S^2 and the other
    even-dimensional spheres are not (hairy ball). A product is parallelizable when its
    factors are, and also when every factor is a sphere or parallelizable and at least one
    factor is parallelizable: TS^n + (trivial line) is trivial, so one flat direction (e.g.
    S^2 x R, S^2 x S^1) suffices. A custom manifold may declare ``is_parallelizable = True``.
    """
    if isinstance(N, Product):
        kinds = [
            _factor_kind(f)
            if not isinstance(f, Product)
            else ("p" if is_parallelizable(f) else "?")
            for f in N.factors
        ]
        return "?" not in kinds and "p" in kinds
    return _factor_kind(N) == "p"


def _refuse(N: Manifold, where: str) -> None:
    if is_parallelizable(N):
        return
    why = (
        f"{N!r} is not parallelizable (no nowhere-vanishing tangent frame: hairy ball theorem)"
        if isinstance(N, Sphere)
        else f"{N!r} is not known to be parallelizable"
    )
    raise DomainError(
        f"{where}: tangent-bundle tasks need a parallelizable task manifold (R^n, S^1, S^3, "
        f"SO(3) or products with a flat factor); {why}, so the permuted task map "
        "sigma_TN o F: TM -> R^{2d} of Appx. D-I is not globally defined. Use a base "
        "pbds.tasks.Task (position-dependent metric, velocity-dependent weight) instead."
    )


@pytree
class TangentMetricWeight(Weight):
    """w^a = G[:d, :d](x, xdot), the position block of the task's own metric."""

    coords: str = static(default="embedding")


def _as_tangent_metric(metric: Any) -> TangentMetric:
    if metric is None:
        return IdentityTangentMetric()
    if isinstance(metric, TangentMetric):
        return metric
    if isinstance(metric, Metric):
        return lift_metric(metric)
    if callable(metric):
        return FunctionTangentMetric(metric)
    raise DomainError(
        "metric must be a TangentMetric, a pbds.tasks Metric (lifted) or a callable "
        f"(x, xdot) -> (2d, 2d); got {type(metric).__name__}"
    )


def _as_weight(weight: Any) -> Weight:
    """``pbds.tasks``' weight field, with the metric weight read from the tangent metric."""
    w = as_weight(weight)
    return TangentMetricWeight() if isinstance(w, MetricWeight) else w


def _check_embedding(component: Any, name: str, N: Manifold, where: str) -> None:
    if component is None or N.is_euclidean:
        return
    if getattr(component, "coords", "embedding") != "embedding":
        raise DomainError(
            f"{where}: the {name} is given in chart coordinates of {N!r}; tangent-bundle "
            "tasks work in embedding coordinates of N only"
        )


@pytree
class TangentTask(TaskFields):
    """A PBDS task on a tangent bundle (Definition D.1), in embedding coordinates of N.

    ``map``: f: M -> N (or a family of K maps); N must be parallelizable (``DomainError``
    otherwise). ``metric``: a ``TangentMetric``, a callable (x, xdot) -> (2d, 2d) in the order
    (x, xdot), or a ``pbds.tasks`` metric (lifted to blockdiag(g(x), g(x))); None is the
    identity. ``potential``: Phi(x). ``dissipation``: F_D(x, xdot) -> (d,). ``weight``: w^a
    (d, d): None / "metric" = the position block of the metric, a number or matrix, a callable
    (x, xdot), or a ``pbds.tasks`` Weight (eq. 13 toggles work on distances as before).
    """

    name: str = static(default="tangent_task")

    _noun = "tangent task"

    def _components(self, map, metric, potential, dissipation, weight, name) -> tuple:
        N = map.codomain
        _refuse(N, f"TangentTask {name!r}")
        metric = _as_tangent_metric(metric)
        weight = _as_weight(weight)
        potential = as_potential(potential, f"TangentTask {name!r}", "x -> scalar")
        dissipation = as_dissipation(dissipation, f"TangentTask {name!r}", "(x, xdot) -> force")
        if isinstance(weight, TangentMetricWeight) and metric.overflows:
            raise DomainError(
                "a barrier metric cannot be its own weight (it overflows); pass weight=1.0 "
                "(uniform, as in Sec. IV-B) or a toggle weight"
            )
        for comp, label in (
            (potential, "potential"),
            (dissipation, "dissipation"),
            (weight, "weight"),
        ):
            _check_embedding(comp, label, N, f"TangentTask {name!r}")
        return map, metric, potential, dissipation, weight, str(name)

    def weight_matrix(self, x: Array, xdot: Array) -> Array:
        """w^a(x, xdot) (d, d)."""
        if isinstance(self.weight, TangentMetricWeight):
            return self.metric.operative(x, xdot)
        return self.weight(x, xdot)

    def forces(self, x: Array, xdot: Array) -> Array | None:
        """F_D(x, xdot) - grad Phi(x) on the position block (None when the task has neither)."""
        if self.potential is None and self.dissipation is None:
            return None
        F = jnp.zeros_like(x)
        if self.dissipation is not None:
            F = F + self.dissipation(x, xdot)
        if self.potential is not None:
            F = F - jax.grad(self.potential)(x)
        return F

    def terms(self, x: Array, xdot: Array, jdot_qd: Array, J: Array) -> dict[str, Array]:
        """C, A, W and the two Xi terms for one task (not a family), see the module docstring.

        ``x, xdot, jdot_qd`` (d,) and ``J`` (d, m) are the jet of the embedded task map in a
        chart of M.
        """
        d = x.shape[-1]
        if J.shape[0] != d:
            raise ShapeError(f"Jacobian of shape {J.shape} for a task in R^{d}")
        Lx, Lv = self.metric.connection(x, xdot)
        xi_v = Lv @ J
        xi_a_qd = Lx @ xdot + Lv @ jdot_qd
        F = self.forces(x, xdot)
        acc = jnp.zeros(d) if F is None else self.metric.solve_force(x, xdot, F)
        W = self.weight_matrix(x, xdot)
        if W.shape != (d, d):
            raise ShapeError(
                f"weight of task {self.name!r} has shape {W.shape}, expected ({d}, {d})"
            )
        return {
            "C": J + xi_v,
            "A": acc - jdot_qd - xi_a_qd,
            "W": W,
            "xi_v": xi_v,
            "xi_a_qd": xi_a_qd,
        }


def lift(task: Task) -> TangentTask:
    """The tangent-bundle task of a base ``pbds.tasks.Task`` with the same components.

    The metric becomes its diagonal lift blockdiag(g(x), g(x)) (velocity-independent, no
    coupling; barrier metrics in log form), potential, dissipation and weight carry over
    (``MetricWeight`` -> the position block, i.e. g). The lifted task contributes exactly what
    the base task does when N is Euclidean. On a curved N (S^1, SO(3)) Appx. D solves its least
    squares in the ambient R^d, the base policy in T_xN; the two agree when the weight is the
    metric (w = g, the default) or a scalar multiple of it, because J^T w then annihilates the
    g-normal part of the ambient residual (Gauss formula). With other weights on a curved N
    they differ.
    """
    if not isinstance(task, Task):
        raise DomainError(f"lift needs a pbds.tasks.Task, got {type(task).__name__}")
    N = task.manifold
    _refuse(N, f"lift of task {task.name!r}")
    where = f"lift of task {task.name!r}"
    _check_embedding(task.metric, "metric", N, where)
    return TangentTask(
        task.map,
        lift_metric(task.metric),
        task.potential,
        task.dissipation,
        task.weight,
        name=task.name,
    )
