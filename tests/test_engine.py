"""The one engine (issue 14): fast paths through protocols with generic defaults, the same
numbers whichever path a task takes, cheap validated calls, batched calls, no hidden state."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import maps, policy, tasks
from pbds.bench.panda_public import public_panda_policy, public_panda_states
from pbds.maps.jacobian import Dense, Identity
from pbds.tasks.components import ConstantWeight, FunctionWeight

SRC = Path(pbds.__file__).parent


@pytest.fixture(scope="module")
def panda_policy():
    return public_panda_policy(num_boxes=4)


def test_import_pbds_reaches_every_documented_module():
    code = (
        "import pbds; pbds.scenes.mug_grasp; pbds.safe.rollout; pbds.maps.robot.ArmKinematics;"
        "pbds.maps.SphereBoxDistances; pbds.tree; pbds.energy; pbds.tangent; pbds.batch"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_engine_reads_no_robot_class_and_no_private_jax():
    """Speed comes through the protocols: the engine modules import no robot family, and no
    module of the package imports jax._src or keeps a registry of classes."""
    for name in ("policy.py", "fold.py", "batch.py", "maps/base.py", "maps/jacobian.py"):
        tree = ast.parse((SRC / name).read_text())
        mods = [
            n.module if isinstance(n, ast.ImportFrom) else a.name
            for n in ast.walk(tree)
            if isinstance(n, (ast.Import, ast.ImportFrom))
            for a in (n.names if isinstance(n, ast.Import) else [n])
        ]
        assert not [m for m in mods if m and ("robot" in m or "scenes" in m)], (name, mods)
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        assert "jax._src" not in text, path
        assert "DIAGONAL_WEIGHTS" not in text, path


def test_no_module_over_600_lines():
    long = {
        str(p.relative_to(SRC)): n
        for p in SRC.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 600
    }
    assert not long, long


def test_compile_options_are_read_only():
    with pytest.raises(TypeError):
        policy.CPU_COMPILE_OPTIONS["xla_cpu_use_fusion_emitters"] = True  # type: ignore[index]
    assert policy.compile_options({}) == {}


def test_dense_default_rows_equal_the_screw_form(panda_policy):
    kin = panda_policy.children[-1].map
    rng = np.random.default_rng(0)
    q, qd = (jnp.asarray(a[0]) for a in public_panda_states(1))
    S = kin.layout.num_spheres
    a, b = rng.integers(0, S, 10), rng.integers(0, S, 10)
    g = jnp.asarray(rng.normal(size=(10, 3)))
    A = jnp.asarray(rng.normal(size=(7, 7)))

    # one compiled program (evaluated op by op, the same numbers took ~150 small programs)
    @jax.jit
    def rows(q, qd):
        y, _, _, J = kin.jet((q, qd, jnp.zeros(7), Identity(7)))
        D = Dense(J.dense())
        c = y[: 3 * S].reshape(S, 3)
        e = c[a] - c[b]
        return (
            J,
            (J.block_rows(a, g, c[a]), D.block_rows(a, g, c[a])),
            (J.block_pair_rows(a, b, e, c[a], c[b]), D.block_pair_rows(a, b, e, c[a], c[b])),
            (Dense(A).chain(J).dense(), J.dense() @ A),
        )

    J, single, pair, chained = rows(q, qd)
    np.testing.assert_allclose(*single, atol=1e-12)
    np.testing.assert_allclose(*pair, atol=1e-12)
    # chain: the identity keeps the structure, a dense input Jacobian makes it dense
    assert Identity(7).chain(J) is J
    np.testing.assert_allclose(*chained, atol=1e-12)


def _reference_terms(task, q, qd):
    """A Euclidean task's (P, r) member by member from its array jet: sum J^T W (A - k)."""
    m = q.shape[0]
    y, u, k, J = policy.push_jet(task.map, (q, qd, jnp.zeros(m), jnp.eye(m)))
    if task.batch is None:
        y, u, k, J = (a[None] for a in (y, u, k, J))
    P, r = jnp.zeros((m, m)), jnp.zeros(m)
    for i in range(y.shape[0]):
        W, a = task.terms(0, y[i], u[i])
        P, r = P + J[i].T @ W @ J[i], r + J[i].T @ W @ (a - k[i])
    return P, r


def test_diagonal_rows_equal_dense_terms():
    R2 = pbds.manifolds.Euclidean(2)
    centres = np.array([[1.0, 0.5], [-0.5, 1.0], [0.3, -1.2]])
    obst = tasks.Obstacle(maps.DistanceToSphere(centres, np.array([0.2, 0.3, 0.25])))
    toggled = tasks.Obstacle(maps.DistanceToSphere(np.array([-0.2, 0.35]), 0.1), weight="smooth")
    scaled = tasks.Attractor(
        maps.Identity(R2), potential=lambda y: y @ y, weight=ConstantWeight(3.0)
    )
    full = tasks.Attractor(
        maps.Identity(R2),
        potential=lambda y: y @ y,
        weight=FunctionWeight(lambda y, u: jnp.array([[2.0, 0.5], [0.5, 1.0]])),
    )
    q, qd = jnp.array([0.1, 0.2]), jnp.array([-0.7, 0.4])
    for t, rows in ((obst, True), (toggled, True), (scaled, True), (full, False)):
        assert t.diagonal_weight == rows

        # one compiled program per task (op by op, the same numbers took ~250 small programs)
        @jax.jit
        def both(q, qd, t=t):
            share = policy.leaf_share(t, (q, qd, jnp.zeros(2), Identity(2)))
            P, r, _, _ = policy.sum_shares([share], 2)
            return share, (P, r), _reference_terms(t, q, qd)

        share, (P, r), (Pd, rd) = both(q, qd)
        assert (share.rows is not None) == rows
        assert np.linalg.norm(Pd) > 0  # an active task
        np.testing.assert_allclose(P, Pd, atol=1e-12)
        np.testing.assert_allclose(r, rd, atol=1e-12)


def test_extrinsic_rule_equals_the_chart_evaluation():
    """A task on S^2 with the round metric and a weight in embedding coordinates is
    evaluated without charts; forcing a chart gives the same acceleration."""
    S2 = pbds.manifolds.Sphere(2)
    goal = np.array([0.0, 0.6, 0.8])
    w = FunctionWeight(lambda y, u: jnp.diag(jnp.array([1.0, 2.0, 3.0])) + jnp.outer(y, y))
    t = tasks.Task(maps.Identity(S2), potential=lambda y: jnp.sum((y - goal) ** 2), weight=w)
    assert t.extrinsic
    pol = pbds.Policy(S2, [t, tasks.Damping(maps.Identity(S2), gain=2.0)])
    x = np.array([0.6, 0.0, 0.8])
    v = np.array([0.2, 0.5, -0.15])
    a = pol.acceleration(x, v)
    for chart in ("north", "south"):
        np.testing.assert_allclose(
            pol.acceleration(x, v, task_charts=(chart, chart)), a, atol=1e-10
        )


def test_validated_call_equals_the_compiled_one(panda_policy):
    Q, QD = public_panda_states(3)
    f = panda_policy.jit()
    for q, qd in zip(Q, QD, strict=True):
        np.testing.assert_allclose(
            panda_policy.acceleration(q, qd), f(q, qd), atol=1e-12, rtol=1e-12
        )


def test_batched_equals_single_calls(panda_policy):
    Q, QD = public_panda_states(37)
    A = panda_policy.batched_acceleration(Q, QD, chunk=8, workers=2)
    f = panda_policy.jit()
    want = np.stack([np.asarray(f(q, qd)) for q, qd in zip(Q, QD, strict=True)])
    np.testing.assert_allclose(A, want, atol=1e-10, rtol=1e-10)
    with pytest.raises(pbds.ShapeError):
        panda_policy.batched_acceleration(np.zeros((0, 7)), np.zeros((0, 7)))
    Q[5, 2] = np.nan
    with pytest.raises(pbds.NonFiniteError, match="state 5"):
        panda_policy.batched_acceleration(Q, QD, chunk=8)


def test_pushed_jets_are_used(panda_policy):
    node = panda_policy.children[-1]
    q, qd = (jnp.asarray(a[0]) for a in public_panda_states(1))

    # one compiled program (op by op, the same numbers took ~240 small programs)
    @jax.jit
    def terms(q, qd):
        kin = node.map.jet((q, qd, jnp.zeros(7), Identity(7)))
        bent = (kin[0], kin[1], kin[2] * jnp.nan, kin[3])  # a poisoned jet
        return (
            panda_policy.chart_terms(0, q, qd),
            panda_policy.chart_terms(0, q, qd, pushed={node.name: kin}),
            panda_policy.chart_terms(0, q, qd, pushed={node.name: bent}),
        )

    (P0, r0), (P1, r1), (_, r_bent) = terms(q, qd)
    np.testing.assert_allclose(P1, P0, atol=1e-12)
    np.testing.assert_allclose(r1, r0, atol=1e-12)
    assert not np.any(np.isfinite(r_bent))  # a poisoned jet poisons the result


def test_nan_from_a_map_names_the_task():
    R2 = pbds.manifolds.Euclidean(2)
    bad = maps.FunctionMap(lambda x: jnp.sqrt(x[:1] - 10.0), 1, domain_dim=2)
    pol = pbds.Policy(
        R2,
        [
            tasks.Damping(maps.Identity(R2)),
            tasks.Attractor(bad, potential=lambda y: y[0] ** 2, name="sqrt_goal"),
        ],
    )
    with pytest.raises(pbds.NonFiniteError, match="sqrt_goal"):
        pol.acceleration([0.0, 0.0], [0.0, 0.0])


@pytest.mark.parametrize("rcond", [-1.0, float("nan"), 1.0, "x", None])
def test_rcond_is_validated(rcond):
    R2 = pbds.manifolds.Euclidean(2)
    with pytest.raises(pbds.DomainError, match="rcond"):
        pbds.Policy(R2, [tasks.Damping(maps.Identity(R2))], rcond=rcond)


@pytest.mark.parametrize("tasks_arg", [None, "damping", 3])
def test_policy_needs_a_task_list(tasks_arg):
    with pytest.raises(pbds.DomainError):
        pbds.Policy(pbds.manifolds.Euclidean(2), tasks_arg)


def test_user_jit_and_vmap_of_engine_calls():
    """The options-compiled call falls back to a plain jit inside a user's trace."""
    R2 = pbds.manifolds.Euclidean(2)
    pol = pbds.Policy(R2, [tasks.Damping(maps.Identity(R2), gain=2.0)])
    f = pol.jit()
    X = jnp.ones((4, 2))
    np.testing.assert_allclose(jax.vmap(f)(X, X), -2.0 * X)
    np.testing.assert_allclose(
        jax.jit(lambda v: f(jnp.zeros(2), v))(jnp.ones(2)), -2.0 * jnp.ones(2)
    )


def test_pack_and_unpack_round_trip():
    from pbds.compile import PACKED_SIZE, pack, unpack

    arrays = [
        jnp.asarray(2.0),  # weak type: its own buffer
        jnp.arange(6.0).reshape(2, 3),
        jnp.asarray(np.float64(3.5)),
        jnp.arange(4, dtype=jnp.int32),
        jnp.ones(PACKED_SIZE + 1),  # large: its own buffer
        jnp.asarray([True, False]),
    ]
    buffers, layout = pack(arrays)
    assert len(buffers) == 5  # float64 (two), int32, bool packed; the weak and the large alone
    back = jax.jit(lambda b: unpack(b, layout))(buffers)
    for a, b in zip(arrays, back, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and a.weak_type == b.weak_type
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_small_solve_equals_the_lapack_one(m, monkeypatch):
    rng = np.random.default_rng(m)
    mats = []
    for _ in range(5):
        A = rng.normal(size=(m, m))
        mats.append(A @ A.T + 1e-3 * np.eye(m))
    mats.append(np.outer(mats[0][0], mats[0][0]))  # singular: the eigen branch
    mats.append(np.full((m, m), np.nan))
    r = rng.normal(size=m)
    # one compile per branch (op by op: one per matrix); a new function after the patch,
    # since SMALL_SOLVE is read when the solve is traced
    solve = jax.jit(lambda P, r: policy.pinv_solve(P, r))
    small = [solve(jnp.asarray(P), jnp.asarray(r)) for P in mats]
    monkeypatch.setattr(policy, "SMALL_SOLVE", 0)
    lapack = jax.jit(lambda P, r: policy.pinv_solve(P, r))
    for P, (x, c) in zip(mats, small, strict=True):
        x0, c0 = lapack(jnp.asarray(P), jnp.asarray(r))
        np.testing.assert_allclose(x, x0, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(c, c0, rtol=1e-10, atol=1e-12)
