"""A faster evaluator of the same PBDS task tree, for the arm's control loop.

``fast_terms(policy, q, qd)`` returns the (P, r) = (sum J^T W J, sum J^T W A) of
``policy.chart_terms(0, q, qd)`` for a policy on a Euclidean M, visiting the same tree with
the same task objects (``Task.terms`` gives every W and A), but:

- maps that provide ``jet(jet)`` (``ArmKinematics`` and the sphere-distance families of
  ``pbds.maps.robot``) push the second-order jet (y, ydot, Jdot qd, J) in closed form instead
  of by nested forward-mode differentiation; every other map uses ``pbds.policy.push_jet``;
- the root jet's Jacobian is the identity and is never multiplied;
- tasks whose weight is diagonal (``DIAGONAL_WEIGHTS``: the toggles of eq. 13, the
  identity, and the weight classes of ``pbds.scenes.mug_tasks``) contribute rows: their
  Jacobian rows J, weights w and targets b = A - k are stacked over the whole tree and
  P = J^T diag(w) J, r = J^T diag(w) b come from two products (instead of two small
  products and two sums per task); other tasks add their P and r as in the engine;
- a single task on an embedded manifold N (S^n, products with R^k) whose metric is the
  identity of the embedding space (the round metric) and whose potential, forces and weight
  are given in embedding coordinates is evaluated extrinsically, without charts:
  P = J^T W J and r = J^T W Pi (F - grad Phi - k), with J, k the embedding jet of the map,
  Pi the tangent projection at y and F, Phi, W the embedding components. This equals the
  chart computation: with psi a chart parametrisation, phi its inverse and Pi = Dpsi Dphi,
  Dpsi J_c = Pi J = J, Dpsi g_c^-1 Dpsi^T = Pi, and by the Gauss formula
  Dpsi (Gamma(ydot, ydot) + k_c) = Pi k (the chart's second-order terms cancel).

The result equals the engine's to rounding (checked in ``tests/test_mug_scene.py``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from pbds.maps.arm_jacobian import ArmJacobian
from pbds.maps.robot import (
    ArmKinematics,
    SphereBoxDistances,
    SphereCupDistances,
    SpherePairDistances,
)
from pbds.policy import Node, push_jet
from pbds.tasks.components import (
    ConstantWeight,
    IdentityMetric,
    MetricWeight,
    SmoothToggleWeight,
    ToggleWeight,
)
from pbds.tasks.task import Task

__all__ = ["DIAGONAL_WEIGHTS", "fast_terms", "push"]

Array = jax.Array


def push(f: Any, jet: tuple) -> tuple:
    """Push a jet (y, u, k, J) through map f; J None means the identity (the root). The
    kinematics map at the root gives its Jacobian in screw form (``ArmJacobian``), which
    only the sphere-distance families read; every other map gets it dense."""
    if isinstance(jet[3], ArmJacobian) and not isinstance(f, SPHERE_FAMILIES):
        jet = (*jet[:3], jet[3].dense())
    if isinstance(f, ArmKinematics):
        return f.structured_jet(jet)
    if hasattr(f, "jet"):
        return f.jet(jet)
    y, u, k, J = jet
    if J is None:
        J = jnp.eye(y.shape[0], dtype=y.dtype)
    return push_jet(f, (y, u, k, J))


def _chart_jet(task: Task, jet: tuple) -> tuple[Any, tuple]:
    N = task.manifold
    if N.is_euclidean:
        return 0, jet
    c = N.choose_chart(jet[0])
    return c, push_jet(lambda z: N.embedding_to_chart(c, z), jet)


def _extrinsic_ok(task: Task) -> bool:
    if task.batch is not None or task.manifold.is_euclidean:
        return False
    if not isinstance(task.metric, IdentityMetric) or task.metric.coords != "embedding":
        return False
    parts = (task.potential, task.dissipation, task.weight)
    return all(c is None or getattr(c, "coords", "embedding") == "embedding" for c in parts)


SPHERE_FAMILIES = (SphereBoxDistances, SphereCupDistances, SpherePairDistances)
"""Maps that read an ``ArmJacobian`` directly (their rows in screw form)."""

ROWS_MAX = 1 << 30
"""Diagonal-weight tasks with at most this many rows are stacked, larger ones contracted on
their own (measured on the mug scene: stacking everything 137 us, only tasks of <= 64 rows
160 us, nothing 185 us)."""

DIAGONAL_WEIGHTS: list[type] = [ToggleWeight, SmoothToggleWeight]
"""Weight classes whose matrices are diagonal (extend it for your own)."""


def _is_diagonal(task: Task) -> bool:
    w = task.weight
    if isinstance(w, MetricWeight):
        return isinstance(task.metric, IdentityMetric)
    if isinstance(w, ConstantWeight):
        return w.W.ndim == 0
    return any(isinstance(w, c) for c in DIAGONAL_WEIGHTS)


def _extrinsic(task: Task, y: Array, u: Array, k: Array, J: Array):
    N = task.manifold
    n = y.shape[0]
    Pi = jax.vmap(lambda e: N.project_tangent(y, e), out_axes=1)(jnp.eye(n, dtype=y.dtype))
    F = jnp.zeros(n) if task.dissipation is None else task.dissipation(y, u)
    if task.potential is not None:
        F = F - jax.grad(task.potential)(y)
    W = jnp.eye(n) if isinstance(task.weight, MetricWeight) else task.weight(y, u)
    return W, Pi @ (F - k), J


def _leaf_rows(task: Task, jet: tuple):
    """("rows", J (n, m), w (n,), b (n,)) for diagonal weights, else ("terms", P, r)."""
    y, u, k, J = push(task.map, jet)
    if J is None:
        J = jnp.eye(y.shape[-1], dtype=y.dtype)
    diag = _is_diagonal(task)
    if _extrinsic_ok(task):
        W, b, J = _extrinsic(task, y, u, k, J)
        if diag:
            return "rows", J, jnp.diagonal(W), b
        WJ = W @ J
        return "terms", J.T @ WJ, WJ.T @ b
    if task.batch is not None and task.manifold.is_euclidean:
        W, a = jax.vmap(lambda y_, u_: task.terms(0, y_, u_))(y, u)  # (K, n, n), (K, n)
        if diag:
            w = jnp.diagonal(W, axis1=1, axis2=2).reshape(-1)
            return "rows", J.reshape(-1, J.shape[-1]), w, (a - k).reshape(-1)
        WJ = jnp.einsum("kab,kbm->kam", W, J)
        P = jnp.einsum("kam,kan->mn", J, WJ)
        return "terms", P, jnp.einsum("kam,ka->m", WJ, a - k)
    if task.batch is None and task.manifold.is_euclidean and diag:
        W, a = task.terms(0, y, u)
        return "rows", J, jnp.diagonal(W), a - k
    P, r = _leaf(task, jet, (y, u, k, J))
    return "terms", P, r


def _leaf(task: Task, jet: tuple, pushed: tuple | None = None) -> tuple[Array, Array]:
    y, u, k, J = push(task.map, jet) if pushed is None else pushed
    if J is None:
        J = jnp.eye(y.shape[-1], dtype=y.dtype)
    if _extrinsic_ok(task):
        W, b, J = _extrinsic(task, y, u, k, J)
        WJ = W @ J
        return J.T @ WJ, WJ.T @ b
    if task.batch is None:
        c, (yc, uc, kc, Jc) = _chart_jet(task, (y, u, k, J))
        W, a = task.terms(c, yc, uc)
        WJ = W @ Jc
        return Jc.T @ WJ, WJ.T @ (a - kc)
    if not task.manifold.is_euclidean:

        def one(jet_):
            c, (yc, uc, kc, Jc) = _chart_jet(task, jet_)
            W, a = task.terms(c, yc, uc)
            WJ = W @ Jc
            return Jc.T @ WJ, WJ.T @ (a - kc)

        P, r = jax.vmap(one)((y, u, k, J))
        return jnp.sum(P, 0), jnp.sum(r, 0)
    W, a = jax.vmap(lambda y_, u_: task.terms(0, y_, u_))(y, u)  # (K, n, n), (K, n)
    WJ = jnp.einsum("kab,kbm->kam", W, J)
    P = jnp.einsum("kam,kan->mn", J, WJ)
    r = jnp.einsum("kam,ka->m", WJ, a - k)
    return P, r


def fast_terms(
    policy: Any, q: Array, qd: Array, pushed: dict[str, tuple] | None = None
) -> tuple[Array, Array]:
    """(P, r) of a policy on a Euclidean manifold at (q, qd) (see the module docstring).

    ``pushed`` maps node names to jets already pushed through their map (e.g. the
    kinematics node's, computed once and shared with a state machine).
    """
    pushed = pushed or {}
    if not policy.manifold.is_euclidean:
        return policy.chart_terms(0, q, qd)
    m = q.shape[0]
    P = jnp.zeros((m, m))
    r = jnp.zeros(m)
    rows: list[tuple[Array, Array, Array]] = []

    def visit(children, jet):
        nonlocal P, r
        screws = isinstance(jet[3], ArmJacobian)
        dense = (*jet[:3], jet[3].dense()) if screws else jet  # once, for the maps needing it
        for child in children:
            child_jet = jet if isinstance(child.map, SPHERE_FAMILIES) else dense
            if isinstance(child, Node):
                if child.name in pushed:
                    j = pushed[child.name]
                else:
                    with jax.named_scope(child.name):
                        j = push(child.map, child_jet)
                visit(child.children, j)
                continue
            with jax.named_scope(child.name):  # names the task's kernels in profiles
                kind, *out = _leaf_rows(child, child_jet)
            if kind == "rows" and out[0].shape[0] <= ROWS_MAX:
                rows.append(tuple(out))
            elif kind == "rows":
                J, w, b = out
                wJ = w[:, None] * J
                P, r = P + J.T @ wJ, r + wJ.T @ b
            else:
                P, r = P + out[0], r + out[1]

    visit(policy.children, (q, qd, jnp.zeros_like(q), None))
    if rows:
        dP, dr = _stacked_terms(rows)
        P, r = P + dP, r + dr
    return P, r


def _stacked_terms(rows: list[tuple[Array, Array, Array]]) -> tuple[Array, Array]:
    """(J^T diag(w) J, J^T diag(w) b) of the stacked rows [(J_i (n_i, m), w_i, b_i)], J laid
    out transposed, (m, sum n_i), so that XLA's dot contracts the minor axis of both operands
    (same-run A/B on the mug call, one CPU: 117 -> 103 us; the batched call unchanged)."""
    JT = jnp.concatenate([x[0].T for x in rows], axis=1)
    w = jnp.concatenate([x[1] for x in rows])
    b = jnp.concatenate([x[2] for x in rows])
    wJT = JT * w
    return wJT @ JT.T, wJT @ b
