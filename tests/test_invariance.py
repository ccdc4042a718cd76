"""Acceptance 3: the embedding-coordinate acceleration does not depend on the charts used."""

import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import pbds
from pbds import manifolds, maps, tasks
from pbds.manifolds import so3_exp

unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(unit, unit, unit).map(np.array)
# 12 examples per property (25 before), for the 10-minute `make test` budget: the tests are
# compile-bound (each new combination of tasks and forced charts is a new program), so the
# examples beyond the first few combinations cost a compile each
SETTINGS = settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)


def square0(y):
    return y[0] ** 2


def half_y1(y):
    return 0.5 * y[1]


def square1(y):
    return y[1] ** 2


def drag(y, ydot):
    return -0.5 * ydot


def sphere_metric(y):
    return jnp.eye(3) * (1.0 + y[0] ** 2) + 0.3 * jnp.outer(y, y)


def circle_metric(y):
    return jnp.eye(2) * (2.0 + y[0])


def body_z(y):
    return y.reshape(3, 3)[:, 2]


def toggle_weight(y, ydot):
    return jnp.eye(2) / (1.0 + y[1] ** 2)


G_SO3 = jnp.asarray(np.asarray(so3_exp(jnp.array([0.4, -1.1, 2.0]))).reshape(9))


def so3_potential(y):
    return jnp.sum((y - G_SO3) ** 2)


def _check(policy, x, v, robot_charts, leaf_chart_options):
    """Every combination of forced robot and task charts gives the same a (1e-9 (1 + |a|))."""
    M = policy.manifold
    for c in robot_charts:
        assume(float(M.chart_margin(M.chart_index(c), jnp.asarray(x))) > 0.1)
    results = []
    for c in robot_charts:
        for tc in leaf_chart_options:
            results.append(policy.acceleration(x, v, chart=c, task_charts=tc))
    a0 = results[0]
    for a in results[1:]:
        assert np.linalg.norm(a - a0) <= 1e-9 * (1 + np.linalg.norm(a0))
    return a0


def _leaf_options(policy, x, draws):
    """Forced task charts per leaf (None for Euclidean leaves), far from their singular sets."""
    leaves = policy.tasks
    opts = []
    for draw in draws:
        tc = []
        for task in leaves:
            N = task.manifold
            if N.is_euclidean or task.batch is not None:
                tc.append(None)
                continue
            y = jnp.asarray(_leaf_value(policy, task, x))
            choices = [k for k in range(N.num_charts) if float(N.chart_margin(k, y)) > 0.1]
            tc.append(choices[draw % len(choices)])
        opts.append(tuple(tc))
    return [None, *opts]


def _leaf_value(policy, task, x):
    for child in policy.children:
        if child is task:
            return task.map(jnp.asarray(x))
    raise AssertionError("leaf not at the root")


@SETTINGS
@given(
    x=vec3,
    v=vec3,
    goal=vec3,
    gain=st.floats(0.5, 5.0),
    use_obstacle=st.booleans(),
    use_pointing=st.booleans(),
)
def test_sphere2(x, v, goal, gain, use_obstacle, use_pointing):
    assume(np.linalg.norm(x) > 0.1 and np.linalg.norm(goal) > 0.1)
    x = x / np.linalg.norm(x)
    v = v - (v @ x) * x
    goal = goal / np.linalg.norm(goal)
    S2 = manifolds.Sphere(2)
    ts = [
        tasks.Damping(maps.Identity(S2), gain=gain),
        tasks.Attractor(maps.DistanceToPoint(goal), potential=square0),
    ]
    if use_obstacle:
        c = -goal * 0.9
        assume(np.linalg.norm(x - c) > 0.35)
        ts.append(
            tasks.Obstacle(maps.DistanceToSphere(c, 0.3), barrier=(1.0, 2.0), weight="smooth")
        )
    if use_pointing:
        # a non-constant metric on S^2 given in embedding coordinates, pulled back per chart
        ts.append(
            tasks.Task(
                maps.Identity(S2),
                metric=tasks.FunctionMetric(sphere_metric),
                potential=half_y1,
                dissipation=drag,
            )
        )
    policy = pbds.Policy(S2, ts)
    a = _check(policy, x, v, ["north", "south"], _leaf_options(policy, x, [0, 1]))
    # the acceleration is consistent with staying on the sphere: x.a = -|v|^2
    assert abs(x @ a + v @ v) < 1e-8 * (1 + np.linalg.norm(a))


@SETTINGS
@given(t=st.floats(-np.pi, np.pi), w=st.floats(-3, 3), goal=st.floats(-np.pi, np.pi))
def test_circle(t, w, goal):
    C = manifolds.Sphere(1)
    x = np.array([np.cos(t), np.sin(t)])
    v = w * np.array([-np.sin(t), np.cos(t)])
    g = np.array([np.cos(goal), np.sin(goal)])
    policy = pbds.Policy(
        C,
        [
            tasks.Damping(maps.Identity(C), gain=2.0),
            tasks.Attractor(maps.DistanceToPoint(g), potential=square0),
            tasks.Task(
                maps.Identity(C),
                metric=tasks.FunctionMetric(circle_metric),
                potential=square1,
            ),
        ],
    )
    _check(policy, x, v, ["angle", "angle_shifted"], [None])


@SETTINGS
@given(p=vec3, w=vec3, use_pointing=st.booleans())
def test_so3(p, w, use_pointing):
    M = manifolds.SO3()
    R = np.asarray(so3_exp(jnp.asarray(3.0 * p)))
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    x, v = R.reshape(9), (R @ W).reshape(9)
    ts = [
        tasks.Attractor(maps.Identity(M), potential=so3_potential),
        tasks.Damping(maps.Identity(M), gain=2.0),
    ]
    if use_pointing:
        # the body z axis on S^2, damped there (task charts of S^2 forced as well)
        pointing = maps.FunctionMap(body_z, manifolds.Sphere(2), 9)
        ts.append(tasks.Damping(pointing, gain=1.5))
    policy = pbds.Policy(M, ts)
    charts = [k for k in range(4) if float(M.chart_margin(k, jnp.asarray(x))) > 0.1]
    assume(len(charts) >= 2)
    opts = [None]
    if use_pointing:
        z = R[:, 2]
        opts = [(None, None, k) for k in (0, 1) if abs(z[2] - (1 if k == 0 else -1)) > 0.01]
    _check(policy, x, v, charts, opts)


@SETTINGS
@given(x=vec3, v=vec3, h=st.floats(-2, 2), hd=st.floats(-2, 2), goal=vec3)
def test_product_sphere_line(x, v, h, hd, goal):
    assume(np.linalg.norm(x) > 0.1 and np.linalg.norm(goal) > 0.1)
    x = x / np.linalg.norm(x)
    v = v - (v @ x) * x
    goal = goal / np.linalg.norm(goal)
    M = manifolds.Product(manifolds.Sphere(2), manifolds.Euclidean(1))
    X = np.concatenate([x, [h]])
    V = np.concatenate([v, [hd]])
    on_sphere = maps.Coordinate((0, 1, 2))
    toggled = maps.ProductMap(
        maps.compose(maps.DistanceToPoint(goal), on_sphere), maps.Coordinate(3)
    )
    policy = pbds.Policy(
        M,
        [
            tasks.Damping(maps.Identity(M), gain=1.0),
            # a distance-toggled attractor on R^2 (Appx. A-III): weight depends on the toggle
            tasks.Attractor(
                toggled,
                potential=square0,
                weight=toggle_weight,
            ),
            tasks.Damping(maps.compose(maps.Identity(manifolds.Sphere(2)), on_sphere), gain=2.0),
        ],
    )
    names = M.chart_names
    _check(policy, X, V, names, _leaf_options(policy, X, [0, 1]))
