"""The sphere-distance families' closed-form jets (written component-wise, pbds.maps.lanes)
against nested forward-mode autodiff of the same maps and against the batched-einsum
formulation they replaced, on random arm states with spheres inside and outside the boxes and
spheres the first joints do not move (zero Jacobian columns)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pbds import geometry
from pbds.maps import lanes
from pbds.maps.jacobian import Dense, Identity
from pbds.maps.robot import ArmKinematics, SphereBoxDistances, SpherePairDistances
from pbds.policy import push_jet
from pbds.robots import Panda


def _old_box_jet(f: SphereBoxDistances, jet):
    """The previous formulation (batched einsums, argmax, reductions), as a reference."""
    S = f.layout.num_spheres
    c, u, k = (t[f.layout.spheres].reshape(S, 3)[f.sphere.array] for t in jet[:3])
    Rt = jnp.swapaxes(f.rotation, 1, 2)
    p = jnp.einsum("kij,kj->ki", Rt, c - f.centre)
    pu = jnp.einsum("kij,kj->ki", Rt, u)
    pk = jnp.einsum("kij,kj->ki", Rt, k)
    q = jnp.abs(p) - f.half_extents
    qmax = jnp.max(q, axis=-1)
    sgn = jnp.where(p >= 0.0, 1.0, -1.0)
    m = jnp.maximum(q, 0.0)
    dout = geometry.safe_norm(m)
    out_pos = dout > 0
    ds = jnp.where(out_pos, dout, 1.0)
    g_out = jnp.where(out_pos[:, None], sgn * m / ds[:, None], 0.0)
    g_in = sgn * jax.nn.one_hot(jnp.argmax(q, axis=-1), 3, dtype=p.dtype)
    outside = qmax > 0.0
    g = jnp.where(outside[:, None], g_out, g_in)
    d = jnp.where(outside, dout, qmax)
    yd = jnp.sum(g * pu, -1)
    active = (q > 0.0).astype(p.dtype)
    curv = jnp.where(outside & out_pos, (jnp.sum(active * pu * pu, -1) - yd**2) / ds, 0.0)
    kk = jnp.sum(g * pk, -1) + curv
    rows = jet[3].block_rows(f.sphere.array, jnp.einsum("kij,kj->ki", f.rotation, g), c)
    return (d - f.radius)[:, None], yd[:, None], kk[:, None], rows[:, None, :]


@pytest.fixture(scope="module")
def setup():
    panda = Panda()
    kin = ArmKinematics(panda)  # every sphere, the base's too (links no joint moves)
    L = kin.layout
    r = np.asarray(panda.sphere_radii)
    rng = np.random.default_rng(7)
    sph = np.concatenate([np.arange(L.num_spheres), rng.integers(0, L.num_spheres, 40)])
    K = sph.size
    rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(K)])
    q0 = np.asarray(panda.q0)
    c0 = np.asarray(kin(jnp.asarray(q0)))[L.spheres].reshape(-1, 3)[sph]
    # every third box around its own sphere's centre at q0 (the sphere inside), the others
    # anywhere near the arm
    centre = np.where(
        (np.arange(K) % 3 == 0)[:, None],
        c0 + 0.01,
        rng.uniform(-0.6, 0.6, (K, 3)) + np.array([0.0, 0.0, 0.5]),
    )
    half = np.where((np.arange(K) % 3 == 0)[:, None], 0.15, rng.uniform(0.03, 0.2, (K, 3)))
    boxes = SphereBoxDistances(L, sph, r[sph], centre, rot, half)
    a, b = rng.integers(0, L.num_spheres, (2, 60))
    a, b = a[a != b], b[a != b]
    pairs = SpherePairDistances(L, a, b, r[a] + r[b])
    kin_jet = jax.jit(lambda q, qd, k: kin.jet((q, qd, k, Identity(7))))
    states = [
        (jnp.asarray(q0 + 0.05 * rng.normal(size=7)), jnp.asarray(rng.normal(size=7)))
        for _ in range(3)
    ]
    return kin_jet, boxes, pairs, states, rng


def _dense(jet):
    return (*jet[:3], jet[3].dense())


def test_box_and_pair_jets_equal_autodiff(setup):
    kin_jet, boxes, pairs, states, rng = setup
    inside = 0
    for fam in (boxes, pairs):
        closed = jax.jit(lambda jet, fam=fam: _dense(fam.jet(jet)))
        auto = jax.jit(lambda jet, fam=fam: push_jet(fam, _dense(jet)))
        for q, qd in states:
            jet = kin_jet(q, qd, jnp.asarray(rng.normal(size=7)))
            got, want = closed(jet), auto(jet)
            for a, b in zip(got, want, strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)
            if fam is boxes:
                inside += int(np.sum(np.asarray(got[0]) < -boxes.radius))
            rows = np.asarray(got[3])[:, 0]
            assert np.any(np.all(rows == 0.0, axis=1))  # spheres no joint moves
    assert inside >= 10  # the inside branch was exercised


def test_box_jet_equals_the_einsum_formulation(setup):
    kin_jet, boxes, _, states, _ = setup
    new = jax.jit(lambda jet: _dense(boxes.jet(jet)))
    old = jax.jit(lambda jet: _old_box_jet(boxes, jet))
    for q, qd in states:
        for J in (None, "dense"):
            jet = kin_jet(q, qd, jnp.zeros(7))
            if J:  # the protocol's generic rows on the dense Jacobian
                jet = (*jet[:3], Dense(jet[3].dense()))
            for a, b in zip(new(jet), old(jet), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13)


def test_member_values_equal_the_jet(setup):
    """``members_values`` (the sphere-box family's own, over components) equals the values
    and velocities of ``members_jet``, inside and outside the boxes."""
    kin_jet, boxes, pairs, states, _ = setup
    for fam in (boxes, pairs):
        vals = jax.jit(fam.members_values)
        full = jax.jit(lambda jet, fam=fam: fam.members_jet(jet, None)[:2])
        for q, qd in states:
            jet = kin_jet(q, qd, jnp.zeros(7))
            for a, b in zip(vals(jet), full(jet), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13)


def test_lanes_match_the_reductions():
    rng = np.random.default_rng(3)
    A = jnp.asarray(rng.normal(size=(5, 3, 3)))
    v = jnp.asarray(rng.normal(size=(5, 3)))
    np.testing.assert_allclose(lanes.matvec(A, v), np.einsum("kij,kj->ki", A, v), rtol=1e-14)
    np.testing.assert_allclose(lanes.rmatvec(A, v), np.einsum("kji,kj->ki", A, v), rtol=1e-14)
    np.testing.assert_allclose(lanes.dot(v, v), np.sum(v * v, -1), rtol=1e-14)
    np.testing.assert_allclose(lanes.max_last(v), np.max(v, -1))
    x = jnp.asarray([0.0, -2.5, jnp.inf, 1e300])
    np.testing.assert_array_equal(lanes.materialise(x), x)
    assert np.isnan(lanes.materialise(jnp.asarray([jnp.nan])))[0]
