"""pbds.paper: the paper's formulation one switch away, and Fig. 5a/5c in it against fixed
figures (measured once with this code; the sums are RK4 discretisation differences between
the chart schemes, deterministic to round-off)."""

from __future__ import annotations

import numpy as np
import pytest

import pbds
from pbds import maps, paper, tasks
from pbds.baselines import consistency
from pbds.demos.paper import PLANAR_CIRCLES, saddle_starts
from pbds.errors import DomainError, ShapeError
from pbds.robots import Panda


# -- the presets -------------------------------------------------------------------------------
def test_presets_are_the_paper_and_the_library_default():
    ours = paper.PAPER.obstacle(maps.DistanceToSphere(np.zeros(3), 0.5))
    assert isinstance(ours.weight, tasks.ToggleWeight)  # eq. 13 alone
    assert paper.PAPER.distance_to_point(np.zeros(3)).smoothing == 0.0
    lib = tasks.Obstacle(maps.DistanceToSphere(np.zeros(3), 0.5))
    default = paper.DEFAULT.obstacle(maps.DistanceToSphere(np.zeros(3), 0.5))
    assert type(default.weight) is type(lib.weight) is tasks.BarrierWeight
    assert (
        paper.DEFAULT.distance_to_point(np.zeros(3)).smoothing
        == maps.DistanceToPoint(np.zeros(3)).smoothing
    )
    assert paper.resolve("paper") is paper.PAPER and paper.resolve(paper.DEFAULT) is paper.DEFAULT
    with pytest.raises(DomainError, match="formulation"):
        paper.resolve("exact")


def test_table1_tasks_follow_the_formulation():
    p, d = paper.table1_tasks("paper"), paper.table1_tasks("default")
    assert [t.map.smoothing for t in (p[0], d[0])] == [0.0, maps.DEFAULT_POINT_SMOOTHING]
    assert isinstance(p[2].weight, tasks.ToggleWeight)
    assert isinstance(d[2].weight, tasks.BarrierWeight)
    assert len(paper.table1_tasks(obstacles=False)) == 2


def test_joint_limit_takes_the_pair_or_both_arrays():
    """``tasks.JointLimit(robot.joint_limits)`` and ``JointLimit(lo, hi, barrier, beta=)``."""
    panda = Panda()
    lo, hi = panda.joint_limits
    q = panda.q0 + 0.4
    one = tasks.JointLimit(panda.joint_limits)
    two = tasks.JointLimit(lo, hi, (0.1, 2.0), beta=np.inf)
    np.testing.assert_array_equal(np.asarray(one.map(q)), np.asarray(two.map(q)))
    assert isinstance(paper.PAPER.joint_limit(panda.joint_limits).weight, tasks.ToggleWeight)
    with pytest.raises(ShapeError, match="pair"):
        tasks.JointLimit([lo, hi, hi])
    with pytest.raises(DomainError, match="lower and upper"):
        tasks.JointLimit(None)


# -- Fig. 5a and 5c in the paper's formulation -------------------------------------------------
@pytest.mark.slow  # make test budget; paper-mode Fig. 5c and the Fig. 5a default stay
def test_fig5a_in_paper_mode():
    """Fig. 5a with the exact goal distance: the three chart schemes agree (summed
    chart-to-chart distance 3.4368e-5 over 1500 samples) and end 2.0072e-4 from the goal."""
    res = consistency("pbds", formulation="paper")
    assert res["formulation"] == "paper"
    assert res["summed_distance"] == pytest.approx(3.4368e-5, rel=1e-3)
    for err in res["final_error"].values():
        assert err == pytest.approx(2.00719e-4, rel=1e-4)


def test_fig5c_in_paper_mode():
    """Fig. 5c with eq. 13's weight: all 50 start velocities end within 2.383e-3 of the goal
    and none enters an obstacle; the smallest clearance is 0.0378 (trajectory 2, obstacle 0),
    against 0.107 with the library's stiffness-bounded default (docs/math.md)."""
    traj = pbds.rollout_batch(
        paper.fig5c_policy(),
        np.tile(paper.FIG5_START, (50, 1)),
        paper.fig5_start_velocities(50),
        18.0,
        0.05,
    )
    c, r = paper.fig5c_obstacles()
    clearance = np.linalg.norm(traj.x[:, :, None] - c, axis=-1) - r
    final = np.linalg.norm(traj.x[:, -1] - paper.FIG5_GOAL, axis=1)
    assert clearance.min() == pytest.approx(0.037844, abs=5e-5)
    assert np.unravel_index(clearance.argmin(), clearance.shape)[::2] == (2, 0)
    assert final.max() == pytest.approx(2.383e-3, rel=2e-3)
    assert np.median(final) < 1e-4


def test_fig5_start_velocities_rotate_about_the_start():
    V = paper.fig5_start_velocities(8)
    np.testing.assert_allclose(V @ paper.FIG5_START, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), np.linalg.norm(V[0]), rtol=1e-14)
    np.testing.assert_allclose(V[0], paper.fig5_start_velocity())


# -- the planar demo's saddle starts -----------------------------------------------------------
def test_saddle_starts_are_the_starts_behind_a_circle():
    centres = PLANAR_CIRCLES[0]
    s = np.linspace(-3.5, 3.5, 6)
    starts = np.array([[a, b] for a in s for b in s])
    flags = saddle_starts(starts, centres)
    np.testing.assert_allclose(starts[flags], [[-0.7, 2.1]])  # 1.75 x the centre (-0.4, 1.2)
    # on the line but between goal and centre, or beyond the goal: not behind the circle
    assert not saddle_starts(np.array([[-0.2, 0.6], [0.4, -1.2]]), centres).any()
