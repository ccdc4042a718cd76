"""Self-collision pairs from the kinematic tree, SRDF disabled pairs, and the warning for
robots without collision geometry.

The rule of :func:`kinematic_pairs` (used by :func:`pbds.robots.from_urdf` and
:class:`pbds.robots.UR5e`; the Panda has its own, sampled rule in
:mod:`pbds.robots.panda_spheres`): a pair of spheres ``(a, b)``, ``a < b``, is checked iff

1. their links belong to different *bodies* that are not adjacent: links joined by fixed
   joints form one rigid body, and two bodies are adjacent when one movable joint joins
   them (their spheres overlap around that joint by construction);
2. the links the spheres were given on (``SerialRobot.sphere_bodies``, the URDF links) are
   not a disabled pair of the SRDF (``<disable_collisions link1="..." link2="..."/>``,
   any reason: Adjacent, Never, Default, ...);
3. they do not overlap at the reference configuration (default: the middle of the joint
   limits, 0 for an unlimited joint): spheres that overlap there are permanent neighbours,
   not a constraint the policy could satisfy.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from pbds.errors import DomainError, PBDSWarning
from pbds.robots._xml import read_xml

__all__ = [
    "NoCollisionGeometryWarning",
    "kinematic_pairs",
    "read_srdf_disabled_pairs",
    "reference_configuration",
]


class NoCollisionGeometryWarning(PBDSWarning):
    """A robot was built without any collision geometry: its policy cannot avoid obstacles
    or itself (no spheres, no self-collision pairs). Give the URDF ``<collision>`` elements
    (spheres, boxes, cylinders or meshes) or add spheres with ``SerialRobot.build``."""


def read_srdf_disabled_pairs(path: str | os.PathLike[str]) -> frozenset[frozenset[str]]:
    """The ``{link1, link2}`` pairs of every ``<disable_collisions>`` of the SRDF at ``path``.

    DomainError when the file is missing, is not XML, or an element lacks a link name.
    """
    fspath, root = read_xml(path, "SRDF", "read_srdf_disabled_pairs")
    pairs = set()
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise DomainError(f"SRDF {fspath!r}: <disable_collisions> needs link1 and link2")
        pairs.add(frozenset((a, b)))
    return frozenset(pairs)


def reference_configuration(robot: Any) -> np.ndarray:
    """(n,) middle of the joint limits, 0 for an unlimited (or half-unlimited) joint."""
    lo, hi = robot.joint_limits
    finite = np.isfinite(lo) & np.isfinite(hi)
    return np.where(finite, (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)) / 2, 0.0)


def _bodies(robot: Any) -> np.ndarray:
    """(L,) rigid-body index of every link: the number of movable joints above it."""
    movable = np.asarray([t != "fixed" for t in robot.joint_types], dtype=np.int64)
    return np.concatenate([[0], np.cumsum(movable)])


def kinematic_pairs(
    robot: Any,
    *,
    disabled: Iterable[Iterable[str]] = (),
    q_reference: Any = None,
) -> np.ndarray:
    """(P, 2) self-collision sphere pairs of ``robot`` by the rule of the module docstring.

    ``disabled``: link-name pairs never checked (e.g. :func:`read_srdf_disabled_pairs`),
    matched against ``robot.sphere_bodies``; ``q_reference`` (n,): rule 3's configuration.
    """
    S = robot.num_spheres
    if S < 2:
        return np.zeros((0, 2), dtype=np.int64)
    body = _bodies(robot)[robot.sphere_link]
    a, b = np.triu_indices(S, 1)
    keep = np.abs(body[a] - body[b]) >= 2
    off = {frozenset(p) for p in disabled}
    if off:
        names = robot.sphere_bodies
        pair = zip(a, b, strict=True)
        keep &= np.asarray([frozenset((names[i], names[j])) not in off for i, j in pair])
    a, b = a[keep], b[keep]
    q = reference_configuration(robot) if q_reference is None else np.asarray(q_reference)
    centres, radii = (np.asarray(x) for x in robot.collision_spheres(q))
    gap = np.linalg.norm(centres[a] - centres[b], axis=-1) - radii[a] - radii[b]
    return np.stack([a[gap > 0], b[gap > 0]], axis=1).astype(np.int64)
