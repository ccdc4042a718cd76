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

The state machine (Appx. A-I) is explicit state, ``MugState(mode)``: mode 0 uses the
above-mug attractor; it switches to mode 1 (axis alignment, grasp-angle alignment, grasp
completion) once the mug moves no faster than ``mug_speed_threshold`` (0.02 m/s) and the hand
centre is within ``switch_distance`` of the above-mug goal; mode 1 falls back to mode 0
whenever the mug moves faster than the threshold again.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds.errors import ConstraintViolationError, DomainError, NonFiniteError, ShapeError
from pbds.scenes.fast_tree import fast_terms
from pbds.scenes.mug_motion import SplineMug, as_mug_motion
from pbds.scenes.mug_tasks import (
    GraspSelector,
    MugDesign,
    build_policy,
    flatten_policy,
    grasp_azimuth,
    set_inputs,
)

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
INCH, FOOT = 0.0254, 0.3048
MUG_RADIUS = 0.04
MUG_HEIGHT = 0.105
DT = 0.01
"""Control period of the scene [s]: the state machine and the mug input update at 100 Hz."""

#: number of times each compiled function was traced (for no-retrace tests)
trace_counts: collections.Counter[str] = collections.Counter()


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def scene_boxes() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Table and boxes 1-6 of the scene file: (name, centre (3,), R_world_box, half extents)."""
    table_size = np.array([9.0, 12.0, 1.0]) * FOOT
    table_corner = np.array([0.0, 0.0, -1.0]) * FOOT
    small = np.array([5.25, 10.5, 5.0]) * INCH
    large = np.array([10.75, 10.5, 5.0]) * INCH
    h, w = 5.0 * INCH, 10.5 * INCH
    boxes = [
        ("table", table_corner + table_size / 2, np.eye(3), table_size),
        ("box1", (0.2, 0.5, h / 2), _rz(np.pi / 4), small),
        ("box2", (0.2, 0.5, 3 * h / 2), _rz(-np.pi / 8), small),
        ("box3", (0.5, 0.2, w / 2), _rz(-np.pi / 10) @ _rx(np.pi / 2), small),
        ("box4", (0.6, 0.7, w / 2), _rz(-np.pi / 3) @ _rx(np.pi / 2), small),
        ("box5", (0.8, 0.4, h / 2), _rz(2 * np.pi / 10), large),
        ("box6", (0.8, 0.4, 3 * h / 2), _rz(np.pi / 10), large),
    ]
    return [(n, np.asarray(c, float), np.asarray(R, float), np.asarray(s) / 2) for n, c, R, s in boxes]


def _scenario_motion(k: int) -> tuple[Any, float]:
    if k == 1:
        return SplineMug.fixed((0.5, 0.5, 0.0)), 4.0
    if k == 2:
        return SplineMug.fixed((0.1, 0.2, 0.0)), 7.0
    if k == 3:
        m = SplineMug.warped(
            (0.5, 5.0), (0.1, 0.2, 0.0), 0.1 * np.array([1.0, -0.5, 0.0]), (0.5, 0.55, 0.0),
            (0.5, 5.0), (0.5, 5.0),
        )
        return m, 10.0
    if k == 4:
        m = SplineMug.warped(
            (0.05, 5.0), (0.9, 0.35, 10 * INCH), 0.1 * np.array([-1.3, 0.5, 0.7]),
            (0.45, 0.5, 0.0), (0.5, 5.0), (0.05, 5.0),
        )
        return m, 10.0
    if k == 5:
        m = SplineMug.warped(
            (0.1, 5.0), (0.9, 0.9, 0.0), 0.1 * np.array([-1.0, -1.0, 3.0]), (0.1, 0.2, 0.0),
            (0.3, 7.0), (0.1, 5.0),
        )
        return m, 15.0
    raise DomainError(f"mug_grasp scenario must be 1..5, got {k!r}")


SCENARIOS = (1, 2, 3, 4, 5)


class MugState(NamedTuple):
    """State of the two-state machine, packed in one array ``data`` (6,) (one argument of a
    compiled call): ``mode`` 0 (above-mug attractor) or 1 (grasp), the grasp ``azimuth``
    (unit (2,) horizontal vector from the mug axis to the grasp point, re-chosen in mode 0
    whenever the mug has moved 2 mm since ``chosen_at``, frozen in mode 1) and
    ``chosen_at`` (3,), the mug position of that choice."""

    data: Any

    @classmethod
    def make(cls, mode: Any, azimuth: Any, chosen_at: Any) -> MugState:
        m = jnp.reshape(jnp.asarray(mode, jnp.float64), (1,))
        return cls(jnp.concatenate([m, jnp.asarray(azimuth), jnp.asarray(chosen_at)]))

    @property
    def mode(self) -> Any:
        return jnp.asarray(self.data)[0].astype(jnp.int32)

    @property
    def azimuth(self) -> Any:
        return jnp.asarray(self.data)[1:3]

    @property
    def chosen_at(self) -> Any:
        return jnp.asarray(self.data)[3:6]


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


# -- validation ------------------------------------------------------------------------------
def _validate_boxes(obstacles: Any) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    out = []
    for i, ob in enumerate(obstacles):
        if isinstance(ob, dict):
            ob = (ob.get("name", f"box{i}"), ob["centre"], ob.get("R", np.eye(3)), ob["half_extents"])
        if len(ob) != 4:
            raise DomainError(f"obstacle {i}: expected (name, centre, R_world_box, half_extents)")
        name, c, R, h = ob
        c = np.asarray(c, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        h = np.asarray(h, dtype=np.float64)
        if c.shape != (3,) or R.shape != (3, 3) or h.shape != (3,):
            raise ShapeError(
                f"obstacle {name!r}: centre (3,), R (3, 3), half_extents (3,) expected, "
                f"got {c.shape}, {R.shape}, {h.shape}"
            )
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(R)) and np.all(np.isfinite(h))):
            raise NonFiniteError(f"obstacle {name!r} has non-finite data")
        if np.any(h <= 0):
            raise DomainError(f"obstacle {name!r}: box sizes must be positive, got half extents {h}")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0:
            raise DomainError(f"obstacle {name!r}: R_world_box is not a rotation")
        out.append((str(name), c, R, h))
    if not out:
        raise DomainError("the scene needs at least one obstacle box (the table)")
    return out


# -- compiled core (one per design / obstacle set, shared by every mug motion) -------------
@functools.lru_cache(maxsize=8)
def _panda():
    from pbds.robots import Panda

    return Panda()


class _Core:
    """The policy tree and its compiled functions for one design and obstacle set."""

    def __init__(self, design: MugDesign, boxes: tuple, mug_radius: float, mug_height: float):
        self.fast = True  # evaluate the tree with pbds.scenes.fast_tree (same result)
        self.design = design
        self.robot = _panda()
        self.boxes = [(n, np.asarray(c), np.asarray(R), np.asarray(h)) for n, c, R, h in boxes]
        self.mug_radius = mug_radius
        self.mug_height = mug_height
        self.policy, self.info = build_policy(
            design, self.robot, self.boxes, mug_radius, mug_height
        )
        self.robot_base = np.asarray(self.robot.T_world_base)[:2, 3]
        self.layout = self.policy.children[-1].map.layout
        self.selector = GraspSelector(
            self.robot, self.boxes, mug_radius, mug_height, preferred_reach=design.preferred_reach
        )
        self.accel = jax.jit(self._accel)
        self._rollouts: dict[int, Callable] = {}
        self.figures = jax.jit(self._figures)

    # the state machine (Appx. A-I)
    def _mode_update(self, p: Array, v: Array, frame: tuple, state: MugState) -> MugState:
        """New state from the mug position p and velocity v and the hand frame (position,
        z axis, y axis)."""
        D = self.design
        hand, z_ax, y_ax = frame
        speed = jnp.sqrt(v @ v)
        mode = jnp.asarray(state.mode, jnp.int32)
        slow = speed <= D.mug_speed_threshold
        # Grasp azimuth: re-chosen in mode 0 once the mug has moved 2 mm since the last choice.
        p_last = jnp.asarray(state.chosen_at)
        redo = (mode == 0) & (jnp.sum((p - p_last) ** 2) > 0.002**2)
        chosen = jax.lax.cond(
            redo,
            lambda: self.selector.choose(p, self.robot_base, state.azimuth, moving=~slow),
            lambda: jnp.asarray(state.azimuth, jnp.float64),
        )
        chosen_at = jnp.where(redo, p, p_last)
        goal = p + jnp.array([0.0, 0.0, self.mug_height + D.above_height])
        goal = goal + self.mug_radius * jnp.concatenate([chosen, jnp.zeros(1)])
        near = jnp.linalg.norm(hand - goal) < D.switch_distance
        cos_max = np.cos(np.radians(D.switch_angle))
        aligned = (-z_ax[2] >= cos_max) & (jnp.abs(y_ax[:2] @ chosen) >= cos_max)
        go = slow & near & aligned
        new = jnp.where(mode == 0, jnp.where(go, 1, 0), jnp.where(slow, 1, 0)).astype(jnp.int32)
        return MugState.make(new, chosen, chosen_at)

    def _kinematics(self, q: Array, qd: Array) -> tuple:
        node = self.policy.children[-1]
        return node.map.jet((q, qd, jnp.zeros_like(q), None))

    @staticmethod
    def _frame(kin_jet: tuple, layout: Any) -> tuple:
        y = kin_jet[0]
        return y[layout.position], y[layout.z_axis], y[layout.y_axis]

    def policy_accel(
        self, p: Array, v: Array, state: MugState, q: Array, qd: Array, kin_jet: Any = None
    ) -> Array:
        """qdd of the policy with the mug at p moving at v, in state ``state``."""
        pol = set_inputs(self.policy, p, state.mode, state.azimuth, v)
        if self.fast:
            pushed = {} if kin_jet is None else {"kinematics": kin_jet}
            P, r = fast_terms(pol, q, qd, pushed)
        else:
            P, r = pol.chart_terms(0, q, qd)
        # P >= I (the joint-damping task has identity metric and weight), so Cholesky is safe.
        L = jnp.linalg.cholesky(P)
        return jax.scipy.linalg.cho_solve((L, True), r)

    def step_state(self, p: Array, v: Array, q: Array, qd: Array, state: MugState):
        """(new state, kinematics jet) at (q, qd) with the mug at p moving at v."""
        jet = self._kinematics(q, qd)
        return self._mode_update(p, v, self._frame(jet, self.layout), state), jet

    def _accel(self, mug: Any, q: Array, qd: Array, t: Array, state: MugState):
        trace_counts["acceleration"] += 1
        p, v = mug.position(t), mug.velocity(t)
        state, jet = self.step_state(p, v, q, qd, state)
        return self.policy_accel(p, v, state, q, qd, jet), state

    def rollout_fn(self, n: int) -> Callable:
        if n not in self._rollouts:
            self._rollouts[n] = jax.jit(functools.partial(self._rollout, n=n))
        return self._rollouts[n]

    def _rollout(self, mug: Any, q0: Array, qd0: Array, state0: MugState, dt: Array, *, n: int):
        trace_counts["rollout"] += 1
        c = jnp.array([0.0, 0.5, 0.5, 1.0])
        wts = jnp.array([1.0, 2.0, 2.0, 1.0]) / 6.0

        def step(carry, k):
            q, qd, state = carry
            t = k * dt
            state, _ = self.step_state(mug.position(t), mug.velocity(t), q, qd, state)

            def stage(sc, cw):
                kq, kv, sq, sv = sc
                ci, wi = cw
                qs = q + ci * dt * kq
                qds = qd + ci * dt * kv
                ts = t + ci * dt
                a = self.policy_accel(mug.position(ts), mug.velocity(ts), state, qs, qds)
                return (qds, a, sq + wi * qds, sv + wi * a), a

            z = jnp.zeros_like(q)
            (_, _, sq, sv), acc = jax.lax.scan(stage, (z, z, z, z), (c, wts))
            q1 = q + dt * sq
            qd1 = qd + dt * sv
            return (q1, qd1, state), (q, qd, acc[0], state.mode, mug.position(t), state.azimuth)

        init = (q0, qd0, jax.tree.map(jnp.asarray, state0))
        _, outs = jax.lax.scan(step, init, jnp.arange(n, dtype=jnp.float64))
        return outs

    # success figures per sample (exact geometry)
    def _figures(self, q: Array, mug_p: Array) -> dict[str, Array]:
        rob = self.robot
        moving = np.asarray(rob.moving_spheres)
        radii = jnp.asarray(rob.sphere_radii)
        lo, hi = rob.joint_limits
        pairs = rob.self_collision_pairs
        R, H = self.mug_radius, self.mug_height

        def one(qk, pk):
            c, _ = rob.collision_spheres(qk)
            cm, rm = c[moving], radii[moving]
            per_box = []
            for _, bc, bR, bh in self.boxes:
                d = jax.vmap(lambda x, bc=bc, bR=bR, bh=bh: geometry.box_distance(x, bc, bR, bh))(cm)
                per_box.append(d - rm)
            box = jnp.min(jnp.stack(per_box))
            cup = jax.vmap(
                lambda x: geometry.cup_distance(x, pk, jnp.array([0.0, 0.0, 1.0]), R, H)
            )(cm) - rm
            sd = jnp.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=-1)
            self_c = jnp.min(sd - radii[pairs[:, 0]] - radii[pairs[:, 1]])
            margin = jnp.min(jnp.minimum(qk - lo, hi - qk))
            T = rob.hand_pose(qk)
            hand, y_ax, z_ax = T[:3, 3], T[:3, 1], T[:3, 2]
            w = hand - (pk + jnp.array([0.0, 0.0, H]))
            rho = jnp.sqrt(w[0] ** 2 + w[1] ** 2)
            rim = jnp.sqrt((rho - R) ** 2 + w[2] ** 2)
            approach = jnp.degrees(jnp.arccos(jnp.clip(-z_ax[2], -1.0, 1.0)))
            radial = jnp.array([w[0], w[1], 0.0]) / jnp.maximum(rho, 1e-12)
            closing = jnp.degrees(jnp.arccos(jnp.clip(jnp.abs(y_ax @ radial), 0.0, 1.0)))
            return {
                "obstacle_clearance": jnp.minimum(box, jnp.min(cup)),
                "box_clearance": box,
                "mug_clearance": jnp.min(cup),
                "self_clearance": self_c,
                "joint_margin": margin,
                "rim_distance": rim,
                "approach_angle": approach,
                "closing_angle": closing,
                "hand": hand,
            }

        return jax.vmap(one)(q, mug_p)


_CORES: dict[Any, _Core] = {}


def _core(design: MugDesign, boxes: list, mug_radius: float, mug_height: float) -> _Core:
    key = (
        design,
        tuple((n, c.tobytes(), R.tobytes(), h.tobytes()) for n, c, R, h in boxes),
        float(mug_radius),
        float(mug_height),
    )
    if key not in _CORES:
        _CORES[key] = _Core(design, tuple(boxes), float(mug_radius), float(mug_height))
    return _CORES[key]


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
        if not (np.isfinite(duration) and duration > 0):
            raise DomainError(f"duration must be positive, got {duration}")
        if not (np.isfinite(dt) and 0 < dt <= duration):
            raise DomainError(f"dt must be in (0, duration], got {dt}")
        if not (mug_radius > 0 and mug_height > 0):
            raise DomainError(f"mug radius and height must be positive: {mug_radius}, {mug_height}")
        self.design = MugDesign() if design is None else design
        boxes = _validate_boxes(scene_boxes() if obstacles is None else obstacles)
        self._core = _core(self.design, boxes, mug_radius, mug_height)
        self.robot = self._core.robot
        self.obstacle_boxes = [(n, c.copy(), R.copy(), h.copy()) for n, c, R, h in boxes]
        self.mug_radius = float(mug_radius)
        self.mug_height = float(mug_height)
        self.duration = float(duration)
        self.dt = float(dt)
        self.scenario = scenario
        self._mug = as_mug_motion(mug_motion, self.duration, self.dt)
        lo, hi = self.robot.joint_limits
        self.q0 = self.robot.validate_configuration((lo + hi) / 2 if q0 is None else q0)
        qd = np.zeros(7) if qd0 is None else np.asarray(qd0, dtype=np.float64)
        if qd.shape != (7,):
            raise ShapeError(f"qd0 must have shape (7,), got {qd.shape}")
        if not np.all(np.isfinite(qd)):
            raise NonFiniteError(f"qd0 is not finite: {qd}")
        self.qd0 = qd
        self._lo, self._hi = lo, hi
        self._check_start()

    # -- inputs ------------------------------------------------------------------------------
    def mug_position(self, t: float) -> np.ndarray:
        """(3,) bottom centre of the mug at time t (numpy)."""
        return np.asarray(self._mug.position(float(t), np), dtype=np.float64).reshape(3)

    def mug_velocity(self, t: float) -> np.ndarray:
        return np.asarray(self._mug.velocity(float(t), np), dtype=np.float64).reshape(3)

    @property
    def mug_motion(self) -> Any:
        return self._mug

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
        p0 = jnp.asarray(self.mug_position(0.0))
        az = self._core.selector.choose(p0, self._core.robot_base)
        return MugState.make(0, az, p0)

    def _check_start(self) -> None:
        f = self.evaluate_states(self.q0[None], np.array([0.0]))
        bad = {
            k: float(f[k][0])
            for k in ("obstacle_clearance", "self_clearance")
            if not f[k][0] > 0
        }
        if bad:
            raise ConstraintViolationError(f"the start configuration is in collision: {bad}")

    # -- policy ------------------------------------------------------------------------------
    def acceleration(self, q: Any, qd: Any, t: float, state: MugState) -> tuple[Array, MugState]:
        """One policy evaluation: (qdd (7,), new state). Validates q (shape, joint limits)."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        if q.shape != (7,) or qd.shape != (7,):
            raise ShapeError(f"q and qd must have shape (7,), got {q.shape} and {qd.shape}")
        if not ((q >= self._lo) & (q <= self._hi)).all():
            self.robot.validate_configuration(q)  # raises the detailed error
        return self._core.accel(self._mug, q, qd, t, state)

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
        q0 = self.q0 if q0 is None else self.robot.validate_configuration(q0)
        qd0 = self.qd0 if qd0 is None else np.asarray(qd0, dtype=np.float64).reshape(7)
        T = self.duration if duration is None else float(duration)
        n = max(1, round(T / self.dt))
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
        q0s = np.asarray(q0s, dtype=np.float64)
        if q0s.ndim != 2 or q0s.shape[1] != 7:
            raise ShapeError(f"q0s must have shape (B, 7), got {q0s.shape}")
        for q in q0s:
            self.robot.validate_configuration(q)
        qd0s = np.zeros_like(q0s) if qd0s is None else np.asarray(qd0s, dtype=np.float64)
        T = self.duration if duration is None else float(duration)
        n = max(1, round(T / self.dt))
        fn = self._core.rollout_fn(n)
        batched = jax.jit(jax.vmap(fn, in_axes=(None, 0, 0, None, None)))
        outs = batched(self._mug, jnp.asarray(q0s), jnp.asarray(qd0s), self.initial_state, self.dt)
        q, qd, a, mode, mug, az = (np.asarray(o) for o in outs)
        t = np.broadcast_to(np.arange(n) * self.dt, q.shape[:2]).copy()
        return MugTrajectory(t, q, qd, a, mode.astype(np.int64), mug, az)

    # -- evaluation --------------------------------------------------------------------------
    def evaluate_states(self, q: Any, t: Any) -> dict[str, np.ndarray]:
        """Success figures per sample for joint positions q (N, 7) at times t (N,)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 7)
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        mug = np.stack([self.mug_position(tk) for tk in t])
        out = self._core.figures(jnp.asarray(q), jnp.asarray(mug))
        return {k: np.asarray(v) for k, v in out.items()}

    def series(self, traj: MugTrajectory) -> dict[str, np.ndarray]:
        """Success figures over time (every sample of the trajectory)."""
        out = self.evaluate_states(traj.x, traj.t)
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
        T = T if duration is None else float(duration)
    else:
        if mug_position is None:
            raise DomainError("mug_grasp needs a scenario (1..5) or a mug_position")
        if duration is None:
            raise DomainError("a custom mug_position needs a duration")
        motion, T = mug_position, float(duration)
    return MugGraspScene(
        motion, T, q0=q0, qd0=qd0, dt=dt, design=design, obstacles=obstacles,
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
