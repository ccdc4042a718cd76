"""The one walk over a task tree (pbds.fold): order, the up rule, the point walks."""

import jax.numpy as jnp
import numpy as np

import pbds
from pbds import fold, manifolds, maps, tasks


def _tree():
    """R^2 -> (x, y, 0) in R^3: goal attractor, a node with an obstacle and a nested node
    (a projection back to R^2) with damping and a second obstacle."""
    R2 = manifolds.Euclidean(2)
    lift = maps.FunctionMap(lambda x: jnp.concatenate([x, jnp.zeros(1)]), 3, domain_dim=2)
    proj = maps.FunctionMap(lambda y: y[:2], 2, domain_dim=3)
    goal = tasks.Attractor(
        maps.DistanceToPoint(np.array([1.0, 0.0])), potential=lambda y: y[0] ** 2, name="goal"
    )
    near = tasks.Obstacle(maps.DistanceToSphere(np.array([[0.0, 2.0, 0.0]]), np.array([0.5])))
    far = tasks.Obstacle(
        maps.DistanceToSphere(np.array([[3.0, 0.0], [0.0, -3.0]]), np.array([1.0, 1.0])),
        name="far",
    )
    damp = tasks.Damping(maps.Identity(R2), gain=1.0, name="damp")
    deep = pbds.Node(proj, [damp, far], name="deep")
    policy = pbds.TaskTree(R2, [goal, pbds.Node(lift, [near, deep], name="lift")])
    return policy, goal, near, far, damp


def test_leaves_depth_first_and_up_rule_nests():
    policy, goal, near, far, damp = _tree()
    assert [t.name for t in fold.leaves(policy.children)] == [
        goal.name,
        near.name,
        damp.name,
        far.name,
    ]
    # up: each node contributes (its name, its children's results); values pushed down count
    # the depth
    out = fold.fold(
        policy.children,
        0,
        lambda node, depth: depth + 1,
        lambda task, depth: (task.name, depth),
        lambda node, depth, below: (node.name, depth, below),
    )
    assert out == [
        ("goal", 0),
        ("lift", 1, [(near.name, 1), ("deep", 2, [("damp", 2), ("far", 2)])]),
    ]


def test_point_walks_equal_composed_maps():
    policy, goal, near, far, _ = _tree()
    x = np.array([0.3, -0.4])
    y3 = np.array([0.3, -0.4, 0.0])
    vals = fold.values(policy.children, x)
    np.testing.assert_allclose(vals[0], goal.map(x))
    np.testing.assert_allclose(vals[1], near.map(y3))
    np.testing.assert_allclose(vals[2], x)
    np.testing.assert_allclose(vals[3], far.map(x))
    barrier = fold.barrier_values(policy.children, x)
    assert len(barrier) == 2  # the two obstacles, depth first; goal and damping skipped
    np.testing.assert_allclose(barrier[0], vals[1])
    np.testing.assert_allclose(barrier[1], vals[3])
    d = pbds.barrier_distances(policy, x)
    np.testing.assert_allclose(d, np.concatenate([np.ravel(vals[1]), np.ravel(vals[3])]))
