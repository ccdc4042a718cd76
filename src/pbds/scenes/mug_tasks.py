"""Tasks of the mug-grasping policy (Appx. A-I): maps, weights and the task tree.

The policy lives on M = R^7 (all Panda joints have limits). Its tree (Appx. B)::

    root q in R^7
    |- joint damping            R^7     F = -diag(25, 25, 18, 18, 16, 14, 18) qd
    |- joint limits             R_+ x14 (family; both sides of every joint)
    '- kinematics node          ArmKinematics: every sphere centre, hand centre, hand z, hand y
       |- arm spheres vs boxes  R_+ family (table + 6 boxes x moving spheres, pruned exactly)
       |- arm spheres vs mug    R_+ family (open cup surface, see MUG_SPHERES_RULE)
       |- self-collision        R_+ family (the robot's 360 pairs)
       |- hand-position damping R^3     F = -40 v
       |- around-mug damping    S^2 x R (direction of the hand from the rim centre, distance)
       |- along-rim damping     S^1 x R (angle of the hand about the mug axis, rim distance)
       |- above-mug attractor   R^2     (distance to the circle h above the rim, rim distance)
       |- axis alignment        R^2     (1 - cos(angle of hand z to -mug axis), rim distance)
       |- grasp-angle alignment R^2     (sin^2(angle of hand y to the radial), rim distance)
       '- grasp completion      R^2     (distance of the hand centre to the rim, rim distance)

Distance toggles (Appx. A-III): every mug task maps to (its task variable, a distance); its
weight is a smooth step of that distance times a *gate* set by the two-state machine (the
above-mug attractor in mode 0, the three grasp attractors in mode 1). Mug position and gates
are pytree leaves replaced at every call (``set_inputs``), so one compiled policy serves a
moving mug.

Attractor potentials are non-conflicting by construction: the position attractor acts on the
hand centre's distance to a circle (a function of the hand position only), the two alignment
attractors on the hand orientation (the grasp-angle one also sees the hand's azimuth about
the mug, which the along-rim damping holds); all are smooth at their goals (no J-dot q-dot
blow-up: every distance carries a small smoothing length).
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
from pbds.tasks.components import LinearDamping, Metric, Weight

__all__ = [
    "MUG_SPHERES_RULE",
    "GatedToggleWeight",
    "GraspSelector",
    "MovingBarrierMetric",
    "MovingToggleWeight",
    "ScaledToggleWeight",
    "HandMugMap",
    "MugDesign",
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
    reach: float = 0.72
    preferred_reach: float = 0.45
    grasp_beta: float = 0.35
    grasp_width: float = 0.1
    smoothing: float = 0.01
    # two-state machine
    switch_distance: float = 0.02
    switch_angle: float = 10.0
    mug_speed_threshold: float = 0.02

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            if not np.all(np.isfinite(v)) or np.any(v < 0):
                raise DomainError(f"MugDesign.{f.name} must be finite and >= 0, got {v}")
        if len(self.joint_damping) != 7:
            raise DomainError("MugDesign.joint_damping needs 7 gains")
        for name in ("box_barrier", "mug_barrier", "self_barrier", "joint_barrier"):
            a, b = getattr(self, name)
            if not (a > 0 and b > 1):
                raise DomainError(f"MugDesign.{name} needs a > 0 and b > 1 (eq. 12)")


def soft_quadratic(k: float, delta: float):
    """Phi(d) = k delta^2 (sqrt(1 + (d / delta)^2) - 1): k d^2 / 2 near 0, k delta d far."""

    def phi(y):
        d = y[0]
        return k * delta**2 * (jnp.sqrt(1.0 + (d / delta) ** 2) - 1.0)

    return phi


def soft_quadratic_norm(k: float, delta: float, eps: float):
    """soft_quadratic of the smoothed norm sqrt(|y[:-1]|^2 + eps^2) (toggle coordinate last)."""
    phi = soft_quadratic(k, delta)

    def fn(y):
        return phi(geometry.smooth_norm(y[:-1], eps)[None])

    return fn


def axis_potential(k: float):
    """Phi(z) = k (1 + z_3) = k/2 |z + e_3|^2 on unit z: 0 when z points straight down."""

    def phi(y):
        return k * (1.0 + y[2])

    return phi


def closing_potential(k: float):
    """Phi(y) = k/2 (1 - y_1^2) on unit y: 0 when y is +-radial (y_1 = +-1)."""

    def phi(y):
        return 0.5 * k * (1.0 - y[0] ** 2)

    return phi


# -- weights -------------------------------------------------------------------------------
def _step(t: Array) -> Array:
    t = jnp.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@pytree
class GatedToggleWeight(Weight):
    """w = gate * s((beta - d) / width) * (length + l)^power * diag(mask), embedding coords.

    ``d = y[toggle]`` is the toggle distance, ``l = y[scaled]`` (default: the toggle) a length of a distance-toggled task (Appx. A-III), s the
    C1 smooth step (1 below beta - width, 0 above beta; 1 everywhere when beta is inf);
    ``gate`` (0 or 1) is set by the state machine for the tasks of ``group`` ("above" in
    mode 0, "grasp" in mode 1, "always" never gated); ``(length + d)^power`` rescales angular
    task spaces to hand-space units (power 2 on S^2/S^1, so their weight is about that of a
    hand velocity). ``mask`` holds the weight of each coordinate (the toggle coordinate
    itself carries none; a scale > 1 gives a task priority in the least-squares fusion).
    """

    gate: Array
    beta: Array
    width: Array
    length: Array
    mask: Array
    toggle: int = static()
    scaled: int = static(default=-1)
    power: int = static(default=0)
    group: str = static(default="always")
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        d = y[self.toggle]
        finite = jnp.isfinite(self.beta)
        s = jnp.where(finite, _step((jnp.where(finite, self.beta, 0.0) - d) / self.width), 1.0)
        w = self.gate * s
        if self.power:
            ell = d if self.scaled < 0 else y[self.scaled]
            w = w * (self.length + ell) ** self.power
        return w * jnp.diag(self.mask)


def _weight(
    n: int,
    toggle: int,
    beta: float,
    width: float,
    group: str,
    *,
    length=0.0,
    power=0,
    scale=1.0,
    scaled=-1,
):
    mask = np.full(n, float(scale))
    mask[toggle] = 0.0
    if scaled >= 0:
        mask[scaled] = 0.0
    return GatedToggleWeight(
        gate=jnp.asarray(1.0),
        beta=jnp.asarray(float(beta)),
        width=jnp.asarray(float(width)),
        length=jnp.asarray(float(length)),
        mask=jnp.asarray(mask),
        toggle=int(toggle),
        scaled=int(scaled),
        power=int(power),
        group=group,
    )


# -- moving-obstacle barrier ----------------------------------------------------------------
@pytree
class MovingBarrierMetric(Metric):
    """Eq. 12 for a distance to a *moving* obstacle, on R^2 = (x, s) (``SphereCupDistances``
    with ``moving=True``: s = dx/dt due to the obstacle's own motion).

    The barrier acts on the obstacle-relative rate xdot_rel = xdot + s: Gamma(ydot, ydot) =
    (-a / (2 x^(b+1)) xdot_rel^2, 0), i.e. eq. 12's geodesic term evaluated with the relative
    velocity (the time-varying task map's extra terms -n . a_obstacle and the change of n
    along the obstacle's motion are neglected). A static arm approached by the obstacle is
    thus pushed away (xdot_rel = s < 0), which a metric on x alone cannot do: its geodesic
    term vanishes at rest. The s coordinate carries unit metric and no weight. Distances are
    floored at ``x_min`` (0.1 mm) so that a violated constraint stays finite.
    """

    a: Array
    b: Array
    x_min: float = static(default=1e-4)
    coords: str = static(default="embedding")

    def _l(self, y: Array) -> Array:
        x = jnp.maximum(y[0], self.x_min)
        return self.a / (self.b * x**self.b)

    def matrix(self, y: Array) -> Array:
        return jnp.diag(jnp.stack([jnp.exp(jnp.minimum(self._l(y), 700.0)), jnp.ones(())]))

    def solve(self, y: Array, f: Array) -> Array:
        return f * jnp.stack([jnp.exp(-self._l(y)), jnp.ones(())])

    def geodesic(self, y: Array, ydot: Array) -> Array:
        x = jnp.maximum(y[0], self.x_min)
        rel = ydot[0] + y[1]
        return jnp.stack([-0.5 * self.a / x ** (self.b + 1.0) * rel**2, jnp.zeros(())])

    def kinetic(self, y: Array, ydot: Array) -> Array:
        rel = ydot[0] + y[1]
        return 0.5 * jnp.exp(jnp.minimum(self._l(y), 700.0)) * rel**2


@pytree
class MovingToggleWeight(Weight):
    """Eq. 13 on the obstacle-relative rate: w = diag(scale, 0) while xdot + s < 0 and
    x < beta, else 0."""

    beta: Array
    scale: Array
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = ((ydot[0] + y[1]) < 0.0) & (y[0] < self.beta)
        return jnp.diag(jnp.stack([jnp.where(on, self.scale, 0.0), jnp.zeros(())]))


@pytree
class ScaledToggleWeight(Weight):
    """Eq. 13 times a constant: w = scale while xdot < 0 and x < beta, else 0.

    The scale gives the constraint tasks priority in the least-squares fusion over the
    attractors (whose weights are raised for precision); eq. 13 itself is scale 1.
    """

    beta: Array
    scale: Array
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        on = (ydot[0] < 0.0) & (y[0] < self.beta)
        return jnp.where(on, self.scale, 0.0).reshape(1, 1)


# -- grasp azimuth ---------------------------------------------------------------------------
class GraspSelector:
    """Chooses the grasp azimuth phi around the rim (the rim point where the hand closes).

    Candidates: ``n`` azimuths evenly spaced around the rim, each with both closing signs.
    For each, the hand (its own spheres, both fingers' and link 7's) is placed at the grasp
    pose (hand centre on the rim, approach axis down, closing direction radial) and its
    clearance to every box is computed. Candidates clearing by at least ``clearance_ok`` are
    feasible; among them the one whose grasp point lies nearest ``preferred_reach`` from the
    robot base (horizontally) wins (the Panda's most comfortable top grasps: near mugs are
    grasped on their far side, far mugs on their near side), else the one with the most
    clearance. A pure function of the mug position (evaluated at every call in mode 0,
    frozen in mode 1).
    """

    def __init__(
        self,
        robot: Any,
        boxes: list,
        mug_radius: float,
        mug_height: float,
        n: int = 24,
        clearance_ok: float = 0.03,
        preferred_reach: float = 0.45,
    ) -> None:
        fk = robot.forward(np.zeros(robot.dof))
        k_hc = robot.frame_names.index("hand_centre")
        T_hc = np.asarray(fk.T_world_frame)[k_hc]
        c = np.asarray(fk.sphere_centres)
        link = robot.sphere_link
        sel = np.flatnonzero(link == robot.frame_links[k_hc])
        T_inv = np.linalg.inv(T_hc)
        self.local = (T_inv[:3, :3] @ c[sel].T).T + T_inv[:3, 3]  # in the hand-centre frame
        self.radii = np.asarray(robot.sphere_radii)[sel]
        self.box_c = np.stack([b[1] for b in boxes])
        self.box_R = np.stack([b[2] for b in boxes])
        self.box_h = np.stack([b[3] for b in boxes])
        self.n = int(n)
        self.clearance_ok = float(clearance_ok)
        self.preferred_reach = float(preferred_reach)
        self.hysteresis = 0.1
        self.mug_radius = float(mug_radius)
        self.mug_height = float(mug_height)

    def clearances(self, mug_base: Array, azimuths: Array) -> Array:
        """(n,) hand-box clearance at the grasp pose for unit azimuths (n, 2), best sign."""

        def one(u, sign):
            y = jnp.concatenate([sign * u, jnp.zeros(1)])
            z = jnp.array([0.0, 0.0, -1.0])
            x = jnp.cross(y, z)
            R = jnp.stack([x, y, z], axis=1)
            g = mug_base + jnp.concatenate([self.mug_radius * u, jnp.array([self.mug_height])])
            pts = g + self.local @ R.T  # (M, 3)
            p = jnp.einsum("bji,bmj->bmi", self.box_R, pts[None] - self.box_c[:, None])
            q = jnp.abs(p) - self.box_h[:, None]
            qmax = jnp.max(q, axis=-1)
            outside = jnp.sqrt(jnp.sum(jnp.maximum(q, 0.0) ** 2, axis=-1))
            d = jnp.where(qmax > 0.0, outside, qmax) - self.radii[None]
            return jnp.min(d)

        plus = jax.vmap(lambda u: one(u, 1.0))(azimuths)
        minus = jax.vmap(lambda u: one(u, -1.0))(azimuths)
        return jnp.maximum(plus, minus)

    def choose(
        self,
        mug_base: Array,
        robot_base: Any = (0.0, 0.0),
        previous: Array | None = None,
        moving: Any = False,
    ) -> Array:
        """The chosen unit azimuth (2,); ``previous`` (if given) is kept unless another
        candidate scores ``hysteresis`` higher while the mug moves (no flicker between
        near-equal choices), 1/20 of that at rest."""
        far = grasp_azimuth(mug_base, robot_base)
        ang = np.arange(self.n) * (2 * np.pi / self.n)
        c, s_ = np.cos(ang), np.sin(ang)
        cand = jnp.stack([c * far[0] - s_ * far[1], s_ * far[0] + c * far[1]], axis=1)
        bonus = jnp.zeros(self.n)
        if previous is not None:
            cand = jnp.concatenate([jnp.asarray(previous)[None], cand])
            h = jnp.where(moving, self.hysteresis, 0.05 * self.hysteresis)
            bonus = jnp.concatenate([jnp.full(1, h), bonus])
        clear = self.clearances(mug_base, cand)
        feasible = clear >= self.clearance_ok
        g = mug_base[:2] - jnp.asarray(robot_base)[:2] + self.mug_radius * cand
        reach = jnp.sqrt(jnp.sum(g * g, axis=1))
        pref = 1.0 / (1.0 + jnp.abs(reach - self.preferred_reach) / 0.05)
        score = jnp.where(feasible, 1.0 + pref + bonus, clear / self.clearance_ok)
        return cand[jnp.argmax(score)]


# -- mug maps ------------------------------------------------------------------------------
_KINDS = ("above", "rim", "axis", "angle", "around", "along")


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
        if k == "around":
            n = geometry.safe_norm(w)
            u = w / jnp.where(n > 0, n, 1.0)
            return jnp.concatenate([u, n[None]])
        u = w[:2] / rho
        return jnp.concatenate([u, d_rim[None], rho[None]])


def _register_diagonal() -> None:
    from pbds.scenes.fast_tree import DIAGONAL_WEIGHTS

    for c in (GatedToggleWeight, MovingToggleWeight, ScaledToggleWeight):
        if c not in DIAGONAL_WEIGHTS:
            DIAGONAL_WEIGHTS.append(c)


# -- the tree ------------------------------------------------------------------------------
def _link_shoulder_prune(robot: Any, boxes: list[tuple], moving: np.ndarray, beta: float):
    """Pairs (sphere, box) that can ever come within ``beta`` (exact for links 1 and 2).

    Links 1 and 2 only rotate about axes through the shoulder point S (the common origin of
    their frames), so a sphere of centre c (link frame) on them stays on the sphere of radius
    |c| about S; since a box distance is 1-Lipschitz, its distance to box B is at least
    dist(S, B) - |c| - r. Pairs with that bound >= beta are never active (the toggle weight of
    eq. 13 is zero for x >= beta) and are dropped; every other pair is kept.
    """
    T = np.asarray(robot.link_poses(np.zeros(robot.dof)))
    links = robot.sphere_link
    centres = np.asarray(robot.sphere_centres_link)
    radii = np.asarray(robot.sphere_radii)
    S1, S2 = T[1, :3, 3], T[2, :3, 3]
    keep = []
    for s in moving:
        lk = int(links[s])
        for b, (_, c, Rb, h) in enumerate(boxes):
            if lk in (1, 2) and np.allclose(S1, S2):
                d_s = float(geometry.box_distance(S1, c, Rb, h))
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
    _register_diagonal()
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

    def cw(beta: float) -> ScaledToggleWeight:
        return ScaledToggleWeight(jnp.asarray(float(beta)), jnp.asarray(D.constraint_weight))

    g = D.grasp_beta, D.grasp_width
    children = [
        tasks.Obstacle(box_map, D.box_barrier, weight=cw(D.beta_box), name="arm_vs_boxes"),
        tasks.Task(
            cup_map,
            metric=MovingBarrierMetric(jnp.asarray(D.mug_barrier[0]), jnp.asarray(D.mug_barrier[1])),
            weight=MovingToggleWeight(jnp.asarray(D.beta_mug), jnp.asarray(D.constraint_weight)),
            name="arm_vs_mug",
        ),
        tasks.Obstacle(self_map, D.self_barrier, weight=cw(D.beta_self), name="self_collision"),
        tasks.Damping(maps.Coordinate(hand_idx, L.dim), gain=D.hand_damping, name="hand_damping"),
        tasks.Damping(
            mug_map("around"),
            gain=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.around_gain),
            weight=_weight(4, 3, D.around_beta, D.around_width, "always", power=2),
            name="around_mug_damping",
        ),
        tasks.Damping(
            mug_map("along"),
            gain=LinearDamping(np.array([1.0, 1.0, 0.0, 0.0]) * D.along_gain),
            weight=_weight(4, 2, D.along_beta, D.along_width, "always", power=2, scaled=3),
            name="along_rim_damping",
        ),
        tasks.Attractor(
            mug_map("above", D.above_height, D.reach),
            potential=soft_quadratic_norm(D.above_gain, D.above_delta, D.smoothing),
            weight=_weight(4, 3, np.inf, 1.0, "above", scale=D.above_weight),
            dissipation=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.above_damping),
            name="above_mug",
        ),
        tasks.Attractor(
            mug_map("axis"),
            potential=axis_potential(D.axis_gain),
            weight=_weight(4, 3, np.inf, 1.0, "always", scale=D.axis_weight),
            dissipation=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.axis_damping),
            name="axis_alignment",
        ),
        tasks.Attractor(
            mug_map("angle"),
            potential=closing_potential(D.angle_gain),
            weight=_weight(4, 3, *g, "always", scale=D.angle_weight),
            dissipation=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.angle_damping),
            name="grasp_angle_alignment",
        ),
        tasks.Attractor(
            mug_map("rim"),
            potential=soft_quadratic_norm(D.rim_gain, D.rim_delta, D.smoothing),
            weight=_weight(4, 3, *g, "grasp", scale=D.rim_weight),
            dissipation=LinearDamping(np.array([1.0, 1.0, 1.0, 0.0]) * D.rim_damping),
            name="grasp_completion",
        ),
    ]
    q_mid = (lo + hi) / 2

    def posture(q):
        return 0.5 * D.posture_gain * jnp.sum((q - q_mid) ** 2)

    root = [
        tasks.Damping(maps.Identity(Euclidean(n)), gain=np.asarray(D.joint_damping), name="joint_damping"),
        tasks.JointLimit(lo, hi, D.joint_barrier, weight=cw(D.beta_joint), name="joint_limits"),
        Node(kin, children, name="kinematics"),
    ]
    if D.posture_gain > 0:
        root.insert(1, tasks.Attractor(maps.Identity(Euclidean(n)), potential=posture, name="posture"))
    policy = Policy(Euclidean(n), root)
    info = {
        "box_pairs": int(len(pairs)),
        "box_pairs_unpruned": int(len(moving) * len(boxes)),
        "mug_pairs": int(len(moving)),
        "self_pairs": int(len(sc)),
        "joint_limits": 2 * n,
        "num_tasks": int(sum(t.batch or 1 for t in policy.tasks)),
    }
    return policy, info


def grasp_azimuth(mug_base: Array, robot_base: Any = (0.0, 0.0)) -> Array:
    """Unit (2,) horizontal direction from the robot base to the mug: the grasp point is the
    rim point on the far side of the mug (a top grasp reached over the mug, the widest reach;
    the rim point nearest the base needs the elbow folded to its limit for mugs close to the
    base)."""
    d = mug_base[:2] - jnp.asarray(robot_base)[:2]
    n = jnp.sqrt(d @ d)
    return jnp.where(n > 1e-9, d / jnp.where(n > 1e-9, n, 1.0), jnp.array([1.0, 0.0]))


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
        if isinstance(x, GatedToggleWeight) and x.group != "always":
            return replace(x, gate=on_above if x.group == "above" else 1.0 - on_above)
        return x

    return jax.tree_util.tree_map(
        visit, policy, is_leaf=lambda x: isinstance(x, (HandMugMap, SphereCupDistances, GatedToggleWeight))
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
    return Policy(policy.manifold, flat, policy.rcond)
