"""Planar layouts of the stress suite's scene classes (``pbds.bench.stress_scenes``).

Each ``_layout_*`` draws one layout in metres from a numpy generator: circles, walls (thin
rectangles), moving circles, start, initial velocity and goal; ``stress_scenes`` places it on
R^2 (random rotation and shift) or wraps it onto S^2. Constants shared by the suite's modules
live here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["BETA", "DURATION", "GEOMETRIC", "K_BOXES", "K_CIRCLES", "K_MOVING"]

K_CIRCLES = 24
K_BOXES = 2
K_MOVING = 2
BETA = 100.0
DURATION = 40.0
_FAR = 1000.0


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


GEOMETRIC = {
    "notch": _layout_notch,
    "pocket": _layout_pocket,
    "wedge": _layout_wedge,
    "fast_approach": _layout_fast,
}
