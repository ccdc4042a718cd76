"""Panda kinematics, collision spheres and self-collision pairs; SerialRobot basics.

The MuJoCo cross-checks use the Panda MJCF shipped in the PyPI package dm-robotics-panda
(hand attached at -45 deg about the flange as dm_robotics does, finger joints at the robot's
``finger_opening``, 0.04 by default: the open hand).
Frame correspondence (fixed offsets, all identities, checked below):
``link0..link7`` = ``panda_link0..7``, ``flange`` = ``panda_link8``, ``hand`` =
``hand/panda_hand``, ``left_finger`` = ``hand/panda_rightfinger`` and ``right_finger`` =
``hand/panda_leftfinger`` (the dm_robotics model names its fingers the other way round).
"""

from __future__ import annotations

import importlib.util

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.robots import JointSpec, Panda, SerialRobot

HI = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
LO = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])

_MUJOCO = importlib.util.find_spec("mujoco") is not None
_DM = _MUJOCO and importlib.util.find_spec("dm_robotics") is not None
if _DM:
    _DM = importlib.util.find_spec("dm_robotics.panda") is not None
needs_mujoco = pytest.mark.skipif(
    not _DM, reason="needs mujoco and dm-robotics-panda (pip install mujoco dm-robotics-panda)"
)


@pytest.fixture(scope="module")
def panda() -> Panda:
    return Panda()


@pytest.fixture(scope="module")
def mj_model():
    from pbds.robots._fit_spheres import load_mujoco_panda

    return load_mujoco_panda()


def _random_q(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LO, HI, size=(n, 7))


def _rot_angle(R1: np.ndarray, R2: np.ndarray) -> float:
    """Angle of R1^T R2, accurate for small angles."""
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(R1 - R2) / (2.0 * np.sqrt(2.0)))))


# --------------------------------------------------------------------------- basics
def test_limits_q0_and_names(panda: Panda) -> None:
    lo, hi = panda.joint_limits
    assert isinstance(lo, np.ndarray) and lo.shape == (7,) and hi.shape == (7,)
    np.testing.assert_array_equal(lo, LO)
    np.testing.assert_array_equal(hi, HI)
    np.testing.assert_allclose(panda.q0, (LO + HI) / 2)
    assert panda.dof == 7
    assert panda.link_names == tuple(f"link{i}" for i in range(8))
    assert panda.frame_names == ("flange", "hand", "hand_centre", "left_finger", "right_finger")
    assert len(panda.sphere_names) == panda.num_spheres == len(panda.sphere_bodies)


def test_zero_configuration_geometry(panda: Panda) -> None:
    q = np.zeros(7)
    T = np.asarray(panda.hand_pose(q))
    # At q = 0 the arm is stretched up with the hand pointing down.
    np.testing.assert_allclose(
        T[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107 - 0.08], atol=1e-15
    )
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(panda.T_world_flange(q))[:3, 3], [0.088, 0, 0.926], atol=1e-15
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_hand_and_finger_frames(panda: Panda, seed: int) -> None:
    q = _random_q(1, seed)[0]
    T_flange = np.asarray(panda.T_world_flange(q))
    T_hand = np.asarray(panda.T_world_hand(q))
    c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
    np.testing.assert_allclose(
        T_flange[:3, :3].T @ T_hand[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-14
    )
    np.testing.assert_allclose(T_hand[:3, 3], T_flange[:3, 3], atol=1e-15)
    T_centre = np.asarray(panda.hand_pose(q))
    np.testing.assert_allclose(T_centre[:3, 3], T_hand[:3, 3] + 0.08 * T_hand[:3, 2], atol=1e-14)
    F = np.asarray(panda.finger_poses(q))
    p_hand = [np.linalg.solve(T_hand, f[:, 3])[:3] for f in F]
    np.testing.assert_allclose(p_hand[0], [0.0, 0.04, 0.0584], atol=1e-14)
    np.testing.assert_allclose(p_hand[1], [0.0, -0.04, 0.0584], atol=1e-14)
    # Each finger frame's y axis points away from the gap.
    np.testing.assert_allclose(F[0][:3, 1], T_hand[:3, 1], atol=1e-14)
    np.testing.assert_allclose(F[1][:3, 1], -T_hand[:3, 1], atol=1e-14)
    np.testing.assert_allclose(np.asarray(panda.frame_pose(q, "left_finger")), F[0])


def test_validate_configuration(panda: Panda) -> None:
    q = panda.validate_configuration(panda.q0)
    assert q.dtype == np.float64
    with pytest.raises(ShapeError):
        panda.validate_configuration(np.zeros(6))
    with pytest.raises(DomainError):
        panda.validate_configuration(np.zeros(7))  # joint 4 limit is [-3.07, -0.07]
    bad = panda.q0.copy()
    bad[2] = np.nan
    with pytest.raises(NonFiniteError):
        panda.validate_configuration(bad)
    with pytest.raises(ShapeError):
        panda.link_poses(jnp.zeros(8))
    with pytest.raises(DomainError):
        panda.frame_pose(panda.q0, "no_such_frame")
    assert isinstance(ShapeError("x"), pbds.PBDSError)


def test_one_pass_forward_matches_methods(panda: Panda) -> None:
    q = _random_q(1, 3)[0]
    fk = jax.jit(panda.forward)(q)
    np.testing.assert_allclose(fk.T_world_link, panda.link_poses(q), atol=1e-15)
    np.testing.assert_allclose(fk.T_world_frame[2], panda.hand_pose(q), atol=1e-15)
    centres, radii = panda.collision_spheres(q)
    np.testing.assert_allclose(fk.sphere_centres, centres, atol=1e-15)
    assert centres.shape == (panda.num_spheres, 3) and radii.shape == (panda.num_spheres,)
    # vmap over a batch of configurations
    Q = _random_q(5, 4)
    hp = jax.vmap(panda.hand_pose)(Q)
    assert hp.shape == (5, 4, 4)
    np.testing.assert_allclose(hp[2], panda.hand_pose(Q[2]), atol=1e-15)


def test_base_pose_moves_everything() -> None:
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.1, -0.2, 0.3]
    q = _random_q(1, 5)[0]
    moved, base = Panda(T_world_base=T), Panda()
    np.testing.assert_allclose(moved.hand_pose(q), T @ np.asarray(base.hand_pose(q)), atol=1e-14)
    c1, _ = moved.collision_spheres(q)
    c0, _ = base.collision_spheres(q)
    np.testing.assert_allclose(c1, np.asarray(c0) @ T[:3, :3].T + T[:3, 3], atol=1e-14)
    again = base.with_base(T)
    assert (
        type(again) is Panda and again.self_collision_pairs.shape == base.self_collision_pairs.shape
    )
    np.testing.assert_allclose(again.hand_pose(q), moved.hand_pose(q), atol=1e-15)
    with pytest.raises(DomainError):
        base.with_base(2 * np.eye(4))
    with pytest.raises(DomainError):
        base.replace(no_such_field=1)


# --------------------------------------------------------------------------- MuJoCo
@needs_mujoco
def test_fk_matches_mujoco(panda: Panda, mj_model) -> None:
    from pbds.robots._fit_spheres import MJ_BODY, mujoco_state

    fk = jax.jit(panda.forward)
    names = list(panda.link_names) + list(panda.frame_names)
    compared = [n for n in names if n in MJ_BODY]
    assert len(compared) == 12  # all links, flange, hand, both fingers (hand_centre: no body)
    offsets = None
    for q in _random_q(25, 11):
        data = mujoco_state(mj_model, q)
        r = fk(q)
        ours = np.concatenate([np.asarray(r.T_world_link), np.asarray(r.T_world_frame)])
        T_off = []
        for n in compared:
            b = mj_model.body(MJ_BODY[n]).id
            T_mj = np.eye(4)
            T_mj[:3, :3] = data.xmat[b].reshape(3, 3)
            T_mj[:3, 3] = data.xpos[b]
            T = ours[names.index(n)]
            assert np.abs(T[:3, 3] - T_mj[:3, 3]).max() < 1e-6, n
            assert _rot_angle(T[:3, :3], T_mj[:3, :3]) < 1e-6, n
            T_off.append(np.linalg.solve(T, T_mj))
        # The fixed offsets between our frames and MuJoCo's bodies are identities.
        offsets = np.asarray(T_off) if offsets is None else offsets
        np.testing.assert_allclose(T_off, offsets, atol=1e-6)
    np.testing.assert_allclose(offsets, np.broadcast_to(np.eye(4), offsets.shape), atol=1e-6)


@needs_mujoco
def test_spheres_cover_mujoco_meshes(panda: Panda, mj_model) -> None:
    """Every mesh vertex of links 1-7, the hand and the fingers inside the spheres (to the
    1e-6 m the models agree); the base above its mounting plate within 9 mm (98 % of its
    vertices within 2 mm).

    The base's 1 cm mounting plate (link0 vertices below z = 0.01 in its frame) lies on the
    table and is deliberately not covered (base spheres stay 5 mm above the table). More
    configurations and finger openings: ``tests/test_robot_collision.py`` (-m slow).
    """
    from pbds.robots._fit_spheres import mujoco_state, world_vertices

    spheres = jax.jit(panda.collision_spheres)
    gaps: dict[str, list[np.ndarray]] = {}
    for q in _random_q(4, 21):
        data = mujoco_state(mj_model, q, panda.finger_opening)
        c, r = (np.asarray(a) for a in spheres(q))
        for body, V in world_vertices(mj_model, data).items():
            if body == "link0":
                V = V[V[:, 2] >= 0.01]  # base at the origin, z up
            d = np.sqrt(((V[:, None, :] - c[None]) ** 2).sum(-1)) - r[None]
            gaps.setdefault(body, []).append(d.min(axis=1))
    per_body = {b: np.concatenate(g) for b, g in gaps.items()}
    assert len(per_body) == 11
    for body, g in per_body.items():
        assert g.max() <= (0.009 if body == "link0" else 1e-6), body
    assert np.mean(per_body["link0"] <= 0.002) > 0.97


def test_sphere_constraints(panda: Panda) -> None:
    """Finger spheres reach at most 4 mm into the gap, palm spheres stay below the grasp,
    base spheres above the table."""
    q = _random_q(1, 7)[0]
    c, r = (np.asarray(a) for a in panda.collision_spheres(q))
    T_hand = np.asarray(panda.T_world_hand(q))
    c_hand = (c - T_hand[:3, 3]) @ T_hand[:3, :3]
    bodies = np.asarray(panda.sphere_bodies)
    fingers = np.isin(bodies, ["left_finger", "right_finger"])
    assert fingers.sum() >= 2
    # The gap between the pads (|y| < 0.04 in the hand frame) is free of spheres but for
    # 4 mm along each pad face.
    assert np.all(np.abs(c_hand[fingers, 1]) - r[fingers] >= 0.04 - 0.004 - 1e-12)
    assert np.any(np.abs(c_hand[fingers, 1]) - r[fingers] < 0.04)  # the pads are covered
    hand = bodies == "hand"
    assert np.all(c_hand[hand, 2] + r[hand] <= 0.072 + 1e-12)
    base = bodies == "link0"
    assert np.all(c[base, 2] - r[base] >= 0.005 - 1e-12)
    assert 40 <= panda.num_spheres <= 60
    assert np.all(panda.sphere_link[~base] > 0)
    np.testing.assert_array_equal(panda.moving_spheres, np.flatnonzero(~base))


# --------------------------------------------------------------------------- self-collision
def test_self_collision_pairs_rule(panda: Panda) -> None:
    P = panda.self_collision_pairs
    link = panda.sphere_link
    assert P.ndim == 2 and P.shape[1] == 2 and len(P) > 0
    assert np.all(P[:, 0] < P[:, 1])
    assert len({tuple(p) for p in P}) == len(P)
    assert np.all(np.abs(link[P[:, 0]] - link[P[:, 1]]) >= 2)  # not same, not adjacent links
    assert np.all(np.asarray(panda.self_collision_distances(panda.q0)) > 0)
    # Pairs left out by the distance rule never overlap on fresh random samples.
    a, b = np.triu_indices(panda.num_spheres, 1)
    cand = np.abs(link[a] - link[b]) >= 2
    listed = {tuple(p) for p in P}
    out = np.array([(i, j) for i, j in zip(a[cand], b[cand], strict=True) if (i, j) not in listed])
    radii = np.asarray(panda.sphere_radii)

    def dist(q):
        c, _ = panda.collision_spheres(q)
        return jnp.linalg.norm(c[out[:, 0]] - c[out[:, 1]], axis=-1) - radii[out].sum(1)

    D = jax.jit(jax.vmap(dist))(_random_q(3000, 99))
    assert float(D.min()) > 0.0
    # ... while the listed pairs do collide somewhere (most of them on these samples).
    Dl = jax.jit(jax.vmap(panda.self_collision_distances))(_random_q(3000, 99))
    assert np.mean(np.asarray(Dl).min(axis=0) < 0.0) > 0.5


# --------------------------------------------------------------------------- derivatives, jit
def test_jacobian_matches_finite_differences(panda: Panda) -> None:
    J = jax.jit(jax.jacfwd(panda.hand_position))
    for q in _random_q(3, 31):
        Jq = np.asarray(J(q))
        h = 1e-6
        fd = np.stack(
            [
                (
                    np.asarray(panda.hand_position(q + h * e))
                    - np.asarray(panda.hand_position(q - h * e))
                )
                / (2 * h)
                for e in np.eye(7)
            ],
            axis=1,
        )
        np.testing.assert_allclose(Jq, fd, atol=1e-8)
    Jc = jax.jit(jax.jacfwd(lambda q: panda.collision_spheres(q)[0]))(q)
    assert Jc.shape == (panda.num_spheres, 3, 7)
    # Base spheres never move.
    np.testing.assert_array_equal(np.asarray(Jc)[panda.sphere_link == 0], 0.0)


def test_jit_does_not_retrace(panda: Panda) -> None:
    traces = []

    def f(q):
        traces.append(1)
        c, r = panda.collision_spheres(q)
        return panda.hand_pose(q), c, r

    jf = jax.jit(f)
    Q = _random_q(3, 41)
    out = [jf(q) for q in Q]
    assert len(traces) == 1
    np.testing.assert_allclose(out[1][0], panda.hand_pose(Q[1]), atol=1e-15)

    # The robot is a pytree: passing a new instance (other base pose) does not retrace either.
    robot_traces = []

    def g(robot, q):
        robot_traces.append(1)
        return robot.hand_pose(q)

    jg = jax.jit(g)
    T = np.eye(4)
    T[0, 3] = 0.5
    jg(panda, Q[0])
    moved = jg(Panda(T_world_base=T), Q[0])
    assert len(robot_traces) == 1
    np.testing.assert_allclose(moved[:3, 3], np.asarray(panda.hand_pose(Q[0]))[:3, 3] + [0.5, 0, 0])


# --------------------------------------------------------------------------- SerialRobot
def _rp_robot() -> SerialRobot:
    """Planar: revolute about z at the origin, link of length 1 along x, prismatic along x."""
    T1 = np.eye(4)
    T1[0, 3] = 1.0
    return SerialRobot.build(
        [
            JointSpec("j1", "revolute", np.eye(4), "l1", (0, 0, 1), -3.0, 3.0),
            JointSpec("j2", "prismatic", T1, "l2", (1, 0, 0), 0.0, 0.5),
            JointSpec("tool", "fixed", T1, "l3"),
        ],
        frames=[("tip", "l3", np.eye(4))],
        spheres=[("l2", (0.0, 0.0, 0.0), 0.1), ("l3", (0.0, 0.0, 0.0), 0.2)],
        self_collision_pairs=[(0, 1)],
        name="rp",
    )


def test_serial_robot_revolute_prismatic_fixed() -> None:
    robot = _rp_robot()
    assert robot.dof == 2 and robot.num_links == 4
    assert robot.movable_joint_names == ("j1", "j2")
    q = np.array([np.pi / 2, 0.3])
    T = np.asarray(jax.jit(robot.frame_pose, static_argnums=1)(q, "tip"))
    np.testing.assert_allclose(T[:3, 3], [0.0, 2.3, 0.0], atol=1e-15)
    c, r = jax.jit(robot.collision_spheres)(q)
    np.testing.assert_allclose(r, [0.1, 0.2])
    np.testing.assert_allclose(c, [[0.0, 1.3, 0.0], [0.0, 2.3, 0.0]], atol=1e-15)
    d = jax.jit(robot.self_collision_distances)(q)
    np.testing.assert_allclose(d, [1.0 - 0.3], atol=1e-15)
    J = jax.jit(jax.jacfwd(lambda q: robot.frame_pose(q, "tip")[:3, 3]))(q)
    np.testing.assert_allclose(J, [[-2.3, 0.0], [0.0, 1.0], [0.0, 0.0]], atol=1e-14)
    with pytest.raises(DomainError):
        robot.validate_configuration([0.0, 0.6])


def test_serial_robot_build_errors() -> None:
    ok = JointSpec("j", "revolute", np.eye(4), "l1")
    with pytest.raises(DomainError):
        SerialRobot.build([JointSpec("j", "ball", np.eye(4), "l1")])
    with pytest.raises(DomainError):
        SerialRobot.build([JointSpec("j", "revolute", np.eye(4), "l1", (0, 0, 0))])
    with pytest.raises(ShapeError):
        SerialRobot.build([JointSpec("j", "revolute", np.eye(3), "l1")])
    with pytest.raises(DomainError):
        SerialRobot.build([JointSpec("j", "revolute", 2 * np.eye(4), "l1")])
    with pytest.raises(DomainError):
        SerialRobot.build([JointSpec("j", "revolute", np.eye(4), "l1", lower=1.0, upper=0.0)])
    with pytest.raises(DomainError):
        SerialRobot.build([ok], spheres=[("nowhere", (0, 0, 0), 0.1)])
    with pytest.raises(DomainError):
        SerialRobot.build([ok], spheres=[("l1", (0, 0, 0), -0.1)])
    with pytest.raises(NonFiniteError):
        SerialRobot.build([ok], spheres=[("l1", (np.nan, 0, 0), 0.1)])
    with pytest.raises(DomainError):
        SerialRobot.build([ok], spheres=[("l1", (0, 0, 0), 0.1)], self_collision_pairs=[(0, 1)])
    with pytest.raises(DomainError):
        SerialRobot.build([ok], frames=[("l1", "l1", np.eye(4))])
