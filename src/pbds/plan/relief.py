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

Goal-local relief (:func:`goal_relief`, what :class:`pbds.plan.track.PlanGuided` applies by
default) relieves robot *spheres*, not world objects, and only near the goal: once the arm is
within ``radius`` of the goal (``|q - q_goal|_inf``; latched: it ends only once the arm
is out of the ball *and* clear of the unrelieved model, checked by the tracker between
control chunks, since leaving it inside would put a barrier at a negative distance),
each robot sphere that the goal brings closer than ``keep_world`` (1 mm) to a static object
of a kind shrinks against that kind (the family's radius leaf) by the goal's deficit. The
other spheres keep the full model (measured: shrinking a shelf leg for the goal's hand
sphere let a tight finger sphere into the leg's mesh), and on the way to the goal the
conservative model holds. Measured on MotionBenchMaker: keeping 5 mm at the goal let the
hand into a shelf leg's mesh (1.6-1.8 mm) at 0.05-0.12 rad from two goals; 1 mm reached 22
of the 25 such goals of problems 1-50 without a mesh collision. The self-collision pairs
that the goal (or start) contradicts get smaller radius sums for the whole run: a pair of
the robot's own spheres is no obstacle of the world (measured: 24 MotionBenchMaker goals of
problems 1-50 put a pair 0.4-9 mm inside each other, the wrist pair ``link5/1 - link7/*``
in every one looked at, and its barrier stopped joint 7 0.3-0.46 rad short of the goal,
outside any goal ball). The radii are runtime data of the compiled programs
(:func:`with_radii`), never a recompile.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree
from pbds.errors import DomainError
from pbds.world import KINDS, World

__all__ = ["GoalRelief", "goal_relief", "radii", "relieved", "with_radii"]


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
        world = world.with_slots(new)
    return world, deltas


def radii(policy: Any) -> dict[str, np.ndarray]:
    """The radius leaves of the policy's collision tasks by task name: ``arm_vs_<kind>``
    its robot spheres' radii (S,), ``self_collision`` its pairs' radius sums (P,)."""
    out = {}
    for t in policy.template.tasks:
        if t.name.startswith("arm_vs_"):
            out[t.name] = np.asarray(t.map.radius, np.float64)
        elif t.name == "self_collision":
            out[t.name] = np.asarray(t.map.radius_sum, np.float64)
    return out


def with_radii(policy: Any, new: dict[str, Any]) -> Any:
    """The policy's template with the radius leaves of :func:`radii` named in ``new``
    replaced (runtime arrays of the same shapes, trace-safe): every occurrence of a leaf (an
    obstacle family's map is shared with its hardware-limit braking tasks)."""
    leaves, treedef = jax.tree.flatten(policy.template)
    for t in policy.template.tasks:
        if t.name not in new:
            continue
        target = t.map.radius_sum if t.name == "self_collision" else t.map.radius
        value = jnp.reshape(jnp.asarray(new[t.name], jnp.float64), jnp.shape(target))
        leaves = [value if leaf is target else leaf for leaf in leaves]
    return jax.tree.unflatten(treedef, leaves)


@pytree
class GoalRelief:
    """The radius leaves (:func:`radii`) a run uses (module docstring): ``near`` within
    ``radius`` (rad, max norm) of the goal (latched), ``far`` before; a negative radius:
    never ``near``."""

    near: dict
    far: dict
    radius: Any


def goal_relief(
    policy: Any,
    world: World,
    q_start: Any,
    q_goal: Any,
    keep: float = 0.005,
    radius: float = 0.3,
    most: float = 0.02,
    most_self: float = 0.01,
    keep_world: float = 0.001,
) -> GoalRelief:
    """The goal-local relief of a run from q_start to q_goal (n,) in ``world`` (module
    docstring): ``near`` every robot sphere s that the goal brings closer than
    ``keep_world`` to a static object of kind k shrinks against that kind by
    ``min(max_slots (keep_world - d_s), most)`` (at least half its radius kept; 0: none);
    ``far`` and ``near``: every self-collision pair that the start or goal brings closer
    than ``keep`` by ``min(keep - d_p, most_self)``. ``keep`` 0: none at all (the policy's
    own radii)."""
    if not (np.isfinite(radius) and radius > 0):
        raise DomainError(f"radius must be finite and > 0, got {radius}")
    own = radii(policy)
    if keep <= 0:
        far = {k: jnp.asarray(v) for k, v in own.items()}
        return GoalRelief(far, far, jnp.asarray(-1.0))
    ends = np.stack([np.asarray(q_start, np.float64), np.asarray(q_goal, np.float64)])
    at = [policy.clearances(q, world) for q in ends]
    far = dict(own)
    if "self_collision" in own:
        d = np.minimum(at[0]["self_collision"], at[1]["self_collision"])
        far["self_collision"] = own["self_collision"] - np.clip(keep - d, 0.0, most_self)
    near = dict(far)
    for name, r in own.items():
        if not name.startswith("arm_vs_"):
            continue
        sl = world.slots(name[len("arm_vs_") :])
        static = (np.asarray(sl.mask) > 0) & ~np.any(np.asarray(sl.v_world_obj) != 0, axis=-1)
        d = np.where(static[None], at[1][name], np.inf)  # (S, K): the goal's distances
        cut = np.clip(keep_world - np.min(d, axis=1, initial=np.inf), 0.0, most)
        near[name] = np.maximum(r - cut, 0.5 * r)
    as_jax = lambda x: {k: jnp.asarray(v) for k, v in x.items()}  # noqa: E731
    return GoalRelief(as_jax(near), as_jax(far), jnp.asarray(float(radius)))
