"""Joint-space plans with the Open Motion Planning Library (OMPL) between two configurations
within the robot's joint limits, any OMPL planner by name per attempt
(``PlannerSettings.planners``; by default RRT-Connect with the margin, then LBKPIECE1 with
half of it, then LBKPIECE1 without:
lazy bi-directional KPIECE checks motions only on a candidate solution, which suits a
validity check of ~2e4 states/s: on four MotionBenchMaker queries RRT-Connect failed within
6 s, LBKPIECE1 solved each in 2-3 s, but its paths are longer; docs/plan.md), motions checked by
:class:`pbds.plan.validity.Validity` (the scene's own collision model, a batch of segment
samples per call; a state is checked with the segment that reaches it, its end sample), the
path shortened by OMPL's simplifier (shortcutting, B-spline smoothing, vertex reduction) and
optionally by a greedy shortcut (:mod:`pbds.plan.shortcut`, ``PlannerSettings.shortcut``),
and checked again at the validity's resolution. Attempts relax the margin and get more time:
attempt k of K keeps ``margin (1 - k / (K - 1))`` (the last none: the sphere model itself is
conservative) for ``time_limit growth^k`` seconds of CPU time (1.5, 6, 24 s by default), so
an easy query gets a path with room for the policy's barriers at once, a goal deep in a
pocket still gets one, and a path with some room is preferred to one without (measured on
MotionBenchMaker's cage: a path that keeps 2.5 mm where the arm must pass stalls the policy,
whose barriers hold it a few mm off the bars; docs/plan.md).

OMPL is the optional extra ``pip install 'pbds[plan]'`` (the ``ompl`` wheel on PyPI); it is
imported on the first plan, and :class:`pbds.MissingDependencyError` names that line when it
is missing. Nothing else in pbds imports it.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
from typing import Any

import numpy as np

from pbds._validate import float_array
from pbds.errors import DomainError, MissingDependencyError, NonFiniteError, ShapeError
from pbds.plan.shortcut import length, shortcut
from pbds.plan.validity import Validity

__all__ = ["SEED", "Plan", "PlannerSettings", "plan", "require_ompl"]

SEED = 1
"""OMPL's random seed, set once per process at the first plan (OMPL cannot reseed later)."""


@functools.lru_cache(maxsize=1)
def require_ompl() -> tuple[Any, Any, Any]:
    """OMPL's ``(base, geometric, util)`` modules, quiet (warnings only);
    :class:`pbds.MissingDependencyError` when the wheel is not installed."""
    try:
        from ompl import base, geometric, util
    except ImportError as e:
        raise MissingDependencyError(
            "planning needs the Open Motion Planning Library: pip install 'pbds[plan]' "
            f"(the ompl wheel; {e})"
        ) from e
    util.setLogLevel(util.LogLevel.LOG_ERROR)
    util.RNG.setSeed(SEED)  # before any sampler exists: the process's plans are repeatable
    return base, geometric, util


@dataclasses.dataclass(frozen=True)
class PlannerSettings:
    """Planner settings: ``time_limit`` (s of the planning thread's CPU time, not wall
    time: the same plans on a loaded machine) of the first attempt; ``planners`` the OMPL
    geometric planner (a class with ``setRange``: ``"RRTConnect"``, ``"LBKPIECE1"``,
    ``"BKPIECE1"``, ``"RRT"``, ...) of each attempt, one attempt each (module docstring:
    margins relaxed, times x ``growth``);
    ``range`` (rad, Euclidean in joint space) the longest tree extension, ``simplify`` (s)
    OMPL's simplification budget, and the
    validity's ``margin`` (m), ``ramp`` (rad) and ``resolution`` (rad);
    ``tries`` queries of the attempt that finds a path, the later ones within the first
    one's time (at least 1 s), the shortest simplified path kept (a cage plan's length is
    its route round the cage, which differs from query to query); ``shortcut`` (rad)
    the waypoint spacing of the greedy shortcut after OMPL's simplifier
    (:func:`pbds.plan.shortcut.shortcut`, with the attempt's checker; 0, the default: none;
    0.25 shortened MotionBenchMaker cage plans by ~1.5 % and did not change the success
    rate: their length is the route around the cage, not local detours; docs/plan.md)."""

    time_limit: float = 1.5
    planners: tuple[str, ...] = ("RRTConnect", "LBKPIECE1", "LBKPIECE1")
    growth: float = 4.0
    range: float = 1.0
    simplify: float = 1.0
    margin: float = 0.015
    ramp: float = 0.3
    resolution: float = 0.03
    shortcut: float = 0.0
    tries: int = 2

    def __post_init__(self) -> None:
        for name in ("time_limit", "range", "resolution", "ramp", "growth"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise DomainError(f"PlannerSettings.{name} must be finite and > 0, got {v}")
        if not (np.isfinite(self.simplify) and self.simplify >= 0):
            raise DomainError("PlannerSettings.simplify must be finite and >= 0")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise DomainError("PlannerSettings.margin must be finite and >= 0")
        if not (isinstance(self.tries, int) and self.tries >= 1):
            raise DomainError(f"PlannerSettings.tries must be an int >= 1, got {self.tries!r}")
        if not (np.isfinite(self.shortcut) and self.shortcut >= 0):
            raise DomainError("PlannerSettings.shortcut must be finite and >= 0")
        names = self.planners
        if (
            not isinstance(names, tuple)
            or not names
            or not all(isinstance(p, str) and p.isidentifier() for p in names)
        ):
            raise DomainError(f"PlannerSettings.planners must name OMPL planners: {names!r}")


@dataclasses.dataclass(frozen=True)
class Plan:
    """A plan: ``path`` (P, n) waypoints from the start to the goal (None when none was
    found), ``status`` (``"exact"``, ``"failed"``, ``"trivial"`` for a direct segment),
    ``seconds`` wall time (planning + simplification + the final check), ``checks`` states
    checked, ``clearance`` the smallest validity clearance along the path (m; at most the host
    model's cap, 5 cm)."""

    path: np.ndarray | None
    status: str
    seconds: float
    checks: int = 0
    clearance: float = float("nan")

    @property
    def ok(self) -> bool:
        return self.path is not None

    @property
    def length(self) -> float:
        """Joint-space length (rad, Euclidean) of the path (NaN without one)."""
        return float("nan") if self.path is None else length(self.path)


def _config(q: Any, what: str, n: int) -> np.ndarray:
    q = float_array(q, what, nonfinite=NonFiniteError)
    if q.shape != (n,):
        raise ShapeError(f"{what} must have shape ({n},), got {q.shape}")
    return q


def _vector(state: Any, n: int) -> np.ndarray:
    return np.array([state[i] for i in range(n)])


def plan(
    validity: Validity,
    q_start: Any,
    q_goal: Any,
    settings: PlannerSettings | None = None,
) -> Plan:
    """A plan from ``q_start`` to ``q_goal`` (n,) in ``validity``'s world (module docstring);
    the margin ramp is set at the two configurations. Within the robot's joint limits (a goal
    beyond them: DomainError). A direct segment that is valid is returned at once."""
    S = settings or PlannerSettings()
    t0 = time.perf_counter()
    robot = validity.policy.robot
    n = validity.dim
    a, b = _config(q_start, "q_start", n), _config(q_goal, "q_goal", n)
    lo, hi = (np.asarray(x, np.float64) for x in robot.joint_limits)
    for q, what in ((a, "q_start"), (b, "q_goal")):
        bad = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9))
        if bad.size:
            raise DomainError(f"{what} is outside the joint limits at joints {bad.tolist()}")
    a, b = np.clip(a, lo, hi), np.clip(b, lo, hi)
    v = dataclasses.replace(
        validity, margin=S.margin, ramp=S.ramp, resolution=S.resolution
    ).for_query(a, b)
    if v.motion(a, b):
        path = np.stack([a, b])
        return Plan(path, "trivial", time.perf_counter() - t0, v.states, float(v.path(path).min()))
    path, K, checked = None, len(S.planners), v.states
    for k in range(K):
        if k:  # relax the margin (the last attempt: the conservative sphere model alone)
            m = S.margin * (1.0 - k / (K - 1))
            checked += v.states
            v = dataclasses.replace(v, margin=m).for_query(a, b)
        t = time.thread_time()
        path = _query(v, a, b, S, S.planners[k], S.time_limit * S.growth**k)
        if path is not None:  # more queries of the same time, the shortest path kept
            dt = max(time.thread_time() - t, 1.0)
            for _ in range(S.tries - 1):
                other = _query(v, a, b, S, S.planners[k], dt)
                if other is not None and length(other) < length(path):
                    path = other
            break
    if path is None:
        return Plan(None, "failed", time.perf_counter() - t0, checked + v.states)
    c = v.path(path)
    if np.any(c <= 0):  # the simplifier's result at the final resolution: keep it honest
        path = _repair(v, path)
        c = v.path(path) if path is not None else np.array([np.nan])
    if path is not None and S.shortcut > 0:  # optional: a deterministic greedy shortcut
        path = shortcut(v, path, S.shortcut)
        c = v.path(path)
    status = "exact" if path is not None else "failed"
    return Plan(path, status, time.perf_counter() - t0, checked + v.states, float(np.min(c)))


def _query(
    v: Validity, a: np.ndarray, b: np.ndarray, S: PlannerSettings, name: str, seconds: float
):
    """One query a -> b of OMPL's planner ``name`` within ``seconds``, simplified: waypoints
    (P, n) or None."""
    ob, og, _ = require_ompl()
    n = len(a)
    lo, hi = (np.asarray(x, np.float64) for x in v.policy.robot.joint_limits)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    # States are checked with the segments that reach them (one batched call per tree
    # extension); the start and goal were checked by the direct segment first.
    ss.setStateValidityChecker(lambda s: True)
    si = ss.getSpaceInformation()
    si.setMotionValidator(_motion_validator(ob)(si, v, n))
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(a[i]), float(b[i])
    ss.setStartAndGoalStates(start, goal)
    kind = getattr(og, name, None)
    if kind is None:
        raise DomainError(f"OMPL has no geometric planner {name!r}")
    planner = kind(si)
    planner.setRange(float(S.range))
    ss.setPlanner(planner)
    ss.solve(_cpu_budget(ob, seconds))
    if not ss.haveExactSolutionPath():
        return None
    if S.simplify > 0:
        ss.simplifySolution(_cpu_budget(ob, S.simplify))
    p = ss.getSolutionPath()
    path = np.stack([_vector(p.getState(i), n) for i in range(p.getStateCount())])
    path[0], path[-1] = a, b
    return path


def _cpu_budget(ob: Any, seconds: float) -> Any:
    """An OMPL termination condition after ``seconds`` of this thread's CPU time
    (``time.thread_time``; the planner and the validity checks run in it), so that a plan
    does not depend on how loaded the machine is, as a wall-clock limit would."""
    deadline = time.thread_time() + float(seconds)
    return ob.PlannerTerminationCondition(lambda: time.thread_time() > deadline)


def _repair(v: Validity, path: np.ndarray) -> np.ndarray | None:
    """Split every invalid segment at its midpoint once (a simplified path that cut a corner
    by less than the resolution); None when that does not make it valid."""
    out = [path[0]]
    for p, q in itertools.pairwise(path):
        if not v.motion(p, q):
            out.append(0.5 * (p + q))
        out.append(q)
    path = np.stack(out)
    return path if np.all(v.path(path) > 0) else None


@functools.lru_cache(maxsize=1)
def _motion_validator(ob: Any) -> type:
    """An OMPL MotionValidator checking a segment with :meth:`Validity.motion`."""

    class SegmentValidator(ob.MotionValidator):
        def __init__(self, si: Any, validity: Validity, n: int) -> None:
            super().__init__(si)
            self.validity, self.n = validity, n

        def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:
            return self.validity.motion(_vector(s1, self.n), _vector(s2, self.n))

    return SegmentValidator
