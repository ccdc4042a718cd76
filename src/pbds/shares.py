"""Each leaf task's share of the sums of eq. 7, and their sum over the tree.

A leaf task at the engine jet of its parent gives its share of

    P = sum_i J_i^T W_i J_i,    r = sum_i J_i^T W_i b_i,    b_i = A_i - Jdot_i qd  (eq. 7-8),

and of eq. 9's energy. Tasks whose weight is diagonal (``Task.diagonal_weight``) give
*rows*: every member's Jacobian rows J (n, m), weights w (n,) and targets b (n,), and the rows
of the whole tree are summed in one Gram product ``J^T diag(w) J``, ``J^T diag(w) b``
(:func:`sum_shares`).

Rows of zero weight add exactly nothing, and a barrier's toggle weight (eq. 13) is 0 for
every member farther than its activation distance or moving away: on an arm among boxes,
0 or 1 of ~1300 sphere rows carry weight in typical states. So a family's rows are kept as a
:class:`~pbds.maps.base.MemberJet` (values and velocities of every member, from which the
weights and accelerations follow; k and J formed on demand), and :func:`sum_shares` forms k,
J and the Gram product only for the ``active_rows`` first members of non-zero weight of each
family (none at all while no member is live), by ``lax.switch``; when a family has more,
the last branch forms every row (exact: the same sums, in another order of the additions).
Under ``vmap`` the choice is made once for the whole batch (:func:`chunk_switch`): the most
general branch any state of the batch needs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap

from pbds._pytree import pytree, static
from pbds.maps import lanes
from pbds.maps.base import FormedMembers, MemberJet, push_jet
from pbds.tasks.task import Task

__all__ = ["ACTIVE_ROWS", "MemberRows", "Share", "chunk_switch", "leaf_share", "sum_shares"]

Array = jax.Array
Jet = tuple[Array, Array, Array, Any]

ACTIVE_ROWS = 16
"""Default number of members per family whose rows :func:`sum_shares` forms when the rest
have zero weight (``Policy(active_rows=...)``); measured on the public Panda policy
(docs/BENCHMARKS.md)."""


def leaf_chart_jet(task: Task, jet: Jet, chart: Any) -> tuple[Any, Jet]:
    """Chart of N (forced or chosen at y) and the array jet in that chart, for one task."""
    N = task.manifold
    if N.is_euclidean:
        return 0, jet
    c = N.choose_chart(jet[0]) if chart is None else chart
    return c, push_jet(lambda z: N.embedding_to_chart(c, z), jet)


def _task_terms(task: Task, jet: Jet, chart: Any) -> tuple[Array, ...]:
    """(J (n, m), W (n, n), b (n,), kinetic, potential) of one task (not a family) from the
    array jet of its embedding coordinates: J^T W J and J^T W b are its shares of eq. 7.
    Extrinsic tasks (``Task.extrinsic``) without a forced chart are evaluated in embedding
    coordinates; all others in a chart of N (b = A - Jdot qd there, eq. 8)."""
    if task.extrinsic and chart is None:
        x, xd, k, J = jet
        W, b = task.extrinsic_terms(x, xd, k)
        kin, pot = task.extrinsic_energy(x, xd)
        return J, W, b, kin, pot
    c, (y, u, k, J) = leaf_chart_jet(task, jet, chart)
    W, a = task.terms(c, y, u)
    kin, pot = task.energy(c, y, u)
    return J, W, a - k, kin, pot


@pytree
class MemberRows:
    """The rows of a Euclidean task with a diagonal weight (a family of K members, or one
    task as K = 1), before their Jacobian is formed: ``members`` the member jet, ``w``
    (K, n) the diagonal weights and ``a`` (K, n) the accelerations A of eq. 8 (b = a - k)."""

    members: MemberJet
    w: Array
    a: Array

    @property
    def size(self) -> int:
        return int(self.w.shape[0])

    def live(self) -> Array:
        """(K,) bool: members whose rows may add to the sums (a non-zero weight, or a
        non-finite acceleration, which the full sums would carry too)."""
        return jnp.any(~((self.w == 0.0) & jnp.isfinite(self.a)), axis=-1)

    def full(self) -> tuple[Array, Array, Array]:
        """(J (K n, m), w (K n,), b (K n,)): every row."""
        k, J = self.members.full()
        return J.reshape(-1, J.shape[-1]), self.w.reshape(-1), (self.a - k).reshape(-1)

    def selected(self, count: int) -> tuple[Array, Array, Array]:
        """(J (S n, m), w, b) of the first S = ``count`` live members (rows of zero weight
        and zero Jacobian fill the slots beyond the live ones); equal to :meth:`full`'s sums
        when at most S members are live."""
        K = self.size
        # the first live members first: distinct scores K - k (exact in float32, K < 2^24)
        score = jnp.where(self.live(), (K - jnp.arange(K)).astype(jnp.float32), 0.0)
        top, idx = jax.lax.top_k(score, count)
        ok = top > 0.0
        k, J = self.members.take(idx)
        w = jnp.where(ok[:, None], self.w[idx], 0.0)
        b = jnp.where(ok[:, None], self.a[idx] - k, 0.0)
        J = jnp.where(ok[:, None, None], J, 0.0)
        return J.reshape(-1, J.shape[-1]), w.reshape(-1), b.reshape(-1)


@pytree
class Share:
    """One leaf task's (or family's) share of the sums of eq. 7 and of eq. 9.

    Diagonal weights of Euclidean tasks give ``rows`` (:class:`MemberRows`, stacked over the
    whole tree into one Gram product by :func:`sum_shares`); other tasks their summed ``P``
    (m, m) and ``r`` (m,). ``kinetic`` is a logarithm for barrier metrics
    (``log_kinetic``), ``potential`` the summed potentials; ``distance`` the smallest
    distance over a constraint (barrier-metric) task's members (None for other tasks; read
    by the validated calls, :func:`pbds.checks.constraint_margin`).
    """

    rows: MemberRows | None
    P: Array | None
    r: Array | None
    kinetic: Array
    potential: Array
    barrier: bool = static(default=False)
    distance: Array | None = None


def leaf_share(task: Task, jet: Jet, chart: Any = None) -> Share:
    """The share of ``task`` (a family: vmapped over its members) at the engine jet ``jet``
    of its parent (J a :class:`~pbds.maps.jacobian.Jacobian`), in chart ``chart`` of N
    (None: chosen per member)."""
    barrier = task.metric.is_barrier
    if task.manifold.is_euclidean and task.diagonal_weight:
        mj = task.map.member_jet(jet)

        def one(y, u):
            return (*task.terms(0, y, u), *task.energy(0, y, u))

        W, a, kin, pot = jax.vmap(one)(mj.y, mj.ydot)
        rows = MemberRows(mj, jnp.diagonal(W, axis1=-2, axis2=-1), a)
        y, P, r = mj.y, None, None
    else:
        y, u, k, Jac = task.map.jet(jet)
        J = Jac.dense()
        if task.batch is None:
            J, W, b, kin, pot = (a[None] for a in _task_terms(task, (y, u, k, J), chart))
        else:
            J, W, b, kin, pot = jax.vmap(lambda *j: _task_terms(task, j, chart))(y, u, k, J)
        if task.diagonal_weight and chart is None:  # an extrinsic task: rows, formed
            w = jnp.diagonal(W, axis1=-2, axis2=-1)
            z = jnp.zeros_like(b)  # b is formed: k = 0 in the member jet, a = b
            rows, P, r = MemberRows(FormedMembers(y.reshape(b.shape), z, z, J), w, b), None, None
        else:
            WJ = jnp.einsum("kab,kbm->kam", W, J)
            rows, P, r = None, jnp.einsum("kam,kan->mn", J, WJ), jnp.einsum("kam,ka->m", WJ, b)
    kin = jax.scipy.special.logsumexp(kin) if barrier else jnp.sum(kin)
    dist = jnp.min(y[..., 0]) if barrier else None
    return Share(rows, P, r, kin, jnp.sum(pot), barrier, dist)


def _gram(rows: Sequence[tuple[Array, Array, Array]]) -> tuple[Array, Array]:
    """(J^T diag(w) J, J^T diag(w) b) of the stacked rows (J laid out transposed (m, R), so
    that XLA's dot contracts the minor axis of both operands: same-run A/B on the mug call,
    one CPU, 117 -> 103 us)."""
    JT = jnp.concatenate([x[0].T for x in rows], axis=1)
    w = jnp.concatenate([x[1] for x in rows])
    b = jnp.concatenate([x[2] for x in rows])
    # stored once (pbds.maps.lanes.materialise): fused into the (m, R) product below, the
    # weights' and targets' arithmetic was recomputed for each of the m rows of JT
    w, b = lanes.materialise((w, b))
    wJT = JT * w
    return wJT @ JT.T, wJT @ b


def _row_sums(rows: Sequence[MemberRows], active_rows: int | None) -> tuple[Array, Array]:
    """(P, r) of the stacked rows. Families of more than ``active_rows`` members whose rows
    are formed on demand (``MemberJet.on_demand``) add nothing while none of their members
    is live, the rows of their live members while each has at most ``active_rows``, and
    every row otherwise (:func:`chunk_switch` over the three); ``active_rows`` None: every
    row always."""
    if active_rows is None:
        return _gram([x.full() for x in rows])
    many = [x for x in rows if x.size > active_rows and x.members.on_demand]
    few = [x for x in rows if not (x.size > active_rows and x.members.on_demand)]
    if not many:
        return _gram([x.full() for x in few])
    counts = jnp.stack([jnp.sum(x.live()) for x in many])
    case = jnp.where(jnp.all(counts == 0), 0, jnp.where(jnp.all(counts <= active_rows), 1, 2))

    def none(ops):
        return _gram([x.full() for x in ops[0]])

    def selected(ops):
        few, many = ops
        return _gram([x.full() for x in few] + [x.selected(active_rows) for x in many])

    def full(ops):
        return _gram([x.full() for x in (*ops[0], *ops[1])])

    return chunk_switch(case, (none, selected, full), (few, many))


def chunk_switch(index: Array, branches: Sequence[Callable], operands: Any) -> Any:
    """``lax.switch(index, branches, operands)`` for branches ordered from the most special
    to the most general (branch i is exact wherever ``index <= i``), that stays a switch under
    ``vmap``: batched, it runs the branch of the largest index of the batch on the whole
    batch (a plain ``vmap`` of ``switch`` runs every branch and selects). NumPy leaves of
    ``operands`` stay compile-time constants. Differentiable in both modes: derivatives go
    through the plain ``lax.switch`` (a ``jax.custom_jvp`` around the
    ``jax.custom_batching.custom_vmap`` rule, which has no reverse mode of its own)."""
    leaves, tree = jax.tree.flatten(operands)
    const = {i: x for i, x in enumerate(leaves) if isinstance(x, np.ndarray)}
    dyn = [x for i, x in enumerate(leaves) if i not in const]

    def rebuild(dyn: list[Array]) -> Any:
        it = iter(dyn)
        full = [const[i] if i in const else next(it) for i in range(len(leaves))]
        return jax.tree.unflatten(tree, full)

    def branch(fn: Callable) -> Callable:
        return lambda d: fn(rebuild(d))

    def plain(i, d):
        return jax.lax.switch(i, [branch(fn) for fn in branches], d)

    @custom_vmap
    def choose(i, d):
        return plain(i, d)

    @choose.def_vmap
    def _batched(axis_size, in_batched, i, d):
        i_batched, d_batched = in_batched
        axes = ([0 if b else None for b in d_batched],)
        out = jax.lax.switch(
            jnp.max(i) if i_batched else i,
            [jax.vmap(branch(fn), in_axes=axes) for fn in branches],
            d,
        )
        return out, jax.tree.map(lambda _: True, out)

    # derivatives through the plain switch (custom_vmap alone has no reverse mode)
    @jax.custom_jvp
    def differentiable(i, d):
        return choose(i, d)

    @differentiable.defjvp
    def _tangent(primals, tangents):
        i, d = primals
        return jax.jvp(lambda d_: plain(i, d_), (d,), (tangents[1],))

    return differentiable(index, dyn)


def sum_shares(
    shares: Sequence[Share], m: int, active_rows: int | None = ACTIVE_ROWS
) -> tuple[Array, Array, Array, Array]:
    """(P, r, V, log_barrier): the sums of eq. 7 over the shares (the rows stacked into one
    Gram product, each family's formed for its live members only while at most
    ``active_rows`` are live), eq. 9's V over the non-barrier tasks and the log of the
    barrier tasks' kinetic energy (-inf when there are none)."""
    P = jnp.zeros((m, m))
    r = jnp.zeros(m)
    rows = [s.rows for s in shares if s.rows is not None]
    if rows:
        P, r = _row_sums(rows, active_rows)
    for s in shares:
        if s.P is not None:
            P, r = P + s.P, r + s.r
    V = sum((s.kinetic + s.potential for s in shares if not s.barrier), jnp.zeros(()))
    V = V + sum((s.potential for s in shares if s.barrier), jnp.zeros(()))
    logs = [s.kinetic for s in shares if s.barrier]
    log_barrier = jax.scipy.special.logsumexp(jnp.stack(logs)) if logs else -jnp.inf
    return P, r, V, jnp.asarray(log_barrier)
