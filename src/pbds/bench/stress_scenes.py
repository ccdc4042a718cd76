"""Seeded generators of adversarial scenes for the robustness suite (planar and on S^2).

The planar layouts of each class are drawn in ``pbds.bench.stress_layouts``, the policies
built in ``pbds.bench.stress_policies`` (re-exported here); this module places layouts on R^2
or S^2 and is the suite's entry point.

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

from pbds.bench.stress_layouts import (
    _FAR,
    BETA,
    DURATION,
    GEOMETRIC,
    K_BOXES,
    K_CIRCLES,
    K_MOVING,
    _Layout,
    _layout_many,
    _layout_moving,
    _rot,
)
from pbds.bench.stress_policies import MovingObstaclePolicy, ScaledSquare, build_policy

__all__ = [
    "BETA",
    "CLASSES",
    "DURATION",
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
DEFAULT_BARRIER = (2.0, 2.0)
DEFAULT_GAIN = 1.0
DEFAULT_DAMPING = 3.0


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
    if cls in GEOMETRIC:
        lay = GEOMETRIC[cls](rng)
        absolute = cls == "fast_approach"
    elif cls == "moving":
        lay = _layout_moving(rng)
    elif cls == "many_constraints":
        lay = _layout_many(rng)
    else:
        sub = str(rng.choice([*list(GEOMETRIC), "many"]))
        lay = _layout_many(rng) if sub == "many" else GEOMETRIC[sub](rng)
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
