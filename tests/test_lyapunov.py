"""Acceptance 5: V of eq. 9 never increases when every weight equals its metric and nothing
toggles; with barrier/toggled tasks the total energy stays finite and bounded.

Tolerance: RK4 at fixed dt conserves energy only up to its local error O(dt^5) per step; on
these smooth, damped examples the largest per-step increase measured is ~1e-13 relative
(round-off), so we allow 1e-9 (1 + V) per step: two orders below any real energy injection
(a physical increase from a sign error in Xi is O(dt |v|^3) ~ 1e-3 here).
"""

import numpy as np
import pytest

import pbds
from helpers import START_5A, hat, policy_5a, policy_5c, rotate, so3_policy, v0_5a
from pbds import manifolds, maps, tasks
from pbds.manifolds import so3_exp

TOL = 1e-9


def assert_non_increasing(V):
    assert np.all(np.isfinite(V))
    inc = np.diff(V) / (1.0 + np.abs(V[:-1]))
    assert inc.max() <= TOL, inc.max()
    assert V[-1] < V[0]


def test_r1_attractor():
    R1 = manifolds.Euclidean(1)
    p = pbds.Policy(
        R1,
        [
            tasks.Attractor(maps.Identity(R1), potential=lambda y: (y[0] - 1) ** 2),
            tasks.Damping(maps.Identity(R1), gain=1.0),
        ],
    )
    assert_non_increasing(pbds.rollout(p, np.array([-2.0]), np.array([3.0]), 10.0, 0.01).V)


def test_r2_distance_attractor():
    R2 = manifolds.Euclidean(2)
    p = pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.DistanceToPoint(np.array([1.0, 2.0])), lambda y: y[0] ** 2),
            tasks.Damping(maps.Identity(R2), gain=2.0),
        ],
    )
    traj = pbds.rollout(p, np.array([-2.0, -1.0]), np.array([1.0, 0.5]), 10.0, 0.01)
    assert_non_increasing(traj.V)


def test_fig5a():
    traj = pbds.rollout(policy_5a(), START_5A, v0_5a(), 15.0, 0.01)
    assert_non_increasing(traj.V)


def test_so3():
    Rg = np.asarray(so3_exp(np.array([0.5, -1.0, 2.0])))
    R0 = np.asarray(so3_exp(np.array([-1.0, 0.3, 0.2])))
    traj = pbds.rollout(
        so3_policy(Rg), R0.reshape(9), (R0 @ hat([0.5, -2.0, 1.0])).reshape(9), 10.0, 0.01
    )
    assert_non_increasing(traj.V)


def test_lyapunov_matches_hand_computation():
    """V = 1/2 |v|^2 (round metric damping) + 1/2 ydot^2 + y^2 (attractor on the distance)."""
    p = policy_5a(smoothing=0.0)
    x, v = START_5A, v0_5a()
    V, log_barrier = p.lyapunov(x, v)
    from helpers import GOAL_5A

    d = np.linalg.norm(x - GOAL_5A)
    ddot = (x - GOAL_5A) @ v / d
    np.testing.assert_allclose(V, 0.5 * v @ v + 0.5 * ddot**2 + d**2, rtol=1e-12)
    assert log_barrier == -np.inf


@pytest.mark.parametrize("k", [0, 7, 19])
def test_barrier_scene_energy_bounded_and_reported_in_log_form(k):
    """Fig. 5c: eq. 9 bounds nothing here, but the non-barrier energy stays below its start
    value plus what the switched barrier can inject (bounded numerically) and every logged
    quantity is finite; the barrier energy is reported as a finite logarithm."""
    p = policy_5c()
    v0 = rotate(START_5A, k * np.pi / 25, v0_5a())
    traj = pbds.rollout(p, START_5A, v0, 18.0, 0.05)
    assert np.all(np.isfinite(traj.V))
    assert traj.V.max() <= 2.0 * traj.V[0]
    speed = np.linalg.norm(traj.v, axis=1)
    assert speed.max() <= 2.0 * np.linalg.norm(v0)
    lb = traj.log_barrier_energy
    assert np.all(np.isfinite(lb[np.linalg.norm(traj.v, axis=1) > 1e-6]))
    assert np.isfinite(lb).any()


def test_barrier_log_energy_matches_naive_and_survives_overflow():
    m = tasks.BarrierMetric(2.0, 2.0)
    y, yd = np.array([0.5]), np.array([-0.3])
    naive = np.log(0.5 * np.exp(2.0 / (2.0 * 0.25)) * 0.09)
    np.testing.assert_allclose(float(m.log_kinetic(y, yd)), naive, rtol=1e-12)
    # at x = 0.01, g = exp(1e4) overflows float64; its logarithm does not
    assert np.isfinite(float(m.log_kinetic(np.array([0.01]), yd)))
    assert float(m.log_kinetic(np.array([0.01]), np.array([0.0]))) == -np.inf
