"""The Panda mug-grasping scene (issue 4): success on scenarios 1-5, tree = flat, analytic
jets = autodiff, bad input, no retrace, the state machine, custom placements, batching."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import geometry
from pbds.errors import DomainError, NonFiniteError, PBDSError, ShapeError
from pbds.maps.jacobian import Dense, Identity
from pbds.maps.robot import ArmKinematics
from pbds.policy import push_jet
from pbds.scenes import MugState, mug_grasp, scene_boxes
from pbds.scenes.mug_tasks import flatten_policy, set_inputs

mg = sys.modules["pbds.scenes.mug_grasp"]
INCH, FOOT = 0.0254, 0.3048


@pytest.fixture(scope="module")
def scene5():
    return mug_grasp(5)


# --------------------------------------------------------------------------- success
@pytest.mark.parametrize(
    "scenario",
    # 1 (static mug) and 5 (moving mug) in every run; 2-4 behind -m slow to keep `make test`
    # within its 10-minute budget (15-25 s each; the MuJoCo loop and the demos cover 5 and 1)
    [pytest.param(s, marks=() if s in (1, 5) else pytest.mark.slow) for s in (1, 2, 3, 4, 5)],
)
def test_scenario_succeeds(scenario):
    scene = mug_grasp(scenario)
    traj = scene.rollout()
    n = round(scene.duration / scene.dt)
    assert traj.x.shape == (n, 7) and traj.t.shape == (n,) and traj.mode.shape == (n,)
    np.testing.assert_allclose(traj.t[1], scene.dt)
    r = scene.evaluate(traj)
    assert r["rim_distance"] <= 0.005, r
    assert r["approach_angle_deg"] <= 10.0, r
    assert r["closing_angle_deg"] <= 10.0, r
    assert r["min_obstacle_clearance"] > 0, r
    assert r["min_self_clearance"] > 0, r
    assert r["min_joint_margin"] > 0, r
    assert r["success"] is True
    # the state machine: grasp mode only while the mug is slow, and it ends in grasp mode
    speed = np.linalg.norm([scene.mug_velocity(t) for t in traj.t], axis=1)
    assert np.all(speed[traj.mode == 1] <= scene.design.mug_speed_threshold)
    assert traj.mode[-1] == 1 and traj.mode[0] == 0


# --------------------------------------------------------------------------- tree vs flat
def _states(scene, k, seed, speed=1.0):
    """Random states with every constraint satisfied (>= 3 mm), the mug next to the hand
    in every other one (so that the mug tasks and its barriers are active)."""
    rng = np.random.default_rng(seed)
    lo, hi = scene.robot.joint_limits
    out = []
    while len(out) < k:
        mode = len(out) % 2
        q = rng.uniform(lo + 0.1, hi - 0.1)
        t = rng.uniform(0.0, scene.duration)
        p = scene.mug_position(t)
        if mode:
            hand = np.asarray(scene.robot.hand_pose(q))[:3, 3]
            p = hand - np.array([0.03, 0.0, 0.16]) + rng.normal(size=3) * 0.01
        mug = scene._core.figures(jnp.asarray(q)[None], jnp.asarray(p)[None])
        if min(float(mug["obstacle_clearance"][0]), float(mug["self_clearance"][0])) < 3e-3:
            continue
        out.append((q, speed * rng.normal(size=7), p, scene.mug_velocity(t), mode))
    return out


def _qdd(P, r):
    return np.linalg.solve(np.asarray(P), np.asarray(r))


def test_tree_flat_and_shared_jet_evaluations_agree(scene5):
    """The tree, the flat policy (every map composed to the root, pushed by nested forward
    mode) and the tree evaluated with the kinematics jet handed in (the scene's call) agree.
    The engine also equalled the deleted hand-fused evaluator (scenes/fast_tree.py) bit for
    bit on the mug scenes' calls before it was removed (see CHANGELOG)."""
    base = scene5._core.policy
    tree_fn = jax.jit(lambda pol, q, qd: pol.chart_terms(0, q, qd))  # also the flat policy
    node = base.children[-1]

    def shared(pol, q, qd):
        kin = node.map.jet((q, qd, jnp.zeros_like(q), Identity(7)))
        return pol.chart_terms(0, q, qd, pushed={node.name: kin})

    fast_fn = jax.jit(shared)
    # slow states: near the boundary of a hardware-limit task (a joint at its speed barrier,
    # an approach on its braking curve) P is as ill-conditioned as at a barrier contact
    for q, qd, p, v, mode in _states(scene5, 4, seed=3, speed=0.3):
        az = jnp.asarray([np.cos(1.0 + mode), np.sin(1.0 + mode)])
        pol = set_inputs(base, jnp.asarray(p), jnp.asarray(mode), az, jnp.asarray(v))
        flat = flatten_policy(pol)
        q, qd = jnp.asarray(q), jnp.asarray(qd)
        a_tree = _qdd(*tree_fn(pol, q, qd))
        a_flat = _qdd(*tree_fn(flat, q, qd))
        a_fast = _qdd(*fast_fn(pol, q, qd))
        scale = np.linalg.norm(a_tree)
        assert scale > 0
        assert np.linalg.norm(a_flat - a_tree) <= 1e-10 * scale
        assert np.linalg.norm(a_fast - a_tree) <= 1e-10 * scale


def _dense(jet):
    return (*jet[:3], jet[3].dense())


def test_analytic_jets_match_autodiff(scene5):
    robot = scene5.robot
    node = scene5.policy.children[-1]
    ref = ArmKinematics(robot, None, analytic=False)
    rng = np.random.default_rng(0)
    lo, hi = robot.joint_limits
    kin_fn = jax.jit(lambda q, qd: _dense(node.map.jet((q, qd, jnp.zeros(7), Identity(7)))))
    ad_fn = jax.jit(lambda m, q, qd: push_jet(m, (q, qd, jnp.zeros(7), jnp.eye(7))))
    fam_jet = jax.jit(lambda m, kin: _dense(m.jet((*kin[:3], Dense(kin[3])))))
    fam_ad = jax.jit(lambda m, kin: push_jet(m, kin))
    for _ in range(3):
        q = jnp.asarray(rng.uniform(lo, hi))
        qd = jnp.asarray(rng.normal(size=7))
        kin = kin_fn(q, qd)
        kin_ad = ad_fn(ref, q, qd)
        for a, b in zip(kin, kin_ad, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)
        # the map's custom forward-mode rule (used by the engine) equals autodiff of the chain
        for a, b in zip(ad_fn(node.map, q, qd), kin_ad, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)
        for task in node.children[:3]:  # boxes, mug, self-collision families
            m = task.map
            if task.name == "arm_vs_mug":  # place the mug among the spheres, moving
                S = robot.num_spheres
                c = np.asarray(kin[0][: 3 * S]).reshape(S, 3)
                m = pbds._pytree.replace(
                    m, base=jnp.asarray(c[40] - [0.02, 0.0, 0.05]), velocity=jnp.ones(3)
                )
            got = fam_jet(m, kin)
            want = fam_ad(m, kin)
            np.testing.assert_allclose(got[0], want[0], atol=1e-14)
            for a, b in zip(got[1:], want[1:], strict=True):
                # the mug's obstacle-rate coordinate enters by value only (see its jet)
                np.testing.assert_allclose(a[:, :1], b[:, :1], rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- bad input
def test_bad_inputs(scene5):
    with pytest.raises(ShapeError):
        mug_grasp(1, q0=np.zeros(6))
    lo, hi = scene5.robot.joint_limits
    with pytest.raises(DomainError):
        mug_grasp(1, q0=hi + 0.1)
    st = scene5.initial_state
    with pytest.raises(ShapeError):
        scene5.acceleration(np.zeros(6), np.zeros(6), 0.0, st)
    with pytest.raises(DomainError, match="joint limits"):
        scene5.acceleration(lo - 0.01, np.zeros(7), 0.0, st)
    with pytest.raises(NonFiniteError):
        mug_grasp(mug_position=lambda t: np.array([0.5, 0.5, np.nan if t > 1 else 0.0]), duration=2)
    with pytest.raises(NonFiniteError):
        mug_grasp(mug_position=[0.5, np.inf, 0.0], duration=2)
    with pytest.raises(ShapeError):
        mug_grasp(mug_position=lambda t: np.zeros(2), duration=2)
    boxes = scene_boxes()
    bad = [*boxes[:-1], ("box6", boxes[-1][1], boxes[-1][2], np.array([0.1, 0.0, 0.1]))]
    with pytest.raises(DomainError, match="positive"):
        mug_grasp(1, obstacles=bad)
    bad = [*boxes[:-1], ("box6", boxes[-1][1], boxes[-1][2], np.array([0.1, -0.2, 0.1]))]
    with pytest.raises(DomainError, match="positive"):
        mug_grasp(1, obstacles=bad)
    for kw in ({}, {"mug_position": (0.5, 0.5, 0.0)}):
        with pytest.raises(DomainError):
            mug_grasp(**kw)
    for sc in (0, 6, 2.5, True):
        with pytest.raises(DomainError):
            mug_grasp(sc)
    # everything above is a PBDSError
    with pytest.raises(PBDSError):
        mug_grasp(1, q0=np.zeros(6))


# --------------------------------------------------------------------------- retracing
def test_no_retrace_on_new_values(scene5):
    rng = np.random.default_rng(1)
    st = scene5.initial_state
    qdd, st = scene5.acceleration(scene5.q0, scene5.qd0, 0.0, st)
    n = mg.trace_counts["acceleration"]
    other = mug_grasp(3)  # another mug motion, same structure: same compiled function
    for scene in (scene5, other):
        for t in (0.37, 4.2):
            q = scene.q0 + rng.normal(size=7) * 0.05
            qdd, st = scene.acceleration(q, rng.normal(size=7), t, st)
            assert np.all(np.isfinite(np.asarray(qdd)))
    assert mg.trace_counts["acceleration"] == n


# --------------------------------------------------------------------------- API
def test_scene_attributes_and_obstacles():
    scene = mug_grasp(1)
    lo, hi = scene.robot.joint_limits
    np.testing.assert_allclose(scene.q0, (lo + hi) / 2)
    np.testing.assert_array_equal(scene.qd0, np.zeros(7))
    assert scene.duration == 4.0 and scene.dt == 0.01
    assert scene.mug_radius == 0.04 and scene.mug_height == 0.105
    np.testing.assert_allclose(scene.mug_position(1.0), [0.5, 0.5, 0.0])
    names = [b[0] for b in scene.obstacle_boxes]
    assert names == ["table", "box1", "box2", "box3", "box4", "box5", "box6"]
    table = scene.obstacle_boxes[0]
    np.testing.assert_allclose(table[1] - table[3], [0.0, 0.0, -FOOT])
    np.testing.assert_allclose(2 * table[3], np.array([9, 12, 1]) * FOOT)
    b3 = scene.obstacle_boxes[3]
    np.testing.assert_allclose(b3[1], [0.5, 0.2, 5.25 * INCH])
    np.testing.assert_allclose(b3[1][2] + np.abs(b3[2][2]) @ b3[3], 10.5 * INCH)  # top
    assert isinstance(scene.initial_state, MugState) and int(scene.initial_state.mode) == 0
    robot = scene.robot
    assert scene.info["mug_pairs"] == len(robot.moving_spheres)  # every moving sphere
    assert scene.info["self_pairs"] == len(robot.self_collision_pairs)


def test_scenario_motions():
    s4 = mug_grasp(4)
    np.testing.assert_allclose(s4.mug_position(0.0), [0.9, 0.35, 10 * INCH], atol=2e-3)
    np.testing.assert_allclose(s4.mug_position(10.0), [0.45, 0.5, 0.0], atol=1e-6)
    # s(t_min) = s_min + 0.01: the mug has moved 0.01 along the spline at t_min
    s5 = mug_grasp(5)
    p1, p1dot = np.array([0.9, 0.9, 0.0]), 0.1 * np.array([-1.0, -1.0, 3.0])
    c = (np.array([0.1, 0.2, 0.0]) - p1 - p1dot * 4.9) / 4.9**2
    np.testing.assert_allclose(s5.mug_position(0.3), p1 + p1dot * 0.01 + c * 1e-4, atol=1e-12)
    # velocities are the time derivative of the positions
    for t in (0.7, 2.0, 4.4):
        fd = (s5.mug_position(t + 1e-6) - s5.mug_position(t - 1e-6)) / 2e-6
        np.testing.assert_allclose(s5.mug_velocity(t), fd, atol=1e-7)


def test_custom_mug_functions():
    # a JAX-traceable function is used exactly, a NumPy-only one through a sampled table
    f_jax = lambda t: jnp.array([0.45 + 0.01 * t, 0.45, 0.0])  # noqa: E731
    f_np = lambda t: np.array([0.45 + 0.01 * np.sin(t), 0.45, 0.0])  # noqa: E731
    for f, kind in ((f_jax, "FunctionMug"), (f_np, "TableMug")):
        scene = mug_grasp(mug_position=f, duration=1.0)
        assert type(scene.mug_motion).__name__ == kind
        np.testing.assert_allclose(scene.mug_position(0.5), np.asarray(f(0.5)), atol=1e-12)
        p = scene.mug_motion.position(jnp.asarray(0.37))  # as the compiled policy sees it
        np.testing.assert_allclose(p, np.asarray(f(0.37)), atol=1e-6)
    traj = scene.rollout(duration=0.2)
    assert traj.x.shape == (20, 7) and np.all(np.isfinite(traj.x))
    np.testing.assert_allclose(traj.mug[7], np.asarray(f_np(0.07)), atol=1e-6)


@pytest.mark.slow  # make test budget (10 min): the batched rollouts take ~40 s at one CPU
def test_vmap_and_batched_rollouts(scene5):
    fn = scene5.acceleration_fn()
    rng = np.random.default_rng(5)
    B = 6
    q = scene5.q0 + 0.05 * rng.normal(size=(B, 7))
    qd = rng.normal(size=(B, 7))
    st = jax.tree.map(lambda a: jnp.stack([a] * B), scene5.initial_state)
    batched = jax.jit(jax.vmap(fn, in_axes=(None, 0, 0, None, 0)))(
        scene5.mug_motion, jnp.asarray(q), jnp.asarray(qd), 1.0, st
    )[0]
    single = np.stack(
        [
            np.asarray(scene5.acceleration(q[i], qd[i], 1.0, scene5.initial_state)[0])
            for i in range(B)
        ]
    )
    np.testing.assert_allclose(np.asarray(batched), single, rtol=1e-9, atol=1e-9)
    chunked, states = scene5.batched_acceleration(q, qd, 1.0, scene5.initial_state, chunk=4)
    np.testing.assert_allclose(np.asarray(chunked), single, rtol=1e-9, atol=1e-9)
    assert states.data.shape == (B, 7)
    tr = scene5.rollout_batch(q[:2], duration=0.1)
    assert tr.x.shape == (2, 10, 7)
    one = scene5.rollout(q0=q[1], duration=0.1)
    np.testing.assert_allclose(tr.x[1], one.x, atol=1e-9)


def test_moving_mug_pushes_a_resting_arm_away():
    """The mug barrier sees the obstacle's own motion: the arm at rest is pushed away."""
    scene = mug_grasp(1)
    core = scene._core
    q = jnp.asarray(scene.q0)
    kin = jax.jit(core._kinematics)(q, jnp.zeros(7))
    S = scene.robot.num_spheres
    c = np.asarray(kin[0][: 3 * S]).reshape(S, 3)
    k = scene.robot.sphere_bodies.index("left_finger") + 2  # a finger sphere
    r = float(np.asarray(scene.robot.sphere_radii)[k])
    # mug wall 5 mm from the sphere, moving towards it at 0.3 m/s (along -x)
    base = c[k] + np.array([0.04 + r + 0.005, 0.0, -0.05])
    v = np.array([-0.3, 0.0, 0.0])
    st = MugState.make(1, [1.0, 0.0], base)
    fn = jax.jit(lambda p, v: core.policy_accel(p, v, st, q, jnp.zeros(7), kin))
    qdd_moving = fn(jnp.asarray(base), jnp.asarray(v))
    qdd_static = fn(jnp.asarray(base), jnp.zeros(3))
    J = np.asarray(kin[3].dense())[3 * k : 3 * k + 3]  # the screw form, made dense
    acc_x = lambda a: float((J @ np.asarray(a))[0])  # noqa: E731
    assert acc_x(qdd_moving) < acc_x(qdd_static) - 1.0  # pushed along -x, with the mug
    d = float(geometry.cup_distance(c[k], base, np.array([0, 0, 1.0]), 0.04, 0.105)) - r
    assert 0 < d < 0.01
