"""Planar point-robot scenes among circles: a seeded random generator and classic traps.

Random scenes (``random_scene``): 8 circles with radius uniform in [0.5, 1.5] and centre
uniform in [-8, 8]^2, every pair at least 0.4 apart surface to surface (rejection sampling,
circle by circle); then a start uniform in [-8, 8]^2 at least 0.5 from every surface and a goal
uniform in [-8, 8]^2 at least 0.3 from every surface. Scene ``i`` of seed ``s`` is drawn from
``numpy.random.default_rng([s, i])``, so any scene can be regenerated on its own.

Classic traps (``classic_traps``), the configurations in which potential fields are known to
fail (Koren & Borenstein 1991). Their starts sit a few centimetres off the symmetry axis, since
on the axis itself every method faces an exactly symmetric (unstable) equilibrium:

- ``goal_behind``: the goal 0.3 behind a circle of radius 1.5, seen from the start (GNRON);
- ``narrow_passage``: two circles 0.5 apart, start and goal on either side of the gap;
- ``obstacle_between``: a circle of radius 1.2 straight between start and goal;
- ``corridor``: a corridor 1.2 wide and 8 long whose walls are rows of overlapping circles,
  start before one end and goal after the other.

All scenes start at rest unless ``v0`` says otherwise.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = [
    "Scene2D",
    "classic_traps",
    "random_scene",
    "random_scenes",
]

N_CIRCLES = 8
RADIUS_RANGE = (0.5, 1.5)
BOX = 8.0
MIN_GAP = 0.4
START_CLEARANCE = 0.5
GOAL_CLEARANCE = 0.3


@dataclasses.dataclass(frozen=True)
class Scene2D:
    """A planar scene: circles (centres (K, 2), radii (K,)), start, goal, initial velocity."""

    name: str
    centres: np.ndarray
    radii: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    v0: np.ndarray
    kind: str = "random"
    seed: Any = None

    @property
    def n_circles(self) -> int:
        return int(self.radii.shape[0])

    def clearance(self, x: Any) -> np.ndarray:
        """Signed distance to the nearest circle surface at points x (..., 2) (< 0 inside)."""
        x = np.asarray(x, dtype=np.float64)
        d = np.linalg.norm(x[..., None, :] - self.centres, axis=-1) - self.radii
        return d.min(axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "seed": self.seed,
            "centres": self.centres.tolist(),
            "radii": self.radii.tolist(),
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "v0": self.v0.tolist(),
        }


def _sample_circles(rng: np.random.Generator, n: int, max_tries: int = 10_000):
    centres: list[np.ndarray] = []
    radii: list[float] = []
    tries = 0
    while len(radii) < n:
        tries += 1
        if tries > max_tries:  # an unlucky packing: start over
            centres, radii, tries = [], [], 0
        r = rng.uniform(*RADIUS_RANGE)
        c = rng.uniform(-BOX, BOX, size=2)
        if all(
            np.linalg.norm(c - c2) - r - r2 >= MIN_GAP
            for c2, r2 in zip(centres, radii, strict=True)
        ):
            centres.append(c)
            radii.append(r)
    return np.array(centres), np.array(radii)


def _sample_free(rng: np.random.Generator, centres, radii, clearance: float) -> np.ndarray:
    while True:
        p = rng.uniform(-BOX, BOX, size=2)
        if np.all(np.linalg.norm(p - centres, axis=1) - radii >= clearance):
            return p


def random_scene(seed: int, index: int = 0) -> Scene2D:
    """Scene ``index`` of the random family with ``seed`` (module docstring)."""
    rng = np.random.default_rng([int(seed), int(index)])
    centres, radii = _sample_circles(rng, N_CIRCLES)
    start = _sample_free(rng, centres, radii, START_CLEARANCE)
    goal = _sample_free(rng, centres, radii, GOAL_CLEARANCE)
    return Scene2D(
        name=f"random-{seed}-{index}",
        centres=centres,
        radii=radii,
        start=start,
        goal=goal,
        v0=np.zeros(2),
        kind="random",
        seed=[int(seed), int(index)],
    )


def random_scenes(n: int, seed: int = 0) -> list[Scene2D]:
    """The first ``n`` random scenes of ``seed``."""
    return [random_scene(seed, i) for i in range(int(n))]


def _trap(name: str, centres, radii, start, goal) -> Scene2D:
    return Scene2D(
        name=name,
        centres=np.asarray(centres, dtype=np.float64).reshape(-1, 2),
        radii=np.asarray(radii, dtype=np.float64).reshape(-1),
        start=np.asarray(start, dtype=np.float64),
        goal=np.asarray(goal, dtype=np.float64),
        v0=np.zeros(2),
        kind="trap",
    )


def classic_traps() -> list[Scene2D]:
    """The four hand-made traps of the module docstring."""
    traps = [
        _trap("goal_behind", [[0.0, 0.0]], [1.5], [-6.0, 0.05], [1.8, 0.0]),
        _trap(
            "narrow_passage",
            [[0.0, 1.75], [0.0, -1.75]],
            [1.5, 1.5],
            [-5.0, 0.5],
            [5.0, -0.5],
        ),
        _trap("obstacle_between", [[0.0, 0.0]], [1.2], [-6.0, 0.05], [6.0, 0.0]),
    ]
    # Corridor: walls of radius-0.5 circles every 0.8 (overlapping: no gaps) along x in
    # [-4, 4], inner faces at y = +-0.6.
    xs = np.arange(-4.0, 4.0 + 1e-9, 0.8)
    r = 0.5
    wall = [[x, 0.6 + r] for x in xs] + [[x, -0.6 - r] for x in xs]
    traps.append(_trap("corridor", wall, [r] * len(wall), [-6.5, 0.05], [6.5, 0.0]))
    return traps
