"""Serial chains from URDF files (parsed with ``yourdfpy``), with their collision geometry.

:func:`from_urdf` keeps the joints on the path from the root link to a tip link (revolute,
continuous, prismatic and fixed). Links hanging off that path through fixed joints (or through
joints frozen with ``joint_positions``) become extra frames of the chain link they are rigidly
attached to. The ``<collision>`` elements of the chain links and of those attached links
become collision spheres (:mod:`pbds.robots.spherize` states each guarantee):

- ``<sphere>``: kept as it is (VAMP-style spherized URDFs, e.g. :data:`PANDA_SPHERIZED_URDF`);
- ``<box>``, ``<cylinder>``: a closed-form cover of the whole solid, at most
  ``spheres_per_geometry`` spheres;
- ``<mesh>`` (read with trimesh, ``scale`` applied): a fitted cover of the whole surface,
  at most ``spheres_per_geometry`` spheres, each triangle inside one sphere (triangles with
  edges longer than ``mesh_spacing`` are cut into smaller similar ones first).

Self-collision pairs follow :func:`pbds.robots.collision.kinematic_pairs` (non-adjacent
bodies, minus an SRDF's disabled pairs when ``srdf=`` is given, minus pairs overlapping at the
middle of the joint limits). A robot without any collision geometry triggers a
:class:`~pbds.robots.collision.NoCollisionGeometryWarning`.
"""

from __future__ import annotations

import importlib.resources
import os
import pathlib
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from pbds._validate import int_at_least, real_scalar
from pbds.errors import DomainError, PBDSError
from pbds.robots import spherize
from pbds.robots.collision import (
    NoCollisionGeometryWarning,
    kinematic_pairs,
    read_srdf_disabled_pairs,
)
from pbds.robots.serial import JointSpec, SerialRobot

__all__ = ["PANDA_SPHERIZED_URDF", "PANDA_SRDF", "from_urdf"]

_DATA = pathlib.Path(str(importlib.resources.files("pbds"))) / "data" / "robots"
PANDA_SPHERIZED_URDF = _DATA / "panda_spherized.urdf"
"""VAMP's Panda URDF with sphere collision geometry (59 spheres; fingers fixed at 0.065 m,
beyond the hand's 0.04 m travel); see ``src/pbds/data/robots/README.md`` for its source and
licence. ``from_urdf(PANDA_SPHERIZED_URDF, tip="panda_hand", srdf=PANDA_SRDF)``."""
PANDA_SRDF = _DATA / "panda.srdf"
"""The SRDF that goes with :data:`PANDA_SPHERIZED_URDF` (its disabled collision pairs)."""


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
    srdf: str | os.PathLike[str] | None = None,
    spheres_per_geometry: int = 8,
    mesh_spacing: float = 0.01,
) -> SerialRobot:
    """A :class:`SerialRobot` for the chain from ``root`` to ``tip`` of the URDF at ``path``.

    ``root`` defaults to the tree's root link, ``tip`` to its only leaf link (DomainError
    if there are several; pass ``tip`` then). ``joint_positions`` freezes off-chain movable
    joints (e.g. ``{"panda_finger_joint1": 0.02}``) so the links behind them become frames.
    Limits come from ``<limit>`` (continuous joints: unlimited; its ``velocity`` and
    ``effort`` give ``robot.hardware_limits``, +inf where absent or 0). Collision geometry and
    self-collision pairs: module docstring (``srdf``: an SRDF whose ``<disable_collisions>``
    pairs are left out; ``spheres_per_geometry``, ``mesh_spacing`` (m): the box, cylinder and
    mesh covers). Mesh files are looked up as given, relative to the URDF's folder, and with
    ``package://name/`` resolved against the folders above it. Raises DomainError for
    unsupported joint types (floating, planar), mimic joints on the chain, missing limits, a
    tip not below the root, unknown joint names in ``joint_positions``, a missing mesh or
    SRDF file; PBDSError when a mesh needs trimesh and it is not installed. Warns
    (:class:`~pbds.robots.collision.NoCollisionGeometryWarning`) when the chain and its
    attached links have no collision geometry at all.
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
    count = int_at_least(spheres_per_geometry, "from_urdf: spheres_per_geometry", 1)
    spacing = real_scalar(mesh_spacing, "from_urdf: mesh_spacing (m)")
    disabled = frozenset() if srdf is None else read_srdf_disabled_pairs(srdf)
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
    unknown = sorted({n for p in disabled for n in p} - set(links))
    if unknown:
        raise DomainError(f"from_urdf: the SRDF {srdf!r} names links not in the URDF: {unknown}")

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
        # <limit velocity= effort=>: absent or 0 (some exporters' "unspecified") -> none
        rated = [getattr(j.limit, k, None) for k in ("velocity", "effort")]
        velocity, effort = (np.inf if not v else float(v) for v in rated)
        specs.append(
            JointSpec(
                name=j.name,
                type=kind,
                T_parent_joint=_origin(j),
                child=j.child,
                axis=j.axis,
                lower=lo,
                upper=hi,
                velocity=velocity,
                effort=effort,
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
    urdf_dir = os.path.dirname(os.path.abspath(fspath))
    for link, anchor, T in owners:
        for k, col in enumerate(links[link].collisions):
            if col.geometry is None:
                continue
            T_s = T @ (np.eye(4) if col.origin is None else np.asarray(col.origin))
            label = f"{link}/{col.name or k}"
            S = _geometry_spheres(col.geometry, label, urdf_dir, count, spacing)
            for j, s in enumerate(spherize.transform_spheres(T_s, S)):
                spheres.append((anchor, s[:3], float(s[3])))
                sphere_names.append(label if col.geometry.sphere is not None else f"{label}.{j}")

    robot_name = name or robot.name
    if not spheres:
        warnings.warn(
            f"from_urdf: robot {robot_name!r} ({fspath}) has no collision geometry on the "
            f"links {chain_links + [a[0] for a in attached]}: it has no collision spheres and "
            "no self-collision pairs, so a policy cannot keep it away from obstacles",
            NoCollisionGeometryWarning,
            stacklevel=2,
        )
    built = SerialRobot.build(
        specs,
        base=root,
        T_world_base=T_world_base,
        frames=attached,
        spheres=spheres,
        sphere_names=sphere_names,
        name=robot_name,
    )
    pairs = kinematic_pairs(built, disabled=disabled)
    return built.replace(pairs=tuple((int(a), int(b)) for a, b in pairs))


def _geometry_spheres(geometry: Any, label: str, urdf_dir: str, count: int, spacing: float) -> Any:
    """(K, 4) spheres covering one URDF ``<geometry>``, in the collision element's frame."""
    g = geometry
    if g.sphere is not None:
        r = real_scalar(g.sphere.radius, f"{label}: sphere radius")
        return np.array([[0.0, 0.0, 0.0, r]])
    if g.box is not None:
        size = np.asarray(g.box.size, dtype=np.float64).reshape(-1)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise DomainError(f"{label}: box size must be 3 positive numbers, got {size}")
        return spherize.box_spheres(size / 2, count)
    if g.cylinder is not None:
        r = real_scalar(g.cylinder.radius, f"{label}: cylinder radius")
        length = real_scalar(g.cylinder.length, f"{label}: cylinder length")
        return spherize.cylinder_spheres(r, length, count)
    if g.mesh is not None:
        path = _mesh_path(g.mesh.filename, urdf_dir, label)
        V, F = spherize.load_mesh(path, g.mesh.scale)
        return spherize.cover_points(spherize.mesh_triangles(V, F, spacing), count)
    raise DomainError(f"{label}: unsupported collision geometry (sphere, box, cylinder, mesh)")


def _mesh_path(filename: str, urdf_dir: str, label: str) -> str:
    """The mesh file a URDF ``filename`` refers to (DomainError naming the tries if none)."""
    name = str(filename)
    tries = []
    if name.startswith("file://"):
        tries.append(name[len("file://") :])
    elif name.startswith("package://"):
        rest = name[len("package://") :]
        sub = rest.split("/", 1)[1] if "/" in rest else rest
        d = urdf_dir
        while True:  # the package folder (or its contents) somewhere above the URDF
            tries += [os.path.join(d, rest), os.path.join(d, sub)]
            parent = os.path.dirname(d)
            if parent == d:
                break
            d = parent
    else:
        tries += [os.path.join(urdf_dir, name), name]
    for t in tries:
        if os.path.isfile(t):
            return t
    raise DomainError(f"{label}: mesh file {name!r} not found (looked for {tries[:4]} ...)")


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
