"""A second call with new values does not retrace (trace counters); task-space logs."""

import numpy as np

import pbds
from pbds import manifolds, maps, tasks

TRACES = []


def counted_potential(y):
    TRACES.append(1)  # runs only while tracing
    return y[0] ** 2


def test_acceleration_and_rollout_do_not_retrace():
    S2 = manifolds.Sphere(2)
    goal = np.array([0.0, 0.6, 0.8])
    policy = pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(goal), potential=counted_potential),
            tasks.Damping(maps.Identity(S2), gain=2.0),
        ],
    )
    x = np.array([1.0, 0.0, 0.0])
    policy.acceleration(x, np.array([0.0, 0.3, 0.1]))
    n = len(TRACES)
    for k in range(3):
        x2 = np.array([np.cos(k), np.sin(k), 0.0])
        policy.acceleration(x2, np.array([0.0, 0.0, 0.2 * k]))
    assert len(TRACES) == n
    # a new policy with other goal values but the same structure reuses the compilation
    other = pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(-goal), potential=counted_potential),
            tasks.Damping(maps.Identity(S2), gain=3.0),
        ],
    )
    other.acceleration(x, np.array([0.0, 0.3, 0.1]))
    assert len(TRACES) == n
    pbds.rollout(policy, x, np.zeros(3), 1.0, 0.1)
    m = len(TRACES)
    pbds.rollout(other, -x, np.array([0.0, 0.1, 0.0]), 1.0, 0.1)
    assert len(TRACES) == m


def test_task_space_logs():
    R2 = manifolds.Euclidean(2)
    c, r = np.array([[2.0, 0.0], [0.0, 2.0]]), np.array([0.5, 0.5])
    policy = pbds.Policy(
        R2,
        [
            tasks.Damping(maps.Identity(R2), gain=1.0),
            tasks.Obstacle(maps.DistanceToSphere(c, r)),
        ],
    )
    traj = pbds.rollout(policy, np.zeros(2), np.array([1.0, 0.0]), 2.0, 0.01, log_tasks=True)
    xs, dists = traj.task_values
    np.testing.assert_allclose(xs, traj.x)
    assert dists.shape == (200, 2, 1)
    np.testing.assert_allclose(dists[:, 0, 0], np.linalg.norm(traj.x - c[0], axis=1) - 0.5)
