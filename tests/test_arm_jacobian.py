"""The screw form of the arm Jacobian (pbds.maps.arm_jacobian) against plain autodiff, the
sphere-distance families' rows from it against the dense Jacobian, the folded barrier
exponent (pbds.tasks.components.power), pbds.realtime and the threaded mug batch."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import realtime
from pbds.maps.arm_jacobian import ArmJacobian
from pbds.maps.jacobian import Dense, Identity
from pbds.maps.robot import (
    ArmKinematics,
    SphereBoxDistances,
    SphereCupDistances,
    SpherePairDistances,
)
from pbds.policy import push_jet
from pbds.robots import Panda
from pbds.tasks.components import power


@pytest.fixture(scope="module")
def panda():
    return Panda()


def _states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_limits
    return [(jnp.asarray(rng.uniform(lo, hi)), jnp.asarray(rng.normal(size=7))) for _ in range(n)]


def test_screw_jacobian_and_jet_equal_autodiff(panda):
    kin = ArmKinematics(panda)
    ref = ArmKinematics(panda, analytic=False)
    struct = jax.jit(lambda q, qd, k: kin.jet((q, qd, k, Identity(7))))
    auto = jax.jit(lambda q, qd, k: push_jet(ref, (q, qd, k, jnp.eye(7))))
    # the dense jet and the chain rule compiled too (op by op they took ~200 small programs)
    dense = jax.jit(lambda q, qd, k: kin.jet((q, qd, k, Identity(7)))[3].dense())
    chained = jax.jit(lambda q, qd, k, A: kin.jet((q, A @ qd[:3], k, Dense(A))))
    chained_auto = jax.jit(lambda q, qd, k, A: push_jet(ref, (q, A @ qd[:3], k, A)))
    rng = np.random.default_rng(1)
    for q, qd in _states(panda, 4):
        k_in = jnp.asarray(rng.normal(size=7))  # a non-zero incoming second-order term
        y, u, k, J = struct(q, qd, k_in)
        assert isinstance(J, ArmJacobian)
        y_r, u_r, k_r, J_r = auto(q, qd, k_in)
        np.testing.assert_allclose(y, y_r, atol=1e-12)
        np.testing.assert_allclose(u, u_r, atol=1e-12)
        np.testing.assert_allclose(k, k_r, atol=1e-11)
        np.testing.assert_allclose(J.dense(), J_r, atol=1e-12)
        rates = jnp.asarray(rng.normal(size=7))
        np.testing.assert_allclose(J.apply(rates), J_r @ rates, atol=1e-12)
        # the dense jet and a non-identity incoming Jacobian (the chain rule)
        np.testing.assert_allclose(dense(q, qd, k_in), J_r, atol=1e-12)
        A = jnp.asarray(rng.normal(size=(7, 3)))
        got = chained(q, qd, k_in, A)
        assert isinstance(got[3], Dense)  # the chain rule makes it dense
        got = (*got[:3], got[3].dense())
        want = chained_auto(q, qd, k_in, A)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-11)


def test_point_and_pair_rows_equal_dense_rows(panda):
    kin = ArmKinematics(panda)
    rng = np.random.default_rng(2)
    S = kin.layout.num_spheres

    # the jet and the rows in one compiled program (op by op: ~100 small programs)
    @jax.jit
    def rows(q, qd, idx, g, ia, ib):
        y, _, _, J = kin.jet((q, qd, jnp.zeros(7), Identity(7)))
        c = y[: 3 * S].reshape(S, 3)
        e = c[ia] - c[ib]  # rows along the pair's own direction (a distance gradient)
        return (
            J.dense(),
            c,
            J.block_rows(idx, g, c[idx]),
            # the generic rows of any Jacobian (the protocol's default on the dense matrix)
            Dense(J.dense()).block_rows(idx, g, None),
            J.block_pair_rows(ia, ib, e, c[ia], c[ib]),
        )

    for q, qd in _states(panda, 3, seed=3):
        idx = rng.integers(0, S, 20)
        g = rng.normal(size=(20, 3))
        ia, ib = rng.integers(0, S, 20), rng.integers(0, S, 20)
        Jd, c, point, generic, pair = rows(q, qd, idx, jnp.asarray(g), ia, ib)
        Jd = np.asarray(Jd)[: 3 * S].reshape(S, 3, 7)
        c = np.asarray(c)
        np.testing.assert_allclose(point, np.einsum("ka,kam->km", g, Jd[idx]), atol=1e-12)
        np.testing.assert_allclose(generic, np.einsum("ka,kam->km", g, Jd[idx]), atol=1e-12)
        e = c[ia] - c[ib]
        want = np.einsum("ka,kam->km", e, Jd[ia] - Jd[ib])
        np.testing.assert_allclose(pair, want, atol=1e-12)


def test_families_give_the_same_jet_from_either_jacobian(panda):
    kin = ArmKinematics(panda)
    L = kin.layout
    r = np.asarray(panda.sphere_radii)
    sph = np.arange(0, L.num_spheres, 3)
    k = sph.size
    rng = np.random.default_rng(4)
    rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(k)])
    fams = [
        SphereBoxDistances(
            L, sph, r[sph], rng.uniform(-0.5, 0.5, (k, 3)), rot, rng.uniform(0.05, 0.2, (k, 3))
        ),
        SphereCupDistances(L, sph, r[sph], (0.4, 0.1, 0.3), 0.04, 0.1, moving=True),
        SpherePairDistances(L, sph[:-1], sph[1:], r[sph[:-1]] + r[sph[1:]]),
    ]

    # every family from either Jacobian in one compiled program (op by op: ~135 programs)
    @jax.jit
    def jets(q, qd):
        jet_s = kin.jet((q, qd, jnp.zeros(7), Identity(7)))
        jet_d = (*jet_s[:3], Dense(jet_s[3].dense()))
        out = []
        for f in fams:
            got, want = f.jet(jet_s), f.jet(jet_d)
            out.append(((*got[:3], got[3].dense()), (*want[:3], want[3].dense())))
        return out

    for q, qd in _states(panda, 3, seed=5):
        for got, want in jets(q, qd):
            for a, b in zip(got, want, strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_power_folds_integer_exponents_and_matches_pow():
    x = jnp.linspace(0.1, 2.0, 7)
    for e in (2.0, 3.0, -3.0, 2.5):
        folded = jax.jit(lambda x, e=e: power(x, np.asarray(e)))  # a trace-time constant
        traced = jax.jit(lambda x, e: power(x, e))
        np.testing.assert_allclose(folded(x), x**e, rtol=1e-14)
        np.testing.assert_allclose(traced(x, e), x**e, rtol=1e-14)
        g1 = jax.grad(lambda x, e=e: jnp.sum(power(x, np.asarray(e))))(x)
        np.testing.assert_allclose(g1, e * x ** (e - 1), rtol=1e-13)
        text = folded.lower(x).as_text()
        assert ("power" in text) == (not float(e).is_integer())


def test_pin_cpu_refuses_once_jax_started():
    jnp.ones(1).block_until_ready()
    assert realtime.jax_started()
    with pytest.raises(pbds.ConfigurationError):
        realtime.pin_cpu()


_CHILD = """
import json, os
import pbds, pbds.realtime as rt
started = rt.jax_started()
before = set(os.listdir("/proc/self/task"))  # e.g. NumPy's BLAS threads, started at import
cpu = rt.pin_cpu()
import jax.numpy as jnp
(jnp.ones((300, 300)) @ jnp.ones((300, 300))).block_until_ready()
new = set(os.listdir("/proc/self/task")) - before
assert new, "JAX started no threads"
cpus = sorted({c for t in new | {str(os.getpid())} for c in os.sched_getaffinity(int(t))})
bad = None
try:
    rt.pin_cpu(10**6)
except pbds.PBDSError as e:
    bad = type(e).__name__
print(json.dumps({"started": started, "cpu": cpu, "cpus": cpus, "bad": bad}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="CPU affinity is Linux's")
def test_pin_cpu_before_jax_pins_every_thread():
    res = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["started"] is False
    assert out["cpus"] == [out["cpu"]]  # the caller and the threads JAX started
    assert out["bad"] == "ConfigurationError"  # JAX has started by then


@pytest.mark.slow  # make test budget; the engine's batched == single test stays in the default run
def test_threaded_batch_equals_one_program():
    from pbds.scenes import mug_grasp

    scene = mug_grasp(5)
    rng = np.random.default_rng(6)
    lo, hi = scene.robot.joint_limits
    B = 37  # not a multiple of the chunk or of the workers: padded slices
    q = np.clip(np.asarray(scene.q0) + 0.2 * rng.normal(size=(B, 7)), lo + 0.05, hi - 0.05)
    qd = 0.3 * rng.normal(size=(B, 7))
    t = np.linspace(0.0, 3.0, B)
    one = scene.batched_acceleration(q, qd, t, scene.initial_state, chunk=8, workers=1)
    three = scene.batched_acceleration(q, qd, t, scene.initial_state, chunk=8, workers=3)
    np.testing.assert_allclose(three[0], one[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(three[1].data, one[1].data)
    for j in (0, B - 1):
        a, st = scene.acceleration(q[j], qd[j], t[j], scene.initial_state)
        np.testing.assert_allclose(one[0][j], a, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(one[1].data[j], st.data, atol=1e-12)
    with pytest.raises(pbds.DomainError):
        scene.batched_acceleration(q, qd, t, scene.initial_state, workers=0)
