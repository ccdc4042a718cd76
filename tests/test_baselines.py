"""Baselines: RMPflow (GDS/RMP) against hand-computed RMPs, APF, and the Fig. 5 consistency test."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import manifolds, maps, tasks
from pbds.baselines import APF, GDSMetric, RMPflow, consistency, fig5_start, fig5_tasks
from pbds.errors import DomainError

R2 = manifolds.Euclidean(2)
S2 = manifolds.Sphere(2)


def _square(y):
    return y[0] ** 2


# -- RMPflow against a hand computation on R^2 ----------------------------------------------
GOAL = np.array([3.0, 1.0])
C_TASK = np.array([0.5, -0.5])
OBS_C, OBS_R = np.array([0.0, 0.0]), 1.0


def _velocity_metric(y, yd):
    return jnp.diag(jnp.array([1.0 + y[0] ** 2 + yd[1] ** 2, 2.0 + (y[1] * yd[0]) ** 2]))


def _rmp_tasks(barrier=(1.0, 2.0)):
    return [
        tasks.Attractor(maps.DistanceToPoint(GOAL, smoothing=0.0), potential=_square),
        tasks.Damping(maps.Identity(R2), gain=3.0),
        tasks.Task(
            maps.Identity(R2),
            metric=GDSMetric(_velocity_metric),
            potential=lambda y: 0.5 * jnp.sum((y - C_TASK) ** 2),
        ),
        # eq. 13's weight (the RMP written out below; RMPflow folds a weight into its metric)
        tasks.Obstacle(
            maps.DistanceToSphere(OBS_C, OBS_R), barrier=barrier, beta=np.inf, stiffness=np.inf
        ),
    ]


def _hand_rmp(q, v, a=1.0, b=2.0):
    """sum J^T M J and sum J^T (f - M Jdot v) written out by hand (numpy)."""
    Ms, fs = [], []
    # attractor on d = |q - g|, G = 1, Phi = d^2
    d = np.linalg.norm(q - GOAL)
    u = (q - GOAL) / d
    jdot = (v @ v - (u @ v) ** 2) / d
    Ms.append(np.outer(u, u))
    fs.append(u * (-2.0 * d - jdot))
    # damping on R^2: G = I, F = -3 v
    Ms.append(np.eye(2))
    fs.append(-3.0 * v)
    # velocity-dependent metric on R^2 (identity map): G = diag(1 + y0^2 + yd1^2, 2 + (y1 yd0)^2)
    y, yd = q, v
    G = np.diag([1 + y[0] ** 2 + yd[1] ** 2, 2 + (y[1] * yd[0]) ** 2])
    Xi = np.array([[0.0, yd[0] * yd[1]], [y[1] ** 2 * yd[0] * yd[1], 0.0]])
    xi = np.array([y[0] * yd[0] ** 2, y[1] * yd[0] ** 2 * yd[1] ** 2])
    Ms.append(G + Xi)
    fs.append(-(y - C_TASK) - xi)
    # barrier on x = |q - c| - r, G = exp(a / (b x^b)) while approaching, xi = 1/2 G' xdot^2
    rho = np.linalg.norm(q - OBS_C)
    n = (q - OBS_C) / rho
    x, xd = rho - OBS_R, n @ v
    if xd < 0:
        g = np.exp(a / (b * x**b))
        dg = g * (-a / x ** (b + 1))
        kdot = (v @ v - xd**2) / rho
        Ms.append(g * np.outer(n, n))
        fs.append(n * (-0.5 * dg * xd**2 - g * kdot))
    return sum(Ms), sum(fs)


@pytest.mark.parametrize(
    "q, v",
    [
        ((1.4, 0.6), (-0.7, -0.2)),  # approaching the obstacle: barrier on
        ((1.5, -0.9), (0.4, 0.3)),  # receding: barrier off
        ((-0.9, 1.6), (0.2, -1.1)),
    ],
)
def test_rmpflow_matches_hand_computed_rmp(q, v):
    q, v = np.array(q), np.array(v)
    M, f = _hand_rmp(q, v)
    expected = np.linalg.solve(M, f)
    got = RMPflow(R2, _rmp_tasks()).acceleration(q, v)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_rmpflow_xi_is_not_pbds_geodesic_term():
    # With velocity-independent metrics and no barrier, the RMP of an identity-metric task set is
    # a plain force balance; PBDS and RMPflow then agree on R^2.
    ts = _rmp_tasks()[:2]
    q, v = np.array([1.0, 2.0]), np.array([0.3, -0.4])
    np.testing.assert_allclose(
        RMPflow(R2, ts).acceleration(q, v), pbds.Policy(R2, ts).acceleration(q, v), atol=1e-12
    )


def test_rmpflow_heavy_barrier_stays_finite_and_acts_as_constraint():
    # barrier (20, 2) at distance 0.1: g = e^1000 overflows float64.
    q = OBS_C + (OBS_R + 0.1) * np.array([np.cos(0.3), np.sin(0.3)])
    n = (q - OBS_C) / np.linalg.norm(q - OBS_C)
    t = np.array([-n[1], n[0]])
    v = -0.5 * n + 0.8 * t
    a = RMPflow(R2, _rmp_tasks(barrier=(20.0, 2.0))).acceleration(q, v)
    assert np.all(np.isfinite(a))
    # The heavy task's own GDS acceleration (xddot = -1/2 l' xdot^2) is met exactly.
    rho = np.linalg.norm(q - OBS_C)
    kdot = (v @ v - (n @ v) ** 2) / rho
    xdd = n @ a + kdot
    assert xdd == pytest.approx(-0.5 * (-20.0 / 0.1**3) * 0.25, rel=1e-8)


def test_rmpflow_log_form_barrier_equals_dense_gds():
    # The same obstacle as a plain velocity-dependent GDS metric w(xdot) exp(1/(2 x^2)).
    dmap = maps.DistanceToSphere(np.array([[0.0, 0.0], [2.0, -1.5]]), np.array([1.0, 0.5]))
    weight = tasks.SmoothToggleWeight(jnp.asarray(np.inf), jnp.asarray(0.5), jnp.asarray(0.1))

    def dense(y, yd):
        return (weight(y, yd)[0, 0] * jnp.exp(1.0 / (2 * y[0] ** 2))).reshape(1, 1)

    base = _rmp_tasks()[:2]
    log_form = RMPflow(R2, [*base, tasks.Obstacle(dmap, barrier=(1.0, 2.0), weight=weight)])
    plain = RMPflow(R2, [*base, tasks.Task(dmap, metric=GDSMetric(dense))])
    for q, v in [((1.3, 0.4), (-0.2, -0.1)), ((1.5, -0.5), (-1.0, 0.3))]:
        np.testing.assert_allclose(
            log_form.acceleration(q, v), plain.acceleration(q, v), rtol=1e-10, atol=1e-12
        )


def test_rmpflow_refuses_unrepresentable_weights():
    with pytest.raises(DomainError):
        RMPflow(R2, [tasks.Damping(maps.Identity(R2), weight=np.diag([1.0, 2.0]))])


def test_gds_metric_is_refused_by_pbds():
    with pytest.raises(DomainError):
        pbds.Policy(R2, _rmp_tasks()[1:3]).acceleration(np.ones(2), np.ones(2))


def test_tangent_bundle_metric_on_s2():
    # Damping metric identity of R^3 in a stereographic chart: g^v = Jpsi^T Jpsi + Jav^T Jav.
    from pbds.baselines.rmpflow import _gds_metric_fn

    damping = fig5_tasks()[1]
    p, pd = np.array([0.3, -0.2]), np.array([0.5, 0.1])
    G = np.asarray(jax.jit(_gds_metric_fn(damping, 0))(p, pd))

    def jpsi(z):  # Jacobian of the north-pole chart's inverse, written out
        s = z @ z
        x = np.concatenate([2 * z, [s - 1]]) / (1 + s)
        return (np.vstack([2 * np.eye(2), 2 * z[None]]) - np.outer(x, 2 * z)) / (1 + s)

    h = 1e-6
    Jav = np.stack([(jpsi(p + h * e) - jpsi(p - h * e)) @ pd / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(G, jpsi(p).T @ jpsi(p) + Jav.T @ Jav, rtol=1e-7)
    # Its curvature matrix Xi_G = 1/2 sum_i pd_i d_pd g_i is symmetric (so the transposed
    # convention of other implementations gives the same policy here).
    dGdv = np.asarray(jax.jit(jax.jacfwd(_gds_metric_fn(damping, 0), argnums=1))(p, pd))
    Xi = 0.5 * np.einsum("jik,i->jk", dGdv, pd)
    np.testing.assert_allclose(Xi, Xi.T, atol=1e-12)
    assert np.abs(Xi).max() > 1e-3


def test_rmpflow_depends_on_the_chart():
    x0, v0 = fig5_start()
    rmp = RMPflow(S2, fig5_tasks())
    a_n, a_s = rmp.acceleration(x0, v0, chart="north"), rmp.acceleration(x0, v0, chart="south")
    assert np.linalg.norm(a_n - a_s) > 1.0
    # a fixed task chart for both robot charts: RMPflow is invariant to the robot's own chart
    a_ns = rmp.acceleration(x0, v0, chart="north", task_charts="south")
    np.testing.assert_allclose(a_ns, a_s, atol=1e-9)


# -- Fig. 5 consistency ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def fig5_results():
    return {k: consistency(k) for k in ("pbds", "rmpflow")}


def test_consistency_pbds(fig5_results):
    res = fig5_results["pbds"]
    assert len(res["trajectories"]["switch"]) == 1500
    assert res["summed_distance"] < 1e-4
    assert max(res["final_error"].values()) < 5e-2


def test_consistency_rmpflow(fig5_results):
    res = fig5_results["rmpflow"]
    assert res["summed_distance"] > 1e3
    # ... although each chart scheme still ends at the goal.
    assert max(res["final_error"].values()) < 5e-2


def test_consistency_figures(fig5_results, tmp_path):
    from pbds.baselines.figures import consistency_figures

    paths = consistency_figures(tmp_path, fig5_results)
    for p in paths.values():
        assert p.exists() and p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- APF ------------------------------------------------------------------------------------
def test_apf_converges_without_obstacles():
    goal = np.array([3.0, -1.0])
    tr = pbds.rollout(APF(goal), np.array([-4.0, 2.0]), np.zeros(2), 30.0, 0.02)
    assert np.linalg.norm(tr.x[-1] - goal) < 1e-6
    assert np.all(np.diff(tr.V) <= 1e-12)  # mechanical energy never increases


def test_apf_start_inside_an_obstacle_is_a_constraint_error():
    """pbds.rollout refuses an APF start inside an obstacle with the library's error (the
    MotionBenchMaker runner met one: an AttributeError before APF had the policy interface)."""
    apf = APF.circles(GOAL, [[0.0, 0.0]], [1.0])
    with pytest.raises(pbds.ConstraintViolationError, match="start is not a valid state"):
        pbds.rollout(apf, np.array([0.2, 0.1]), np.zeros(2), 0.1, 0.01)


def test_apf_force_is_minus_gradient_of_potential():
    apf = APF.circles(GOAL, [[0.0, 0.0], [1.0, 2.5]], [1.0, 0.5])
    qs = jnp.array([[1.5, 0.3], [0.9, 1.7], [-2.0, -2.0]])
    force = jax.jit(jax.vmap(apf.force))(qs)
    grad = jax.jit(jax.vmap(jax.grad(apf.potential)))(qs)
    np.testing.assert_allclose(force, -grad, rtol=1e-12)


def test_apf_gets_stuck_in_a_local_minimum():
    # A cup of three overlapping circles open towards the start, the goal behind it.
    goal = np.array([3.0, 0.0])
    apf = APF.circles(goal, [[0.0, 0.0], [-0.7, 1.1], [-0.7, -1.1]], [0.8, 0.8, 0.8])
    tr = pbds.rollout(apf, np.array([-4.0, 0.3]), np.zeros(2), 30.0, 0.02)
    x = jnp.asarray(tr.x[-1])
    assert np.linalg.norm(x - goal) > 1.0
    assert np.linalg.norm(tr.v[-1]) < 1e-6
    # ... and the rest point is a strict local minimum of the APF potential.
    force, hess = jax.jit(lambda z: (apf.force(z), jax.hessian(apf.potential)(z)))(x)
    assert np.linalg.norm(force) < 1e-8
    assert np.linalg.eigvalsh(np.asarray(hess)).min() > 0
