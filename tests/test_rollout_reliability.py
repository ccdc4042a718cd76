"""Rollouts never fail silently (issue 19): time-varying policies move in time in both
rollout modes, fixed-step blow-ups raise with the time and the task named, bad arguments
and oversized requests are clear errors before any work."""

from typing import Any

import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import integrate, manifolds, maps, safe, tasks
from pbds._pytree import pytree
from pbds.bench import stress_scenes as ss
from pbds.errors import ConstraintViolationError, DivergenceError, DomainError, NonFiniteError

R2 = manifolds.Euclidean(2)


def _policy(centres, radii, goal, k=1.0, damping=3.0, **obstacle):
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(
                maps.DistanceToPoint(np.asarray(goal)), potential=lambda y: k * y[0] ** 2
            ),
            tasks.Damping(maps.Identity(R2), gain=damping),
            tasks.Obstacle(
                maps.DistanceToSphere(np.asarray(centres), np.asarray(radii)),
                name="ball",
                **obstacle,
            ),
        ],
    )


# -- one time-aware path ------------------------------------------------------------------------
@pytree
class _FrozenTime(safe.TimeVaryingPolicy):
    """The wrapped policy at t = 0 forever (what pbds.rollout used to integrate)."""

    inner: Any

    def __init__(self, inner):
        object.__setattr__(self, "inner", inner)

    @property
    def manifold(self):
        return self.inner.manifold

    @property
    def rcond(self):
        return self.inner.rcond

    def chart_acceleration_at(self, chart, q, qd, t):
        return self.inner.chart_acceleration_at(chart, q, qd, 0.0 * t)

    def chart_lyapunov(self, chart, q, qd):
        return self.inner.chart_lyapunov(chart, q, qd)


def test_moving_obstacles_move_in_the_fixed_step_rollout_as_in_the_safe_one():
    # Tolerance: both integrate the same time-varying dynamics; what differs is the fixed
    # step's error. The barrier weight switches at xdot = 0, where RK4 is first order: fixed
    # step vs a 20x finer one measured 8e-5 (dt = 0.005) and 1.5e-5 (dt = 0.0025), the safe
    # mode 3.5e-6 from the fine one. 5e-4 is six times the measured gap at dt = 0.005; the
    # rollout that ignores time (the old behaviour) is off by metres.
    scene = ss.make("moving", "R2", 0, 1)
    p = ss.build_policy(scene, "fixed")
    T, dt = 4.0, 0.005
    fixed = pbds.rollout(p, scene.start, scene.v0, T, dt)
    adaptive = safe.rollout(p, scene.start, scene.v0, T, dt, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(fixed.t, adaptive.t)
    gap = np.abs(fixed.x - adaptive.x).max()
    assert gap < 5e-4, gap
    assert np.abs(fixed.v - adaptive.v).max() < 2e-3
    centres = np.stack([np.asarray(p.centres(t)) for t in fixed.t])  # (N, K, 2)
    clearance = np.linalg.norm(fixed.x[:, None] - centres, axis=-1) - np.asarray(p.radii)
    assert clearance.min() > 0
    frozen = pbds.rollout(_FrozenTime(p), scene.start, scene.v0, T, dt)
    assert np.abs(frozen.x - adaptive.x).max() > 100 * gap


# -- the divergence monitor ---------------------------------------------------------------------
def test_grazing_approach_blow_up_raises_with_time_and_task():
    # 5 cm from a unit circle at 6 m/s, 20 degrees into it, eq. 13's weight: RK4 at dt = 0.01
    # reaches 418 m/s (bound 11) and the old check (NaN only) said nothing
    p = _policy(np.zeros((1, 2)), np.ones(1), (5.0, 0.0), stiffness=np.inf)
    th = np.radians(20.0)
    x0, v0 = np.array([0.0, 1.05]), 6.0 * np.array([np.cos(th), -np.sin(th)])
    tr = pbds.rollout(p, x0, v0, 5.0, 0.01, on_error="return")
    assert np.all(np.isfinite(tr.v)) and np.linalg.norm(tr.v, axis=1).max() > 20 * safe.speed_bound(
        p, x0, v0
    )
    with pytest.raises(DivergenceError, match=r"t = 0\.01.*'ball'") as err:
        pbds.rollout(p, x0, v0, 5.0, 0.01)
    assert isinstance(err.value, NonFiniteError)
    assert "pbds.safe.rollout" in str(err.value)
    # the safe mode resolves it
    ok = safe.rollout(p, x0, v0, 5.0, 0.01)
    assert np.linalg.norm(ok.v, axis=1).max() <= safe.speed_bound(p, x0, v0)


def test_slalom_at_a_coarse_step_raises():
    # seven balls in a slalom, a stiff goal (Phi = 20 d^2): RK4 at dt = 0.1 blows up to 4e57
    # without a NaN; dt = 0.01 is fine
    C = np.array([[k * 1.2, 0.55 if k % 2 else -0.55] for k in range(1, 8)])
    p = _policy(C, np.full(7, 0.5), (10.0, 0.0), k=20.0, damping=2.0)
    with pytest.raises(DivergenceError, match=r"step 3 \(t = 0\.3\).*'ball' \(member \d\)"):
        pbds.rollout(p, np.zeros(2), np.zeros(2), 20.0, 0.1)
    tr = pbds.rollout(p, np.zeros(2), np.zeros(2), 20.0, 0.01)
    assert np.linalg.norm(tr.x[-1] - [10.0, 0.0]) < 1e-3
    # batched: the failing rollout is named
    X0 = np.array([[0.0, 0.0], [0.0, 0.1]])
    with pytest.raises(DivergenceError, match="of the batch"):
        pbds.rollout_batch(p, X0, np.zeros((2, 2)), 20.0, 0.1)
    assert pbds.rollout_batch(p, X0, np.zeros((2, 2)), 2.0, 0.1, on_error="return").x.shape == (
        2,
        20,
        2,
    )


# -- arguments checked before any work ----------------------------------------------------------
@pytest.mark.parametrize("fn", [pbds.rollout, safe.rollout], ids=["fixed", "safe"])
def test_bad_arguments_are_clear_errors(fn):
    p = _policy(np.array([[3.0, 3.0]]), np.ones(1), (5.0, 0.0))
    x0, v0 = np.zeros(2), np.zeros(2)
    for bad in ("rasie", None, "Raise"):
        with pytest.raises(DomainError, match="on_error"):
            fn(p, x0, v0, 1.0, 0.1, on_error=bad)
    with pytest.raises(DomainError, match="samples"):
        fn(p, x0, v0, 1e9, 0.01)  # 1e11 samples: beyond int32
    with pytest.raises(DomainError, match="GiB"):
        fn(p, x0, v0, 1e7, 0.01)  # 1e9 samples: 60 GiB of output
    for duration, dt in ((-1.0, 0.01), (0.0, 0.01), (1.0, 0.0), (np.nan, 0.01)):
        with pytest.raises(DomainError):
            fn(p, x0, v0, duration, dt)
    assert len(fn(p, x0, v0, 0.001, 0.01)) == 1  # shorter than dt: one sample, as before


@pytest.mark.parametrize(
    "fn", [pbds.rollout_batch, safe.rollout_batch, pbds.rollout_policies, safe.rollout_policies]
)
def test_empty_batches_are_refused(fn):
    p = _policy(np.array([[3.0, 3.0]]), np.ones(1), (5.0, 0.0))
    with pytest.raises(DomainError, match="empty"):
        fn(p, np.zeros((0, 2)), np.zeros((0, 2)), 1.0, 0.1)


def test_output_limit_counts_the_batch():
    p = _policy(np.array([[3.0, 3.0]]), np.ones(1), (5.0, 0.0))
    B = 4000
    n = int(integrate.MAX_OUTPUT_BYTES / (8 * B * 8)) + 100  # just above the limit
    with pytest.raises(DomainError, match="GiB"):
        pbds.rollout_batch(p, np.zeros((B, 2)), np.zeros((B, 2)), n * 0.01, 0.01)


# -- the task is named ----------------------------------------------------------------------------
def test_a_map_that_turns_nan_mid_rollout_is_named():
    # a map that is NaN beyond x = 0.5: the rollout starts well before it and runs into it
    def wall(x):
        return jnp.where(x[:1] > 0.5, jnp.nan, 2.0 - x[:1])

    p = pbds.Policy(
        R2,
        [
            tasks.Attractor(
                maps.DistanceToPoint(np.array([1.0, 0.0])), potential=lambda y: y[0] ** 2
            ),
            tasks.Damping(maps.Identity(R2), gain=1.0),
            tasks.Task(
                maps.FunctionMap(wall, 1, domain_dim=2),
                potential=lambda y: 0.1 * y[0] ** 2,
                name="bad wall",
            ),
        ],
    )
    with pytest.raises(
        NonFiniteError, match=r"t = 1.2.*'bad wall' \(FunctionMap\) maps it .* to \[nan\]"
    ):
        pbds.rollout(p, np.zeros(2), np.zeros(2), 3.0, 0.01)


def test_a_start_in_collision_names_the_constraint():
    p = _policy(np.array([[1.0, 0.0]]), np.array([0.3]), (2.0, 0.0))
    with pytest.raises(ConstraintViolationError, match=r"inside the constraint of task 'ball'"):
        pbds.rollout(p, np.array([0.9, 0.0]), np.zeros(2), 1.0, 0.01)
    with pytest.raises(ConstraintViolationError, match=r"task 'ball'"):
        safe.rollout(p, np.array([0.9, 0.0]), np.zeros(2), 1.0, 0.01)
