"""Rows formed for the members of non-zero weight only (``pbds.shares``): the selected sums
equal the full ones (every row formed) on states with 0, a few, exactly S and more than S
live members per family (the last through the full fallback), for the sphere families'
per-member rows (``LayoutMembers``), a user's on-demand family and the default
(``FormedMembers``, never selected), one state
at a time and batched (``chunk_switch``: one branch per batch)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import manifolds, maps, tasks
from pbds._pytree import pytree, replace
from pbds.bench.panda_public import public_panda_policy, public_panda_states
from pbds.maps.base import MemberJet
from pbds.maps.jacobian import Identity
from pbds.shares import ACTIVE_ROWS, MemberRows, _gram

S = ACTIVE_ROWS  # the joint limits' 14 rows stay formed in full below it
FULL = 10**6  # every family below this size: all rows formed (the reference)


@jax.jit
def _terms(policy, q, qd):
    return policy.chart_terms(0, q, qd)


@jax.jit
def _batched_terms(policies, Q, QD):
    return jax.vmap(lambda p, q, qd: p.chart_terms(0, q, qd))(policies, Q, QD)


@jax.jit
def _live(policy, q, qd):
    rows = [s.rows for s in policy.shares(0, q, qd) if s.rows is not None]
    return [jnp.sum(r.live()) for r in rows if r.size > S]


def _live_counts(policy, q, qd) -> list[int]:
    """Live members of each family of more than S members at (q, qd)."""
    return [int(n) for n in _live(policy, q, qd)]


def _with_betas(policy, betas):
    """The policy with the barrier tasks of its kinematics node activated at ``betas``."""
    node = policy.children[-1]
    kids = tuple(
        replace(t, weight=replace(t.weight, beta=np.asarray(float(b))))
        for t, b in zip(node.children, betas, strict=True)
    )
    return replace(policy, children=(*policy.children[:-1], replace(node, children=kids)))


def _betas_for(policy, q, qd, n):
    """Activation distances at which exactly n[i] members of family i are on at (q, qd)
    (toggle: on while approaching and closer than beta)."""
    node = policy.children[-1]
    jet = node.map.jet((jnp.asarray(q), jnp.asarray(qd), jnp.zeros(7), Identity(7)))
    out = []
    for task, k in zip(node.children, n, strict=True):
        mj = task.map.member_jet(jet)
        y, yd = np.asarray(mj.y[:, 0]), np.asarray(mj.ydot[:, 0])
        d = np.sort(y[yd < 0.0])
        assert d.size > k, "not enough approaching members for this count"
        out.append(0.5 * (d[k - 1] + d[k]) if k else 0.5 * d[0])
    return out


@pytest.fixture(scope="module")
def panda():
    policy = public_panda_policy(num_boxes=4)
    Q, QD = public_panda_states(3, seed=5)
    QD = 3.0 * QD  # fast enough that about half the members approach their obstacles
    return policy, Q, QD


def _assert_same(a, b):
    for x, y in zip(a, b, strict=True):
        x, y = np.asarray(x), np.asarray(y)
        scale = max(1.0, float(np.max(np.abs(y))))
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * scale)


@pytest.fixture(scope="module")
def arm_families():
    policy = public_panda_policy(num_boxes=4)
    node = policy.children[-1]
    q, qd = public_panda_states(1, seed=5)
    return node.map, [t.map for t in node.children], q[0], 3.0 * qd[0]


@jax.jit
def _family_sums(kin, family, q, qd, w, a):
    """(P, r) of a family's rows with weights w and accelerations a (K, 1): every row formed,
    and only the S first live members'."""
    rows = MemberRows(family.member_jet(kin.jet((q, qd, jnp.zeros(7), Identity(7)))), w, a)
    return _gram([rows.full()]), _gram([rows.selected(S)])


@pytest.mark.parametrize("count", [0, 1, 5, S])
def test_sphere_family_rows_of_live_members(arm_families, count):
    """The sphere families' per-member rows (``LayoutMembers.take``: the member's jet and
    screw row formed alone) summed over the live members equal the sums of every row."""
    kin, families, q, qd = arm_families
    rng = np.random.default_rng(count)
    for family in families:
        K = family.batch
        w = np.zeros((K, 1))
        w[rng.choice(K, count, replace=False), 0] = rng.uniform(0.5, 2.0, count)
        a = rng.normal(size=(K, 1))
        full, sel = _family_sums(kin, family, q, qd, w, a)
        assert np.linalg.norm(np.asarray(full[0])) > 0 or count == 0
        _assert_same(sel, full)


@pytest.mark.slow
@pytest.mark.parametrize("counts", [(0, 0), (1, 2), (S, S), (S + 1, 1), (2, 3 * S), (40, 60)])
def test_selected_rows_equal_full_rows(panda, counts):
    policy, Q, QD = panda
    for i in range(2):
        p = _with_betas(policy, _betas_for(policy, Q[i], QD[i], counts))
        assert _live_counts(replace(p, active_rows=S), Q[i], QD[i]) == list(counts)
        sel = _terms(replace(p, active_rows=S), Q[i], QD[i])
        ref = _terms(replace(p, active_rows=FULL), Q[i], QD[i])
        assert np.linalg.norm(np.asarray(ref[0])) > 0
        _assert_same(sel, ref)


@pytest.mark.slow
def test_batched_panda_selection_equals_single_states(panda):
    """A batch where every state fits runs the selected branch; one state beyond S sends the
    whole batch to the full one: both equal the full sums state by state."""
    policy, Q, QD = panda
    q, qd = np.stack([Q[0]] * 3), np.stack([QD[0]] * 3)
    fits = _with_betas(policy, _betas_for(policy, Q[0], QD[0], (S, 1)))
    many = _with_betas(policy, _betas_for(policy, Q[0], QD[0], (3 * S, 1)))
    for batch in ((fits, fits, fits), (fits, many, fits)):
        stacked = jax.tree.map(lambda *a: jnp.stack(a), *batch)
        out = _batched_terms(replace(stacked, active_rows=S), q, qd)
        for j, pol in enumerate(batch):
            ref = _terms(replace(pol, active_rows=FULL), q[j], qd[j])
            _assert_same([x[j] for x in out], ref)


@pytree
class _CircleMembers(MemberJet):
    """A user's on-demand member jet: k and J of the members asked for from the sub-family
    of those circles alone (``Map.jet``'s nested forward mode)."""

    family: maps.DistanceToSphere
    parent: tuple
    y: jax.Array
    ydot: jax.Array

    @property
    def on_demand(self) -> bool:
        return True

    def full(self):
        return self.take(jnp.arange(self.y.shape[0]))

    def take(self, members):
        f = self.family
        sub = replace(f, center=f.center[members], radius=f.radius[members])
        _, _, k, J = maps.DistanceToSphere.jet(sub, self.parent)
        return k, J.dense()


@pytree
class _OnDemandCircles(maps.DistanceToSphere):
    def __init__(self, center, radius):  # the parent's validation, not a dataclass __init__
        super().__init__(center, radius)

    def member_jet(self, jet):
        y, u, _, _ = self.jet(jet)
        return _CircleMembers(self, jet, y, u)


def _circle_policy(n_on: int, q: np.ndarray, qd: np.ndarray, on_demand: bool) -> pbds.Policy:
    """Damping and 120 circle obstacles on R^2, exactly n_on of them on at (q, qd)."""
    R2 = manifolds.Euclidean(2)
    t = np.linspace(0.0, 2 * np.pi, 120, endpoint=False)
    centres = np.stack([2.0 * np.cos(t), 2.0 * np.sin(t)], 1)
    dist = np.linalg.norm(centres - q, axis=1) - 0.3
    rate = -(centres - q) @ qd / np.linalg.norm(centres - q, axis=1)
    d = np.sort(dist[rate < 0])
    assert d.size > n_on
    beta = 0.5 * (d[n_on - 1] + d[n_on]) if n_on else 0.5 * d[0]
    family = (_OnDemandCircles if on_demand else maps.DistanceToSphere)(centres, 0.3)
    obstacle = tasks.Obstacle(family, beta=beta)
    damping = tasks.Damping(maps.Identity(R2), gain=1.0)
    return pbds.Policy(R2, [damping, obstacle], active_rows=S)


Q2, QD2 = np.array([0.2, -0.1]), np.array([0.3, 0.5])


@pytest.mark.parametrize("on_demand", [True, False])
@pytest.mark.parametrize("n_on", [0, 3, S, S + 1, 2 * S + 3])
def test_user_family_rows(n_on, on_demand):
    """A user's family with an on-demand member jet (rows of the live members only, under
    the engine's switch) and one with the default (``Map.member_jet``: formed in full, never
    selected) give the sums of every row."""
    sel = _circle_policy(n_on, Q2, QD2, on_demand)
    assert _live_counts(sel, Q2, QD2) == [n_on]
    _assert_same(_terms(sel, Q2, QD2), _terms(replace(sel, active_rows=FULL), Q2, QD2))
    # active_rows=None: no selection at all, the same sums
    _assert_same(_terms(sel, Q2, QD2), _terms(replace(sel, active_rows=None), Q2, QD2))


@pytest.mark.parametrize(
    "counts", [(0, 0, 0), (2, 0, 1), (2, S, 0), (2, S + 1, 0), (0, 2 * S + 3, 0)]
)
def test_batched_selection_one_branch_per_batch(counts):
    """Under vmap (``chunk_switch``) the whole batch takes the most general branch any of its
    states needs (none live, at most S, more): every state's sums equal the full ones."""
    q, qd = np.stack([Q2] * 3), np.stack([QD2] * 3)
    pols = [_circle_policy(n, Q2, QD2, True) for n in counts]
    out = _batched_terms(jax.tree.map(lambda *a: jnp.stack(a), *pols), q, qd)
    for j, pol in enumerate(pols):
        ref = _terms(replace(pol, active_rows=FULL), Q2, QD2)
        _assert_same([x[j] for x in out], ref)


@pytest.mark.parametrize("n_on", [2, S + 1])
def test_derivatives_through_the_selection(n_on):
    """Forward and reverse mode through the selected sums equal those of the full sums."""
    sel = _circle_policy(n_on, Q2, QD2, True)

    @jax.jit
    def derivatives(policy, q, qd):
        def r(x):
            return policy.chart_terms(0, x, qd)[1]

        return jax.jvp(r, (q,), (jnp.array([1.0, -0.5]),))[1], jax.grad(lambda x: r(x)[0])(q)

    ref = derivatives(replace(sel, active_rows=FULL), Q2, QD2)
    assert np.linalg.norm(np.asarray(ref[1])) > 0
    _assert_same(derivatives(sel, Q2, QD2), ref)


def test_active_rows_must_be_a_positive_integer():
    R2 = manifolds.Euclidean(2)
    with pytest.raises(pbds.DomainError, match="active_rows"):
        pbds.Policy(R2, [tasks.Damping(maps.Identity(R2))], active_rows=0)
    assert pbds.Policy(R2, [tasks.Damping(maps.Identity(R2))], active_rows=None).active_rows is None
