"""Closed loop: the policy drives the simulated Panda through computed-torque control.

At every control period ``1 / rate`` the loop reads ``q, qd`` from MuJoCo, asks the policy
for ``qdd`` (carrying the scene's state-machine state from call to call), and applies

    tau = M(q) qdd + qfrc_bias(q, qd) - qfrc_passive(q, qd) + tau_friction

as ``qfrc_applied``, held (zero-order) over the ``substeps`` physics steps of the period.
``qfrc_passive`` holds the joint damping and the model's body gravity compensation, so
``tau`` is the torque a Franka torque interface takes (gravity excluded, as ``libfranka``).
Dry friction (``frictionloss``) is a MuJoCo constraint, not part of ``qfrc_passive``; with
``friction_compensation=True`` the loop adds ``f tanh(v_des / v_eps)`` with ``v_des`` the
velocity the command asks for at the end of the period (``qd + qdd / rate``); the residual
left (stiction near velocity reversals, the soft friction constraint) is what the tracking
figures measure.

Physics: ``mj_step1`` (kinematics, M, bias, passive, collisions at the current state), torque,
``mj_step2`` (constraints, semi-implicit Euler). The mocap mug follows ``mug_position(t)``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from pbds.errors import DomainError, NonFiniteError
from pbds.sim.model import SimModel, build_scene_model


@dataclasses.dataclass
class ContactEvent:
    """One active MuJoCo contact (penetration) between a robot geom and an obstacle."""

    step: int
    t: float
    robot_geom: str
    obstacle: str
    obstacle_geom: str
    dist: float


@dataclasses.dataclass
class SimRecord:
    """Per control step k (t_k = k / rate, k = 0..n-1) and the final state (index n).

    ``q``, ``qd`` (n+1, 7) measured at t_k; ``qdd_cmd`` (n, 7) the policy's acceleration;
    ``qdd_real`` (n, 7) the realised mean acceleration over the period
    ``(qd[k+1] - qd[k]) * rate``; ``tau`` (n, 7) applied torque (friction compensation
    included), ``tau_friction`` (n, 7) its compensation part; ``policy_time`` and
    ``step_time`` (n,) wall seconds of the policy call (to a NumPy array) and of the rest of
    the period (torque, physics, recording); ``mug`` (n+1, 3) mug bottom centre;
    ``contacts_obstacle`` (n+1,) active robot-obstacle contacts seen at each state,
    ``contacts_self`` (n+1,) active robot-robot contacts, ``clearance`` (n+1,) smallest
    robot-obstacle mesh distance MuJoCo reported (capped at the model's clearance margin),
    ``limit_active`` (n+1,) active joint-limit constraints; ``events`` every active
    robot-obstacle contact; ``state`` the policy state after the last call.
    """

    rate: float
    substeps: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd_cmd: np.ndarray
    qdd_real: np.ndarray
    tau: np.ndarray
    tau_friction: np.ndarray
    policy_time: np.ndarray
    step_time: np.ndarray
    mug: np.ndarray
    contacts_obstacle: np.ndarray
    contacts_self: np.ndarray
    clearance: np.ndarray
    limit_active: np.ndarray
    events: list[ContactEvent]
    state: Any
    friction: bool
    friction_compensation: bool
    wall_time: float

    @property
    def n_steps(self) -> int:
        return int(self.qdd_cmd.shape[0])

    @property
    def t_all(self) -> np.ndarray:
        """(n+1,) times of ``q``/``qd`` samples."""
        return np.arange(self.n_steps + 1) / self.rate

    def timing(self) -> dict[str, float]:
        """Median / 99th percentile / worst policy, step and loop (policy + step) times (s),
        and the real-time factor (simulated time / wall time of the loop)."""
        out: dict[str, float] = {}
        loop = self.policy_time + self.step_time
        for name, x in (("policy", self.policy_time), ("step", self.step_time), ("loop", loop)):
            out[f"{name}_median"] = float(np.median(x))
            out[f"{name}_p99"] = float(np.quantile(x, 0.99))
            out[f"{name}_worst"] = float(np.max(x))
        out["rate_median_hz"] = 1.0 / out["loop_median"]
        out["overruns"] = int(np.sum(loop > 1.0 / self.rate))
        out["realtime_factor"] = float(self.n_steps / self.rate / np.sum(loop))
        return out


class Simulator:
    """Reusable closed-loop runner for one scene (build the MuJoCo model once).

    ``Simulator(scene, rate=1000, substeps=1, friction=True, friction_compensation=True,
    v_eps=0.01, clearance_margin=0.02)``; :meth:`run` simulates ``scene.duration`` seconds
    from ``scene.q0, scene.qd0`` (or the given state) and returns a :class:`SimRecord`.
    """

    def __init__(
        self,
        scene: Any,
        *,
        rate: float = 1000.0,
        substeps: int = 1,
        friction: bool = True,
        friction_compensation: bool = True,
        v_eps: float = 0.01,
        t_ff: float | None = None,
        alpha: float = 0.0,
        clearance_margin: float = 0.02,
        sim: SimModel | None = None,
    ) -> None:
        if not (np.isfinite(rate) and rate > 0):
            raise DomainError(f"rate must be positive, got {rate}")
        if int(substeps) != substeps or substeps < 1:
            raise DomainError(f"substeps must be a positive integer, got {substeps}")
        if v_eps <= 0:
            raise DomainError(f"v_eps must be positive, got {v_eps}")
        self.scene = scene
        self.rate = float(rate)
        self.substeps = int(substeps)
        self.friction_compensation = bool(friction_compensation)
        self.v_eps = float(v_eps)
        self.t_ff = 1.0 / rate if t_ff is None else float(t_ff)
        self.alpha = float(alpha)
        h = 1.0 / (self.rate * self.substeps)
        self.sim = sim or build_scene_model(
            scene, timestep=h, friction=friction, clearance_margin=clearance_margin
        )
        if abs(self.sim.timestep - h) > 1e-12:
            raise DomainError(f"model timestep {self.sim.timestep} != 1 / (rate * substeps) = {h}")

    # ------------------------------------------------------------------ contacts
    def _scan_contacts(self, d: Any, step: int, t: float, events: list[ContactEvent]):
        """(active robot-obstacle, active robot-robot, min robot-obstacle distance)."""
        n = d.ncon
        sim = self.sim
        if n == 0:
            return 0, 0, np.inf
        con = d.contact
        geom = con.geom[:n]
        dist = con.dist[:n]
        active = con.exclude[:n] == 0
        g0, g1 = sim.geom_group[geom[:, 0]], sim.geom_group[geom[:, 1]]
        robot_obs = ((g0 == 1) & (g1 >= 2)) | ((g1 == 1) & (g0 >= 2))
        robot_self = (g0 == 1) & (g1 == 1)
        clearance = float(dist[robot_obs].min()) if robot_obs.any() else np.inf
        hits = np.flatnonzero(robot_obs & active)
        for i in hits:
            a, b = int(geom[i, 0]), int(geom[i, 1])
            if sim.geom_group[a] != 1:
                a, b = b, a
            events.append(
                ContactEvent(
                    step, t, sim.geom_label(a), sim.geom_owner(b), sim.geom_label(b), float(dist[i])
                )
            )
        return len(hits), int(np.sum(robot_self & active)), clearance

    # ------------------------------------------------------------------ loop
    def run(
        self,
        duration: float | None = None,
        *,
        q0: Any = None,
        qd0: Any = None,
        state: Any = None,
        warmup: bool = True,
    ) -> SimRecord:
        import mujoco

        scene, sim = self.scene, self.sim
        m = sim.model
        d = mujoco.MjData(m)
        duration = float(scene.duration if duration is None else duration)
        n = round(duration * self.rate)
        if n < 1:
            raise DomainError(f"duration {duration} s is shorter than one control period")
        qa, va = sim.qpos_adr, sim.dof_adr
        d.qpos[qa] = np.asarray(scene.q0 if q0 is None else q0, dtype=np.float64)
        d.qvel[va] = np.asarray(scene.qd0 if qd0 is None else qd0, dtype=np.float64)
        state = scene.initial_state if state is None else state
        policy = scene.acceleration
        if warmup:  # compile outside the timed loop
            np.asarray(policy(d.qpos[qa].copy(), d.qvel[va].copy(), 0.0, state)[0])

        S, rate = self.substeps, self.rate
        h = 1.0 / (rate * S)
        mug = np.asarray([scene.mug_position(k / rate) for k in range(n + 1)], dtype=np.float64)
        if not np.all(np.isfinite(mug)):
            raise NonFiniteError("mug_position(t) returned a non-finite value")
        mug_sub = None
        if S > 1:
            ts = np.arange(n * S) * h
            mug_sub = np.asarray([scene.mug_position(float(t)) for t in ts], dtype=np.float64)

        rec_q = np.empty((n + 1, 7))
        rec_qd = np.empty((n + 1, 7))
        qdd_cmd = np.empty((n, 7))
        tau_rec = np.empty((n, 7))
        tauf_rec = np.zeros((n, 7))
        t_pol = np.empty(n)
        t_step = np.empty(n)
        c_obs = np.zeros(n + 1, dtype=np.int64)
        c_self = np.zeros(n + 1, dtype=np.int64)
        clear = np.full(n + 1, np.inf)
        lim = np.zeros(n + 1, dtype=np.int64)
        events: list[ContactEvent] = []
        fl = sim.frictionloss if self.friction_compensation else None
        Mqdd = np.empty(m.nv)
        dob = np.zeros(7)
        limit_type = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
        mocap = sim.mug_mocap
        perf = time.perf_counter
        wall0 = perf()

        for k in range(n):
            t0 = perf()
            d.mocap_pos[mocap] = mug[k]
            mujoco.mj_step1(m, d)
            q = d.qpos[qa].copy()
            qd = d.qvel[va].copy()
            t1 = perf()
            qdd_j, state = policy(q, qd, k / rate, state)
            qdd = np.asarray(qdd_j, dtype=np.float64)
            t2 = perf()
            if not np.all(np.isfinite(qdd)):
                raise NonFiniteError(f"policy returned a non-finite acceleration at t = {k / rate}")
            full = np.zeros(m.nv)
            full[va] = qdd
            mujoco.mj_mulM(m, d, Mqdd, full)
            tau = Mqdd + d.qfrc_bias - d.qfrc_passive
            if fl is not None:
                tf = np.zeros(m.nv)
                tf[va] = fl * np.tanh((qd + qdd * self.t_ff) / self.v_eps)
                if self.alpha > 0 and k > 0:
                    a_real = (qd - rec_qd[k - 1]) * rate
                    err = np.zeros(m.nv)
                    err[va] = a_real - qdd_cmd[k - 1]
                    mujoco.mj_mulM(m, d, Mqdd, err)
                    dob = np.clip(dob - self.alpha * Mqdd[va], -2 * fl - 0.1, 2 * fl + 0.1)
                tf[va] += dob
                tau += tf
                tauf_rec[k] = tf[va]
            d.qfrc_applied[:] = tau
            mujoco.mj_step2(m, d)
            # Contacts and limits found in step1 belong to the state at t_k.
            c_obs[k], c_self[k], clear[k] = self._scan_contacts(d, k, k / rate, events)
            lim[k] = int(np.sum(d.efc_type[: d.nefc] == limit_type))
            for s in range(1, S):
                d.mocap_pos[mocap] = mug_sub[k * S + s]
                mujoco.mj_step1(m, d)
                d.qfrc_applied[:] = tau
                mujoco.mj_step2(m, d)
                a, b, c = self._scan_contacts(d, k, (k * S + s) * h, events)
                c_obs[k] += a
                c_self[k] += b
                clear[k] = min(clear[k], c)
                lim[k] += int(np.sum(d.efc_type[: d.nefc] == limit_type))
            rec_q[k], rec_qd[k] = q, qd
            qdd_cmd[k], tau_rec[k] = qdd, tau[va]
            t3 = perf()
            t_pol[k] = t2 - t1
            t_step[k] = (t1 - t0) + (t3 - t2)
        wall = perf() - wall0
        d.mocap_pos[mocap] = mug[n]
        mujoco.mj_forward(m, d)
        rec_q[n], rec_qd[n] = d.qpos[qa], d.qvel[va]
        c_obs[n], c_self[n], clear[n] = self._scan_contacts(d, n, n / rate, events)
        lim[n] = int(np.sum(d.efc_type[: d.nefc] == limit_type))
        qdd_real = np.diff(rec_qd, axis=0) * rate
        return SimRecord(
            rate=rate,
            substeps=S,
            t=np.arange(n) / rate,
            q=rec_q,
            qd=rec_qd,
            qdd_cmd=qdd_cmd,
            qdd_real=qdd_real,
            tau=tau_rec,
            tau_friction=tauf_rec,
            policy_time=t_pol,
            step_time=t_step,
            mug=mug,
            contacts_obstacle=c_obs,
            contacts_self=c_self,
            clearance=np.minimum(clear, sim.clearance_margin),
            limit_active=lim,
            events=events,
            state=state,
            friction=sim.friction,
            friction_compensation=self.friction_compensation,
            wall_time=wall,
        )


def simulate(scene: Any, **kwargs: Any) -> SimRecord:
    """One closed-loop run: ``Simulator(scene, **options).run()`` (see :class:`Simulator`)."""
    run_keys = {"duration", "q0", "qd0", "state", "warmup"}
    run_kw = {k: kwargs.pop(k) for k in list(kwargs) if k in run_keys}
    return Simulator(scene, **kwargs).run(**run_kw)
