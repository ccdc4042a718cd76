"""The compiled core of the mug scene: the state machine, one policy evaluation, the rollout
scan and the success figures, for one design and obstacle set (shared by every mug motion:
the motion and the state are arguments, the policy's constants are folded)."""

from __future__ import annotations

import collections
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pbds import batch, geometry, integrate
from pbds.compile import ARM_COMPILE_OPTIONS, BATCHED_COMPILE_OPTIONS, jit
from pbds.limit_stage import AccelerationLimit
from pbds.maps.jacobian import Identity
from pbds.scenes.mug_azimuth import GraspSelector
from pbds.scenes.mug_tasks import MugDesign, build_policy, set_inputs

__all__ = ["MugState", "trace_counts"]

Array = jax.Array

#: number of times each compiled function was traced (for no-retrace tests)
trace_counts: collections.Counter[str] = collections.Counter()


class MugState(NamedTuple):
    """State of the two-state machine, packed in one array ``data`` (7,) (one argument of a
    compiled call): ``mode`` 0 (above-mug attractor) or 1 (grasp), the grasp ``azimuth``
    (unit (2,) horizontal vector from the mug axis to the grasp point; in mode 0 re-chosen
    when the mug has moved 2 mm since ``chosen_at`` and at least 50 ms have passed since
    ``chosen_time``; frozen in mode 1), ``chosen_at`` (3,) the mug position and
    ``chosen_time`` the time of that choice."""

    data: Any

    @classmethod
    def make(cls, mode: Any, azimuth: Any, chosen_at: Any, chosen_time: Any = 0.0) -> MugState:
        m = jnp.reshape(jnp.asarray(mode, jnp.float64), (1,))
        tc = jnp.reshape(jnp.asarray(chosen_time, jnp.float64), (1,))
        return cls(jnp.concatenate([m, jnp.asarray(azimuth), jnp.asarray(chosen_at), tc]))

    @property
    def mode(self) -> Any:
        return jnp.asarray(self.data)[0].astype(jnp.int32)

    @property
    def azimuth(self) -> Any:
        return jnp.asarray(self.data)[1:3]

    @property
    def chosen_at(self) -> Any:
        return jnp.asarray(self.data)[3:6]

    @property
    def chosen_time(self) -> Any:
        return jnp.asarray(self.data)[6]


# -- compiled core (one per design / obstacle set, shared by every mug motion) -------------
@functools.lru_cache(maxsize=8)
def _panda():
    from pbds.robots import Panda

    return Panda(finger_opening=0.02)  # the scene file's grasp opening (mug handle)


class _Core:
    """The policy tree and its compiled functions for one design and obstacle set."""

    def __init__(self, design: MugDesign, boxes: tuple, mug_radius: float, mug_height: float):
        self.design = design
        self.robot = _panda()
        self.boxes = [(n, np.asarray(c), np.asarray(R), np.asarray(h)) for n, c, R, h in boxes]
        self.mug_radius = mug_radius
        self.mug_height = mug_height
        self.policy, self.info = build_policy(
            design, self.robot, self.boxes, mug_radius, mug_height
        )
        self.stage = None
        if design.hardware_limits:
            amax = design.acceleration_fraction * self.robot.hardware_limits.numpy("acceleration")
            self.stage = AccelerationLimit(amax, design.acceleration_stage)
        self.robot_base = np.asarray(self.robot.T_world_base)[:2, 3]
        self.kinematics = next(c for c in self.policy.children if c.name == "kinematics")
        self.layout = self.kinematics.map.layout
        self.selector = GraspSelector(
            self.robot, self.boxes, mug_radius, mug_height, preferred_reach=design.preferred_reach
        )
        # single-state call: pbds.compile.ARM_COMPILE_OPTIONS; batched: BATCHED_COMPILE_OPTIONS;
        # scan programs keep XLA's defaults (see there)
        self.accel = jit(self._accel, options=ARM_COMPILE_OPTIONS)
        self.batched = jit(
            self._batched, static_argnames=("chunk",), options=BATCHED_COMPILE_OPTIONS
        )
        self._rollouts: dict[int, Callable] = {}
        self.figures = jax.jit(self._figures)

    # the state machine (Appx. A-I)
    def _redo(self, p: Array, v: Array, state: MugState, t: Array) -> tuple[Array, Array]:
        """(redo, slow): the grasp azimuth is re-chosen in mode 0 once the mug has moved 2 mm
        since the last choice and 50 ms have passed; slow: the mug is below the threshold."""
        slow = jnp.sqrt(v @ v) <= self.design.mug_speed_threshold
        moved = jnp.sum((p - jnp.asarray(state.chosen_at)) ** 2) > 0.002**2
        mode = jnp.asarray(state.mode, jnp.int32)
        return (mode == 0) & moved & (t - state.chosen_time >= 0.05), slow

    def _choose(self, p: Array, az: Array, slow: Array) -> Array:
        return self.selector.choose(p, self.robot_base, az, moving=~slow)

    def _mode_update(
        self, p: Array, v: Array, frame: tuple, state: MugState, t: Array, chosen: Any = None
    ) -> MugState:
        """New state at time t from the mug position p and velocity v and the hand frame
        (position, z axis, y axis); ``chosen``: the azimuth of this step when the caller has
        made the choice (the batched call), else chosen here."""
        D = self.design
        hand, z_ax, y_ax = frame
        mode = jnp.asarray(state.mode, jnp.int32)
        redo, slow = self._redo(p, v, state, t)

        def choose(args):
            # The barrier keeps XLA from hoisting the (costly) selection out of the branch.
            return self._choose(*jax.lax.optimization_barrier(args))

        if chosen is None:
            chosen = jax.lax.cond(
                redo,
                choose,
                lambda args: jnp.asarray(args[1], jnp.float64),
                (p, state.azimuth, slow),
            )
        chosen_at = jnp.where(redo, p, jnp.asarray(state.chosen_at))
        chosen_time = jnp.where(redo, t, state.chosen_time)
        goal = p + jnp.array([0.0, 0.0, self.mug_height + D.above_height])
        goal = goal + self.mug_radius * jnp.concatenate([chosen, jnp.zeros(1)])
        near = jnp.linalg.norm(hand - goal) < D.switch_distance
        cos_max = np.cos(np.radians(D.switch_angle))
        aligned = (-z_ax[2] >= cos_max) & (jnp.abs(y_ax[:2] @ chosen) >= cos_max)
        go = slow & near & aligned
        new = jnp.where(mode == 0, jnp.where(go, 1, 0), jnp.where(slow, 1, 0)).astype(jnp.int32)
        return MugState.make(new, chosen, chosen_at, chosen_time)

    def _choose_some(self, p: Array, az: Array, slow: Array, redo: Array) -> Array:
        """The azimuths of a chunk of states (C, ...): re-chosen where ``redo``. Under ``vmap``
        a ``lax.cond`` evaluates both branches, i.e. the selection for every state; here it
        runs on the states that need it only: none, up to C // 4 of them gathered into one
        smaller vmapped selection, or (more) all of them."""
        C = az.shape[0]
        K = max(1, C // 4)
        count = jnp.sum(redo)
        idx = jnp.nonzero(redo, size=K, fill_value=0)[0]
        dest = jnp.where(jnp.arange(K) < count, idx, C)  # C: dropped

        def some(_):
            sel = jax.vmap(self._choose)(p[idx], az[idx], slow[idx])
            return az.at[dest].set(sel, mode="drop")

        def every(_):
            return jnp.where(redo[:, None], jax.vmap(self._choose)(p, az, slow), az)

        branch = jnp.where(count == 0, 0, jnp.where(count <= K, 1, 2))
        return jax.lax.switch(branch, [lambda _: az, some, every], None)

    def _kinematics(self, q: Array, qd: Array) -> tuple:
        node = self.kinematics
        with jax.named_scope("kinematics"):
            return node.map.jet((q, qd, jnp.zeros_like(q), Identity(q.shape[-1])))

    @staticmethod
    def _frame(kin_jet: tuple, layout: Any) -> tuple:
        y = kin_jet[0]
        return y[layout.position], y[layout.z_axis], y[layout.y_axis]

    def policy_accel(
        self, p: Array, v: Array, state: MugState, q: Array, qd: Array, kin_jet: Any = None
    ) -> Array:
        """qdd of the policy with the mug at p moving at v, in state ``state``."""
        pol = set_inputs(self.policy, p, state.mode, state.azimuth, v)
        pushed = None if kin_jet is None else {"kinematics": kin_jet}
        P, r = pol.chart_terms(0, q, qd, pushed=pushed)
        # P >= I (the joint-damping task has identity metric and weight), so Cholesky is safe.
        with jax.named_scope("solve"):
            if self.stage is not None:  # the acceleration limits (pbds.limit_stage)
                return self.stage.solve(P, r)
            L = jnp.linalg.cholesky(P)
            return jax.scipy.linalg.cho_solve((L, True), r)

    def step_state(self, p: Array, v: Array, q: Array, qd: Array, state: MugState, t: Array):
        """(new state, kinematics jet) at (q, qd, t) with the mug at p moving at v."""
        jet = self._kinematics(q, qd)
        with jax.named_scope("state_machine"):
            return self._mode_update(p, v, self._frame(jet, self.layout), state, t), jet

    def _accel(self, mug: Any, q: Array, qd: Array, t: Array, state: MugState):
        trace_counts["acceleration"] += 1
        p, v = mug.position(t), mug.velocity(t)
        state, jet = self.step_state(p, v, q, qd, state, t)
        return self.policy_accel(p, v, state, q, qd, jet), state

    def _batched(self, mug: Any, q: Array, qd: Array, t: Array, state: MugState, chunk: int):
        """B evaluations, vmapped over chunks of ``chunk`` states and looped over the chunks
        (``lax.map``): the working set of a chunk stays in cache (one vmap over 1024 states
        is memory-bound: 3x slower per state than the chunked form). Within a chunk the grasp
        selection runs only for the states that need it (``_choose_some``)."""
        trace_counts["batched"] += 1
        B = q.shape[0]
        C = max(1, min(int(chunk), B))
        n = -(-B // C)

        def padded(a):
            a = jnp.asarray(a)
            a = jnp.concatenate([a, jnp.repeat(a[-1:], n * C - B, axis=0)])
            return a.reshape(n, C, *a.shape[1:])

        def one_chunk(args):
            q_, qd_, t_, data = args
            st = MugState(data)
            p, v = jax.vmap(mug.position)(t_), jax.vmap(mug.velocity)(t_)
            jet = jax.vmap(self._kinematics)(q_, qd_)
            frame = jax.vmap(lambda j: self._frame(j, self.layout))(jet)
            redo, slow = jax.vmap(self._redo)(p, v, st, t_)
            az = jax.vmap(lambda d: MugState(d).azimuth)(data)
            chosen = self._choose_some(p, az, slow, redo)
            new = jax.vmap(self._mode_update)(p, v, frame, st, t_, chosen)
            qdd = jax.vmap(self.policy_accel)(p, v, new, q_, qd_, jet)
            return qdd, new.data

        qdd, data = jax.lax.map(one_chunk, tuple(padded(a) for a in (q, qd, t, state.data)))
        return qdd.reshape(n * C, -1)[:B], MugState(data.reshape(n * C, -1)[:B])

    def batched_parallel(
        self, mug: Any, q: Array, qd: Array, t: Array, state: MugState, chunk: int, workers: int
    ):
        """``batched`` on ``workers`` equal slices of the batch at once, one per thread
        (:func:`pbds.batch.on_threads`: one compiled program serves every slice)."""

        def run(q_, qd_, t_, data_):
            qdd, st = self.batched(mug, q_, qd_, t_, MugState(data_), chunk=chunk)
            return qdd, st.data

        qdd, data = batch.on_threads(run, (q, qd, t, state.data), workers, min_states=chunk)
        return qdd, MugState(data)

    def rollout_fn(self, n: int) -> Callable:
        if n not in self._rollouts:
            self._rollouts[n] = jax.jit(functools.partial(self._rollout, n=n))
        return self._rollouts[n]

    def _rollout(self, mug: Any, q0: Array, qd0: Array, state0: MugState, dt: Array, *, n: int):
        """n control periods through the integrator core (:func:`pbds.integrate.fixed_step`):
        the state machine once per period (its ``update`` hook), then ``design.substeps``
        RK4 steps of dt / substeps with the state held (stages scanned: the policy is
        traced once)."""
        trace_counts["rollout"] += 1

        def field(t, y, state):
            q, qd = y
            a = self.policy_accel(mug.position(t), mug.velocity(t), state, q, qd)
            return (qd, a), a

        def update(t, y, state):
            q, qd = y
            state, _ = self.step_state(mug.position(t), mug.velocity(t), q, qd, state, t)
            return y, state

        def observe(t, y, state, acc):
            return (y[0], y[1], acc, state.mode, mug.position(t), state.azimuth)

        _, outs = integrate.fixed_step(
            integrate.RK4,
            field,
            (q0, qd0),
            jax.tree.map(jnp.asarray, state0),
            n,
            dt,
            substeps=self.design.substeps,
            update=update,
            observe=observe,
            scan_stages=True,
        )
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
                d = jax.vmap(lambda x, bc=bc, bR=bR, bh=bh: geometry.box_distance(x, bc, bR, bh))(
                    cm
                )
                per_box.append(d - rm)
            box = jnp.min(jnp.stack(per_box))
            cup = (
                jax.vmap(lambda x: geometry.cup_distance(x, pk, jnp.array([0.0, 0.0, 1.0]), R, H))(
                    cm
                )
                - rm
            )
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


def _core(design: MugDesign, boxes: list, mug_radius: float, mug_height: float) -> _Core:
    """The compiled core for one design and obstacle set (the last 8 kept: cores hold
    compiled programs, shared by every scene with the same design and obstacles)."""
    key = tuple(
        (n, *(np.asarray(a, np.float64).tobytes() for a in (c, R, h))) for n, c, R, h in boxes
    )
    return _cached_core(design, key, float(mug_radius), float(mug_height))


@functools.lru_cache(maxsize=8)
def _cached_core(design: MugDesign, key: tuple, mug_radius: float, mug_height: float) -> _Core:
    boxes = tuple(
        (n, np.frombuffer(c), np.frombuffer(R).reshape(3, 3), np.frombuffer(h))
        for n, c, R, h in key
    )
    return _Core(design, boxes, mug_radius, mug_height)
