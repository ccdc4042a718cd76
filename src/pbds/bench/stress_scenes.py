"""Seeded generators of adversarial scenes for the robustness suite (planar and on S^2).

Every scene is drawn from ``numpy.random.default_rng([seed, class id, manifold id, index])``,
so any single scene can be regenerated (``make(cls, manifold, seed, index)``); hypothesis
strategies over the same generators are in :func:`scene_strategy`.

Classes (``CLASSES``), each on ``"R2"`` and ``"S2"``:

- ``notch``: two overlapping circles (centre distance 55-98 % of the radii's sum) forming a
  notch; the goal behind the pair, so the attractor drives the robot into the notch; start
  on the notch's bisector (exactly symmetric), 1e-4..1e-2 off it (slightly asymmetric) or
  0.05..0.5 off it, from rest or moving towards the notch.
- ``pocket``: 3-6 overlapping circles on an arc (a U-shaped pocket, 120-270 degrees), the
  goal behind its bottom, the robot in front of or inside the mouth.
- ``wedge``: two walls (thin rectangles) meeting at an angle of 15-170 degrees, the robot
  inside the V, the goal behind the apex.
- ``fast_approach``: a start 0.02-0.3 from a circle (sometimes two overlapping circles), at
  1-10 units/s towards it (incidence up to 70 degrees off the normal).
- ``moving``: 1-2 circles moving at the robot's start (offset up to 0.5) with initial speed
  0.3-2 units/s decaying as exp(-t / tau) so that they stop around the start (the robot is
  pushed away, then must go around them), static circles kept clear of their sweep so that
  an escape always exists, the goal clear of their final positions.
- ``extreme_barrier``: a layout of the classes above with barrier ``a`` in 1e-3..1e2 (log
  uniform) and ``b`` in 1.2..6.
- ``extreme_gain``: a layout of the classes above with attractor gain k in 0.1..100 (Phi =
  k y^2) and damping gain in 1..min(300, 10 k) (log uniform; the bound keeps the overdamped
  time constant below 5 s so that the scenes' 40 s suffice to settle).
- ``many_constraints``: 12-24 overlapping circles forming a closed cage around the start
  (goal outside: the robot must come to rest against many active constraints) or a long wall
  between start and goal.
- ``degenerate``: no damping task and a start from rest, so (A2) fails at t = 0 (the
  attractor alone has rank 1); the expected outcome is a loud ``IllPosedPolicyError``, never
  a silent NaN.

Planar layouts are in metres (circle radii 0.3-1.5), randomly rotated and shifted. On S^2
the same layouts are drawn in the tangent plane at a random point, scaled by ``S2_SCALE``
and wrapped onto the sphere by the exponential map; circles become balls centred on the
sphere (ambient distance), walls thin slabs centred on the sphere with the radial direction
in their plane, moving circles move along great circles.
Distances of ``fast_approach`` (clearance, speed) are absolute on both manifolds.
Families have fixed sizes (``K_CIRCLES``, ``K_BOXES``, ``K_MOVING``) so that scenes stack into
one pytree; unused members are parked 1000 away (on S^2: moving balls of radius 1e-3 at the
centre of the sphere). Every constraint has beta = ``BETA`` = 100: beyond every scene's
extent, so that it acts as beta = infinity on the real obstacles (the speed bound of
``pbds.safe.speed_bound`` needs that: no constraint switches on at x = beta) while the parked
ones stay off (with beta = infinity a parked obstacle would switch on whenever the robot
moves towards it and add a unit-weight row to the least squares).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import manifolds, maps, tasks
from pbds._pytree import pytree, static
from pbds.policy import Policy, pinv_solve, push_jet
from pbds.safe import TimeVaryingPolicy, static_barrier_distances
from pbds.tasks.components import Potential

__all__ = [
    "CLASSES",
    "K_BOXES",
    "K_CIRCLES",
    "K_MOVING",
    "MANIFOLDS",
    "MovingObstaclePolicy",
    "ScaledSquare",
    "StressScene",
    "build_policy",
    "generate",
    "make",
    "scene_strategy",
]

CLASSES = (
    "notch",
    "pocket",
    "wedge",
    "fast_approach",
    "moving",
    "extreme_barrier",
    "extreme_gain",
    "many_constraints",
    "degenerate",
)
MANIFOLDS = ("R2", "S2")
S2_SCALE = 0.22
K_CIRCLES = 24
K_BOXES = 2
K_MOVING = 2
DEFAULT_BARRIER = (2.0, 2.0)
DEFAULT_GAIN = 1.0
DEFAULT_DAMPING = 3.0
BETA = 100.0
DURATION = 40.0
_FAR = 1000.0


@dataclasses.dataclass(frozen=True)
class StressScene:
    """One scene. Arrays are in embedding coordinates (d = 2 on R2, 3 on S2)."""

    name: str
    cls: str
    manifold: str
    centres: np.ndarray  # (K, d) circles / balls
    radii: np.ndarray  # (K,)
    box_centres: np.ndarray  # (B, d)
    box_half: np.ndarray  # (B, d)
    box_rot: np.ndarray  # (B, d, d)
    moving_p0: np.ndarray  # (Km, d): R2 centre at t=0; S2 unit vector at t=0
    moving_p1: np.ndarray  # (Km, d): R2 velocity; S2 unit vector (great-circle partner)
    moving_omega: np.ndarray  # (Km,) S2 angular speed (unused on R2)
    moving_radii: np.ndarray  # (Km,)
    moving_tau: np.ndarray  # (Km,) the motion decays as exp(-t / tau): the ball stops
    start: np.ndarray
    v0: np.ndarray
    goal: np.ndarray
    barrier: tuple[float, float] = DEFAULT_BARRIER
    gain: float = DEFAULT_GAIN
    damping: float = DEFAULT_DAMPING
    degenerate: bool = False
    duration: float = DURATION
    dt: float = 0.02
    seed: tuple[int, ...] = ()
    variant: str = ""

    @property
    def dim(self) -> int:
        return int(self.start.shape[0])

    @property
    def moving(self) -> bool:
        return self.moving_radii.size > 0

    def moving_centres(self, t: Any) -> np.ndarray:
        """Centres of the moving circles at times t: (..., Km, d)."""
        t = np.asarray(t, dtype=np.float64)[..., None, None]
        tau = self.moving_tau[:, None]
        s = tau * -np.expm1(-t / tau)  # travelled time-equivalent: tau (1 - exp(-t / tau))
        if self.manifold == "R2":
            return self.moving_p0 + self.moving_p1 * s
        w = self.moving_omega[:, None] * s
        return self.moving_p0 * np.cos(w) + self.moving_p1 * np.sin(w)

    def clearance(self, x: Any, t: Any = None) -> np.ndarray:
        """Signed distance to the nearest obstacle surface at points x (..., d)."""
        x = np.asarray(x, dtype=np.float64)
        d = [np.min(np.linalg.norm(x[..., None, :] - self.centres, axis=-1) - self.radii, -1)]
        if self.box_half.size:
            d.append(np.min(_box_sdf(x, self.box_centres, self.box_half, self.box_rot), -1))
        if self.moving:
            tt = np.zeros(x.shape[:-1]) if t is None else np.broadcast_to(t, x.shape[:-1])
            c = self.moving_centres(tt)
            d.append(np.min(np.linalg.norm(x[..., None, :] - c, axis=-1) - self.moving_radii, -1))
        return np.min(np.stack(d), axis=0)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def _box_sdf(x, c, h, R):
    p = np.einsum("kji,...kj->...ki", R, x[..., None, :] - c)
    q = np.abs(p) - h
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(np.max(q, -1), 0.0)


# -- planar layouts -------------------------------------------------------------------------------
@dataclasses.dataclass
class _Layout:
    circles: list[tuple[np.ndarray, float]]
    walls: list[tuple[np.ndarray, np.ndarray, float, float]]  # centre, direction, half L, half w
    start: np.ndarray
    v0: np.ndarray
    goal: np.ndarray
    moving: list[tuple[np.ndarray, np.ndarray, float, float]] = dataclasses.field(
        default_factory=list
    )  # centre at t = 0, initial velocity, radius, decay time
    variant: str = ""
    fast: tuple[float, float, float] = (0.0, 0.0, 0.0)  # clearance, speed, incidence


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _offset(rng: np.random.Generator) -> tuple[float, str]:
    kind = rng.integers(3)
    sign = rng.choice([-1.0, 1.0])
    if kind == 0:
        return 0.0, "symmetric"
    if kind == 1:
        return float(sign * 10 ** rng.uniform(-4, -2)), "slightly-asymmetric"
    return float(sign * rng.uniform(0.05, 0.5)), "asymmetric"


def _approach_velocity(rng, direction: np.ndarray) -> np.ndarray:
    if rng.random() < 0.5:
        return np.zeros(2)
    return rng.uniform(0.2, 2.0) * direction / np.linalg.norm(direction)


def _layout_notch(rng) -> _Layout:
    r1, r2 = rng.uniform(0.5, 1.5, size=2)
    lo = abs(r1 - r2) + 0.1
    s = max(lo + 0.05, (r1 + r2) * rng.uniform(0.55, 0.98))
    # centres on the y axis; intersection points at x = -/+ xn
    y1 = (s**2 + r1**2 - r2**2) / (2 * s)
    xn = np.sqrt(max(r1**2 - y1**2, 1e-6))
    c1 = np.array([0.0, y1])
    c2 = np.array([0.0, y1 - s])
    off, variant = _offset(rng)
    start = np.array([-xn - rng.uniform(1.0, 4.0), off])
    goal = np.array([max(c1[0] + r1, c2[0] + r2) + rng.uniform(0.5, 3.0), rng.uniform(-0.2, 0.2)])
    v0 = _approach_velocity(rng, np.array([-xn, 0.0]) - start)
    return _Layout([(c1, r1), (c2, r2)], [], start, v0, goal, variant=variant)


def _layout_pocket(rng) -> _Layout:
    n = int(rng.integers(3, 7))
    span = np.deg2rad(rng.uniform(120, 270))
    r = rng.uniform(0.4, 1.0)
    # spacing between neighbours 1.0-1.7 r (overlapping) fixes the arc radius
    spacing = r * rng.uniform(1.0, 1.7)
    R = spacing / (2 * np.sin(span / (2 * (n - 1))))
    th = np.linspace(-span / 2, span / 2, n)
    circles = [(R * np.array([np.cos(t), np.sin(t)]), r) for t in th]
    off, variant = _offset(rng)
    inside = rng.random() < 0.5 and R - r > 0.5
    x0 = rng.uniform(0.0, R - r - 0.3) if inside else -rng.uniform(0.5, 3.0)
    start = np.array([x0, off])
    goal = np.array([R + r + rng.uniform(0.5, 2.5), rng.uniform(-0.2, 0.2)])
    v0 = _approach_velocity(rng, np.array([1.0, 0.0]))
    return _Layout(circles, [], start, v0, goal, variant=variant + ("-inside" if inside else ""))


def _layout_wedge(rng) -> _Layout:
    alpha = np.deg2rad(rng.uniform(15, 170))
    L = rng.uniform(2.0, 5.0)
    w = rng.uniform(0.1, 0.4)
    walls = []
    for sgn in (-1.0, 1.0):
        d = np.array([np.cos(np.pi + sgn * alpha / 2), np.sin(np.pi + sgn * alpha / 2)])
        # the walls overlap at the apex (each extends w beyond it)
        centre = d * (L / 2 - w)
        walls.append((centre, d, L / 2, w / 2))
    off, variant = _offset(rng)
    # inside the V: along the bisector (-x), far enough from both walls
    xs = -rng.uniform(0.4, 0.8) * L * np.cos(alpha / 2)
    need = (w / 2 + 0.15) / np.sin(alpha / 2)
    xs = min(xs, -need - 0.1)
    start = np.array([xs, off * min(1.0, abs(xs) * np.tan(alpha / 2) * 0.5)])
    goal = np.array([rng.uniform(0.6, 3.0), rng.uniform(-0.3, 0.3)])
    v0 = _approach_velocity(rng, np.array([1.0, 0.0]))
    return _Layout([], walls, start, v0, goal, variant=variant)


def _layout_fast(rng) -> _Layout:
    r = rng.uniform(0.3, 1.5)
    c = np.zeros(2)
    circles = [(c, r)]
    variant = "single"
    if rng.random() < 0.3:
        r2 = rng.uniform(0.3, 1.5)
        circles.append((np.array([0.0, rng.uniform(0.6, 0.95) * (r + r2)]), r2))
        variant = "two-circles"
    clearance = 10 ** rng.uniform(np.log10(0.02), np.log10(0.3))
    phi = rng.uniform(0, 2 * np.pi)
    u = np.array([np.cos(phi), np.sin(phi)])
    start = c + (r + clearance) * u
    inc = np.deg2rad(rng.uniform(-70, 70))
    speed = 10 ** rng.uniform(0, 1)
    v0 = speed * (_rot(inc) @ -u)
    goal = c + rng.uniform(r + 0.5, r + 4.0) * np.array([np.cos(phi + np.pi), np.sin(phi + np.pi)])
    goal = goal + rng.normal(0, 0.5, 2)
    return _Layout(circles, [], start, v0, goal, variant=variant, fast=(clearance, speed, inc))


def _layout_moving(rng) -> _Layout:
    start = np.zeros(2)
    n = int(rng.integers(1, 3))
    base = rng.uniform(0, 2 * np.pi)
    moving = []
    for _ in range(n):
        ang = base + rng.uniform(-0.6, 0.6)
        dirn = np.array([np.cos(ang), np.sin(ang)])
        dist = rng.uniform(2.0, 5.0)
        r = rng.uniform(0.3, 1.0)
        perp = np.array([-dirn[1], dirn[0]])
        c0 = start + dirn * (dist + r) + perp * rng.uniform(-0.5, 0.5)
        speed = rng.uniform(0.3, 2.0)
        travel = dist + r + rng.uniform(-r, 1.0)  # the ball stops around the start
        moving.append((c0, -dirn * speed, r, travel / speed))
    circles = []
    for _ in range(int(rng.integers(0, 3))):
        # static circles far from every sweep line (an escape always exists)
        for _try in range(100):
            c = rng.uniform(-6, 6, size=2)
            rs = rng.uniform(0.4, 1.0)
            ok = all(_line_distance(c, c0, v) > rm + rs + 2.0 for c0, v, rm, _ in moving)
            if ok and np.linalg.norm(c) > rs + 1.0:
                circles.append((c, rs))
                break
    goal = -rng.uniform(1.0, 4.0) * np.array([np.cos(base), np.sin(base)]) + rng.normal(0, 0.5, 2)
    v0 = np.zeros(2) if rng.random() < 0.5 else rng.normal(0, 0.5, 2)
    return _Layout(circles, [], start, v0, goal, moving=moving, variant=f"{n}-moving")


def _line_distance(p, c0, v):
    u = v / np.linalg.norm(v)
    d = p - c0
    return np.linalg.norm(d - (d @ u) * u)


def _layout_many(rng) -> _Layout:
    n = int(rng.integers(12, K_CIRCLES + 1))
    r = rng.uniform(0.3, 0.7)
    if rng.random() < 0.5:
        # closed cage around the start (neighbours overlap): the goal is unreachable
        R = n * r * rng.uniform(0.6, 0.95) / np.pi
        R = max(R, r + 0.6)
        th = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 1)
        circles = [(R * np.array([np.cos(t), np.sin(t)]), r) for t in th]
        start = rng.uniform(-0.3, 0.3, 2) * (R - r - 0.3)
        goal = np.array([R + r + rng.uniform(0.5, 2.0), 0.0])
        variant = "cage"
    else:
        # a long wall of overlapping circles between start and goal
        spacing = r * rng.uniform(0.6, 1.6)
        ys = (np.arange(n) - (n - 1) / 2) * spacing
        circles = [(np.array([rng.normal(0, 0.1 * r), y]), r) for y in ys]
        start = np.array([-rng.uniform(1.0, 3.0), rng.uniform(-1, 1)])
        goal = np.array([rng.uniform(1.0, 3.0), rng.uniform(-1, 1)])
        variant = "wall"
    v0 = _approach_velocity(rng, goal - start)
    return _Layout(circles, [], start, v0, goal, variant=variant)


_GEOMETRIC = {
    "notch": _layout_notch,
    "pocket": _layout_pocket,
    "wedge": _layout_wedge,
    "fast_approach": _layout_fast,
}


# -- layout -> scene ------------------------------------------------------------------------------
def _exp_map(p: np.ndarray, e1: np.ndarray, e2: np.ndarray, uv: np.ndarray) -> np.ndarray:
    w = uv[0] * e1 + uv[1] * e2
    n = np.linalg.norm(w)
    if n < 1e-15:
        return p.copy()
    return np.cos(n) * p + np.sin(n) * w / n


def _exp_jvp(p, e1, e2, uv, duv):
    def f(z):
        w = z[0] * jnp.asarray(e1) + z[1] * jnp.asarray(e2)
        n = jnp.sqrt(jnp.sum(w**2) + 1e-300)
        return jnp.cos(n) * jnp.asarray(p) + jnp.sin(n) * w / n

    x, v = jax.jvp(f, (jnp.asarray(uv, jnp.float64),), (jnp.asarray(duv, jnp.float64),))
    x = np.asarray(x)
    return x / np.linalg.norm(x), np.asarray(v) - (np.asarray(v) @ x) * x


def _frame(rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = rng.normal(size=3)
    p /= np.linalg.norm(p)
    a = np.array([1.0, 0.0, 0.0]) if abs(p[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - (a @ p) * p
    e1 /= np.linalg.norm(e1)
    return p, e1, np.cross(p, e1)


def _wall_box_2d(c, d, hl, hw):
    R = np.array([[d[0], -d[1]], [d[1], d[0]]])
    return c, np.array([hl, hw]), R


def _to_scene(
    lay: _Layout,
    manifold: str,
    rng: np.random.Generator,
    name: str,
    cls: str,
    seed: tuple[int, ...],
    absolute: bool = False,
    **params: Any,
) -> StressScene:
    """Place a planar layout: random rotation and translation (R2) or wrap onto S^2."""
    theta = rng.uniform(0, 2 * np.pi)
    Rp = _rot(theta)
    shift = rng.uniform(-3, 3, 2)

    def plane(p):
        return Rp @ np.asarray(p, dtype=np.float64) + shift

    if manifold == "R2":
        cen = [plane(c) for c, _ in lay.circles]
        rad = [r for _, r in lay.circles]
        boxes = [_wall_box_2d(plane(c), Rp @ d, hl, hw) for c, d, hl, hw in lay.walls]
        mv = [(plane(c0), Rp @ v, 0.0, r, tau) for c0, v, r, tau in lay.moving]
        start, goal, v0 = plane(lay.start), plane(lay.goal), Rp @ lay.v0
        pad_c, pad_r = np.array([_FAR, _FAR]), 0.5
        pad_box = (np.array([_FAR, -_FAR]), np.array([0.5, 0.5]), np.eye(2))
        pad_mv = (np.array([-_FAR, _FAR]), np.zeros(2), 0.0, 0.5, 1.0)
    else:
        p, e1, e2 = _frame(rng)
        s = S2_SCALE

        def sph(uv):
            return _exp_map(p, e1, e2, s * plane(uv))

        # absolute-unit layouts (fast_approach) keep their clearance: radii scale, distances not
        cen = [sph(c) for c, _ in lay.circles]
        rad = [s * r for _, r in lay.circles]
        boxes = []
        for c, d, hl, hw in lay.walls:
            cc = sph(c)
            _, t = _exp_jvp(p, e1, e2, s * plane(c), s * (Rp @ d))
            t /= np.linalg.norm(t)
            m = np.cross(cc, t)
            boxes.append((cc, np.array([s * hl, s * hw, 0.3]), np.stack([t, m, cc], axis=1)))
        mv = []
        for c0, v, r, tau in lay.moving:
            x0 = sph(c0)
            _, t = _exp_jvp(p, e1, e2, s * plane(c0), s * (Rp @ v))
            om = np.linalg.norm(t)
            mv.append((x0, t / om, om, s * r, tau))
        start, v0 = _exp_jvp(p, e1, e2, s * plane(lay.start), s * (Rp @ lay.v0))
        goal = sph(lay.goal)
        if absolute:
            # fast_approach: clearance and speed are absolute; rebuild the start on the sphere
            clearance, speed, inc = lay.fast
            c0, r0 = cen[0], rad[0]
            chord = min(r0 + clearance, 1.99)
            ang = 2 * np.arcsin(chord / 2)
            e = _orth(c0)
            e = np.cos(theta) * e + np.sin(theta) * np.cross(c0, e)
            start = np.cos(ang) * c0 + np.sin(ang) * e
            t_in = c0 - (c0 @ start) * start
            t_in /= np.linalg.norm(t_in)
            v0 = speed * (np.cos(inc) * t_in + np.sin(inc) * np.cross(start, t_in))
        pad_c, pad_r = np.array([_FAR, _FAR, _FAR]), 0.5
        pad_box = (np.array([_FAR, -_FAR, _FAR]), np.array([0.5, 0.5, 0.5]), np.eye(3))
    d = start.shape[0]
    K = K_CIRCLES
    if len(cen) > K:
        raise ValueError(f"{name}: {len(cen)} circles, at most {K}")
    far = [pad_c + 10.0 * k * np.eye(d)[0] for k in range(K - len(cen))]
    centres = np.array(cen + far).reshape(K, d)
    radii = np.array(rad + [pad_r] * (K - len(cen)))
    B = K_BOXES
    boxes = boxes + [pad_box] * (B - len(boxes))
    bc = np.array([b[0] for b in boxes]).reshape(B, d)
    bh = np.array([b[1] for b in boxes]).reshape(B, d)
    br = np.array([b[2] for b in boxes]).reshape(B, d, d)
    if mv:
        Km = K_MOVING
        if manifold == "S2":
            # padding: a still ball of radius 1e-3 at the centre of the sphere (distance ~1)
            pad = (np.zeros(3), _orth(start), 0.0, 1e-3, 1.0)
        else:
            pad = pad_mv
        mv = mv + [pad] * (Km - len(mv))
        mp0 = np.array([m[0] for m in mv])
        mp1 = np.array([m[1] for m in mv])
        mom = np.array([m[2] for m in mv])
        mr = np.array([m[3] for m in mv])
        mtau = np.array([m[4] for m in mv])
    else:
        mp0 = mp1 = np.zeros((0, d))
        mom = mr = mtau = np.zeros(0)
    return StressScene(
        name=name,
        cls=cls,
        manifold=manifold,
        centres=centres,
        radii=radii,
        box_centres=bc,
        box_half=bh,
        box_rot=br,
        moving_p0=mp0,
        moving_p1=mp1,
        moving_omega=mom,
        moving_radii=mr,
        moving_tau=mtau,
        start=start,
        v0=v0,
        goal=goal,
        seed=seed,
        variant=lay.variant,
        **params,
    )


def _orth(x):
    a = np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e = a - (a @ x) * x
    return e / np.linalg.norm(e)


def make(cls: str, manifold: str, seed: int, index: int, max_tries: int = 50) -> StressScene:
    """Scene ``index`` of class ``cls`` on ``manifold`` ("R2" or "S2") for ``seed``."""
    if cls not in CLASSES:
        raise ValueError(f"unknown class {cls!r}; choose from {CLASSES}")
    if manifold not in MANIFOLDS:
        raise ValueError(f"unknown manifold {manifold!r}; choose from {MANIFOLDS}")
    key = (int(seed), CLASSES.index(cls), MANIFOLDS.index(manifold), int(index))
    rng = np.random.default_rng(list(key))
    name = f"{cls}-{manifold}-{seed}-{index}"
    for _ in range(max_tries):
        scene = _draw(cls, manifold, rng, name, key)
        if _valid(scene):
            return scene
    raise RuntimeError(f"could not draw a valid scene for {name}")


def _draw(cls, manifold, rng, name, key) -> StressScene:
    params: dict[str, Any] = {}
    absolute = False
    if cls in _GEOMETRIC:
        lay = _GEOMETRIC[cls](rng)
        absolute = cls == "fast_approach"
    elif cls == "moving":
        lay = _layout_moving(rng)
    elif cls == "many_constraints":
        lay = _layout_many(rng)
    else:
        sub = str(rng.choice([*list(_GEOMETRIC), "many"]))
        lay = _layout_many(rng) if sub == "many" else _GEOMETRIC[sub](rng)
        absolute = sub == "fast_approach"
        lay.variant = f"{sub}:{lay.variant}"
        if cls == "extreme_barrier":
            params["barrier"] = (float(10 ** rng.uniform(-3, 2)), float(rng.uniform(1.2, 6.0)))
        elif cls == "extreme_gain":
            # attractor gain k in 0.1..100, damping in 1..min(300, 10 k) (log uniform): the
            # overdamped time constant damping / (2 k) stays <= 5 s, so 40 s suffice to settle
            k = float(10 ** rng.uniform(-1, 2))
            params["gain"] = k
            params["damping"] = float(10 ** rng.uniform(0, np.log10(min(300.0, max(10 * k, 1.0)))))
        elif cls == "degenerate":
            # from rest: every constraint is off at t = 0, the attractor alone has rank 1
            params["degenerate"] = True
            params["duration"] = 10.0
            lay.v0 = np.zeros(2)
            lay.fast = (lay.fast[0], 0.0, lay.fast[2])
    return _to_scene(lay, manifold, rng, name, cls, key, absolute=absolute, **params)


def _valid(s: StressScene) -> bool:
    if s.clearance(s.start) <= 1e-3:
        return False
    if s.cls in ("many_constraints",) and s.variant == "cage":
        return True
    if s.moving:
        final = s.moving_centres(1e6)
        gap = np.linalg.norm(final - s.goal, axis=-1) - s.moving_radii
        if np.min(gap) <= 0.3 * (S2_SCALE if s.manifold == "S2" else 1.0):
            return False
    # the goal must be free (0.1 planar-equivalent) unless the layout hides it on purpose
    free = 0.1 * (S2_SCALE if s.manifold == "S2" else 1.0)
    return bool(s.clearance(s.goal) > free)


def generate(
    n_per_class: int,
    seed: int = 0,
    classes: Sequence[str] = CLASSES,
    manifolds_: Sequence[str] = MANIFOLDS,
) -> list[StressScene]:
    """``n_per_class`` scenes of every class on every manifold (in class, manifold order)."""
    return [
        make(c, m, seed, i) for c in classes for m in manifolds_ for i in range(int(n_per_class))
    ]


def scene_strategy(cls: str, manifold: str):
    """A hypothesis strategy drawing scenes of one class (by seed and index)."""
    from hypothesis import strategies as st

    return st.builds(
        lambda s, i: make(cls, manifold, s, i),
        st.integers(0, 2**31 - 1),
        st.integers(0, 10_000),
    )


# -- policies -------------------------------------------------------------------------------------
@pytree
class ScaledSquare(Potential):
    """Phi = k y_0^2 with the gain k a pytree leaf (so scenes of different gains stack)."""

    k: jax.Array = 1.0

    def __call__(self, y: jax.Array) -> jax.Array:
        return jnp.asarray(self.k * y[0] ** 2).reshape(())


def _obstacle(map_, barrier, formulation: str):
    if formulation == "paper":  # exactly eq. 13 (w = 1 while approaching)
        return tasks.Obstacle(map_, barrier=barrier, beta=BETA, stiffness=np.inf)
    if formulation == "fixed":  # the engine's default, the stiffness-bounded weight
        return tasks.Obstacle(map_, barrier=barrier, beta=BETA)
    raise ValueError(f"formulation must be 'paper' or 'fixed', got {formulation!r}")


def build_policy(scene: StressScene, formulation: str = "fixed", moving_slots: int = 0) -> Any:
    """The scene's policy: attractor Phi = k y^2 on the (smoothed) goal distance, damping on
    the whole manifold (absent for ``degenerate``), one constraint task per family (circles,
    walls, moving circles); ``formulation="paper"`` uses eq. 13's weight, ``"fixed"`` the
    stiffness-bounded weight (the default of ``tasks.Obstacle``); both with beta = ``BETA``.

    ``moving_slots=K`` wraps a static scene's policy into a :class:`MovingObstaclePolicy` with
    K still balls parked 1000 away (beyond ``BETA``: their weight is exactly 0, the
    acceleration unchanged), so that static and moving scenes stack into one pytree.
    """
    M = manifolds.Euclidean(2) if scene.manifold == "R2" else manifolds.Sphere(2)
    ts: list[Any] = [
        tasks.Attractor(
            maps.DistanceToPoint(scene.goal),
            potential=ScaledSquare(None, "embedding", jnp.asarray(float(scene.gain))),
        )
    ]
    if not scene.degenerate:
        ts.append(tasks.Damping(maps.Identity(M), gain=float(scene.damping)))
    ts.append(
        _obstacle(maps.DistanceToSphere(scene.centres, scene.radii), scene.barrier, formulation)
    )
    ts.append(
        _obstacle(
            maps.DistanceToBox(scene.box_centres, scene.box_half, scene.box_rot),
            scene.barrier,
            formulation,
        )
    )
    base = Policy(M, ts)
    if scene.moving:
        p0, p1, om = scene.moving_p0, scene.moving_p1, scene.moving_omega
        rad, tau = scene.moving_radii, scene.moving_tau
    elif moving_slots:
        k, d = int(moving_slots), scene.dim
        p0 = _FAR * (np.ones((k, d)) + np.arange(k)[:, None] * np.eye(d)[0])
        p1, om, rad, tau = np.zeros((k, d)), np.zeros(k), np.full(k, 0.5), np.ones(k)
    else:
        return base
    moving = _obstacle(maps.DistanceToSphere(p0, rad), scene.barrier, formulation)
    return MovingObstaclePolicy(
        base,
        moving,
        *(jnp.asarray(a) for a in (p0, p1, om, rad, tau)),
        circular=scene.manifold == "S2",
    )


@pytree
class MovingObstaclePolicy(TimeVaryingPolicy):
    """A PBDS policy plus a family of moving balls (time-varying constraint tasks).

    Ball j has centre ``p0 + s p1`` (``circular=False``) or ``p0 cos(w s) + p1 sin(w s)``
    (``circular=True``: a great circle of the unit sphere), s = tau (1 - exp(-t / tau)), so
    that it starts at speed |p1| (or w) and stops after travelling tau |p1|. Its constraint
    task is the
    distance d_j(x, t) = |x - c_j(t)| - r_j with the weight and metric of ``task`` (a
    constraint ``Task`` whose map is only a template); the jet of d_j includes the ball's
    motion (ydot = n . (xdot - cdot), and the second-order term of t), obtained by pushing the
    augmented jet of (x, t) with tdot = 1 through d. Implements the time-varying protocol of
    ``pbds.safe.rollout`` (:class:`pbds.safe.TimeVaryingPolicy`).
    """

    base: Policy
    task: Any
    p0: jax.Array
    p1: jax.Array
    omega: jax.Array
    radii: jax.Array
    tau: jax.Array
    circular: bool = static(default=False)

    def __init__(self, base, task, p0, p1, omega, radii, tau, circular=False):
        for k, v in (
            ("base", base),
            ("task", task),
            ("p0", p0),
            ("p1", p1),
            ("omega", omega),
            ("radii", radii),
            ("tau", tau),
            ("circular", bool(circular)),
        ):
            object.__setattr__(self, k, v)

    @property
    def manifold(self):
        return self.base.manifold

    @property
    def rcond(self):
        return self.base.rcond

    @property
    def children(self):
        return self.base.children

    def centres(self, t):
        s = (self.tau * -jnp.expm1(-t / self.tau))[:, None]
        if self.circular:
            w = self.omega[:, None] * s
            return self.p0 * jnp.cos(w) + self.p1 * jnp.sin(w)
        return self.p0 + self.p1 * s

    def _moving_terms(self, chart, q, qd, t):
        x, xd, k, J = self.base.root_jet(chart, q, qd)
        z = (
            jnp.concatenate([x, t[None]]),
            jnp.concatenate([xd, jnp.ones(1)]),
            jnp.concatenate([k, jnp.zeros(1)]),
            jnp.concatenate([J, jnp.zeros((1, J.shape[1]))]),
        )

        def one(idx):
            def dist(zz):
                c = self.centres(zz[-1])[idx]
                diff = zz[:-1] - c
                rho = jnp.sqrt(jnp.sum(diff**2) + 1e-300)
                return (rho - self.radii[idx])[None]

            y, u, kk, Jd = push_jet(dist, z)
            W = self.task.weight(y, u)
            a = -self.task.metric.geodesic(y, u)
            WJ = W @ Jd
            return Jd.T @ WJ, WJ.T @ (a - kk)

        P, r = jax.vmap(one)(jnp.arange(self.radii.shape[0]))
        return jnp.sum(P, 0), jnp.sum(r, 0)

    def chart_acceleration_at(self, chart, q, qd, t):
        P, r = self.base.chart_terms(chart, q, qd)
        Pm, rm = self._moving_terms(chart, q, qd, jnp.asarray(t, jnp.float64))
        return pinv_solve(P + Pm, r + rm)

    def chart_barrier_distances(self, chart, q, t):
        static = static_barrier_distances(self.base, chart, q)
        M = self.manifold
        x = q if M.is_euclidean else M.chart_to_embedding(chart, q)
        c = self.centres(t)
        dm = jnp.sqrt(jnp.sum((x - c) ** 2, -1)) - self.radii
        return jnp.concatenate([static, dm])

    def chart_lyapunov(self, chart, q, qd):
        return self.base.chart_lyapunov(chart, q, qd)
