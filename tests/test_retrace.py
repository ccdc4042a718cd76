"""A second call with new values does not retrace (trace counters); task-space logs."""

import jax
import numpy as np

import pbds
from pbds import manifolds, maps, tasks

TRACES = []


def counted_potential(y):
    if isinstance(y, jax.core.Tracer):  # a trace (the task's construction evaluates it eagerly)
        TRACES.append(1)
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


def test_mug_scene_acceleration_does_not_retrace():
    """The control-loop call of the mug scene: new q, qd, t and the carried state (and another
    scenario of the same structure) reuse the compiled call; so does the batched call."""
    from pbds.scenes import mug_grasp
    from pbds.scenes.mug_core import trace_counts

    scene = mug_grasp(5)
    rng = np.random.default_rng(0)
    qdd, state = scene.acceleration(scene.q0, scene.qd0, 0.0, scene.initial_state)
    n = trace_counts["acceleration"]
    for sc in (scene, mug_grasp(2)):
        for t in (0.01, 0.5, 3.0):
            q = sc.q0 + 0.05 * rng.normal(size=7)
            qdd, state = sc.acceleration(q, 0.1 * rng.normal(size=7), t, state)
            assert np.all(np.isfinite(np.asarray(qdd)))
    assert trace_counts["acceleration"] == n
    Q = scene.q0 + 0.05 * rng.normal(size=(8, 7))
    scene.batched_acceleration(Q, np.zeros_like(Q), 1.0, state, chunk=4)
    b = trace_counts["batched"]
    scene.batched_acceleration(Q[::-1], np.ones_like(Q), np.linspace(0, 2, 8), state, chunk=4)
    assert trace_counts["batched"] == b
