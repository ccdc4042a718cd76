"""pbds.scenes.reach: one compiled program for every world and goal (compiles counted), goals
in joint space and as a frame pose, joint limits at distance 0, allowed contacts, moving
obstacles, bad input. A small 4-joint arm keeps the default run cheap; the Panda runs are
marked slow (and the example)."""

from __future__ import annotations

import contextlib
import re
import runpy
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds.errors import ConstraintViolationError, DomainError, NonFiniteError, ShapeError
from pbds.maps.primitives import INACTIVE_DISTANCE
from pbds.robots import JointSpec, SerialRobot
from pbds.scenes import JointGoal, PoseGoal, ReachDesign, barrier_for_length, reach
from pbds.world import Box, Capacity, Cylinder, HalfSpace, World

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


def _trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def toy_arm() -> SerialRobot:
    """A 4-joint arm (yaw, pitch, pitch, roll), 0.97 m tall at q = 0, with two 'finger'
    spheres at the tool."""
    joints = [
        JointSpec("j1", "revolute", _trans(0, 0, 0.1), "l1", (0, 0, 1), -2.9, 2.9),
        JointSpec("j2", "revolute", _trans(0, 0, 0.2), "l2", (0, 1, 0), -1.8, 1.8),
        JointSpec("j3", "revolute", _trans(0, 0, 0.35), "l3", (0, 1, 0), -2.5, 2.5),
        JointSpec("j4", "revolute", _trans(0, 0, 0.3), "l4", (0, 0, 1), -2.9, 2.9),
    ]
    spheres = [
        ("l1", (0, 0, 0.1), 0.06),
        ("l2", (0, 0, 0.1), 0.05),
        ("l2", (0, 0, 0.25), 0.05),
        ("l3", (0, 0, 0.1), 0.04),
        ("l3", (0, 0, 0.25), 0.04),
        ("l4", (0, 0, 0.05), 0.035),
        ("l4", (0, 0.03, 0.12), 0.015),
        ("l4", (0, -0.03, 0.12), 0.015),
    ]
    names = ["l1/0", "l2/0", "l2/1", "l3/0", "l3/1", "l4/0", "finger/0", "finger/1"]
    return SerialRobot.build(
        joints,
        base="l0",
        frames=[("hand_centre", "l4", _trans(0, 0, 0.12))],
        spheres=spheres,
        sphere_names=names,
        self_collision_pairs=[(0, 5), (0, 6), (0, 7), (1, 6), (1, 7)],
        name="toy",
    )


Q0 = np.array([0.0, 0.4, 1.2, 0.0])
Q_GOAL = np.array([1.0, 0.7, 0.9, 0.5])
CAP = Capacity(sphere=1, box=2, cylinder=1, capsule=1, halfspace=1)
GROUPS = [("finger",), ("l1", "l2", "l3", "l4")]  # group 1: the whole arm
DURATION = 4.0  # one sample count for every long rollout (one compiled program)


def make(toy, world, goal):
    """Every policy of these tests has this structure (capacity, groups): programs shared."""
    return reach(toy, world, goal, contact_groups=GROUPS)


def hand(toy, q):
    return np.asarray(toy.frame_pose(q, "hand_centre"))[:3, 3]


def worlds():
    """Three worlds of one capacity: different poses, sizes, masks, velocities, contacts."""
    cap = CAP
    a = World.from_primitives(
        [
            Box((0.05, 0.05, 0.1), (0.5, 0.4, 0.2), name="block"),
            Cylinder(0.03, 0.1, (-0.3, 0.4, 0.3)),
            HalfSpace((0, 0, 1), (0, 0, -0.01), name="floor"),
        ],
        cap,
    )
    b = a.with_box(1, (0.1, 0.02, 0.3), (0.1, -0.5, 0.3)).with_sphere(0, 0.05, (0.0, 0.6, 0.9))
    c = b.without("box", 0).with_capsule(0, 0.03, 0.2, (-0.5, -0.3, 0.4))
    c = c.with_allowed_contact("sphere", 0, 0).with_sphere(0, 0.04, (0.3, 0.3, 0.5), (0, 0, 0.1))
    return a, b, c


@pytest.fixture(scope="module")
def toy():
    return toy_arm()


@pytest.fixture(scope="module")
def joint_policy(toy):
    return make(toy, worlds()[0], Q_GOAL)


@contextlib.contextmanager
def counting_compiles():
    """Counts XLA backend compiles (every jit, also of eager ops) inside the block."""
    count = [0]

    def listener(event, duration, **kwargs):
        if event == BACKEND_COMPILE:
            count[0] += 1

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield count
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def test_one_program_serves_every_world_goal_and_robot_instance(toy, joint_policy):
    p = joint_policy
    w_a, w_b, w_c = worlds()
    qd = np.full(4, 0.1)
    rng = np.random.default_rng(0)
    goals = [JointGoal(jnp.asarray(Q_GOAL + rng.uniform(-0.2, 0.2, 4))) for _ in range(3)]

    def every_call(policy, world, goal):
        a = policy.acceleration(Q0, qd, world=world, goal=goal)
        b = policy.jit()(Q0, qd, world, goal)
        t = policy.rollout(Q0, duration=DURATION, world=world, goal=goal)
        return a, np.asarray(b), t

    first = every_call(p, w_a, goals[0])  # compiles the three programs (and eager ops)
    with counting_compiles() as count:
        outs = [every_call(p, w, g) for w, g in zip((w_b, w_c), goals[1:], strict=True)]
        again = make(toy_arm(), w_c, goals[2].q_goal)
        outs.append(every_call(again, w_c, goals[2]))
    assert count[0] == 0
    # the inputs reached the programs: other worlds and goals give other accelerations, the
    # same inputs the same ones, and the jitted call equals the validated one
    assert not np.allclose(first[0], outs[0][0])
    np.testing.assert_allclose(outs[1][0], outs[2][0], rtol=1e-12)
    for a, b, _ in (first, *outs):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_empty_slots_and_allowed_contacts_add_exactly_nothing(toy, joint_policy):
    """A world whose slots are all empty, or all allowed to the whole arm, gives the
    acceleration of the policy without obstacles; a box ahead of the moving hand does not."""
    none = reach(toy, World.empty(0), Q_GOAL)
    placed = worlds()[1]
    allowed = placed
    for kind in ("sphere", "box", "cylinder", "capsule", "halfspace"):
        for slot in range(CAP[kind]):
            allowed = allowed.with_allowed_contact(kind, slot, group=1)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, qd = Q0 + 0.3 * rng.normal(size=4), rng.normal(size=4)
        ref = none.acceleration(q, qd)
        for w in (World.empty(CAP), allowed):
            got = joint_policy.acceleration(q, qd, world=w, goal=Q_GOAL)
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
        v = (hand(toy, q + 1e-6 * qd) - hand(toy, q)) / 1e-6
        ahead = placed.with_box(0, (0.03,) * 3, hand(toy, q) + 0.1 * v / np.linalg.norm(v))
        assert not np.allclose(joint_policy.acceleration(q, qd, world=ahead, goal=Q_GOAL), ref)
    cl = joint_policy.clearances(Q0, allowed)
    assert set(cl) == {"joint_limits", "arm_vs_sphere", "arm_vs_box", "arm_vs_cylinder",
                       "arm_vs_capsule", "arm_vs_halfspace", "self_collision"}  # fmt: skip
    assert cl["arm_vs_box"].shape == (8, 2) and np.all(cl["arm_vs_box"] == INACTIVE_DISTANCE)


def test_joint_goal_reached_around_an_obstacle(toy, joint_policy):
    traj = joint_policy.rollout(Q0, duration=DURATION, dt=0.01)
    assert np.max(np.abs(traj.x[-1] - Q_GOAL)) < 0.05
    clear = np.array(
        [min(v.min() for v in joint_policy.clearances(q).values()) for q in traj.x[::10]]
    )
    assert clear.min() > 0
    assert np.all(np.isfinite(traj.x)) and np.all(traj.rcond > 1e-10)


def test_pose_goal_reached(toy):
    T = np.asarray(toy.frame_pose(Q_GOAL, "hand_centre"))
    policy = make(toy, worlds()[0], T)
    assert isinstance(policy.goal, PoseGoal)
    traj = policy.rollout(Q0, duration=DURATION, dt=0.01)
    T_end = np.asarray(toy.frame_pose(traj.x[-1], "hand_centre"))
    assert np.linalg.norm(T_end[:3, 3] - T[:3, 3]) < 5e-3
    cos = (np.trace(T[:3, :3].T @ T_end[:3, :3]) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 1.0


def test_states_and_goals_on_joint_limits_are_legal(toy):
    lo, hi = toy.joint_limits
    start = np.array([lo[0], hi[1], 0.5, hi[3]])  # exactly on three limits
    goal = np.array([lo[0], 0.3, hi[2], hi[3] - 1.0])  # j1 stays on its limit, j3 goes to one
    policy = make(toy, World.empty(CAP), goal)
    cl = policy.clearances(start)["joint_limits"]
    m = ReachDesign().joint_limit_margin
    np.testing.assert_allclose(np.sort(cl)[:3], m, atol=1e-12)  # distance 0 -> the margin
    assert policy.clearances(goal)["self_collision"].min() > 0.05  # a feasible goal
    a = policy.acceleration(start, np.zeros(4))
    assert np.all(np.isfinite(a))
    traj = policy.rollout(start, duration=DURATION, dt=0.01)
    assert np.max(np.abs(traj.x[-1] - goal)) < 0.05
    assert np.all(traj.x >= lo - m) and np.all(traj.x <= hi + m)


def test_allowed_contacts_are_masked_per_group(toy, joint_policy):
    grasped = worlds()[0].with_sphere(0, 0.02, hand(toy, Q0), name="grasped")
    with pytest.raises(ConstraintViolationError, match=r"finger/.*sphere slot 0"):
        joint_policy.rollout(Q0, duration=DURATION, world=grasped)
    allowed = grasped.with_allowed_contact("sphere", 0, group=0)
    cl = joint_policy.clearances(Q0, allowed)["arm_vs_sphere"][:, 0]
    finger = ["finger" in n for n in np.array(toy.sphere_names)[toy.sphere_link > 0]]
    assert np.all(cl[finger] == INACTIVE_DISTANCE)
    assert np.all(cl[~np.array(finger)] < INACTIVE_DISTANCE)
    joint_policy.rollout(Q0, duration=DURATION, world=allowed)  # legal now


def test_a_moving_obstacle_pushes_a_resting_arm_away(toy, joint_policy):
    """The barrier acts on the obstacle-relative rate: an arm at rest at its goal gives way
    to a ball coming at it (a still-world barrier only brakes the robot's own motion)."""
    start = hand(toy, Q_GOAL) + np.array([0.0, 0.0, 0.25])
    still = worlds()[0].with_sphere(0, 0.03, start)
    ball = still.with_sphere(0, 0.03, start, v_world_obj=(0.0, 0.0, -0.3))
    np.testing.assert_allclose(
        joint_policy.acceleration(Q_GOAL, np.zeros(4), world=still, goal=Q_GOAL), 0, atol=1e-9
    )
    traj = joint_policy.rollout(Q_GOAL, duration=DURATION / 2, dt=0.005, world=ball, goal=Q_GOAL)
    clear = [
        joint_policy.clearances(q, ball.at(t))["arm_vs_sphere"].min()
        for q, t in zip(traj.x[::10], traj.t[::10], strict=True)
    ]
    assert min(clear) > 0
    assert np.max(np.abs(traj.x - Q_GOAL)) > 0.05  # it moved out of the way


def test_bad_input_is_named(toy, joint_policy):
    p = joint_policy
    with pytest.raises(DomainError, match="j2=2"):
        reach(toy, World.empty(0), [0, 2.0, 0, 0])
    with pytest.raises(ShapeError, match="goal"):
        reach(toy, World.empty(0), np.zeros(3))
    with pytest.raises(DomainError, match="capacity"):
        p.acceleration(Q0, np.zeros(4), world=World.empty(1))
    with pytest.raises(DomainError, match="joint goal"):
        p.acceleration(Q0, np.zeros(4), goal=np.eye(4))
    with pytest.raises(NonFiniteError, match="qd"):
        p.acceleration(Q0, [0, np.nan, 0, 0])
    with pytest.raises(DomainError, match="rotation"):
        reach(toy, World.empty(0), PoseGoal(np.zeros(3), 2 * np.eye(3)))
    with pytest.raises(DomainError, match="'palm' names no sphere"):
        reach(toy, World.empty(0), Q_GOAL, contact_groups=[("palm",)])
    with pytest.raises(DomainError, match=r"ReachDesign\.beta_obstacle"):
        ReachDesign(beta_obstacle=-1.0)
    with pytest.raises(DomainError, match="World"):
        reach(toy, [Box((0.1,) * 3)], Q_GOAL)
    hand = np.asarray(toy.frame_pose(Q0, "hand_centre"))[:3, 3]
    wall = worlds()[0].with_box(1, (0.05, 0.05, 0.05), hand, name="crate")
    with pytest.raises(ConstraintViolationError, match="box slot 1"):
        p.rollout(Q0, duration=DURATION, world=wall)


def test_barrier_for_length():
    assert barrier_for_length(1.0) == (2.0, 2.0)  # the paper's (2, 2) at unit length
    a, b = barrier_for_length(0.03)
    assert b == 2.0 and abs(a - 1.8e-3) < 1e-15
    assert ReachDesign().obstacle_barrier == (a, b)
    with pytest.raises(DomainError):
        barrier_for_length(0.0)


# -- the Panda (slow: each Panda program compiles for 10-30 s) ----------------------------------
@pytest.mark.slow
def test_panda_one_program_for_every_world():
    panda = pbds.robots.Panda()
    boxes = [Box((0.05, 0.2, 0.2), (0.6, 0.0, 0.4)), Box((0.3, 0.3, 0.02), (0.5, 0.3, 0.1))]
    cap = Capacity(box=12, cylinder=10)
    w1 = World.from_primitives(boxes, cap)
    w2 = World.from_primitives([boxes[0], Cylinder(0.03, 0.07, (0.5, -0.3, 0.3))], cap)
    q0 = np.asarray(panda.q0)
    fingers = [("left_finger", "right_finger")]
    p = reach(panda, w1, q0 + 0.2, contact_groups=fingers)
    f = p.jit()
    f(q0, np.zeros(7), w1, p.goal)
    with counting_compiles() as count:
        p2 = reach(
            pbds.robots.Panda(), w2, q0 - 0.2, contact_groups=[("left_finger", "right_finger")]
        )
        a = p2.jit()(q0, np.zeros(7), w2, p2.goal)
    assert count[0] == 0 and np.all(np.isfinite(np.asarray(a)))


def test_reach_among_obstacles_example_and_the_docs():
    """The example (the Panda among a wall, a bottle and a table), then the code blocks of
    docs/reach.md (the same policy structure: its programs are reused)."""
    out = runpy.run_path(str(EXAMPLES / "reach_among_obstacles.py"), run_name="example")["run"]()
    assert out["position_error"] < 5e-3
    assert out["angle_error_deg"] < 1.0
    assert out["min_clearance"] > 0
    doc = (EXAMPLES.parent / "docs" / "reach.md").read_text()
    namespace: dict = {}
    for block in re.findall(r"```python\n(.*?)```", doc, flags=re.S):
        exec(compile(block, "docs/reach.md", "exec"), namespace)


@pytest.mark.slow
def test_safe_and_plain_rollouts_of_the_time_varying_policy(toy, joint_policy):
    """The ReachPolicy through pbds.safe.rollout (adaptive, moving ball) and pbds.rollout
    directly (a TimeVaryingPolicy): no failure, positive clearances, the same end state as
    the policy's own rollout in a still world."""
    start = hand(toy, Q_GOAL) + np.array([0.0, 0.0, 0.25])
    ball = worlds()[0].with_sphere(0, 0.03, start, v_world_obj=(0.0, 0.0, -0.3))
    traj = joint_policy.rollout(Q_GOAL, duration=2.0, dt=0.01, world=ball, safe=True)
    clear = [
        joint_policy.clearances(q, ball.at(t))["arm_vs_sphere"].min()
        for q, t in zip(traj.x[::10], traj.t[::10], strict=True)
    ]
    assert min(clear) > 0 and np.all(np.isfinite(traj.x))
    bound = joint_policy.with_inputs(worlds()[0], Q_GOAL)
    plain = pbds.rollout(bound, Q0, np.zeros(4), DURATION, 0.01)
    own = joint_policy.rollout(Q0, duration=DURATION)
    np.testing.assert_allclose(plain.x[-1], own.x[-1], atol=1e-8)


def test_urdf_arm_example():
    """examples/urdf_arm_reach.py: a six-joint arm from its URDF (cylinder links, a fixed
    tool point) reaches a pose past a wall (its own compiled program)."""
    out = runpy.run_path(str(EXAMPLES / "urdf_arm_reach.py"), run_name="example")["run"]()
    assert out["position_error"] < 5e-3
    assert out["angle_error_deg"] < 1.0
    assert out["min_clearance"] > 0
