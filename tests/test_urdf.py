"""from_urdf: the hand-written Panda URDF reproduces Panda(); joint types, frames, spheres.

(Collision covers, SRDF pairs and the no-geometry warning: tests/test_robot_collision.py.)"""

from __future__ import annotations

import pathlib

import jax
import numpy as np
import pytest

import pbds  # noqa: F401  (float64)
from pbds.errors import DomainError
from pbds.robots import NoCollisionGeometryWarning, Panda, from_urdf

pytest.importorskip("yourdfpy", reason="from_urdf needs yourdfpy (pip install yourdfpy)")

DATA = pathlib.Path(__file__).parent / "data"
PANDA_URDF = DATA / "panda.urdf"


def test_panda_urdf_matches_panda() -> None:
    with pytest.warns(NoCollisionGeometryWarning):  # the file has no <collision> elements
        robot = from_urdf(PANDA_URDF, tip="panda_hand_centre")
    panda = Panda(finger_opening=0.02)  # the file's fingers
    assert robot.dof == 7
    assert robot.link_names[:8] == tuple(f"panda_link{i}" for i in range(8))
    assert robot.link_names[8:] == ("panda_link8", "panda_hand", "panda_hand_centre")
    assert robot.frame_names == ("panda_leftfinger", "panda_rightfinger")
    assert robot.joint_types == ("revolute",) * 7 + ("fixed",) * 3
    for a, b in zip(robot.joint_limits, panda.joint_limits, strict=True):
        np.testing.assert_array_equal(a, b)

    def poses(q):
        L = robot.link_poses(q)
        F = robot.frame_poses(q)
        ours = (L[:8], L[8], L[9], L[10], F)
        ref = (
            panda.link_poses(q),
            panda.T_world_flange(q),
            panda.T_world_hand(q),
            panda.hand_pose(q),
            panda.finger_poses(q),
        )
        return ours, ref

    poses = jax.jit(poses)
    rng = np.random.default_rng(0)
    for q in rng.uniform(*panda.joint_limits, size=(20, 7)):
        ours, ref = poses(q)
        for a, b in zip(ours, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert robot.num_spheres == 0 and len(robot.self_collision_pairs) == 0


def test_tip_must_be_named_when_ambiguous() -> None:
    with pytest.raises(DomainError, match="several tip links"):
        from_urdf(PANDA_URDF)
    with pytest.raises(DomainError):
        from_urdf(PANDA_URDF, tip="no_such_link")
    with pytest.raises(DomainError, match="not below"):
        from_urdf(PANDA_URDF, root="panda_link3", tip="panda_link2")
    # A sub-chain: root and tip inside the tree.
    with pytest.warns(NoCollisionGeometryWarning):
        sub = from_urdf(PANDA_URDF, root="panda_link2", tip="panda_link4")
    assert sub.dof == 2 and sub.link_names == ("panda_link2", "panda_link3", "panda_link4")


SMALL = """<?xml version="1.0"?>
<robot name="small">
  <link name="base"/>
  <link name="a">
    <collision name="ball"><origin xyz="0.1 0 0"/><geometry><sphere radius="0.05"/></geometry>
    </collision>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <link name="b"/>
  <link name="tool">
    <collision><origin xyz="0 0 0.02"/><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
  <link name="side"/>
  <link name="slider"/>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="a"/><child link="b"/><origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>
    <axis xyz="1 0 0"/><limit lower="-0.1" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="b"/><child link="tool"/><origin xyz="0 0 0.5"/>
  </joint>
  <joint name="side_joint" type="fixed">
    <parent link="a"/><child link="side"/><origin xyz="0 1 0"/>
  </joint>
  <joint name="free_slide" type="prismatic">
    <parent link="side"/><child link="slider"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def test_small_chain_joint_types_frames_and_spheres(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "small.urdf"
    path.write_text(SMALL)
    with pytest.raises(DomainError, match="several tip links"):
        from_urdf(path)
    robot = from_urdf(path, tip="tool", joint_positions={"free_slide": 0.3}, spheres_per_geometry=1)
    assert robot.joint_types == ("revolute", "prismatic", "fixed")
    lo, hi = robot.joint_limits
    np.testing.assert_array_equal(lo, [-np.inf, -0.1])
    np.testing.assert_array_equal(hi, [np.inf, 0.4])
    assert robot.frame_names == ("side", "slider")
    q = np.array([np.pi / 2, 0.25])
    # spin rotates everything by 90 deg about z; the slider moves along b's x = a's y.
    T_tool = np.asarray(robot.frame_pose(q, "tool"))
    np.testing.assert_allclose(T_tool[:3, 3], [-0.25, 1.0, 0.5], atol=1e-14)
    np.testing.assert_allclose(
        np.asarray(robot.frame_pose(q, "slider"))[:3, 3], [-1.0, 0.0, 0.3], atol=1e-14
    )
    c, r = robot.collision_spheres(q)
    # the 0.1 m cube becomes one sphere through its corners (spheres_per_geometry=1)
    assert robot.sphere_names == ("a/ball", "a/1.0", "tool/0")
    np.testing.assert_allclose(r, [0.05, 0.05 * np.sqrt(3), 0.01])
    np.testing.assert_allclose(c, [[0.0, 0.1, 0.0], [0, 0, 0], [-0.25, 1.0, 0.52]], atol=1e-14)
    assert robot.sphere_bodies == ("a", "a", "tool")
    # a and tool (fixed to b) are joined by one movable joint: adjacent bodies, no pairs
    assert robot.self_collision_pairs.shape == (0, 2)
    # Without freezing, the movable off-chain joint is left out.
    assert from_urdf(path, tip="tool").frame_names == ("side",)


def test_unsupported_joints(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "floating.urdf"
    path.write_text(SMALL.replace('type="continuous"', 'type="floating"'))
    with pytest.raises(DomainError, match="unsupported"):
        from_urdf(path, tip="tool")
    path.write_text(SMALL.replace('<limit lower="-0.1" upper="0.4" effort="1" velocity="1"/>', ""))
    with pytest.raises(DomainError, match="limit"):
        from_urdf(path, tip="tool")
    with pytest.raises(DomainError):
        from_urdf(tmp_path / "missing.urdf")


def test_fixed_joints_fold_into_frames() -> None:
    """without_fixed_joints: same q -> same sphere centres and the same pose of every link
    and frame (the fixed links become frames); ArmKinematics accepts a URDF chain that ends in
    fixed joints (a flange, a hand, a tool point) and gives the original robot's poses."""
    from pbds.maps.robot import ArmKinematics
    from pbds.robots import PANDA_SPHERIZED_URDF, PANDA_SRDF

    robot = from_urdf(PANDA_SPHERIZED_URDF, tip="panda_hand", srdf=PANDA_SRDF)
    assert "fixed" in robot.joint_types
    chain = robot.without_fixed_joints()
    assert chain.joint_types == ("revolute",) * 7 and chain.dof == robot.dof
    assert chain.sphere_names == robot.sphere_names and chain.pairs == robot.pairs
    assert chain.without_fixed_joints() is chain
    rng = np.random.default_rng(3)
    lo, hi = robot.joint_limits
    kin = ArmKinematics(robot, None, "panda_hand")
    for q in rng.uniform(lo, hi, size=(3, robot.dof)):
        c0, r0 = robot.collision_spheres(q)
        c1, r1 = chain.collision_spheres(q)
        np.testing.assert_allclose(np.asarray(c1), np.asarray(c0), atol=1e-12)
        np.testing.assert_array_equal(np.asarray(r1), np.asarray(r0))
        # a movable link, the last (fixed) link, a frame on it (one compile per name)
        for name in (robot.link_names[3], robot.link_names[-1], robot.frame_names[-1]):
            np.testing.assert_allclose(
                np.asarray(chain.frame_pose(q, name)),
                np.asarray(robot.frame_pose(q, name)),
                atol=1e-12,
                err_msg=name,
            )
        y = np.asarray(kin(q))
        T = np.asarray(robot.frame_pose(q, "panda_hand"))
        np.testing.assert_allclose(y[kin.layout.position], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(y[kin.layout.spheres], np.asarray(c0).reshape(-1), atol=1e-12)
