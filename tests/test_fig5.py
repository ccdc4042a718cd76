"""Acceptance 1-2 of the engine issue: the paper's Fig. 5a and 5c on S^2."""

import numpy as np
import pytest

import pbds
from helpers import GOAL_5A, START_5A, obstacles_5c, policy_5a, policy_5c, rotate, v0_5a


@pytest.fixture(scope="module")
def fig5a():
    policy = policy_5a()
    return {
        c: pbds.rollout(policy, START_5A, v0_5a(), duration=15.0, dt=0.01, charts=c)
        for c in ("north", "south", "switch")
    }


def test_fig5a_charts_agree_and_reach_goal(fig5a):
    xn, xs, xw = (fig5a[c].x for c in ("north", "south", "switch"))
    assert xn.shape == (1500, 3)
    total = np.sum(
        np.linalg.norm(xn - xs, axis=1)
        + np.linalg.norm(xs - xw, axis=1)
        + np.linalg.norm(xw - xn, axis=1)
    )
    assert total < 1e-4
    for traj in fig5a.values():
        assert np.linalg.norm(traj.x[-1] - GOAL_5A) < 5e-3
        np.testing.assert_allclose(traj.t, np.arange(1500) * 0.01)
        np.testing.assert_allclose(traj.x[0], START_5A)


def test_fig5a_chart_labels(fig5a):
    assert set(fig5a["north"].charts) == {"north"}
    assert set(fig5a["south"].charts) == {"south"}
    w = fig5a["switch"]
    assert set(w.charts) == {"north", "south"}
    # the switching scheme uses the chart whose pole is in the other hemisphere
    expected = np.where(w.x[:, 2] < 0, "north", "south")
    assert np.all(w.charts == expected)


def test_fig5c_all_reach_goal_without_entering_obstacles():
    policy = policy_5c()
    v0 = v0_5a()
    V0 = np.array([rotate(START_5A, k * np.pi / 25, v0) for k in range(50)])
    X0 = np.tile(START_5A, (50, 1))
    traj = pbds.rollout_batch(policy, X0, V0, duration=18.0, dt=0.05)
    assert traj.x.shape == (50, 360, 3)
    final = np.linalg.norm(traj.x[:, -1] - GOAL_5A, axis=1)
    assert np.all(final < 5e-2), final.max()
    c, r = obstacles_5c()
    clearance = np.linalg.norm(traj.x[:, :, None, :] - c, axis=-1) - r
    assert clearance.min() > 0
    # every start direction differs, so the fan really spreads
    assert np.ptp(traj.x[:, 30, 0]) > 0.3
