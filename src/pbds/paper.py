"""The paper's formulation one switch away, and the paper's running example built with it.

The library departs from the paper's equations in two places, both for robustness, and both
are its defaults:

- ``maps.DistanceToPoint`` is smoothed, y = sqrt(|x - c|^2 + eps^2) with eps = 1e-2
  (``maps.DEFAULT_POINT_SMOOTHING``): the exact distance has J-dot q-dot = |v_perp|^2 / d,
  unbounded at the goal (docs/math.md, "Singular points of maps").
- ``tasks.Obstacle`` and ``tasks.JointLimit`` multiply eq. 13's toggle by the stiffness bound
  min(1 + G(x) / G_ref, 1e8), G = a / (2 x^(b+1)), G_ref >= 30 (``tasks.BarrierWeight``):
  eq. 13's unit weight lets a robot pressed into a concave corner blow up the integrator
  (docs/math.md, "Constraint metrics").

A :class:`Formulation` names one choice of both. :data:`PAPER` is the paper's equations
exactly (eq. 13's weight alone, ``stiffness=np.inf``; exact distances, ``smoothing=0``);
:data:`DEFAULT` is what ``pbds.tasks`` and ``pbds.maps`` do when nothing is said. The
builders of the running example (Table I, Fig. 5) take either and default to the paper's.

Measured on Fig. 5c (50 start velocities, T = 18 s, dt = 0.05, ``pbds demo sphere``): the
smallest obstacle clearance is 0.038 with :data:`PAPER` and 0.107 with :data:`DEFAULT`, and
the trajectories differ by up to 0.94 (``tests/test_paper_mode.py``).

    from pbds import paper
    policy = paper.fig5c_policy()                    # Table I with obstacles, eq. 13
    policy = paper.fig5c_policy(paper.DEFAULT)       # the library's engineering choices
    task = paper.PAPER.obstacle(my_distance_map)     # any constraint, the paper's way
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pbds import manifolds, maps, tasks
from pbds.errors import DomainError
from pbds.policy import Policy
from pbds.tasks.components import STIFFNESS_REF

__all__ = [
    "DEFAULT",
    "FIG5_GOAL",
    "FIG5_OBSTACLES",
    "FIG5_START",
    "PAPER",
    "Formulation",
    "fig5_start_velocities",
    "fig5_start_velocity",
    "fig5a_policy",
    "fig5c_obstacles",
    "fig5c_policy",
    "resolve",
    "square_potential",
    "table1_tasks",
]


@dataclasses.dataclass(frozen=True)
class Formulation:
    """One choice of the two places where the library departs from the paper.

    ``point_smoothing``: eps of ``maps.DistanceToPoint`` (0: the exact distance).
    ``stiffness``: the G_ref floor of ``tasks.BarrierWeight`` (``np.inf``: eq. 13's weight
    alone). ``label``: one line naming the choice, written into the figures drawn with it.
    """

    name: str
    point_smoothing: float
    stiffness: float
    label: str

    def distance_to_point(self, centre: Any) -> maps.DistanceToPoint:
        """y = |x - c| (paper) or sqrt(|x - c|^2 + eps^2) (default); ``centre`` (d,)."""
        return maps.DistanceToPoint(centre, smoothing=self.point_smoothing)

    def obstacle(
        self,
        distance: maps.Map,
        barrier: tuple[float, float] = (2.0, 2.0),
        beta: float = np.inf,
        name: str = "obstacle",
    ) -> tasks.Task:
        """``tasks.Obstacle`` (metric of eq. 12, toggle of eq. 13) with this weight."""
        return tasks.Obstacle(distance, barrier, beta, name=name, stiffness=self.stiffness)

    def joint_limit(
        self,
        lower: Any,
        upper: Any = None,
        barrier: tuple[float, float] = (0.1, 2.0),
        beta: float = np.inf,
    ) -> tasks.Task:
        """``tasks.JointLimit`` with this weight (``lower`` may be ``robot.joint_limits``)."""
        return tasks.JointLimit(lower, upper, barrier, beta, stiffness=self.stiffness)


PAPER = Formulation(
    "paper",
    0.0,
    np.inf,
    "paper formulation: eq. 13 weight, exact distances",
)
DEFAULT = Formulation(
    "default",
    maps.DEFAULT_POINT_SMOOTHING,
    STIFFNESS_REF,
    f"library default: stiffness-bounded weight (G_ref >= {STIFFNESS_REF:g}), "
    f"goal distance smoothed (eps = {maps.DEFAULT_POINT_SMOOTHING:g})",
)


def resolve(formulation: str | Formulation) -> Formulation:
    """:data:`PAPER` or :data:`DEFAULT` from ``"paper"`` / ``"default"`` (or as given)."""
    if isinstance(formulation, Formulation):
        return formulation
    if formulation == "paper":
        return PAPER
    if formulation == "default":
        return DEFAULT
    raise DomainError(
        f"formulation must be 'paper', 'default' or a Formulation, got {formulation!r}"
    )


# -- the running example (Sec. III-IV, Table I, Fig. 5) ----------------------------------------
FIG5_GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3.0)
FIG5_START = -FIG5_GOAL
FIG5_OBSTACLES = (
    ((1.0, 1.2, 0.8), 0.4),
    ((-0.2, 0.2, 1.0), 0.3),
    ((0.2, -0.2, -1.0), 0.3),
    ((-1.2, 1.0, -0.8), 0.4),
    ((-1.2, -0.9, -0.1), 0.3),
)
"""Fig. 5c's five balls as (direction, radius): each centre lies along its direction at
1 - r / 2 from the origin, so the ball cuts a cap out of the unit sphere."""


def square_potential(y: Any) -> Any:
    """Phi(y) = y^2 on a 1-D task manifold (Table I's goal attraction); ``y`` (1,)."""
    return y[0] ** 2


def fig5c_obstacles() -> tuple[np.ndarray, np.ndarray]:
    """Fig. 5c's obstacles: centres (5, 3) and radii (5,)."""
    c = np.array([(1 - r / 2) * np.asarray(d) / np.linalg.norm(d) for d, r in FIG5_OBSTACLES])
    return c, np.array([r for _, r in FIG5_OBSTACLES])


def fig5_start_velocity() -> np.ndarray:
    """(3,): (2, 1, 1) projected onto the tangent plane at :data:`FIG5_START`."""
    v = np.array([2.0, 1.0, 1.0])
    return v - (v @ FIG5_START) * FIG5_START


def fig5_start_velocities(n: int = 50) -> np.ndarray:
    """(n, 3): :func:`fig5_start_velocity` rotated about the start by k 2 pi / n (Fig. 5c)."""
    v0, axis = fig5_start_velocity(), FIG5_START
    a = 2 * np.pi * np.arange(int(n)) / int(n)
    return np.cos(a)[:, None] * v0 + np.sin(a)[:, None] * np.cross(axis, v0)


def table1_tasks(
    formulation: str | Formulation = "paper",
    obstacles: bool = True,
    goal: Any = FIG5_GOAL,
    damping: float = 4.0,
) -> list[tasks.Task]:
    """Table I's tasks on S^2: goal attraction (Phi = y^2 on the ambient distance to
    ``goal``), damping (gain 4 on the identity of S^2, metric I_3) and, with ``obstacles``,
    one constraint family on the distances to Fig. 5c's balls with g = exp(1/x^2)
    (``barrier=(2, 2)``, Sec. IV-C) and eq. 13's weight with beta = inf."""
    f = resolve(formulation)
    S2 = manifolds.Sphere(2)
    out = [
        tasks.Attractor(f.distance_to_point(np.asarray(goal, float)), potential=square_potential),
        tasks.Damping(maps.Identity(S2), gain=damping),
    ]
    if obstacles:
        c, r = fig5c_obstacles()
        out.append(f.obstacle(maps.DistanceToSphere(c, r), barrier=(2.0, 2.0)))
    return out


def fig5a_policy(formulation: str | Formulation = "paper") -> Policy:
    """Fig. 5a: Table I without obstacles."""
    return Policy(manifolds.Sphere(2), table1_tasks(formulation, obstacles=False))


def fig5c_policy(formulation: str | Formulation = "paper") -> Policy:
    """Fig. 5c: Table I with the five obstacles."""
    return Policy(manifolds.Sphere(2), table1_tasks(formulation, obstacles=True))
