"""Acceptance 6: bad input gets a clear PBDSError subclass, singular points are handled on
purpose (finite acceleration or a clear error, as documented)."""

import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from helpers import GOAL_5A, START_5A, policy_5a, policy_5c, v0_5a
from pbds import manifolds, maps, tasks
from pbds.errors import (
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)


def test_hierarchy():
    for cls in (
        ShapeError,
        OffManifoldError,
        NonFiniteError,
        DomainError,
        IllPosedPolicyError,
        ConstraintViolationError,
    ):
        assert issubclass(cls, PBDSError)


def test_wrong_shapes():
    p = policy_5a()
    with pytest.raises(ShapeError, match="shape"):
        p.acceleration(np.zeros(2), np.zeros(2))
    with pytest.raises(ShapeError):
        p.acceleration(START_5A, np.zeros(4))
    with pytest.raises(ShapeError):
        maps.DistanceToSphere(np.zeros((2, 3)), np.ones(3))


def test_off_manifold_and_non_tangent():
    p = policy_5a()
    with pytest.raises(OffManifoldError, match="from Sphere"):
        p.acceleration(START_5A * 1.01, v0_5a())
    with pytest.raises(OffManifoldError, match="tangent"):
        p.acceleration(START_5A, START_5A)
    # a tiny error within tolerance is projected away, not rejected
    a = p.acceleration(START_5A * (1 + 1e-9), v0_5a())
    assert np.all(np.isfinite(a))


def test_non_finite_state():
    p = policy_5a()
    with pytest.raises(NonFiniteError):
        p.acceleration(np.array([np.nan, 0, 1.0]), np.zeros(3))
    with pytest.raises(NonFiniteError):
        p.acceleration(START_5A, np.array([np.inf, 0, 0]))


def test_empty_and_mismatched_tasks():
    S2 = manifolds.Sphere(2)
    with pytest.raises(DomainError, match="empty"):
        pbds.Policy(S2, [])
    with pytest.raises(DomainError, match="R\\^2"):
        pbds.Policy(S2, [tasks.Damping(maps.Identity(manifolds.Euclidean(2)))])
    with pytest.raises(DomainError):
        pbds.Policy(S2, ["not a task"])
    with pytest.raises(DomainError):
        tasks.Obstacle(maps.Identity(S2))  # not a distance
    with pytest.raises(DomainError):
        tasks.Obstacle(maps.DistanceToPoint(GOAL_5A), barrier=(-1.0, 2.0))
    with pytest.raises(DomainError):
        maps.DistanceToSphere(np.zeros(3), -0.1)
    with pytest.raises(DomainError):
        maps.DistanceToBox(np.zeros(3), np.array([0.1, 0.0, 0.2]))


def test_rank_deficient_policy_is_reported():
    """(A2): an attractor on a distance alone leaves the tangential direction free."""
    R2 = manifolds.Euclidean(2)
    p = pbds.Policy(R2, [tasks.Attractor(maps.Coordinate(0), potential=lambda y: y[0] ** 2)])
    with pytest.raises(IllPosedPolicyError, match="A2"):
        p.acceleration(np.array([1.0, 2.0]), np.zeros(2))
    with pytest.raises(IllPosedPolicyError):
        pbds.rollout(p, np.array([1.0, 2.0]), np.zeros(2), 1.0, 0.1)


def test_start_inside_obstacle():
    p = policy_5c()
    c, r = p.tasks[2].map.center[0], p.tasks[2].map.radius[0]
    inside = np.asarray(c) / np.linalg.norm(c)  # a point of S^2 within the first ball
    assert np.linalg.norm(inside - np.asarray(c)) < float(r)
    with pytest.raises(ConstraintViolationError, match="inside"):
        pbds.rollout(p, inside, np.zeros(3), 1.0, 0.05)


def test_bad_rollout_arguments():
    p = policy_5a()
    with pytest.raises(DomainError):
        pbds.rollout(p, START_5A, v0_5a(), duration=-1.0, dt=0.01)
    with pytest.raises(DomainError, match="chart"):
        pbds.rollout(p, START_5A, v0_5a(), 1.0, 0.01, charts="east")


def test_state_at_the_goal_of_a_distance_attractor_is_finite():
    """Documented: DistanceToPoint is smoothed (eps = 1e-2), so J -> 0 at its centre and the
    policy is finite there; with smoothing=0 the Jacobian is set to 0 at the centre (safe
    norm), still finite."""
    for eps in (maps.DEFAULT_POINT_SMOOTHING, 0.0):
        p = policy_5a(smoothing=eps)
        for v in (np.zeros(3), np.array([0.3, 0.3, 0.0])):
            v = v - (v @ GOAL_5A) * GOAL_5A
            a = p.acceleration(GOAL_5A, v)
            assert np.all(np.isfinite(a))


def test_tangential_speed_near_goal_stays_bounded():
    """Passing the goal with tangential speed: the smoothed distance bounds J-dot q-dot by
    |v|^2 / eps (the exact distance gives |v|^2 / d, unbounded)."""
    p = policy_5a()
    v = np.array([1.0, 1.0, 0.0])
    v -= (v @ GOAL_5A) * GOAL_5A
    v /= np.linalg.norm(v)
    worst = 0.0
    for d in (1e-1, 1e-2, 1e-3, 1e-5, 0.0):
        # a point at geodesic distance d from the goal, moving tangentially
        w = np.cross(GOAL_5A, v)
        x = np.cos(d) * GOAL_5A + np.sin(d) * w
        vt = v - (v @ x) * x
        worst = max(worst, np.linalg.norm(p.acceleration(x, vt)))
    assert worst < 1.0 / maps.DEFAULT_POINT_SMOOTHING


def test_obstacle_centre_and_chart_pole_are_finite():
    """At an obstacle centre the distance's gradient is 0 (safe norm): the compiled call is
    finite there, and the validated call refuses the state (inside the obstacle, issue 19).
    At a chart's pole: the automatic chart avoids it; forcing that chart gives a clear
    error."""
    R2 = manifolds.Euclidean(2)
    p = pbds.Policy(
        R2,
        [
            tasks.Damping(maps.Identity(R2)),
            tasks.Obstacle(maps.DistanceToSphere(np.zeros(2), 0.5)),
        ],
    )
    assert np.all(np.isfinite(np.asarray(p.jit()(np.zeros(2), np.array([0.1, 0.0])))))
    with pytest.raises(ConstraintViolationError, match="inside the constraint of task"):
        p.acceleration(np.zeros(2), np.array([0.1, 0.0]))
    p2 = policy_5a()
    north = np.array([0.0, 0.0, 1.0])
    assert np.all(np.isfinite(p2.acceleration(north, np.array([0.1, 0.2, 0.0]))))
    with pytest.raises(PBDSError):
        p2.acceleration(north, np.array([0.1, 0.2, 0.0]), chart="north")


def test_barrier_accelerations_stay_finite_near_the_constraint():
    R1 = manifolds.Euclidean(1)
    p = pbds.Policy(
        R1,
        [tasks.Damping(maps.Identity(R1)), tasks.Obstacle(maps.Identity(R1), barrier=(2, 2))],
    )
    for x in (1e-2, 1e-3, 1e-4, 1e-5):
        a = p.acceleration(np.array([x]), np.array([-1.0]))
        assert np.isfinite(a).all() and a[0] > 0  # pushed back, never NaN
    # moving away, the toggled weight switches the barrier off: plain damping
    np.testing.assert_allclose(p.acceleration(np.array([1e-4]), np.array([1.0])), [-1.0])


def test_function_map_with_wrong_output_shape():
    R2 = manifolds.Euclidean(2)
    bad = maps.FunctionMap(lambda x: jnp.zeros(3), 2, domain_dim=2)
    p = pbds.Policy(R2, [tasks.Damping(maps.Identity(R2)), tasks.Damping(bad)])
    with pytest.raises(ShapeError):
        p.acceleration(np.zeros(2), np.zeros(2))
