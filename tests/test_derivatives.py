"""Acceptance 4: Christoffel symbols and J-dot q-dot against finite differences; the sign of
Xi; tree (forward and pull-up, eq. 16-19) against the flat policy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import manifolds, maps, tasks
from pbds.policy import push_jet
from pbds.tasks.components import christoffel, geodesic_term
from pbds.tree import pullup_acceleration

RNG = np.random.default_rng(0)


def metric_2d(y):
    return jnp.array([[2.0 + jnp.sin(y[0]), 0.3 * y[1]], [0.3 * y[1], 1.0 + y[0] ** 2]])


def christoffel_fd(g_fn, y, h=1e-5):
    """Gamma^k_ij from central differences of the metric (numpy)."""
    n = len(y)
    dg = np.zeros((n, n, n))  # dg[a, b, c] = d_c g_ab
    for c in range(n):
        e = np.zeros(n)
        e[c] = h
        dg[:, :, c] = (np.asarray(g_fn(y + e)) - np.asarray(g_fn(y - e))) / (2 * h)
    ginv = np.linalg.inv(np.asarray(g_fn(y)))
    first = 0.5 * (
        np.einsum("jhi->hij", dg) + np.einsum("ihj->hij", dg) - np.einsum("ijh->hij", dg)
    )
    return np.einsum("kh,hij->kij", ginv, first)


# compiled once for every seed (op by op, the first seed took ~70 small programs)
_christoffel_2d = jax.jit(lambda y: christoffel(metric_2d, y))
_geodesic_2d = jax.jit(lambda y, ydot: geodesic_term(metric_2d, y, ydot))


@pytest.mark.parametrize("seed", range(5))
def test_christoffel_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    y = rng.normal(size=2)
    G = np.asarray(_christoffel_2d(jnp.asarray(y)))
    np.testing.assert_allclose(G, christoffel_fd(jax.jit(metric_2d), y), atol=1e-8)
    assert np.allclose(G, np.swapaxes(G, 1, 2))  # torsion-free: symmetric in i, j
    ydot = rng.normal(size=2)
    contracted = np.einsum("kij,i,j->k", G, ydot, ydot)
    np.testing.assert_allclose(
        np.asarray(_geodesic_2d(jnp.asarray(y), jnp.asarray(ydot))),
        contracted,
        rtol=1e-10,
        atol=1e-12,
    )


def test_barrier_christoffel_in_log_form():
    """Gamma = 1/2 d(log g)/dx = -a / (2 x^(b+1)) for g = exp(a / (b x^b)), finite at tiny x."""
    m = tasks.BarrierMetric(2.0, 2.0)
    for x in (0.5, 0.1):
        gfn = lambda y: jnp.exp(2.0 / (2.0 * y[0] ** 2)).reshape(1, 1)  # noqa: E731
        fd = christoffel_fd(gfn, np.array([x]), h=1e-7)[0, 0, 0]
        np.testing.assert_allclose(
            float(m.geodesic(jnp.array([x]), jnp.array([1.0]))[0]), fd, rtol=1e-5
        )
    tiny = m.geodesic(jnp.array([1e-4]), jnp.array([1.0]))
    np.testing.assert_allclose(float(tiny[0]), -1.0 / 1e-12, rtol=1e-12)
    assert np.isfinite(float(m.log_metric(jnp.array([1e-6]))))


def test_pulled_back_round_metric_geodesic_matches_generic():
    """Constant ambient metric shortcut (Gamma = g^-1 J^T gbar D^2 psi) == autodiff Gamma."""
    S2 = manifolds.Sphere(2)
    task = tasks.Damping(maps.Identity(S2), gain=1.0)
    for chart in (0, 1):
        _, _, geodesic, _ = task._chart_metric(chart)
        matrix = task._chart_metric(chart)[0]
        y, yd = jnp.asarray(RNG.normal(size=2)), jnp.asarray(RNG.normal(size=2))
        # both in one compiled program (op by op: ~50 small programs per chart)
        both = jax.jit(lambda y, yd: (geodesic(y, yd), geodesic_term(matrix, y, yd)))
        shortcut, generic = both(y, yd)
        np.testing.assert_allclose(np.asarray(shortcut), np.asarray(generic), rtol=1e-9)


def _sphere_state():
    x = np.array([0.3, -0.5, 0.8])
    x /= np.linalg.norm(x)
    v = np.array([1.0, 0.4, -0.2])
    v -= (v @ x) * x
    return x, v


def test_extrinsic_round_metric_gives_geodesics():
    """Automatic task chart: the round-metric damping task takes the extrinsic shortcut
    (``Task.extrinsic``, no Christoffel term), so this checks that shortcut, not the sign of
    Xi (``test_xi_sign_gives_geodesics`` does)."""
    S2 = manifolds.Sphere(2)
    task = tasks.Damping(maps.Identity(S2), gain=tasks.LinearDamping(0.0))
    assert task.extrinsic
    policy = pbds.Policy(S2, [task])
    x, v = _sphere_state()
    for chart in ("north", "south"):
        a = policy.acceleration(x, v, chart=chart)
        np.testing.assert_allclose(a, -(v @ v) * x, atol=1e-12)


@pytest.mark.parametrize("task_chart", [0, 1], ids=["task_north", "task_south"])
@pytest.mark.parametrize("robot_chart", ["north", "south"])
def test_xi_sign_gives_geodesics(robot_chart, task_chart):
    """The sign of Xi (eq. 8, derived form -(Jdot + Xi) qd): with only the round-metric task
    on S^2 and no forces, forced through a stereographic chart of the task (``task_charts``,
    so ``Task.terms`` and its Christoffel term Gamma(ydot, ydot) are used, not the extrinsic
    shortcut), the policy is the geodesic flow: a great circle, a = -|v|^2 x in R^3. With
    eq. 8's printed sign (+Gamma) the result depends on the task chart and misses -|v|^2 x by
    up to 6.3 (task chart north) and 0.66 (south) here, measured by flipping the source."""
    S2 = manifolds.Sphere(2)
    policy = pbds.Policy(S2, [tasks.Damping(maps.Identity(S2), gain=tasks.LinearDamping(0.0))])
    x, v = _sphere_state()
    # the chart path's Christoffel term is far from zero here, so a sign error shows
    y, ydot = S2.tangent_to_chart(task_chart, jnp.asarray(x), jnp.asarray(v))
    gamma = policy.tasks[0]._chart_metric(task_chart)[2](y, ydot)
    assert np.linalg.norm(np.asarray(gamma)) > 0.1
    a = policy.acceleration(x, v, chart=robot_chart, task_charts=(task_chart,))
    np.testing.assert_allclose(a, -(v @ v) * x, atol=1e-12)


def polar_metric(y):
    """The Euclidean metric of the plane in polar coordinates y = (r, theta)."""
    return jnp.diag(jnp.array([1.0, y[0] ** 2]))


def test_xi_sign_polar_metric_gives_straight_lines():
    """The sign of Xi with a non-constant metric (Christoffel symbols by autodiff,
    ``geodesic_term``): on R^2 with coordinates q = (r, theta) and the task metric
    diag(1, r^2), the geodesics are straight lines of the plane, so with no forces qdd must be
    the second derivative of (|p + t u|, atan2) along a Cartesian straight line p + t u,
    computed here without any Christoffel symbol (r'' = r theta'^2, theta'' = -2 r' theta' / r).
    The printed sign of eq. 8 gives exactly -qdd.
    """
    R2 = manifolds.Euclidean(2)
    task = tasks.Task(maps.Identity(R2), metric=polar_metric)
    assert not task.extrinsic
    policy = pbds.Policy(R2, [task])
    q = np.array([1.3, 0.4])
    qd = np.array([-0.7, 0.9])
    p = q[0] * np.array([np.cos(q[1]), np.sin(q[1])])
    u = qd[0] * np.array([np.cos(q[1]), np.sin(q[1])]) + q[0] * qd[1] * np.array(
        [-np.sin(q[1]), np.cos(q[1])]
    )

    def polar_along_line(t):
        z = jnp.asarray(p) + t * jnp.asarray(u)
        return jnp.stack([jnp.linalg.norm(z), jnp.arctan2(z[1], z[0])])

    velocity = lambda t: jax.jvp(polar_along_line, (t,), (1.0,))[1]  # noqa: E731
    np.testing.assert_allclose(np.asarray(velocity(0.0)), qd, rtol=1e-14)
    expected = np.asarray(jax.jvp(velocity, (0.0,), (1.0,))[1])
    np.testing.assert_allclose(expected, [q[0] * qd[1] ** 2, -2 * qd[0] * qd[1] / q[0]], rtol=1e-14)
    np.testing.assert_allclose(policy.acceleration(q, qd), expected, rtol=1e-12)


def _fd_jdot(f, q, qd, h=1e-6):
    """Jdot qd = d/dt (J(q + t qd) qd) by central differences of the Jacobian."""
    J = jax.jacfwd(f)
    return (np.asarray(J(q + h * qd) @ qd) - np.asarray(J(q - h * qd) @ qd)) / (2 * h)


@pytest.mark.parametrize(
    "fmap",
    [
        maps.DistanceToPoint(np.array([0.2, -0.1, 0.4])),
        maps.DistanceToSphere(np.array([0.2, -0.1, 0.4]), 0.1),
        maps.DistanceToBox(np.array([0.5, 0.0, 0.1]), np.array([0.2, 0.1, 0.3]), rounding=0.05),
        maps.AngularPositionAroundPoint(np.array([0.1, 0.2, -0.3])),
        maps.DistanceToSegment(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0]), 0.05),
    ],
    ids=["point", "sphere", "box", "angular", "segment"],
)
def test_jet_jdot_qdot_matches_finite_differences(fmap):
    q = jnp.asarray(RNG.normal(size=3))
    qd = jnp.asarray(RNG.normal(size=3))
    jet = (q, qd, jnp.zeros(3), jnp.eye(3))
    _, ydot, k, J = push_jet(fmap, jet)
    np.testing.assert_allclose(np.asarray(J), np.asarray(jax.jacfwd(fmap)(q)), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(ydot), np.asarray(J @ qd), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(k), _fd_jdot(fmap, q, qd), rtol=1e-5, atol=1e-7)


def test_jet_through_chart_of_sphere():
    """Jdot qd through the stereographic chart of S^2 (the robot's root edge)."""
    S2 = manifolds.Sphere(2)
    f = lambda p: S2.chart_to_embedding(0, p)  # noqa: E731
    q, qd = jnp.array([0.3, -0.7]), jnp.array([0.5, 0.2])
    _, _, k, _ = push_jet(f, (q, qd, jnp.zeros(2), jnp.eye(2)))
    np.testing.assert_allclose(np.asarray(k), _fd_jdot(f, q, qd), rtol=1e-6, atol=1e-8)


def _random_tree(rng):
    """A 3-level tree on R^3 with a nonlinear intermediate map feeding several leaf types."""
    M = manifolds.Euclidean(3)
    A = rng.normal(size=(4, 3))

    def warp(x):
        return jnp.concatenate([jnp.tanh(A[:3] @ x), jnp.sin(A[3:] @ x)])

    inner = maps.FunctionMap(warp, 4, domain_dim=3)
    c = rng.normal(size=(5, 3))
    leaves_on_node = [
        tasks.Attractor(maps.DistanceToPoint(rng.normal(size=3)), potential=_square),
        tasks.Obstacle(
            maps.DistanceToSphere(c * 3.0, 0.2), barrier=(1.0, 2.0), weight="smooth", beta=5.0
        ),
        tasks.Damping(maps.Identity(manifolds.Euclidean(3)), gain=2.0),
    ]
    proj = maps.FunctionMap(lambda y: y[:3], 3, domain_dim=4)
    node_children = [
        maps_task(proj, leaf) for leaf in leaves_on_node
    ]  # leaves see R^3 via a projection of the 4-D node
    deep = pbds.Node(proj, [tasks.Damping(maps.Identity(manifolds.Euclidean(3)), gain=0.7)])
    tree_children = [
        tasks.Damping(maps.Identity(M), gain=1.0),
        pbds.Node(inner, [*node_children, deep]),
    ]
    flat_children = [
        tasks.Damping(maps.Identity(M), gain=1.0),
        *[_composed(t, inner) for t in node_children],
        _composed(_composed(deep.children[0], proj), inner),
    ]
    return M, tree_children, flat_children


def _square(y):
    return y[0] ** 2


def maps_task(inner_map, task):
    """The same task seen through an extra map (a leaf whose map is composed)."""
    return _composed(task, inner_map)


def _composed(task, inner_map):
    return pbds.tasks.Task(
        maps.compose(task.map, inner_map),
        task.metric,
        task.potential,
        task.dissipation,
        task.weight,
        task.name,
    )


@pytest.mark.parametrize("seed", range(4))
def test_tree_equals_flat(seed):
    rng = np.random.default_rng(seed)
    M, tree_children, flat_children = _random_tree(rng)
    tree = pbds.TaskTree(M, tree_children)
    flat = pbds.Policy(M, flat_children)
    pull = jax.jit(lambda q, qd: pullup_acceleration(tree, 0, q, qd)[0])  # one compile
    for _ in range(3):
        x, v = rng.normal(size=3), rng.normal(size=3)
        a_tree = tree.acceleration(x, v)
        a_flat = flat.acceleration(x, v)
        np.testing.assert_allclose(a_tree, a_flat, rtol=1e-10, atol=1e-12)
        a_pull = pull(jnp.asarray(x), jnp.asarray(v))
        np.testing.assert_allclose(np.asarray(a_pull), a_flat, rtol=1e-10, atol=1e-12)


def test_pullup_on_sphere_equals_forward():
    """Eq. 16-19 on a non-Euclidean root (the chart is the root's edge) == forward policy."""
    from helpers import policy_5c

    policy = policy_5c()
    S2 = policy.manifold
    x = np.array([0.2, 0.9, -0.3])
    x /= np.linalg.norm(x)
    v = np.array([-0.5, 0.1, 0.2])
    v -= (v @ x) * x

    # both charts, both evaluations in one compiled program (op by op: ~150 small programs)
    @jax.jit
    def both(x, v):
        out = []
        for chart in (0, 1):
            q, qd = S2.tangent_to_chart(chart, x, v)
            a_fwd, _ = policy.chart_acceleration(chart, q, qd)
            a_pull, _ = pullup_acceleration(policy, chart, q, qd)
            out.append((a_pull, a_fwd))
        return out

    for a_pull, a_fwd in both(jnp.asarray(x), jnp.asarray(v)):
        np.testing.assert_allclose(np.asarray(a_pull), np.asarray(a_fwd), rtol=1e-10)


def test_policy_equals_hand_computed_eq7():
    """One-dimensional check of eq. 7-8 by hand: two tasks on R."""
    M = manifolds.Euclidean(1)
    policy = pbds.Policy(
        M,
        [
            tasks.Attractor(maps.Identity(M), potential=lambda y: 3.0 * y[0] ** 2),
            tasks.Damping(maps.Identity(M), gain=2.0),
        ],
    )
    x, v = np.array([0.5]), np.array([-0.2])
    # qdd = (1 * (-6 x) + 1 * (-2 v)) / (1 + 1)
    np.testing.assert_allclose(policy.acceleration(x, v), [(-6 * 0.5 + 0.4) / 2], rtol=1e-14)
