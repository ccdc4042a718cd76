r"""Relief of a conservative sphere model at the configurations a query must reach.

A robot's collision spheres enclose its meshes with room to spare, so a configuration that is
collision-free on the meshes (a grasp deep in a shelf, a benchmark's goal) can lie on or
inside an obstacle in the sphere model: measured on MotionBenchMaker's Panda problems 1-50,
34 of the 350 goals put a sphere up to 1.8 cm inside an obstacle (and 24 inside another
sphere of the robot). The policy's barriers then hold the arm a few mm outside the model's
surface, short of the goal.

:func:`relieved` shrinks each world object that a required configuration q_r (start, goal)
comes closer to than ``keep``: with ``d_k = min_{r, s} d(q_r)_{s,k}`` (every robot sphere s
against slot k, the policy's own distances) the object shrinks by ``delta_k = min(keep - d_k,
most)`` where positive: a sphere's radius, a box's half extents, a cylinder's or capsule's
radius and half length each by ``delta_k`` (each keeping at least the fraction ``least`` of
its size), a half-space's plane moved by ``delta_k`` along its normal. Shrinking every half
extent of a box by delta moves its surface inwards by at least delta everywhere, so those
configurations then keep ``keep`` (unless a size hits its least fraction or the cap).

``most`` = 1 cm: the whole object shrinks, so the rest of the path loses that much of the
model's conservatism too (measured: a 2.3 cm relief of a table top let the hand touch its
mesh on the way). Only what the configurations themselves contradict is relieved: the
objects they stay clear of are untouched, and the meshes (the judge) still decide what a
collision is. Self-collision pairs are part of the robot, not of the world: an endpoint
inside them is the validity's slack (:mod:`pbds.plan.validity`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pbds.errors import DomainError
from pbds.world import KINDS, World

__all__ = ["relieved"]


def _field(kind: str) -> str:
    return "boxes" if kind == "box" else kind + "s"


def relieved(
    policy: Any,
    world: World,
    configurations: Any,
    keep: float = 0.005,
    least: float = 0.5,
    most: float = 0.01,
) -> tuple[World, dict[str, np.ndarray]]:
    """``world`` relieved at ``configurations`` (m, n) (module docstring) and the shrink
    ``delta`` (K,) per kind (m; zeros for the untouched slots). ``policy``: a
    :func:`pbds.scenes.reach` policy (its ``clearances``)."""
    for name, v in (("keep", keep), ("most", most)):
        if not (np.isfinite(v) and v >= 0):
            raise DomainError(f"{name} must be finite and >= 0, got {v}")
    if not 0.0 < least <= 1.0:
        raise DomainError(f"least must be in (0, 1], got {least}")
    Q = np.atleast_2d(np.asarray(configurations, np.float64))
    per = [policy.clearances(q, world) for q in Q]
    deltas: dict[str, np.ndarray] = {}
    for kind in KINDS:
        sl = world.slots(kind)
        name = "arm_vs_" + kind
        if not sl.capacity or name not in per[0]:
            continue
        d = np.min([np.min(c[name], axis=0) for c in per], axis=0)  # (K,)
        on = np.asarray(sl.mask) > 0
        delta = np.where(on, np.clip(keep - d, 0.0, most), 0.0)
        deltas[kind] = delta
        if not np.any(delta > 0):
            continue
        size = np.asarray(sl.size, np.float64)
        if kind == "halfspace":
            n_world = np.asarray(sl.R_world_obj, np.float64)[:, :, 2]
            p = np.asarray(sl.p_world_obj, np.float64) - delta[:, None] * n_world
            new = dataclasses.replace(sl, p_world_obj=p)
        else:
            shrunk = np.where(size > 0, size - delta[:, None], size)
            new = dataclasses.replace(sl, size=np.maximum(shrunk, least * size))
        world = dataclasses.replace(world, **{_field(kind): new})
    return world, deltas
