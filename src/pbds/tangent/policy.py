"""The multi-task PBDS policy on tangent-bundle tasks (Sec. IV-B, Definition D.2, eq. 51-53).

    qdd = (sum_i C_i^T w_i C_i)^+ sum_i C_i^T w_i A_i

with C_i, A_i from ``TangentTask.terms`` (chart q of M, embedding coordinates of every N_i).
Same interface as ``pbds.Policy``: ``acceleration(x, v)`` in embedding coordinates of M,
``chart_acceleration(chart, q, qd) -> (qdd, rcond)`` for ``pbds.rollout``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import rcond_value
from pbds.errors import DomainError
from pbds.manifolds import Manifold
from pbds.manifolds.base import check_manifold
from pbds.policy import Jet, Node, PolicyBase, pinv_solve, push_jet, validate_state
from pbds.tangent.task import TangentTask, lift
from pbds.tasks.task import Task

__all__ = ["TangentPolicy"]

Array = jax.Array


def _task_sums(task: TangentTask, jet: Jet) -> tuple[Array, Array]:
    """(C^T W C, C^T W A) of one task or the sum over a family."""

    def one(x, u, k, J):
        t = task.terms(x, u, k, J)
        WC = t["W"] @ t["C"]
        return t["C"].T @ WC, WC.T @ t["A"]

    x, u, k, J = push_jet(task.map, jet)
    if task.batch is None:
        return one(x, u, k, J)
    P, r = jax.vmap(one)(x, u, k, J)
    return jnp.sum(P, 0), jnp.sum(r, 0)


@pytree
class TangentPolicy(PolicyBase):
    """A multi-task PBDS policy whose tasks map TM -> TN_i (Definition D.2).

    ``tasks``: ``TangentTask`` objects; base ``pbds.tasks.Task`` objects are accepted and
    lifted with ``pbds.tangent.lift`` (see there for when that reproduces the base task).
    Each task map takes embedding coordinates of ``manifold``; intermediate ``Node`` trees
    are not supported (compose the maps instead).
    """

    manifold: Manifold = static()
    children: tuple[TangentTask, ...]
    rcond: float = static(default=1e-10)

    def __init__(self, manifold: Manifold, tasks: Sequence[Any], rcond: float = 1e-10) -> None:
        check_manifold(manifold, "TangentPolicy")
        if isinstance(tasks, (TangentTask, Task)):
            tasks = [tasks]
        children = []
        for t in tasks:
            if isinstance(t, Task):
                t = lift(t)
            elif isinstance(t, Node):
                raise DomainError("TangentPolicy takes a flat list of tasks (no Node trees)")
            elif not isinstance(t, TangentTask):
                raise DomainError(f"tasks must be TangentTask or Task, got {type(t).__name__}")
            t.map.check_domain(manifold.embed_dim, f"TangentPolicy on {manifold!r}")
            children.append(t)
        if not children:
            raise DomainError("TangentPolicy: the task list is empty")
        object.__setattr__(self, "manifold", manifold)
        object.__setattr__(self, "children", tuple(children))
        object.__setattr__(self, "rcond", rcond_value(rcond))

    @property
    def tasks(self) -> list[TangentTask]:
        return list(self.children)

    # -- pure, jit-able core (chart coordinates of M) --------------------------------------
    def chart_terms(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """(P, r) = (sum C^T w C, sum C^T w A) in chart ``chart`` of M."""
        jet = self.array_root_jet(chart, q, qd)
        m = self.manifold.dim
        P, r = jnp.zeros((m, m)), jnp.zeros(m)
        for task in self.children:
            dP, dr = _task_sums(task, jet)
            P, r = P + dP, r + dr
        return P, r

    def chart_acceleration(self, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
        """(qdd, rcond) in chart coordinates; rcond = lambda_min / lambda_max of P."""
        P, r = self.chart_terms(chart, q, qd)
        return pinv_solve(P, r)

    def task_terms(self, chart: Any, q: Array, qd: Array) -> list[dict[str, Array]]:
        """Per task: C, A, W, xi_v, xi_a_qd in chart ``chart`` of M (families: leading axis)."""
        jet = self.array_root_jet(chart, q, qd)
        out = []
        for task in self.children:
            x, u, k, J = push_jet(task.map, jet)
            if task.batch is None:
                out.append(task.terms(x, u, k, J))
            else:
                out.append(jax.vmap(task.terms)(x, u, k, J))
        return out

    def mass(self, x: Any, v: Any, chart: int | str | None = None) -> np.ndarray:
        """sum_i C_i^T w_i C_i at (x, v) in a chart of M (the policy's total "mass")."""
        x, v = validate_state(self.manifold, x, v)
        M = self.manifold
        c = M.choose_chart(x) if chart is None else M.chart_index(chart)
        q, qd = M.tangent_to_chart(c, x, v)
        return np.asarray(_jit_chart_terms(self, c, q, qd)[0])


@jax.jit
def _jit_chart_terms(policy: TangentPolicy, chart, q, qd):
    return policy.chart_terms(chart, q, qd)
