"""Tangent-bundle tasks (Sec. IV-B, Appx. D): Christoffel code, Id_R formula, reduction to the
base policy, chart consistency on S^1 and SO(3), refusal of S^2, the velocity-metric demo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import pbds
from pbds import manifolds, maps, tangent, tasks
from pbds.manifolds import so3_exp
from pbds.tangent import (
    ConformalTangentMetric,
    FunctionTangentMetric,
    TangentPolicy,
    TangentTask,
    VelocityBarrierMetric,
    christoffel,
    lift,
)

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)
unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(unit, unit, unit).map(np.array)


def hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


# -- metrics used below (module level: one compilation per policy) -------------------------
def coupled_metric(x, xd):
    """A velocity-dependent metric on R^{2d} with position/velocity coupling."""
    z = jnp.concatenate([x, xd])
    phi = jnp.concatenate([jnp.sin(x), 0.5 * xd + 0.2 * x])
    return (1.0 + 0.3 * x[0] ** 2 + 0.1 * xd @ xd) * jnp.eye(z.size) + 0.2 * jnp.outer(phi, phi)


def _fd_christoffel(G, z, h=1e-5):
    n = z.size
    dG = np.zeros((n, n, n))
    for c in range(n):
        e = np.zeros(n)
        e[c] = h
        dG[:, :, c] = (np.asarray(G(z + e)) - np.asarray(G(z - e))) / (2 * h)
    first = 0.5 * (
        np.einsum("jhi->hij", dG) + np.einsum("ihj->hij", dG) - np.einsum("ijh->hij", dG)
    )
    return np.linalg.solve(np.asarray(G(z)), first.reshape(n, -1)).reshape(n, n, n)


# -- 1. Christoffel symbols against finite differences -------------------------------------
@pytest.mark.parametrize("d", [1, 3])
def test_christoffel_matches_finite_differences(d):
    rng = np.random.default_rng(d)
    metric = FunctionTangentMetric(coupled_metric)
    G = jax.jit(lambda z_: coupled_metric(z_[:d], z_[d:]))
    gamma_fn, connection = jax.jit(metric.christoffel), jax.jit(metric.connection)
    for _ in range(3):
        x, xd = rng.normal(size=d), rng.normal(size=d)
        z = np.concatenate([x, xd])
        gam = np.asarray(gamma_fn(jnp.asarray(x), jnp.asarray(xd)))
        fd = _fd_christoffel(G, z)
        assert np.max(np.abs(gam - fd)) <= 1e-8 * (1 + np.max(np.abs(fd)))
        # torsion-free: symmetric in the lower indices
        np.testing.assert_allclose(gam, np.swapaxes(gam, 1, 2), atol=1e-13)
        # the contraction used by the policy: L[k, i] = Gamma^k_ij V^j, V = (xd, 0), k < d
        Lx, Lv = connection(jnp.asarray(x), jnp.asarray(xd))
        L = fd[:d, :, :d] @ xd
        np.testing.assert_allclose(np.asarray(Lx), L[:, :d], atol=1e-8)
        np.testing.assert_allclose(np.asarray(Lv), L[:, d:], atol=1e-8)
    # the generic helper on a plain function of z (compiled: op by op, ~50 small programs)
    z = jnp.asarray(rng.normal(size=2 * d))
    np.testing.assert_allclose(
        np.asarray(jax.jit(lambda z: christoffel(lambda z_: coupled_metric(z_[:d], z_[d:]), z))(z)),
        np.asarray(gamma_fn(z[:d], z[d:])),
        atol=1e-14,
    )


def _log_factor(x, xd):
    return 0.4 * jnp.sin(x[0]) + 0.3 * x @ xd + 0.2 * xd @ xd


@pytest.mark.parametrize(
    "metric",
    [
        VelocityBarrierMetric(2.0, (1.0, 2.0)),
        VelocityBarrierMetric(1.5, (0.5, 1.0), G0=np.diag([1.0, 2.0])),
        ConformalTangentMetric(_log_factor, G0=np.array([[2.0, 0.3], [0.3, 1.0]])),
    ],
    ids=["velocity-barrier", "velocity-barrier-G0", "conformal"],
)
def test_log_form_connection_matches_finite_differences(metric):
    """The closed (log) form of conformal metrics equals Gamma of the full 2d metric."""
    rng = np.random.default_rng(7)
    G = jax.jit(lambda z_: metric.matrix(z_[:2], z_[2:]))
    connection = jax.jit(metric.connection)
    for _ in range(4):
        x, xd = rng.normal(size=2), 0.4 * rng.normal(size=2)
        z = np.concatenate([x, xd])
        fd = _fd_christoffel(G, z, h=1e-6)
        L = fd[:2, :, :2] @ xd
        Lx, Lv = connection(jnp.asarray(x), jnp.asarray(xd))
        scale = 1 + np.max(np.abs(L))
        np.testing.assert_allclose(np.asarray(Lx), L[:, :2], atol=1e-7 * scale)
        np.testing.assert_allclose(np.asarray(Lv), L[:, 2:], atol=1e-7 * scale)
        F = rng.normal(size=2)
        Ginv = np.linalg.inv(np.asarray(metric.matrix(jnp.asarray(x), jnp.asarray(xd))))
        np.testing.assert_allclose(
            np.asarray(metric.solve_force(jnp.asarray(x), jnp.asarray(xd), jnp.asarray(F))),
            Ginv[:2, :2] @ F,
            rtol=1e-12,
        )


def test_velocity_barrier_stays_finite_at_the_limit():
    m = VelocityBarrierMetric(1.0, (2.0, 2.0))
    x = jnp.zeros(1)
    for v in (0.999, 1 - 1e-6, 1.0, 1.5):
        _, Lv = m.connection(x, jnp.array([v]))
        acc = m.solve_force(x, jnp.array([v]), jnp.ones(1))
        assert np.all(np.isfinite(np.asarray(Lv))) and np.all(np.isfinite(np.asarray(acc)))


# -- 2. Sec. IV-B's Id_R special case ---------------------------------------------------------
def g1(x, v):
    return 1.0 + 0.5 * x**2 + 0.3 * v**2


def g2(x, v):
    return jnp.exp(0.2 * x * v + 0.4 * v**2)


def _block(g):
    def metric(x, xd):
        return jnp.diag(jnp.array([g(x[0], xd[0]), 2.0 + x[0] ** 2]))

    return metric


def test_id_r_formula_of_section_4b():
    """qdd = sum (1 + Xi^v)(g^-1 F - Xi^a qd) / sum (1 + Xi^v)^2 (names of the general formula;
    the printed Id_R case swaps them), with the + sign of the derivation."""
    R = manifolds.Euclidean(1)
    gs = (g1, g2)
    pots = (lambda y: 0.7 * (y[0] - 1.0) ** 2, lambda y: jnp.sin(y[0]))
    diss = (lambda y, yd: -0.5 * yd, lambda y, yd: -0.2 * yd**3)
    ts = [
        TangentTask(maps.Identity(R), _block(g), potential=P, dissipation=D, weight=1.0)
        for g, P, D in zip(gs, pots, diss, strict=True)
    ]
    policy = TangentPolicy(R, ts)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, v = rng.normal(), rng.normal()
        num = den = 0.0
        for g, P, D in zip(gs, pots, diss, strict=True):
            gv = float(g(x, v))
            xi_v = 0.5 / gv * float(jax.grad(g, 1)(x, v)) * v
            xi_a = 0.5 / gv * float(jax.grad(g, 0)(x, v)) * v
            F = float(D(x, v)) - float(jax.grad(P)(jnp.array([x]))[0])
            num += (1 + xi_v) * (F / gv - xi_a * v)
            den += (1 + xi_v) ** 2
        a = policy.acceleration([x], [v])[0]
        assert abs(a - num / den) <= 1e-12 * (1 + abs(a))


# -- 3. Reduction: velocity-independent metrics give the base policy ------------------------
def _metric_r2(y):
    return jnp.eye(2) * (1 + y[0] ** 2) + 0.3 * jnp.outer(y, y)


def _weight_r2(y, yd):
    return jnp.eye(2) / (1 + yd[0] ** 2) + 0.1 * jnp.outer(y, y)


G_SO3 = jnp.asarray(np.asarray(so3_exp(jnp.array([0.4, -1.1, 2.0]))).reshape(9))


def _scene(name):
    if name == "R2":
        M = manifolds.Euclidean(2)
        ts = [
            tasks.Attractor(
                maps.DistanceToPoint(np.array([1.0, 2.0])), potential=lambda y: y[0] ** 2
            ),
            tasks.Damping(maps.Identity(M), gain=2.0),
            tasks.Obstacle(
                maps.DistanceToSphere(np.array([[0.5, 0.5], [-1.0, 0.3]]), np.array([0.2, 0.3])),
                barrier=(2.0, 2.0),
                weight="smooth",
                smooth_width=(0.5, 0.1),
            ),
            tasks.Task(
                maps.Identity(M),
                metric=tasks.FunctionMetric(_metric_r2),
                potential=lambda y: 0.5 * y[1],
                dissipation=lambda y, yd: -0.5 * yd,
                weight=_weight_r2,
            ),
        ]
        return M, ts
    if name == "S2-robot":
        M = manifolds.Sphere(2)
        incl = maps.FunctionMap(lambda x: x, manifolds.Euclidean(3), 3)
        ts = [
            tasks.Attractor(
                maps.DistanceToPoint(np.array([1.0, -1.0, -1.0]) / np.sqrt(3)),
                potential=lambda y: y[0] ** 2,
            ),
            tasks.Damping(incl, gain=3.0),
            tasks.Task(
                incl,
                metric=tasks.FunctionMetric(lambda y: jnp.eye(3) * (2 + y[2])),
                potential=lambda y: y[0],
            ),
        ]
        return M, ts
    if name == "S1":
        M = manifolds.Sphere(1)
        ts = [
            tasks.Damping(maps.Identity(M), gain=2.0),
            tasks.Attractor(
                maps.DistanceToPoint(np.array([np.cos(1.0), np.sin(1.0)])),
                potential=lambda y: y[0] ** 2,
            ),
            tasks.Task(
                maps.Identity(M),
                metric=tasks.FunctionMetric(lambda y: jnp.eye(2) * (2.0 + y[0])),
                potential=lambda y: y[1] ** 2,
                dissipation=lambda y, yd: -0.3 * yd,
            ),
        ]
        return M, ts
    M = manifolds.SO3()
    body_z = maps.FunctionMap(lambda y: y.reshape(3, 3)[:, 2], manifolds.Euclidean(3), 9)
    ts = [
        tasks.Attractor(maps.Identity(M), potential=lambda y: jnp.sum((y - G_SO3) ** 2)),
        tasks.Damping(maps.Identity(M), gain=2.0),
        # (a non-constant metric on a curved N is covered by the S1 scene: the base policy's
        # pulled-back SO(3) version takes ~20 s to compile)
        # Euclidean task manifold: any weight reduces exactly
        tasks.Task(body_z, potential=lambda z: z[2], weight=lambda y, yd: jnp.diag(1 + yd**2)),
    ]
    return M, ts


def _random_state(M, rng):
    if isinstance(M, manifolds.Euclidean):
        return 2 * rng.normal(size=M.n), rng.normal(size=M.n)
    if isinstance(M, manifolds.Sphere):
        x = rng.normal(size=M.n + 1)
        x /= np.linalg.norm(x)
        v = rng.normal(size=M.n + 1)
        return x, v - (v @ x) * x
    R = np.asarray(so3_exp(jnp.asarray(rng.normal(size=3))))
    return R.reshape(9), (R @ hat(rng.normal(size=3))).reshape(9)


@pytest.mark.parametrize(
    "name",
    # R2 (flat: the least curved case of the other three) behind -m slow, for the budget
    [pytest.param("R2", marks=pytest.mark.slow), "S2-robot", "S1", "SO3"],
)
def test_reduction_to_base_policy(name):
    M, ts = _scene(name)
    base = pbds.Policy(M, ts)
    tb = TangentPolicy(M, [lift(t) for t in ts])
    rng = np.random.default_rng(11)
    done = 0
    while done < 8:  # one forced chart (one compilation), states well inside it
        x, v = _random_state(M, rng)
        if float(M.chart_margin(0, jnp.asarray(x))) < 0.3:
            continue
        a0 = base.acceleration(x, v, chart=0)
        a1 = tb.acceleration(x, v, chart=0)
        assert np.linalg.norm(a1 - a0) <= 1e-10 * np.linalg.norm(a0)
        done += 1
    # the lifted tasks have no "mass" term (compiled: op by op, ~100 small programs)
    q, qd = M.tangent_to_chart(0, jnp.asarray(x), jnp.asarray(v))
    xi_v = jax.jit(lambda q, qd: [terms["xi_v"] for terms in tb.task_terms(0, q, qd)])(q, qd)
    assert len(xi_v) == len(ts)
    for xi in xi_v:
        assert float(jnp.max(jnp.abs(xi))) == 0.0


def test_reduction_needs_a_metric_weight_on_curved_task_manifolds():
    """Documented limit of ``lift``: on S^1 with a weight that is not the metric, Appx. D's
    ambient least squares and the base policy's tangent least squares differ."""
    C = manifolds.Sphere(1)
    ts = [
        tasks.Damping(maps.Identity(C), gain=2.0),
        tasks.Task(
            maps.Identity(C),
            potential=lambda y: y[1] ** 2,
            metric=tasks.FunctionMetric(lambda y: jnp.eye(2) * (2.0 + y[0])),
            weight=lambda y, yd: jnp.diag(jnp.array([1.0, 3.0])),
        ),
    ]
    x = np.array([np.cos(0.7), np.sin(0.7)])
    v = 0.5 * np.array([-np.sin(0.7), np.cos(0.7)])
    a0 = pbds.Policy(C, ts).acceleration(x, v)
    a1 = TangentPolicy(C, ts).acceleration(x, v)
    assert np.linalg.norm(a1 - a0) > 1e-4 * np.linalg.norm(a0)


# -- 4. Chart consistency with velocity-dependent metrics -------------------------------------
def _pos_part(x, xd):
    return jnp.eye(x.size) * (1.0 + 0.2 * xd @ xd) + 0.1 * jnp.outer(x, x)


def _xcoord_metric(x, xd):
    g = 1.0 + 0.5 * xd[0] ** 2 + 0.2 * x[0]
    return jnp.array([[g, 0.1 * xd[0]], [0.1 * xd[0], 1.0]])


CIRCLE = manifolds.Sphere(1)
CIRCLE_POLICY = TangentPolicy(
    CIRCLE,
    [
        TangentTask(maps.Identity(CIRCLE), VelocityBarrierMetric(4.0, (1.0, 2.0)), weight=1.0),
        TangentTask(
            maps.Identity(CIRCLE),
            FunctionTangentMetric(coupled_metric),
            potential=lambda y: y[1] ** 2,
            dissipation=lambda y, yd: -0.4 * yd,
        ),
        TangentTask(
            maps.FunctionMap(lambda x: x[:1], manifolds.Euclidean(1), 2),
            FunctionTangentMetric(_xcoord_metric),
            potential=lambda y: 0.5 * y[0] ** 2,
        ),
        tasks.Attractor(
            maps.DistanceToPoint(np.array([np.cos(2.0), np.sin(2.0)])),
            potential=lambda y: y[0] ** 2,
        ),
    ],
)

ROT = manifolds.SO3()
BODY_Z = maps.FunctionMap(lambda y: y.reshape(3, 3)[:, 2], manifolds.Euclidean(3), 9)
SO3_POLICY = TangentPolicy(
    ROT,
    [
        TangentTask(maps.Identity(ROT), VelocityBarrierMetric(8.0, (1.0, 1.0)), weight=1.0),
        TangentTask(
            maps.Identity(ROT),
            potential=lambda y: jnp.sum((y - G_SO3) ** 2),
            dissipation=lambda y, yd: -2.0 * yd,
        ),
        TangentTask(
            maps.Identity(ROT), FunctionTangentMetric(coupled_metric), potential=lambda y: y[1]
        ),
        TangentTask(
            BODY_Z,
            FunctionTangentMetric(coupled_metric),
            potential=lambda z: z[2],
            weight=lambda y, yd: jnp.eye(3) + 0.3 * jnp.outer(yd, yd),
        ),
    ],
)


def _chart_fn(policy):
    return jax.jit(lambda x, v, c: policy.embedding_acceleration(x, v, c))


CIRCLE_FN = _chart_fn(CIRCLE_POLICY)
SO3_FN = _chart_fn(SO3_POLICY)


def _consistent(fn, M, x, v):
    charts = [k for k in range(M.num_charts) if float(M.chart_margin(k, jnp.asarray(x))) >= 0.1]
    assume(len(charts) >= 2)
    out = []
    for c in charts:
        a, cond = fn(jnp.asarray(x), jnp.asarray(v), jnp.asarray(c, jnp.int32))
        assert float(cond) > 1e-10
        out.append(np.asarray(a))
    for a in out[1:]:
        assert np.linalg.norm(a - out[0]) <= 1e-9 * (1 + np.linalg.norm(out[0]))
    return out[0]


@SETTINGS
@given(t=st.floats(-np.pi, np.pi), w=st.floats(-3.0, 3.0))
def test_chart_consistency_circle(t, w):
    x = np.array([np.cos(t), np.sin(t)])
    v = w * np.array([-np.sin(t), np.cos(t)])
    a = _consistent(CIRCLE_FN, CIRCLE, x, v)
    assert abs(x @ a + v @ v) <= 1e-9 * (1 + np.linalg.norm(a))  # stays on S^1


@SETTINGS
@given(p=vec3, w=vec3)
def test_chart_consistency_so3(p, w):
    R = np.asarray(so3_exp(jnp.asarray(3.0 * p)))
    x, v = R.reshape(9), (R @ hat(2.0 * w)).reshape(9)
    a = _consistent(SO3_FN, ROT, x, v)
    # a is the second derivative of a rotation curve: R^T a - (R^T v)^2 is skew
    Om = R.T @ v.reshape(3, 3)
    A = R.T @ a.reshape(3, 3) - Om @ Om
    assert np.linalg.norm(A + A.T) <= 1e-9 * (1 + np.linalg.norm(a))


# -- 5. Refusals and validation -----------------------------------------------------------------
def test_sphere2_is_refused():
    S2 = manifolds.Sphere(2)
    with pytest.raises(pbds.DomainError, match="not parallelizable"):
        TangentTask(maps.Identity(S2))
    with pytest.raises(pbds.DomainError, match="parallelizable"):
        lift(tasks.Damping(maps.Identity(S2), gain=1.0))
    with pytest.raises(pbds.DomainError, match="parallelizable"):
        TangentPolicy(S2, [tasks.Damping(maps.Identity(S2), gain=1.0)])
    with pytest.raises(pbds.DomainError):
        TangentTask(maps.Identity(manifolds.Sphere(4)))
    for N in (
        manifolds.Euclidean(3),
        manifolds.Sphere(1),
        manifolds.Sphere(3),
        manifolds.SO3(),
        manifolds.Product(manifolds.Sphere(1), manifolds.Euclidean(1)),
        manifolds.Product(S2, manifolds.Euclidean(1)),
    ):  # S^2 x R is parallelizable
        assert tangent.is_parallelizable(N)
    assert not tangent.is_parallelizable(manifolds.Product(S2, S2))


def test_validation_errors():
    R = manifolds.Euclidean(2)
    with pytest.raises(pbds.DomainError, match="own weight"):
        TangentTask(maps.Identity(R), VelocityBarrierMetric(1.0))
    bad = TangentPolicy(R, [TangentTask(maps.Identity(R), lambda x, xd: jnp.eye(2))])
    with pytest.raises(pbds.ShapeError):
        bad.acceleration([0.0, 0.0], [0.0, 0.0])
    off = TangentPolicy(R, [TangentTask(maps.Identity(R), potential=lambda y: y @ y, weight=0.0)])
    with pytest.raises(pbds.IllPosedPolicyError):
        off.acceleration([1.0, 0.0], [0.0, 0.0])
    C = manifolds.Sphere(1)
    with pytest.raises(pbds.DomainError, match="chart coordinates"):
        lift(
            tasks.Task(maps.Identity(C), metric=tasks.FunctionMetric(lambda y: jnp.eye(1), "chart"))
        )


def test_rollout_keeps_the_velocity_limit_on_the_circle():
    """pbds.rollout runs tangent policies; a strong pull cannot break the speed barrier."""
    goal = np.array([-1.0, 0.0])
    policy = TangentPolicy(
        CIRCLE,
        [
            TangentTask(maps.Identity(CIRCLE), VelocityBarrierMetric(1.0, (1.0, 1.0)), weight=1.0),
            tasks.Attractor(
                maps.DistanceToPoint(goal),
                potential=lambda y: 20.0 * y[0] ** 2,
                dissipation=lambda y, yd: -1.0 * yd,
            ),
        ],
    )
    traj = pbds.rollout(policy, [np.cos(0.3), np.sin(0.3)], [0.0, 0.0], 6.0, 0.005)
    speed = np.linalg.norm(traj.v, axis=1)
    assert speed.max() < 1.0
    assert speed.max() > 0.8  # the pull does drive it close to the limit
    assert np.all(np.abs(np.linalg.norm(traj.x, axis=1) - 1) < 1e-6)


# -- 6. The Sec. IV-B demonstration --------------------------------------------------------------
def test_velocity_metrics_demo(tmp_path):
    from pbds.demos import velocity_metrics as vm

    p = vm.Params(dt=0.01)
    res = vm.run(tmp_path, p)
    tb, base = res["tangent"], res["base"]
    # the velocity barrier keeps the limit, also under a 30x stiffer attractor
    assert tb["peak_speed"] < p.vmax and tb["stress_peak_speed"] < p.vmax
    assert base["peak_speed"] < p.vmax  # the toggled weight holds it in the nominal scene
    assert tb["speed_at_switch"] > 0.8 * p.vmax and base["speed_at_switch"] > 0.8 * p.vmax
    # the inflated mass: reversal measurably slower than with the base PBDS design
    assert tb["mass_at_switch"] > 50 * base["mass_at_switch"]
    assert tb["time_to_stop"] > 3 * base["time_to_stop"]
    assert tb["time_to_reverse"] > 3 * base["time_to_reverse"]
    assert tb["overshoot"] > 1.0 > base["overshoot"]
    # both reach the goal
    assert base["final_error"] < 1e-3 and tb["final_error"] < 0.05
    assert (tmp_path / "velocity_metrics.png").stat().st_size > 10_000
    table = vm.format_table(res)
    assert "time to stop" in table and "peak speed" in table
