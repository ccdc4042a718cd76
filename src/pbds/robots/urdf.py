"""Serial chains from URDF files (parsed with ``yourdfpy``; meshes are never loaded).

:func:`from_urdf` keeps the joints on the path from the root link to a tip link (revolute,
continuous, prismatic and fixed). Links hanging off that path through fixed joints (or through
joints frozen with ``joint_positions``) become extra frames of the chain link they are rigidly
attached to. ``<collision>`` spheres of the chain links and of those attached links become
collision spheres (other collision shapes are ignored).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from pbds._validate import real_scalar
from pbds.errors import DomainError, PBDSError
from pbds.robots.serial import JointSpec, SerialRobot

__all__ = ["from_urdf"]


def _motion(joint: Any, value: float) -> np.ndarray:
    """T_joint_child (4, 4) of a URDF joint at displacement ``value`` (numpy)."""
    T = np.eye(4)
    if joint.type == "fixed" or value == 0.0:
        return T
    u = np.asarray(joint.axis, dtype=np.float64)
    u = u / np.linalg.norm(u)
    if joint.type == "prismatic":
        T[:3, 3] = value * u
        return T
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    T[:3, :3] = np.eye(3) + np.sin(value) * K + (1.0 - np.cos(value)) * K @ K
    return T


def _origin(joint: Any) -> np.ndarray:
    return np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)


def from_urdf(
    path: str | os.PathLike[str],
    tip: str | None = None,
    *,
    root: str | None = None,
    joint_positions: Mapping[str, float] | None = None,
    T_world_base: Any = None,
    name: str | None = None,
) -> SerialRobot:
    """A :class:`SerialRobot` for the chain from ``root`` to ``tip`` of the URDF at ``path``.

    ``root`` defaults to the tree's root link, ``tip`` to its only leaf link (DomainError
    if there are several; pass ``tip`` then). ``joint_positions`` freezes off-chain movable
    joints (e.g. ``{"panda_finger_joint1": 0.02}``) so the links behind them become frames.
    Limits come from ``<limit>`` (continuous joints: unlimited). Raises DomainError for
    unsupported joint types (floating, planar), mimic joints on the chain, missing limits or
    a tip not below the root.
    """
    try:
        import yourdfpy
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise PBDSError("from_urdf needs the optional dependency yourdfpy") from exc

    try:
        fspath = os.fspath(path)
    except TypeError as exc:
        raise DomainError(f"from_urdf: path must be a file path, got {path!r}") from exc
    if not os.path.isfile(fspath):
        what = "is a folder, not a file" if os.path.isdir(fspath) else "does not exist"
        raise DomainError(f"from_urdf: the URDF file {fspath!r} {what}")
    for arg, value in (("tip", tip), ("root", root), ("name", name)):
        if value is not None and not isinstance(value, str):
            raise DomainError(f"from_urdf: {arg} must be a string, got {value!r}")
    try:
        urdf = yourdfpy.URDF.load(
            fspath,
            build_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:
        raise DomainError(f"cannot read URDF {fspath!r}: {exc}") from exc
    robot = urdf.robot
    links = {link.name: link for link in robot.links}
    by_child = {j.child: j for j in robot.joints}
    children: dict[str, list[Any]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    frozen = _frozen_positions(joint_positions, [j.name for j in robot.joints])

    if root is None:
        roots = [n for n in links if n not in by_child]
        if len(roots) != 1:
            raise DomainError(f"URDF has {len(roots)} root links {roots}; pass root=")
        root = roots[0]
    if root not in links:
        raise DomainError(f"unknown root link {root!r}; links: {sorted(links)}")
    if tip is None:
        leaves = [n for n in links if n not in children and n != root]
        if len(leaves) != 1:
            raise DomainError(f"URDF has several tip links {sorted(leaves)}; pass tip=")
        tip = leaves[0]
    if tip not in links:
        raise DomainError(f"unknown tip link {tip!r}; links: {sorted(links)}")

    chain: list[Any] = []
    link = tip
    while link != root:
        if link not in by_child:
            raise DomainError(f"tip link {tip!r} is not below the root link {root!r}")
        chain.append(by_child[link])
        link = by_child[link].parent
    chain.reverse()
    if not chain:
        raise DomainError("the chain from root to tip has no joints")
    on_chain_frozen = sorted(j.name for j in chain if j.name in frozen and j.type != "fixed")
    if on_chain_frozen:
        raise DomainError(
            f"joint_positions names joints of the chain {on_chain_frozen}: only off-chain "
            "joints can be frozen (chain joints are the configuration q)"
        )

    specs = []
    for j in chain:
        kind = "revolute" if j.type == "continuous" else j.type
        if kind not in ("revolute", "prismatic", "fixed"):
            raise DomainError(f"joint {j.name!r}: unsupported type {j.type!r}")
        if j.mimic is not None and kind != "fixed":
            raise DomainError(f"joint {j.name!r}: mimic joints on the chain are not supported")
        lo, hi = -np.inf, np.inf
        if j.type in ("revolute", "prismatic"):
            if j.limit is None:
                raise DomainError(f"joint {j.name!r}: a {j.type} joint needs <limit>")
            lo = 0.0 if j.limit.lower is None else float(j.limit.lower)
            hi = 0.0 if j.limit.upper is None else float(j.limit.upper)
        specs.append(
            JointSpec(
                name=j.name,
                type=kind,
                T_parent_joint=_origin(j),
                child=j.child,
                axis=j.axis,
                lower=lo,
                upper=hi,
            )
        )

    # Rigidly attached links: (name, chain link, T_chainlink_link), depth first.
    chain_links = [root] + [j.child for j in chain]
    on_chain = set(chain_links)
    attached: list[tuple[str, str, np.ndarray]] = []

    def attach(link: str, anchor: str, T: np.ndarray) -> None:
        for j in children.get(link, []):
            if j.child in on_chain or (j.type != "fixed" and j.name not in frozen):
                continue
            T_child = T @ _origin(j) @ _motion(j, float(frozen.get(j.name, 0.0)))
            attached.append((j.child, anchor, T_child))
            attach(j.child, anchor, T_child)

    for c in chain_links:
        attach(c, c, np.eye(4))

    spheres, sphere_names = [], []
    owners = [(c, c, np.eye(4)) for c in chain_links] + attached
    for link, anchor, T in owners:
        for k, col in enumerate(links[link].collisions):
            if col.geometry is None or col.geometry.sphere is None:
                continue
            T_s = T @ (np.eye(4) if col.origin is None else np.asarray(col.origin))
            spheres.append((anchor, T_s[:3, 3], float(col.geometry.sphere.radius)))
            sphere_names.append(f"{link}/{col.name or k}")

    return SerialRobot.build(
        specs,
        base=root,
        T_world_base=T_world_base,
        frames=attached,
        spheres=spheres,
        sphere_names=sphere_names,
        name=name or robot.name,
    )


def _frozen_positions(joint_positions: Any, known: list[str]) -> dict[str, float]:
    """``joint_positions`` as {name: float}: known joint names, finite values (DomainError)."""
    if joint_positions is None:
        return {}
    if not isinstance(joint_positions, Mapping):
        raise DomainError(
            f"joint_positions must be a mapping {{joint name: value}}, got {joint_positions!r}"
        )
    unknown = sorted(str(k) for k in joint_positions if k not in known)
    if unknown:
        raise DomainError(f"joint_positions: unknown joints {unknown}; joints: {sorted(known)}")
    return {
        k: real_scalar(v, f"joint_positions[{k!r}]", positive=False)
        for k, v in joint_positions.items()
    }
