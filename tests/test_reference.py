"""Independent NumPy implementations (the perf references) agree with the engine."""

import numpy as np

import pbds
from helpers import GOAL_5A, policy_5a
from pbds import manifolds, maps, tasks
from pbds.bench.reference import NumpyPlanarPBDS, NumpySphereAttractor


def test_sphere_reference_matches_policy():
    ref = NumpySphereAttractor(GOAL_5A, gain=4.0)
    policy = policy_5a()
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.normal(size=3)
        x /= np.linalg.norm(x)
        v = rng.normal(size=3)
        v -= (v @ x) * x
        np.testing.assert_allclose(
            policy.acceleration(x, v), ref.acceleration(x, v), rtol=1e-9, atol=1e-12
        )


def test_planar_reference_matches_policy():
    rng = np.random.default_rng(4)
    goal = np.array([3.0, 1.0])
    c = np.array([[1.0, 0.5], [2.0, -1.0], [-1.0, 1.5]])
    r = np.array([0.4, 0.5, 0.3])
    ref = NumpyPlanarPBDS(goal, c, r)
    R2 = manifolds.Euclidean(2)
    policy = pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.DistanceToPoint(goal), potential=lambda y: y[0] ** 2),
            tasks.Damping(maps.Identity(R2), gain=3.0),
            tasks.Obstacle(maps.DistanceToSphere(c, r), barrier=(20.0, 2.0), beta=5.0),
        ],
    )
    for _ in range(20):
        x = rng.uniform(-2, 4, size=2)
        if np.min(np.linalg.norm(x - c, axis=1) - r) < 0.3:
            continue
        v = rng.normal(size=2)
        np.testing.assert_allclose(
            policy.acceleration(x, v), ref.acceleration(x, v), rtol=1e-9, atol=1e-9
        )
