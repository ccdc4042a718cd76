"""Tasks of the mug-grasping policy (Appx. A-I): maps, design parameters and the task tree.

The policy lives on M = R^7 (all Panda joints have limits). Its tree (Appx. B)::

    root q in R^7
    |- joint damping            R^7       F = -diag(25, 25, 18, 18, 16, 14, 18) qd, weight I
    |- posture                  R^7       weak pull to mid-range (null space; posture_gain)
    |- joint limits             R_+ x14   family, both sides of every joint (eq. 12-13)
    '- kinematics node          ArmKinematics: 46 sphere centres, hand centre, hand z, hand y
       |- arm vs boxes          R_+ x219  table + 6 boxes x 40 moving spheres, pruned exactly
       |- arm vs mug            R^2 x40   open cup surface, moving-obstacle barrier
       |- self-collision        R_+ x360  the robot's sphere pairs
       |- hand damping          R^3       F = -40 v
       |- around-mug damping    S^2 x R   direction of the hand from the rim centre | distance
       |- along-rim damping     S^1 x R^2 hand azimuth about the mug axis | rim dist., radius
       |- above-mug attractor   R^3 x R   hand - (point above the grasp point) | rim distance
       |- axis alignment        R^3 x R   hand z (pulled to -mug axis) | rim distance
       |- grasp-angle alignment R^3 x R   hand y in the grasp-azimuth frame (to +-radial) | rim
       |- grasp completion      R^3 x R   hand - grasp point on the rim | rim distance
       '- approach floor        R^2       height above the approach cone | radial distance

Distance toggles (Appx. A-III): every mug task maps to (its task variable, a distance); its
weight is a smooth step of that distance (``GatedToggleWeight``), times a *gate* set by the
two-state machine: the above-mug attractor and the approach floor in mode 0, the grasp
completion in mode 1; the two alignment attractors are distance-toggled only, i.e. active in
both modes (the paper's grouping puts them in mode 1 only; aligning during the approach keeps
the wrist from swinging into the clutter and lets the switch wait for an aligned hand).
Mug position and velocity, the gates and the grasp azimuth are pytree leaves replaced at
every call (``set_inputs``), so one compiled policy serves a moving mug.

Attractors are non-conflicting by construction: the two position attractors act on the hand
centre only (one at a time), the two alignment attractors on the hand's orientation only (the
grasp azimuth is an input, not a function of the hand position); all are smooth at their
goals (no J-dot q-dot blow-up: every norm carries a small smoothing length). Their weights
are raised (``*_weight``) for priority in the least-squares fusion and they carry their own
critical damping; the constraint tasks' toggles are scaled by ``constraint_weight`` so that
the constraints keep priority over the raised attractors.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry, maps, tasks
from pbds._pytree import pytree, replace, static
from pbds.errors import DomainError
from pbds.manifolds import Euclidean, Manifold, Product, Sphere
from pbds.maps.base import Map
from pbds.maps.robot import (
    ArmKinematics,
    KinematicsLayout,
    SphereBoxDistances,
    SphereCupDistances,
    SpherePairDistances,
)
from pbds.policy import Node, Policy
from pbds.scenes.mug_azimuth import GraspSelector, grasp_azimuth
from pbds.scenes.mug_components import (
    GatedBarrierWeight,
    GatedToggleWeight,
    MovingBarrierMetric,
    MovingToggleWeight,
    ScaledToggleWeight,
    ToggledBarrierMetric,
    axis_potential,
    closing_potential,
    gated_weight,
    soft_quadratic_norm,
)
from pbds.tasks.components import (
    MAX_WEIGHT,
    LinearDamping,
    stiffness_reference,
)
from pbds.tasks.limits import arm_limit_tasks

__all__ = [
    "MUG_SPHERES_RULE",
    "GatedBarrierWeight",
    "GatedToggleWeight",
    "GraspSelector",
    "HandMugMap",
    "MovingBarrierMetric",
    "MovingToggleWeight",
    "MugDesign",
    "ScaledToggleWeight",
    "ToggledBarrierMetric",
    "build_policy",
    "flatten_policy",
    "grasp_azimuth",
    "set_inputs",
]

Array = jax.Array

MUG_SPHERES_RULE = """Every moving sphere (links 1-7, hand, both fingers) avoids the mug's
open, zero-thickness surface (cup_distance - radius). The fingers can straddle the rim
because the finger spheres never reach into the 4 cm gap between the pads (c_y - r >= 0 in
the finger frames) and the palm spheres stay 8 mm above the hand centre: at the grasp the
wall passes through the gap 2 cm from each pad's spheres, so no sphere is ever asked to
cross the wall. The mug barrier is the narrowest of the scene (its length scale is 1 cm) so
that this 8 mm palm clearance at the goal leaves the grasp reachable."""


# -- design --------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class MugDesign:
    """Gains, barriers and activation distances of the mug policy (SI units, radians).

    Barriers are ``(a, b)`` of eq. 12, g = exp(a / (b x^b)); ``beta_*`` the activation
    distances of eq. 13 (the toggle weights are on while the distance decreases below beta).
    Attractor potentials are soft quadratics ``k delta^2 (sqrt(1 + (d / delta)^2) - 1)``
    (quadratic within ``delta`` of the goal, linear beyond: a bounded pull).
    """

    joint_damping: tuple[float, ...] = (25.0, 25.0, 18.0, 18.0, 16.0, 14.0, 18.0)
    hand_damping: float = 40.0
    # constraints
    box_barrier: tuple[float, float] = (1.8e-3, 2.0)
    beta_box: float = 0.12
    mug_barrier: tuple[float, float] = (1e-3, 2.0)
    beta_mug: float = 0.06
    self_barrier: tuple[float, float] = (1e-3, 2.0)
    beta_self: float = 0.06
    joint_barrier: tuple[float, float] = (0.02, 2.0)
    beta_joint: float = 0.4
    constraint_weight: float = 100.0
    stiffness: float = 100.0
    """G_ref of the constraint weights' factor 1 + G(x)/G_ref (``tasks.BarrierWeight``);
    ``np.inf`` gives eq. 13's weight (times ``constraint_weight``)."""
    substeps: int = 2
    """RK4 steps per control period in ``scene.rollout`` (the state machine and the mug input
    update once per period). With 1 (dt = 0.01 s) an arm squeezed between a sliding mug and a
    box leaves RK4's stability interval (the mug barrier, a = 1e-3, has a 1 cm length scale):
    1 of 10 sliding mugs of ``tests/test_mug_robustness.py`` blew up; with 2 none does."""
    mug_stiffness: float = np.inf
    """The same for the arm-vs-mug barrier. Off by default: the grasp itself brings the palm
    to within ~5 mm of the rim, where the factor of this narrow barrier (a = 1e-3) is ~100
    and holds the hand back (scenarios 1 and 5 then miss the rim by 8 mm at the end)."""
    # distance-toggled dampings (S^2 around the rim centre, S^1 about the mug axis)
    around_gain: float = 4.0
    around_beta: float = 0.25
    around_width: float = 0.1
    along_gain: float = 6.0
    along_beta: float = 0.12
    along_width: float = 0.06
    # attractors
    above_height: float = 0.1
    above_gain: float = 400.0
    above_delta: float = 0.1
    rim_gain: float = 400.0
    rim_delta: float = 0.1
    rim_weight: float = 100.0
    rim_damping: float = 40.0
    above_weight: float = 10.0
    above_damping: float = 40.0
    axis_gain: float = 80.0
    axis_weight: float = 10.0
    axis_damping: float = 18.0
    angle_gain: float = 80.0
    angle_weight: float = 10.0
    angle_damping: float = 18.0
    posture_gain: float = 1.0
    # approach floor (mode 0): the hand stays above rim + floor_height near the mug
    floor_height: float = 0.06
    floor_barrier: tuple[float, float] = (1.8e-3, 2.0)
    floor_beta: float = 0.1
    floor_toggle: float = 0.25
    floor_width: float = 0.05
    reach: float = 0.72
    preferred_reach: float = 0.45
    grasp_beta: float = 0.35
    grasp_width: float = 0.1
    smoothing: float = 0.01
    # two-state machine
    switch_distance: float = 0.02
    switch_angle: float = 10.0
    mug_speed_threshold: float = 0.02
    # hardware limits (issue 17: ``pbds.tasks.limits``, ``pbds.limit_stage``)
    hardware_limits: bool = True
    """Joint/hand speed and braking tasks at ``robot.hardware_limits`` and the acceleration
    stage on eq. 7's solution; False: the paper's policy exactly."""
    velocity_fraction: float = 0.9  # joint velocity barriers at this fraction of the rated
    hand_speed: float = 1.5  # m/s (the Panda's rated Cartesian speed: 1.7 m/s)
    braking_deceleration: float = 1.0  # m/s^2: approach rates below sqrt(2 alpha d)
    joint_braking: float = 2.0  # rad/s^2: the same towards the joint position limits
    velocity_barrier: tuple[float, float] = (1.0, 1.0)
    velocity_activation: float = 0.5
    acceleration_fraction: float = 1.0
    acceleration_stage: str = "qp"  # "qp" (box-constrained eq. 7) or "scale"

    def __post_init__(self) -> None:
        for name in ("stiffness", "mug_stiffness"):
            if not getattr(self, name) > 0:
                raise DomainError(f"MugDesign.{name} must be > 0 (inf: eq. 13)")
        if self.acceleration_stage not in ("qp", "scale"):
            raise DomainError("MugDesign.acceleration_stage must be 'qp' or 'scale'")
        if not isinstance(self.hardware_limits, (bool, np.bool_)):
            raise DomainError(f"MugDesign.hardware_limits must be a bool: {self.hardware_limits!r}")
        rates = ("velocity_fraction", "hand_speed", "acceleration_fraction", "joint_braking")
        if min(getattr(self, n) for n in (*rates, "braking_deceleration")) <= 0:
            raise DomainError(f"MugDesign: {rates} and braking_deceleration must be > 0")
        if not 0 <= self.velocity_activation < 1:
            raise DomainError("MugDesign.velocity_activation must be in [0, 1)")
        for f in dataclasses.fields(self):
            if f.name in ("stiffness", "mug_stiffness", "acceleration_stage"):
                continue
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise DomainError(f"MugDesign.{f.name} must be finite and >= 0, got {v}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise DomainError(f"MugDesign.substeps must be an integer >= 1, got {self.substeps}")
        if len(self.joint_damping) != 7:
            raise DomainError("MugDesign.joint_damping needs 7 gains")
        for name in (
            "box_barrier",
            "mug_barrier",
            "self_barrier",
            "joint_barrier",
            "floor_barrier",
        ):
            a, b = getattr(self, name)
            if not (a > 0 and b > 1):
                raise DomainError(f"MugDesign.{name} needs a > 0 and b > 1 (eq. 12)")


# -- mug maps ------------------------------------------------------------------------------
_KINDS = ("above", "rim", "axis", "angle", "around", "along", "floor")


@pytree
class HandMugMap(Map):
    """Task maps of the hand relative to the mug, from the kinematics node's vector.

    With the rim centre c = base + height a (mug axis a = +z), w = hand - c, rho the smoothed
    horizontal distance of the hand from the axis and eps = ``smoothing``:

    - ``"above"``: (hand - g', d_rim) in R^3 x R: offset from the point g + h a, h =
      ``offset``, above the grasp point g (below), pulled horizontally towards the robot base
      to at most ``reach`` from it (an unreachable mug is approached as far as is
      comfortable, not with the arm stretched into its limits);
    - ``"rim"``: (hand - g, d_rim) in R^3 x R: the hand's offset from the grasp point
      g = c + R (cos phi, sin phi, 0) on the rim, phi the grasp azimuth (``azimuth`` leaf,
      the unit vector (cos phi, sin phi); see ``grasp_azimuth``). 3-D tasks (not their
      distances) so that the least-squares fusion holds the hand on the line to the goal
      while the alignment tasks turn the wrist (a 1-D distance task leaves the perpendicular
      directions to the dampers alone);
    - ``"axis"``: (z_hand, d_rim) in R^3 x R: the approach axis (its attractor pulls it to -a,
      straight down the mug axis);
    - ``"angle"``: (Rz(-phi) y_hand, d_rim) in R^3 x R: the finger-closing direction in the
      frame of the grasp azimuth (first coordinate: its radial component; the attractor
      pulls it to +-1, i.e. radial at the grasp point);
    - ``"around"``: (w / |w|, |w|) in S^2 x R;
    - ``"along"``: ((w_x, w_y) / rho, d_rim, rho) in S^1 x R^2 (rho scales the weight, so the
      damping stays bounded where the hand passes over the mug axis);
    - ``"floor"``: (x, rho - R) in R^2 with x = w_z - h + relu_eps(rho - R): the hand's
      height above the approach cone (apex plane h = ``offset`` above the rim over the rim
      circle, widening at 45 degrees outside it; relu_eps the smoothed ramp), and its
      horizontal distance outside the rim circle (the toggle): in mode 0 the hand comes
      down onto the mug from above, never from the side under the rim level;

    with d_rim the (smoothed) distance of the hand centre to the rim circle.
    """

    base: Array
    azimuth: Array
    layout: KinematicsLayout = static()
    kind: str = static()
    cup_radius: float = static(default=0.04)
    cup_height: float = static(default=0.105)
    offset: float = static(default=0.0)
    smoothing: float = static(default=0.01)
    reach: float = static(default=np.inf)

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise DomainError(f"HandMugMap kind must be one of {_KINDS}, got {self.kind!r}")

    @property
    def codomain(self) -> Manifold:
        if self.kind == "around":
            return Product(Sphere(2), Euclidean(1))
        if self.kind == "along":
            return Product(Sphere(1), Euclidean(2))
        if self.kind == "floor":
            return Euclidean(2)
        return Euclidean(4)

    @property
    def domain_dim(self) -> int:
        return self.layout.dim

    def __call__(self, x: Array) -> Array:
        L = self.layout
        hand = x[L.position]
        eps = self.smoothing
        R = self.cup_radius
        w = hand - (self.base + jnp.array([0.0, 0.0, self.cup_height]))
        rho = geometry.smooth_norm(w[:2], 1e-3)
        d_rim = geometry.smooth_norm(jnp.stack([rho - R, w[2]]), eps)
        k = self.kind
        if k == "rim":
            g = jnp.concatenate([R * self.azimuth, jnp.zeros(1)])
            return jnp.concatenate([w - g, d_rim[None]])
        if k == "above":
            top = self.base + jnp.concatenate(
                [R * self.azimuth, jnp.array([self.cup_height + self.offset])]
            )
            if np.isfinite(self.reach):
                r = geometry.safe_norm(top[:2])
                f = jnp.minimum(1.0, self.reach / jnp.where(r > 0, r, 1.0))
                top = jnp.concatenate([top[:2] * f, top[2:]])
            return jnp.concatenate([hand - top, d_rim[None]])
        if k == "axis":
            return jnp.concatenate([x[L.z_axis], d_rim[None]])
        if k == "angle":
            y = x[L.y_axis]
            c, sn = self.azimuth[0], self.azimuth[1]
            yr = jnp.stack([c * y[0] + sn * y[1], -sn * y[0] + c * y[1], y[2]])
            return jnp.concatenate([yr, d_rim[None]])
        if k == "floor":
            e = rho - R
            ramp = 0.5 * (e + geometry.smooth_norm(e[None], eps))
            return jnp.stack([w[2] - self.offset + ramp, e])
        if k == "around":
            n = geometry.safe_norm(w)
            u = w / jnp.where(n > 0, n, 1.0)
            return jnp.concatenate([u, n[None]])
        n = geometry.safe_norm(w[:2])  # exact: the point lies on S^1
        u = jnp.where(n > 0, w[:2] / jnp.where(n > 0, n, 1.0), jnp.array([1.0, 0.0]))
        return jnp.concatenate([u, d_rim[None], rho[None]])


# -- the tree ------------------------------------------------------------------------------
def _link_shoulder_prune(robot: Any, boxes: list[tuple], moving: np.ndarray, beta: float):
    """Pairs (sphere, box) that can ever come within ``beta`` (exact for links 1 and 2).

    Links 1 and 2 only rotate about axes through the shoulder point S (the common origin of
    their frames), so a sphere of centre c (link frame) on them stays on the sphere of radius
    |c| about S; since a box distance is 1-Lipschitz, its distance to box B is at least
    dist(S, B) - |c| - r. Pairs with that bound >= beta are never active (the toggle weight of
    eq. 13 is zero for x >= beta) and are dropped; every other pair is kept.
    """
    # Link frame origins at any q (a revolute joint does not move its own origin).
    O = np.asarray(robot.T_parent_joint)
    T1 = np.asarray(robot.T_world_base) @ O[0]
    S1, S2 = T1[:3, 3], (T1 @ O[1])[:3, 3]
    links = robot.sphere_link
    centres = np.asarray(robot.sphere_centres_link)
    radii = np.asarray(robot.sphere_radii)
    keep = []
    for s in moving:
        lk = int(links[s])
        for b, (_, c, Rb, h) in enumerate(boxes):
            if lk in (1, 2) and np.allclose(S1, S2):
                q = np.abs(np.asarray(Rb).T @ (S1 - c)) - h
                d_s = np.linalg.norm(np.maximum(q, 0.0)) if q.max() > 0 else q.max()
                if d_s - np.linalg.norm(centres[s]) - radii[s] >= beta:
                    continue
            keep.append((int(s), b))
    return np.asarray(keep, dtype=np.int64).reshape(-1, 2)


def build_policy(
    design: MugDesign,
    robot: Any,
    boxes: list[tuple[str, Any, Any, Any]],
    mug_radius: float,
    mug_height: float,
    mug_base: Any = (0.5, 0.5, 0.0),
    analytic: bool = True,
) -> tuple[Policy, dict[str, Any]]:
    """The mug policy as a task tree, and a dict describing it (families and sizes)."""
    D = design
    lo, hi = robot.joint_limits
    n = robot.dof
    kin = ArmKinematics(robot, None, "hand_centre", analytic=analytic)
    L = kin.layout
    moving = np.asarray(robot.moving_spheres)
    radii = np.asarray(robot.sphere_radii)

    pairs = _link_shoulder_prune(robot, boxes, moving, D.beta_box)
    bc = np.stack([np.asarray(boxes[b][1], float) for b in pairs[:, 1]])
    bR = np.stack([np.asarray(boxes[b][2], float) for b in pairs[:, 1]])
    bh = np.stack([np.asarray(boxes[b][3], float) for b in pairs[:, 1]])
    box_map = SphereBoxDistances(L, pairs[:, 0], radii[pairs[:, 0]], bc, bR, bh)
    cup_map = SphereCupDistances(
        L, moving, radii[moving], mug_base, mug_radius, mug_height, moving=True
    )
    sc = robot.self_collision_pairs
    self_map = SpherePairDistances(L, sc[:, 0], sc[:, 1], radii[sc[:, 0]] + radii[sc[:, 1]])

    def mug_map(kind: str, offset: float = 0.0, reach: float = np.inf) -> HandMugMap:
        return HandMugMap(
            base=jnp.asarray(np.asarray(mug_base, float)),
            azimuth=jnp.asarray([1.0, 0.0]),
            layout=L,
            kind=kind,
            cup_radius=float(mug_radius),
            cup_height=float(mug_height),
            offset=float(offset),
            smoothing=float(D.smoothing),
            reach=float(reach),
        )

    hand_idx = tuple(range(L.position.start, L.position.stop))

    def bw(beta: float, barrier: tuple[float, float], stiffness: float) -> tasks.BarrierWeight:
        a, b = (float(v) for v in barrier)
        g_ref = np.inf if stiffness == np.inf else stiffness_reference(a, b, stiffness)
        one = (a, b, float(beta), g_ref, MAX_WEIGHT, 1.0, 1.0)
        return tasks.BarrierWeight(*(np.asarray(float(v)) for v in one))  # folded constants

    def cw(beta: float, barrier: tuple[float, float]) -> ScaledToggleWeight:
        return ScaledToggleWeight(bw(beta, barrier, D.stiffness), jnp.asarray(D.constraint_weight))

    g = D.grasp_beta, D.grasp_width
    children = [
        tasks.Obstacle(
            box_map, D.box_barrier, weight=cw(D.beta_box, D.box_barrier), name="arm_vs_boxes"
        ),
        tasks.Task(
            cup_map,
            metric=MovingBarrierMetric(
                np.asarray(D.mug_barrier[0], float), np.asarray(D.mug_barrier[1], float)
            ),
            weight=MovingToggleWeight(
                jnp.asarray(D.beta_mug),
                jnp.asarray(D.constraint_weight),
                bw(D.beta_mug, D.mug_barrier, D.mug_stiffness),
            ),
            name="arm_vs_mug",
        ),
        tasks.Obstacle(
            self_map, D.self_barrier, weight=cw(D.beta_self, D.self_barrier), name="self_collision"
        ),
        tasks.Damping(maps.Coordinate(hand_idx, L.dim), gain=D.hand_damping, name="hand_damping"),
        tasks.Damping(
            mug_map("around"),
            gain=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.around_gain),
            weight=gated_weight(4, 3, D.around_beta, D.around_width, "always", power=2),
            name="around_mug_damping",
        ),
        tasks.Damping(
            mug_map("along"),
            gain=LinearDamping(np.array([1.0, 1.0, 0.0, 0.0]) * D.along_gain),
            weight=gated_weight(4, 2, D.along_beta, D.along_width, "always", power=2, scaled=3),
            name="along_rim_damping",
        ),
    ]
    # The four alignment stages: an attractor on a mug map, gated by the grasp state, damped
    # in the three position coordinates; weight and damping are the design's <stage>_weight
    # and <stage>_damping.
    potentials = {
        "above": soft_quadratic_norm(D.above_gain, D.above_delta, D.smoothing),
        "axis": axis_potential(D.axis_gain),
        "angle": closing_potential(D.angle_gain),
        "rim": soft_quadratic_norm(D.rim_gain, D.rim_delta, D.smoothing),
    }
    stages = (  # (task map, stage, task name, gate (beta, width, when))
        (mug_map("above", D.above_height, D.reach), "above", "above_mug", (np.inf, 1.0, "above")),
        (mug_map("axis"), "axis", "axis_alignment", (np.inf, 1.0, "always")),
        (mug_map("angle"), "angle", "grasp_angle_alignment", (*g, "always")),
        (mug_map("rim"), "rim", "grasp_completion", (*g, "grasp")),
    )
    xyz = np.array([1.0, 1.0, 1.0, 0.0])
    for target, stage, name, gate in stages:
        children.append(
            tasks.Attractor(
                target,
                potential=potentials[stage],
                weight=gated_weight(4, 3, *gate, scale=getattr(D, f"{stage}_weight")),
                dissipation=LinearDamping(xyz * getattr(D, f"{stage}_damping")),
                name=name,
            )
        )
    limit_root: list = []
    if D.hardware_limits:
        limit_root, limit_node = arm_limit_tasks(
            robot.hardware_limits,
            maps.Coordinate(hand_idx, L.dim),
            (("boxes", box_map), ("mug", replace(cup_map, moving=False))),
            velocity_fraction=D.velocity_fraction,
            hand_speed=D.hand_speed,
            deceleration=D.braking_deceleration,
            joint_deceleration=D.joint_braking,
            barrier=D.velocity_barrier,
            activation=D.velocity_activation,
        )
        children.extend(limit_node)
    if D.floor_height > 0:
        children.append(
            tasks.Task(
                mug_map("floor", D.floor_height),
                metric=ToggledBarrierMetric(
                    np.asarray(D.floor_barrier[0], float), np.asarray(D.floor_barrier[1], float)
                ),
                weight=GatedBarrierWeight(
                    gate=jnp.asarray(1.0),
                    beta=jnp.asarray(D.floor_beta),
                    beta_d=jnp.asarray(D.floor_toggle),
                    width=jnp.asarray(D.floor_width),
                    scale=jnp.asarray(D.constraint_weight),
                    group="above",
                ),
                name="approach_floor",
            )
        )
    q_mid = (lo + hi) / 2

    def posture(q):
        return 0.5 * D.posture_gain * jnp.sum((q - q_mid) ** 2)

    root = [
        tasks.Damping(
            maps.Identity(Euclidean(n)), gain=np.asarray(D.joint_damping), name="joint_damping"
        ),
        tasks.JointLimit(
            lo, hi, D.joint_barrier, weight=cw(D.beta_joint, D.joint_barrier), name="joint_limits"
        ),
        Node(kin, children, name="kinematics"),
    ]
    root[-1:-1] = limit_root
    if D.posture_gain > 0:
        root.insert(
            1, tasks.Attractor(maps.Identity(Euclidean(n)), potential=posture, name="posture")
        )
    # every row formed, no row selection (pbds.shares): the mug's families are small or
    # live near the grasp, and selection cost the scenario-5 replay 1.30x with the hardware
    # limits off and 1.04x with them on (same-run lock-step A/B, one CPU, 2026-12-17)
    policy = Policy(Euclidean(n), root, active_rows=None)
    info = {
        "box_pairs": len(pairs),
        "box_pairs_unpruned": int(len(moving) * len(boxes)),
        "mug_pairs": len(moving),
        "self_pairs": len(sc),
        "joint_limits": 2 * n,
        "num_tasks": int(sum(t.batch or 1 for t in policy.tasks)),
    }
    return policy, info


def set_inputs(
    policy: Policy,
    mug_base: Array,
    mode: Array,
    azimuth: Array | None = None,
    mug_velocity: Array | None = None,
) -> Policy:
    """The policy with the mug at ``mug_base`` moving at ``mug_velocity`` (default 0), the
    gates of state-machine ``mode`` and the grasp ``azimuth`` (unit (2,) vector; default
    ``grasp_azimuth(mug_base)``).

    Works on traced values (no validation): mode 0 gates the "above" tasks on, mode 1 the
    "grasp" tasks.
    """
    on_above = jnp.where(mode == 0, 1.0, 0.0)
    if azimuth is None:
        azimuth = grasp_azimuth(mug_base)
    if mug_velocity is None:
        mug_velocity = jnp.zeros(3)

    def visit(x):
        if isinstance(x, HandMugMap):
            return replace(x, base=mug_base, azimuth=azimuth)
        if isinstance(x, SphereCupDistances):
            return replace(x, base=mug_base, velocity=mug_velocity)
        if isinstance(x, (GatedToggleWeight, GatedBarrierWeight)) and x.group != "always":
            return replace(x, gate=on_above if x.group == "above" else 1.0 - on_above)
        return x

    return jax.tree_util.tree_map(
        visit,
        policy,
        is_leaf=lambda x: isinstance(
            x, (HandMugMap, SphereCupDistances, GatedToggleWeight, GatedBarrierWeight)
        ),
    )


def flatten_policy(policy: Policy) -> Policy:
    """The same policy as a flat task list: each leaf's map composed with its node's maps."""
    flat: list[tasks.Task] = []

    def visit(children, inner):
        for c in children:
            if isinstance(c, Node):
                visit(c.children, c.map if inner is None else maps.compose(c.map, inner))
            else:
                flat.append(c if inner is None else replace(c, map=maps.compose(c.map, inner)))

    visit(policy.children, None)
    return Policy(policy.manifold, flat, policy.rcond, policy.active_rows)
