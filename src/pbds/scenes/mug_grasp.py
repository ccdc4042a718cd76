"""The dynamic mug-grasping scene (Sec. V, Appx. A-I; data in ``scenes/mug_grasp.md``).

``mug_grasp(scenario)`` for scenarios 1-5, or ``mug_grasp(mug_position=p, duration=T)``
with p a fixed (3,) point or a function of time. The scene object holds the start state,
the obstacles, the mug motion and one compiled policy:

- ``scene.acceleration(q, qd, t, state) -> (qdd, state)``: one policy evaluation (the call a
  control loop makes): the state machine's update at (q, t), then the PBDS policy with the
  mug at p_mug(t) and the attractors of the current mode;
- ``scene.rollout()``: the scene's own closed loop in one ``lax.scan``: the state machine
  updates once per control period ``dt`` and the mode is held over the period, which is
  integrated by classical RK4 (the four stages run in an inner ``lax.scan``, so the policy is
  traced once per compile);
- ``scene.evaluate(traj)``: the success figures of the scene file (exact geometry of our
  spheres against the boxes, the table and the open mug).

The state machine (Appx. A-I) is explicit functional state, ``MugState`` (one array, carried
through ``acceleration`` and the rollout scan, so rollouts stay jittable and vmap-able):
mode 0 uses the above-mug attractor (and the approach floor); it switches to mode 1 (grasp
completion) once the mug moves no faster than ``mug_speed_threshold`` (0.02 m/s), the hand
centre is within ``switch_distance`` (2 cm) of the above-mug goal and the approach and
closing directions are within ``switch_angle`` (10 deg) of their goals; mode 1 falls back to
mode 0 whenever the mug moves faster than the threshold again. The state also holds the
grasp azimuth (the rim point to grasp, chosen by ``GraspSelector`` from the mug position and
the obstacles; re-chosen in mode 0 as the mug moves, frozen in mode 1).

Control period ``dt`` = 0.01 s. Integration: classical RK4 per period, the mode held over the
period (the policy is piecewise smooth in time between mode switches). Its barriers are
resolved at this step: at dt = 0.005 the five scenarios succeed with the same final figures
and minimum clearances within 1 mm.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import integrate, realtime
from pbds._validate import describe, float_array, real_scalar
from pbds.errors import ConstraintViolationError, DomainError, NonFiniteError, ShapeError
from pbds.scenes import mug_checks as checks
from pbds.scenes.mug_core import MugState, _core, trace_counts
from pbds.scenes.mug_data import (
    DT,
    MUG_HEIGHT,
    MUG_RADIUS,
    SCENARIOS,
    _scenario_motion,
    scene_boxes,
)
from pbds.scenes.mug_motion import as_mug_motion
from pbds.scenes.mug_tasks import MugDesign, flatten_policy, set_inputs

__all__ = [
    "MUG_HEIGHT",
    "MUG_RADIUS",
    "SCENARIOS",
    "MugGraspScene",
    "MugState",
    "MugTrajectory",
    "mug_grasp",
    "scene_boxes",
    "trace_counts",
]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class MugTrajectory:
    """A rolled-out scene: ``t`` (N,), joint ``x`` and ``v`` (N, 7), the commanded
    acceleration ``a`` (N, 7) at each sample, the state-machine ``mode`` (N,) and grasp
    ``azimuth`` (N, 2) used from each sample on, and the mug's bottom centre ``mug`` (N, 3)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    mode: np.ndarray
    mug: np.ndarray
    azimuth: np.ndarray

    def __len__(self) -> int:
        return int(self.t.shape[-1])


# -- the scene -------------------------------------------------------------------------------
class MugGraspScene:
    """A mug-grasping run: start state, obstacles, mug motion, compiled policy.

    Attributes: ``q0``, ``qd0`` (7,), ``duration``, ``dt`` (control period), ``scenario``
    (1-5 or None), ``robot`` (the Panda), ``obstacle_boxes`` (list of ``(name, centre (3,),
    R_world_box (3, 3), half_extents (3,))``, the table first), ``mug_radius``,
    ``mug_height``, ``design`` (:class:`MugDesign`), ``policy`` (the task tree with the mug at
    its t = 0 position, mode 0), ``info`` (task counts). See the module docstring.
    """

    def __init__(
        self,
        mug_motion: Any,
        duration: float,
        *,
        q0: Any = None,
        qd0: Any = None,
        dt: float = DT,
        design: MugDesign | None = None,
        obstacles: Any = None,
        mug_radius: float = MUG_RADIUS,
        mug_height: float = MUG_HEIGHT,
        scenario: int | None = None,
    ) -> None:
        duration = real_scalar(duration, "duration")
        dt = real_scalar(dt, "dt", high=duration)
        mug_radius = real_scalar(mug_radius, "mug_radius", high=1.0)
        mug_height = real_scalar(mug_height, "mug_height", high=1.0)
        if not (design is None or isinstance(design, MugDesign)):
            raise DomainError(f"design must be a MugDesign, got {type(design).__name__}")
        self.design = MugDesign() if design is None else design
        boxes = checks.validate_boxes(scene_boxes() if obstacles is None else obstacles)
        self._core = _core(self.design, boxes, mug_radius, mug_height)
        self.robot = self._core.robot
        self.obstacle_boxes = [(n, c.copy(), R.copy(), h.copy()) for n, c, R, h in boxes]
        self.mug_radius = float(mug_radius)
        self.mug_height = float(mug_height)
        self.duration = float(duration)
        self.dt = float(dt)
        self.scenario = scenario
        try:
            self._mug = as_mug_motion(mug_motion, self.duration, self.dt)
        except (TypeError, ValueError) as e:
            if callable(mug_motion):
                raise
            raise ShapeError(
                f"mug_position must be a (3,) point, a function of time or a mug motion, got "
                f"{describe(mug_motion)}"
            ) from e
        self._check_placements()
        lo, hi = self.robot.joint_limits
        self.q0 = self.robot.validate_configuration((lo + hi) / 2 if q0 is None else q0)
        self.qd0 = np.zeros(7) if qd0 is None else checks.joint_velocities(qd0, "qd0")
        self._lo, self._hi = lo, hi
        self._initial_state: MugState | None = None
        self._check_start(self.q0)

    # -- inputs ------------------------------------------------------------------------------
    def mug_position(self, t: float) -> np.ndarray:
        """(3,) bottom centre of the mug at time t (numpy)."""
        t = checks.time_value(t)
        return np.asarray(self._mug.position(t, np), dtype=np.float64).reshape(3)

    def mug_velocity(self, t: float) -> np.ndarray:
        t = checks.time_value(t)
        return np.asarray(self._mug.velocity(t, np), dtype=np.float64).reshape(3)

    @property
    def mug_motion(self) -> Any:
        return self._mug

    @property
    def hardware_limits(self) -> Any:
        """The robot's joint limits the policy respects (``MugDesign.hardware_limits``), or
        None (the paper's policy): what ``pbds.sim.Simulator`` enforces by default."""
        return self.robot.hardware_limits if self.design.hardware_limits else None

    @property
    def info(self) -> dict[str, Any]:
        return dict(self._core.info)

    @property
    def policy(self):
        """The task tree with the mug at its t = 0 position, mode 0 (azimuth +x)."""
        st = self.initial_state
        return set_inputs(
            self._core.policy,
            jnp.asarray(self.mug_position(0.0)),
            st.mode,
            st.azimuth,
            jnp.asarray(self.mug_velocity(0.0)),
        )

    def flat_policy(self):
        """:attr:`policy` as a flat task list (maps composed down to the root)."""
        return flatten_policy(self.policy)

    @property
    def initial_state(self) -> MugState:
        """Mode 0, the grasp azimuth chosen for the mug's position at t = 0 (on the host)."""
        if self._initial_state is None:
            p0 = self.mug_position(0.0)
            az = self._core.selector.choose(p0, self._core.robot_base, xp=np)
            self._initial_state = MugState(
                np.concatenate([[0.0], az, p0, [0.0]]).astype(np.float64)
            )
        return self._initial_state

    def _check_start(self, q: np.ndarray, what: str = "the start configuration") -> None:
        """Reject a start in collision (NumPy, so that building compiles nothing big)."""
        mug = self.mug_position(0.0)
        bad = checks.start_clearances(
            self.robot, q, self.obstacle_boxes, mug, self.mug_radius, self.mug_height
        )
        if bad:
            raise ConstraintViolationError(f"{what} is in collision: {bad}")

    def _check_placements(self) -> None:
        """The mug never inside a box, the table or the robot's base; at rest on a surface
        (``pbds.scenes.mug_checks``), checked every ``PLACEMENT_STEP`` of the run (at most
        ``PLACEMENT_SAMPLES`` times)."""
        n = min(
            checks.PLACEMENT_SAMPLES, max(1, int(np.ceil(self.duration / checks.PLACEMENT_STEP)))
        )
        times = np.linspace(0.0, self.duration, n + 1)
        pos = np.stack([self.mug_position(t) for t in times])
        fixed = np.setdiff1d(np.arange(self.robot.num_spheres), self.robot.moving_spheres)
        c, r = (np.asarray(a) for a in self.robot.collision_spheres(self.robot.q0))
        checks.check_placements(
            times, pos, self.obstacle_boxes, self.mug_radius, self.mug_height, (c[fixed], r[fixed])
        )

    # -- policy ------------------------------------------------------------------------------
    def acceleration(self, q: Any, qd: Any, t: float, state: MugState) -> tuple[Array, MugState]:
        """One policy evaluation: (qdd (7,), new state). Validates q (shape, finite, joint
        limits), qd (finite, within ``VELOCITY_FACTOR`` x the rated velocities), t (finite),
        ``state`` (a MugState) and the result: NonFiniteError, ConstraintViolationError (the
        arm in collision) or CommandBoundError for a command beyond ``ACCELERATION_FACTOR`` x
        the rated accelerations (``pbds.scenes.mug_checks``)."""
        q = self._joints(q, "q", (7,))
        qd = checks.joint_velocities(qd, "qd")
        t = checks.time_value(t)
        checks.validate_state_data(state, MugState)
        qdd, new = self._core.accel(self._mug, q, qd, t, state)
        checks.check_command(self, qdd, q, t)
        return qdd, new

    def _joints(self, q: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """``q`` of ``shape`` ((7,) or (B, 7), B >= 1): finite and within the joint limits."""
        if shape == (7,) and checks.fast_vector(q, self._hi, self._lo):
            return q
        q = float_array(q, name, nonfinite=NonFiniteError, allow_empty=True)
        if q.shape != shape or q.size == 0:
            raise ShapeError(f"{name} must have shape {shape} (B >= 1), got {q.shape}")
        if not ((q >= self._lo) & (q <= self._hi)).all():
            for row in q.reshape(-1, 7):
                self.robot.validate_configuration(row)  # raises the detailed error
        return q

    def batched_acceleration(
        self, q: Any, qd: Any, t: Any, state: MugState, chunk: int = 64, workers: int | None = None
    ) -> tuple[Array, MugState]:
        """B policy evaluations at once: q, qd (B, 7), t a scalar or (B,), state one
        ``MugState`` (shared) or B of them (data (B, 7)). Returns (qdd (B, 7), states).
        Validates the inputs and every result like ``acceleration``.

        The batch is vmapped in chunks of ``chunk`` states and split over ``workers`` threads
        (default: the CPUs this process may run on, ``pbds.realtime.usable_cpus``), each running
        the same compiled program on its slice."""
        B = np.shape(q)[0] if np.ndim(q) == 2 else 0
        q = self._joints(q, "q", (B, 7))
        qd = checks.joint_velocities(qd, "qd", q.shape)
        t = float_array(t, "t", nonfinite=NonFiniteError)
        if t.shape not in ((), (B,)):
            raise ShapeError(f"t must be a number or of shape ({B},), got {t.shape}")
        t = np.broadcast_to(t, (B,))
        data = checks.validate_state_data(state, MugState, batch=B)
        data = np.broadcast_to(data, (B, data.shape[-1]))
        chunk, workers = checks.chunking(chunk, workers)
        workers = realtime.usable_cpus() if workers is None else workers
        qdd, new = self._core.batched_parallel(
            self._mug, q, qd, t, MugState(data), chunk=chunk, workers=workers
        )
        checks.check_command(self, qdd, q, t)
        return qdd, new

    def acceleration_fn(self) -> Callable:
        """The pure jitted ``(mug, q, qd, t, state) -> (qdd, state)`` (no validation; vmap-able:
        ``jax.vmap(fn, in_axes=(None, 0, 0, None, 0))``), and ``scene.mug_motion`` its mug."""
        return self._core.accel

    # -- rollout -----------------------------------------------------------------------------
    def rollout(
        self,
        q0: Any = None,
        qd0: Any = None,
        duration: float | None = None,
        on_error: str = "raise",
    ) -> MugTrajectory:
        """The closed loop from (q0, qd0) (default: the scene's) over ``duration``.

        ``on_error="raise"`` raises NonFiniteError if the state becomes non-finite;
        ``"return"`` returns the trajectory as it is.
        """
        integrate.check_on_error(on_error)
        q0, qd0, n = self._starts(q0, qd0, duration, None)
        fn = self._core.rollout_fn(n)
        outs = fn(self._mug, jnp.asarray(q0), jnp.asarray(qd0), self.initial_state, self.dt)
        q, qd, a, mode, mug, az = (np.asarray(o) for o in outs)
        traj = MugTrajectory(np.arange(n) * self.dt, q, qd, a, mode.astype(np.int64), mug, az)
        if on_error == "raise" and not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            k = int(np.argmax(~np.all(np.isfinite(q) & np.isfinite(qd), axis=1)))
            raise NonFiniteError(f"the rollout became non-finite at step {k} (t = {k * self.dt:g})")
        return traj

    def rollout_batch(self, q0s: Any, qd0s: Any = None, duration: float | None = None):
        """Rollouts from B start states (B, 7) in one vmapped scan: arrays with a leading B."""
        B = np.shape(q0s)[0] if np.ndim(q0s) == 2 else 0
        q0s, qd0s, n = self._starts(q0s, qd0s, duration, B)
        fn = self._core.rollout_fn(n)
        batched = jax.jit(jax.vmap(fn, in_axes=(None, 0, 0, None, None)))
        outs = batched(self._mug, jnp.asarray(q0s), jnp.asarray(qd0s), self.initial_state, self.dt)
        q, qd, a, mode, mug, az = (np.asarray(o) for o in outs)
        t = np.broadcast_to(np.arange(n) * self.dt, q.shape[:2]).copy()
        return MugTrajectory(t, q, qd, a, mode.astype(np.int64), mug, az)

    def _starts(self, q0: Any, qd0: Any, duration: Any, batch: int | None) -> tuple[Any, Any, int]:
        """Validated start states: of one rollout (``batch`` None: (7,), q0 None for the
        scene's) or of ``batch`` (B, 7): within the joint limits and clear of collision,
        velocities as ``acceleration``; and the sample count of ``duration`` (default the
        scene's), bounded before any work."""
        one = batch is None
        if one and q0 is None:
            q0 = self.q0
        else:
            q0 = self._joints(q0, "q0" if one else "q0s", (7,) if one else (batch, 7))
            for k, row in enumerate(q0.reshape(-1, 7)):
                self._check_start(row, "q0" if one else f"start {k} of the batch")
        if qd0 is None:
            qd0 = self.qd0 if one else np.zeros_like(q0)
        else:
            qd0 = checks.joint_velocities(qd0, "qd0" if one else "qd0s", q0.shape)
        T = self.duration if duration is None else real_scalar(duration, "duration")
        n = integrate.sample_count(T, self.dt)
        integrate.check_output_size(n, 7 * 3 + 6, 1 if one else len(q0))
        return q0, qd0, n

    # -- evaluation --------------------------------------------------------------------------
    def evaluate_states(self, q: Any, t: Any) -> dict[str, np.ndarray]:
        """Success figures per sample for joint positions q (N, 7) at times t (N,)."""
        q = float_array(q, "q", ndim=(1, 2), nonfinite=NonFiniteError).reshape(-1, 7)
        t = float_array(t, "t", ndim=(0, 1), nonfinite=NonFiniteError).reshape(-1)
        if q.shape[0] != t.shape[0]:
            raise ShapeError(f"q (N, 7) and t (N,) disagree: {q.shape[0]} and {t.shape[0]}")
        mug = np.stack([self.mug_position(tk) for tk in t])
        out = self._core.figures(jnp.asarray(q), jnp.asarray(mug))
        return {k: np.asarray(v) for k, v in out.items()}

    def series(self, traj: MugTrajectory) -> dict[str, np.ndarray]:
        """Success figures over time (every sample of the trajectory)."""
        try:
            out = self.evaluate_states(traj.x, traj.t)
        except AttributeError:
            raise DomainError(
                f"expected a trajectory with x and t (a MugTrajectory of scene.rollout(), a "
                f"simulation record), got {describe(traj)}"
            ) from None
        out["t"] = np.asarray(traj.t)
        out["mode"] = np.asarray(traj.mode)
        out["mug_speed"] = np.linalg.norm(np.stack([self.mug_velocity(t) for t in traj.t]), axis=1)
        return out

    def evaluate(self, traj: MugTrajectory) -> dict[str, Any]:
        """Success figures of the scene file (see ``SUCCESS`` for the thresholds)."""
        s = self.series(traj)
        res = {
            "rim_distance": float(s["rim_distance"][-1]),
            "approach_angle_deg": float(s["approach_angle"][-1]),
            "closing_angle_deg": float(s["closing_angle"][-1]),
            "min_obstacle_clearance": float(np.min(s["obstacle_clearance"])),
            "min_box_clearance": float(np.min(s["box_clearance"])),
            "min_mug_clearance": float(np.min(s["mug_clearance"])),
            "min_self_clearance": float(np.min(s["self_clearance"])),
            "min_joint_margin": float(np.min(s["joint_margin"])),
            "grasp_time": _first_true(s["mode"] == 1, s["t"]),
            "finite": bool(np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.v))),
        }
        res["success"] = bool(
            res["finite"]
            and res["rim_distance"] <= SUCCESS["rim_distance"]
            and res["approach_angle_deg"] <= SUCCESS["approach_angle_deg"]
            and res["closing_angle_deg"] <= SUCCESS["closing_angle_deg"]
            and res["min_obstacle_clearance"] > 0
            and res["min_self_clearance"] > 0
            and res["min_joint_margin"] > 0
        )
        return res

    def __repr__(self) -> str:
        what = f"scenario={self.scenario}" if self.scenario else "custom"
        return f"MugGraspScene({what}, duration={self.duration:g}, dt={self.dt:g})"


SUCCESS = {"rim_distance": 0.005, "approach_angle_deg": 10.0, "closing_angle_deg": 10.0}
"""Thresholds of the scene file at the last sample (clearances and margins must stay > 0)."""


def _first_true(mask: np.ndarray, t: np.ndarray) -> float:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else float("nan")


def mug_grasp(
    scenario: int | None = None,
    *,
    mug_position: Any = None,
    duration: float | None = None,
    q0: Any = None,
    qd0: Any = None,
    dt: float = DT,
    design: MugDesign | None = None,
    obstacles: Any = None,
) -> MugGraspScene:
    """The mug scene: ``mug_grasp(1..5)`` or ``mug_grasp(mug_position=p, duration=T)``.

    ``p`` is a fixed (3,) bottom centre or a function of time returning one; ``q0``/``qd0``
    override the start (default: mid-range joints at rest); ``obstacles`` replaces the table
    and boxes (list of ``(name, centre, R_world_box, half_extents)``).
    """
    if scenario is not None:
        if mug_position is not None:
            raise DomainError("give either a scenario or a mug_position, not both")
        if not isinstance(scenario, (int, np.integer)) or isinstance(scenario, bool):
            raise DomainError(f"mug_grasp scenario must be an integer 1..5, got {scenario!r}")
        motion, T = _scenario_motion(int(scenario))
        T = T if duration is None else real_scalar(duration, "duration")
    else:
        if mug_position is None:
            raise DomainError("mug_grasp needs a scenario (1..5) or a mug_position")
        if duration is None:
            raise DomainError("a custom mug_position needs a duration")
        motion, T = mug_position, real_scalar(duration, "duration")
    return MugGraspScene(
        motion,
        T,
        q0=q0,
        qd0=qd0,
        dt=dt,
        design=design,
        obstacles=obstacles,
        scenario=None if scenario is None else int(scenario),
    )


def timed_first_acceleration(scenario: int = 5) -> tuple[float, float]:
    """(seconds to build the scene, seconds from then to the first acceleration)."""
    t0 = time.perf_counter()
    scene = mug_grasp(scenario)
    t1 = time.perf_counter()
    qdd, _ = scene.acceleration(scene.q0, scene.qd0, 0.0, scene.initial_state)
    jax.block_until_ready(qdd)
    return t1 - t0, time.perf_counter() - t1
