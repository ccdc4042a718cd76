"""Hardware limits in the reaching-scene builder (issue 17): ``robot.hardware_limits`` from the
joints (a URDF's ``<limit velocity= effort=>``), the limit tasks and the acceleration stage on
by default, ``ReachDesign(hardware_limits=False)`` without them, and the same run exceeding the
limits when they are off. A small 4-joint arm with low limits keeps it cheap (~10 s); the
Panda on the MotionBenchMaker problems is in ``pbds.bench.hardware_limits`` (slow)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from pbds.errors import DomainError, NonFiniteError
from pbds.robots import JointSpec, Panda, SerialRobot, from_urdf
from pbds.robots.limits import PANDA_LIMITS
from pbds.scenes import ReachDesign, reach
from pbds.world import Box, Capacity, World

LIMITS = {"velocity": 0.8, "acceleration": 4.0, "jerk": 2000.0, "effort": 50.0}
DT, DURATION = 0.01, 4.0


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def limited_arm(**rates) -> SerialRobot:
    """A 3-joint arm (yaw, pitch, pitch) with rated limits on every joint."""
    axes = [(0, 0, 1), (0, 1, 0), (0, 1, 0)]
    offsets = [0.1, 0.2, 0.35]
    joints = [
        JointSpec(f"j{i}", "revolute", _trans(0, 0, h), f"l{i + 1}", a, -2.5, 2.5, **rates)
        for i, (a, h) in enumerate(zip(axes, offsets, strict=True))
    ]
    spheres = [("l2", (0, 0, 0.15), 0.05), ("l3", (0, 0, 0.15), 0.04), ("l3", (0, 0, 0.3), 0.03)]
    return SerialRobot.build(
        joints,
        base="l0",
        frames=[("hand_centre", "l3", _trans(0, 0, 0.35))],
        spheres=spheres,
        name="limited",
    )


@pytest.fixture(scope="module")
def arm():
    return limited_arm(**LIMITS)


GOAL = np.array([2.0, 1.0, -1.2])
DESIGNS = {
    "on": ReachDesign(),
    "off": ReachDesign(hardware_limits=False),
    "undamped": ReachDesign(speed_damping=0.0),  # the speed tasks ask for no deceleration
}


@pytest.fixture(scope="module")
def runs(arm):
    """The same far joint goal under each design: (policy, trajectory, qdd); the commanded
    qdd at the samples for the default design only (one compile less each)."""
    world = World.from_primitives([Box((0.05, 0.05, 0.05), (0.4, 0.4, 0.1))], Capacity(box=1))
    out = {}
    for key, design in DESIGNS.items():
        pol = reach(arm, world, GOAL, design)
        traj = pol.rollout(np.zeros(3), duration=DURATION, dt=DT)
        qdd = np.diff(traj.v, axis=0) / DT
        if key == "on":
            f = pol.jit()
            qdd = jax.vmap(lambda q, v, f=f, p=pol: f(q, v, p.world, p.goal))(traj.x, traj.v)
        out[key] = (pol, traj, np.asarray(qdd))
    return out


def _worst(limits, traj, qdd):
    """Worst ratios: velocity, the commanded and the differenced acceleration, jerk."""
    a = np.diff(traj.v, axis=0) / DT  # what an independent check reads off the samples
    return {
        "velocity": limits.ratios("velocity", traj.v).max(),
        "acceleration": limits.ratios("acceleration", qdd).max(),
        "acceleration_fd": limits.ratios("acceleration", a).max(),
        "jerk": limits.ratios("jerk", np.diff(a, axis=0) / DT).max(),
    }


@pytest.mark.filterwarnings("ignore::pbds.robots.NoCollisionGeometryWarning")
def test_robot_limits_from_joints_and_urdf(arm):
    lim = arm.hardware_limits
    for k, v in LIMITS.items():
        np.testing.assert_array_equal(lim.numpy("torque" if k == "effort" else k), v)
    np.testing.assert_array_equal(lim.numpy("lower"), arm.joint_limits[0])
    assert limited_arm().hardware_limits is None  # no rate given: no limits
    urdf = from_urdf("tests/data/panda.urdf", tip="panda_hand_centre")
    np.testing.assert_array_equal(
        urdf.hardware_limits.numpy("velocity"), PANDA_LIMITS.numpy("velocity")
    )
    np.testing.assert_array_equal(urdf.hardware_limits.numpy("torque"), [87] * 4 + [12] * 3)
    assert np.all(np.isinf(urdf.hardware_limits.numpy("acceleration")))
    assert Panda().hardware_limits is PANDA_LIMITS
    for bad, err in ((0.0, DomainError), (-1.0, DomainError), (np.nan, NonFiniteError)):
        with pytest.raises(err, match="velocity"):
            limited_arm(velocity=bad)
    with pytest.raises(DomainError, match="jerk"):
        limited_arm(jerk="fast")
    for kw in ({"hardware_limits": 1}, {"velocity_fraction": 0.0}, {"frame_speed": np.nan}):
        with pytest.raises(DomainError):
            ReachDesign(**kw)


def test_reach_limit_tasks_on_by_default_and_off_switch(runs):
    on = {t.name for t in runs["on"][0].tasks}
    off = {t.name for t in runs["off"][0].tasks}
    assert on - off == {
        "joint_velocity_limits",
        "braking_joint_limits",
        "braking_arm_vs_box",
        "hand_speed_limit",
    }
    assert runs["on"][0].stage is not None and runs["off"][0].stage is None
    assert reach(limited_arm(), World.empty(Capacity(box=1)), np.zeros(3)).stage is None


def test_reach_within_limits_and_beyond_them_without(arm, runs):
    lim = arm.hardware_limits
    held = {k: _worst(lim, *runs[k][1:]) for k in ("on", "undamped")}
    free = _worst(lim, *runs["off"][1:])
    for worst in held.values():
        assert max(worst.values()) <= 1.0 + 1e-9, held
    # the same run without the limit tasks and the stage exceeds them
    assert free["velocity"] > 1.2 and free["acceleration"] > 2.0, free
    # joint 1 cruises at its speed barrier: with the speed damping it stops at its goal
    # (2.0 rad), without it overshoots (Sec. IV-B's "high inertia", docs/reach.md)
    over = {k: runs[k][1].x[:, 0].max() - GOAL[0] for k in DESIGNS}
    assert over["on"] < 0.01 and over["off"] < 0.01 and over["undamped"] > 0.2, over
    err = np.abs(runs["on"][1].x[-1] - GOAL).max()
    assert err < 0.01, err


@pytest.mark.slow  # 14 MotionBenchMaker problems, 10 s each, with and without limits (~3 min)
def test_mbm_problems_within_limits():
    """Issue 17's acceptance on the reaching problems of tests/data/mbm (kinematic rollout):
    with the limits every ratio <= 1 and no mesh collision; as many successes as without."""
    from pbds.bench.hardware_limits import reach_rows

    rows = reach_rows("tests/data/mbm")
    on = [r for r in rows if r["limits"]]
    off = [r for r in rows if not r["limits"]]
    assert len(on) == len(off) == 14 and not any("error" in r for r in rows)
    for r in on:
        assert max(r[k] for k in ("velocity", "acceleration", "jerk")) <= 1.0 + 1e-9, r
        assert not r["collided"], r
    assert sum(r["success"] for r in on) >= sum(r["success"] for r in off)
