"""The computational tree of Appx. B in its pull-up form (eq. 16-19).

``Policy`` evaluates a tree by pushing jets down (forward accumulation, fastest when the
robot dimension m is small). This module computes the same (P, r) by pulling quantities up
from the leaves, as eq. 16-19 write it, each node working in its own coordinates:

    leaf:          P = Jf^T W Jf,   r = Jf^T W (g^-1 (F_D - grad Phi) - Gamma(ydot, ydot) - Jfdot u)
    intermediate:  P = Jf^T (sum P_c) Jf,   r = Jf^T (sum r_c - (sum P_c) Jfdot u)
    root:          qdd = P^+ r                                                        (eq. 19)

with f the edge map from the immediate parent, u the parent's velocity and Jfdot u the
edge's own second-order term D^2 f(u, u). The term (sum P_c) Jfdot u is the ``(sum B_c) Jfdot``
of eq. 17 (printed without its dot; B = P at every node). r collects F - (A + xi) qd of
eq. 16-18 as one vector, so the xi tensors are never formed.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from pbds.fold import fold
from pbds.policy import Jet, Policy, pinv_solve, push_jet
from pbds.shares import leaf_chart_jet as _leaf_chart_jet
from pbds.tasks.task import Task

__all__ = ["pullup_acceleration", "pullup_terms"]

Array = jax.Array


def _local_jet(f: Any, y: Array, u: Array) -> Jet:
    """Jet of an edge with the parent's own coordinates as the base (J = df, k = D^2 f(u, u))."""
    return push_jet(f, (y, u, jnp.zeros_like(y), jnp.eye(y.shape[0], dtype=y.dtype)))


def _leaf(task: Task, parent: Jet) -> tuple[Array, Array]:
    """A leaf's (P, r) = (Jf^T W Jf, Jf^T W (a - Jfdot u)) in its parent's coordinates."""

    def one(jet):
        c, (yc, uc, kc, J) = _leaf_chart_jet(task, jet, None)
        W, a = task.terms(c, yc, uc)
        WJ = W @ J
        return J.T @ WJ, WJ.T @ (a - kc)

    jet = _local_jet(task.map, parent[0], parent[1])
    if task.batch is None:
        return one(jet)
    P, r = jax.vmap(one)(jet)
    return jnp.sum(P, 0), jnp.sum(r, 0)


def _edge(node: Any, parent: Jet) -> Jet:
    return _local_jet(node.map, parent[0], parent[1])


def _sum(terms: list[tuple[Array, Array]], n: int) -> tuple[Array, Array]:
    """(sum P_c, sum r_c) over a node's children, in order."""
    P, r = jnp.zeros((n, n)), jnp.zeros(n)
    for dP, dr in terms:
        P, r = P + dP, r + dr
    return P, r


def _pull(jet: Jet, children: list[tuple[Array, Array]]) -> tuple[Array, Array]:
    """A node's (P, r) in its parent's coordinates from its children's (eq. 17): Jf^T (sum
    P_c) Jf, Jf^T (sum r_c - (sum P_c) Jfdot u), with ``jet`` the edge's local jet."""
    _, _, k, Jf = jet
    Pc, rc = _sum(children, k.shape[0])
    return Jf.T @ Pc @ Jf, Jf.T @ (rc - Pc @ k)


def pullup_terms(policy: Policy, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
    """(P, r) at the root by eq. 16-19 (the robot chart is the root's edge): one
    :func:`pbds.fold.fold` down the tree (local jets) and back up (``up`` = eq. 17)."""
    M = policy.manifold
    root = (q, qd, None, None)
    if not M.is_euclidean:
        root = _local_jet(lambda p: M.chart_to_embedding(chart, p), q, qd)
    terms = fold(policy.children, root, _edge, _leaf, lambda node, jet, below: _pull(jet, below))
    if M.is_euclidean:
        return _sum(terms, q.shape[0])
    return _pull(root, terms)


def pullup_acceleration(policy: Policy, chart: Any, q: Array, qd: Array) -> tuple[Array, Array]:
    """(qdd, rcond) in chart coordinates by the pull-up tree."""
    return pinv_solve(*pullup_terms(policy, chart, q, qd))
