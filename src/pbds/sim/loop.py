"""Closed loop: the policy drives the simulated Panda through computed-torque control.

At every control period ``1 / rate`` the loop reads ``q, qd`` from MuJoCo, asks the policy
for ``qdd`` (carrying the scene's state-machine state from call to call), and applies

    tau = M(q) qdd + qfrc_bias(q, qd) - qfrc_passive(q, qd) + tau_friction

as ``qfrc_applied``, held (zero-order) over the ``substeps`` physics steps of the period.
``qfrc_passive`` holds the joint damping and the model's body gravity compensation, so
``tau`` is the torque a Franka torque interface takes (gravity excluded, as ``libfranka``).
Dry friction (``frictionloss``) is a MuJoCo constraint, not part of ``qfrc_passive``: the
loop compensates it (see :class:`Simulator`, ``compensation``) and the tracking figures
measure what is left.

Physics: ``mj_step1`` (kinematics, M, bias, passive, collisions at the current state), torque,
``mj_step2`` (constraints, semi-implicit Euler). The mocap mug follows ``mug_position(t)``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pbds import progress
from pbds.errors import DomainError, NonFiniteError, PBDSError
from pbds.limit_stage import rate_limit
from pbds.robots.limits import PANDA_LIMITS, JointLimits
from pbds.sim.model import SimModel, build_scene_model
from pbds.sim.record import ContactEvent, SimRecord


class SimulationAborted(PBDSError):
    """The policy refused a measured state (or returned a non-finite acceleration)."""


COMPENSATION = ("none", "feedforward", "observer", "feedforward+observer")


class Simulator:
    """Reusable closed-loop runner for one scene (the MuJoCo model is built once).

    ``Simulator(scene, rate=1000, substeps=1, friction=True, compensation="observer",
    v_eps=0.01, observer_gain=1.0, torque_limits=None, limits=None, clearance_margin=0.02)``;
    :meth:`run` simulates ``scene.duration`` seconds from ``scene.q0, scene.qd0`` (or the
    given state) and returns a :class:`SimRecord`.

    Friction compensation ``compensation``:

    - ``"none"``: pure computed torque; the dry friction is an unmodelled disturbance.
    - ``"feedforward"``: ``f tanh(v_des / v_eps)``, ``f`` the joint's ``frictionloss`` and
      ``v_des = qd + qdd / rate`` the velocity the command asks for at the end of the period.
    - ``"observer"``: a one-step disturbance observer on the acceleration error,
      ``u_k = clip(u_{k-1} - g M(q_k) (a_real,k-1 - qdd_k-1), +-(2 f + 0.1))``, with
      ``a_real,k-1 = (qd_k - qd_k-1) rate`` from the measured velocities (gain ``g`` =
      ``observer_gain``; 1 is dead-beat). It cancels what the model does not know (dry
      friction, its soft stiction zone) within one period. The clip bounds what it can add
      (it must not push into an unexpected contact). On hardware, a momentum observer on
      the measured torques plays this role; velocity differencing is fine here (no noise).
    - ``"feedforward+observer"``: both.

    ``limits``: the joint limits the loop enforces (:class:`pbds.robots.limits.JointLimits`,
    e.g. ``scene.hardware_limits`` of a mug scene, which the demo passes), or None (the
    default: the command as the policy gives it). With limits, each period's
    command is rate-limited to the jerk limit and kept in the acceleration box
    (:func:`pbds.limit_stage.rate_limit`, from the previous command, zero at the start), and the
    torque limits are the limits' ``torque`` unless ``torque_limits`` says otherwise.

    ``torque_limits``: None (torques unbounded unless ``limits`` gives them: the check is of
    the policy as commanded), ``"panda"`` (the Panda's 87/12 Nm) or (7,) Nm; the motor torque
    (gravity included) is clipped there, as the robot's drives would, and ``record.saturated``
    marks the steps.
    """

    def __init__(
        self,
        scene: Any,
        *,
        rate: float = 1000.0,
        substeps: int = 1,
        friction: bool = True,
        compensation: str = "observer",
        v_eps: float = 0.01,
        observer_gain: float = 1.0,
        torque_limits: Any = None,
        limits: JointLimits | None = None,
        clearance_margin: float = 0.02,
        sim: SimModel | None = None,
    ) -> None:
        if not (np.isfinite(rate) and rate > 0):
            raise DomainError(f"rate must be positive, got {rate}")
        if int(substeps) != substeps or substeps < 1:
            raise DomainError(f"substeps must be a positive integer, got {substeps}")
        if compensation not in COMPENSATION:
            raise DomainError(f"compensation must be one of {COMPENSATION}, got {compensation!r}")
        if not v_eps > 0:
            raise DomainError(f"v_eps must be positive, got {v_eps}")
        if not 0.0 < observer_gain <= 1.5:
            raise DomainError(f"observer_gain must be in (0, 1.5], got {observer_gain}")
        self.scene = scene
        self.rate = float(rate)
        self.substeps = int(substeps)
        self.compensation = compensation
        self.v_eps = float(v_eps)
        self.observer_gain = float(observer_gain)
        if limits is not None and not isinstance(limits, JointLimits):
            raise DomainError(f"limits must be a JointLimits, got {type(limits).__name__}")
        self.limits = limits
        if isinstance(torque_limits, str):
            if torque_limits != "panda":
                raise DomainError(f"torque_limits must be 'panda', (7,) or None: {torque_limits!r}")
            torque_limits = PANDA_LIMITS.numpy("torque")
        if torque_limits is None and limits is not None and np.all(np.isfinite(limits.torque)):
            torque_limits = limits.numpy("torque")
        if torque_limits is not None:
            torque_limits = np.broadcast_to(np.asarray(torque_limits, dtype=np.float64), (7,))
            if not np.all(torque_limits > 0):
                raise DomainError(f"torque limits must be positive: {torque_limits}")
        self.torque_limits = torque_limits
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
        if n == 0:
            return 0, 0, np.inf
        sim = self.sim
        con = d.contact
        geom = con.geom[:n]
        active = con.exclude[:n] == 0
        # Distance to the obstacle's surface (the mug's plates: to their mid-surface).
        dist = con.dist[:n] + sim.geom_offset[geom[:, 0]] + sim.geom_offset[geom[:, 1]]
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
        abort_on_error: bool = True,
        show_progress: bool = True,
    ) -> SimRecord:
        """Simulate ``duration`` (default ``scene.duration``) seconds; see :class:`SimRecord`.

        When the policy raises a :class:`pbds.PBDSError` (e.g. the measured state left the
        joint limits) or returns a non-finite acceleration, the run stops there: the record
        is cut at that step and ``aborted`` says why (``abort_on_error=False`` raises
        :class:`SimulationAborted` instead). ``show_progress``: a bar on stderr when it is a
        terminal (see :mod:`pbds.progress`), updated outside the timed part of each step."""
        import mujoco

        scene, sim = self.scene, self.sim
        m = sim.model
        d = mujoco.MjData(m)
        duration = float(scene.duration if duration is None else duration)
        n = round(duration * self.rate)
        if n < 1:
            raise DomainError(f"duration {duration} s is shorter than one control period")
        d.qpos[:] = np.asarray(scene.q0 if q0 is None else q0, dtype=np.float64)
        d.qvel[:] = np.asarray(scene.qd0 if qd0 is None else qd0, dtype=np.float64)
        state = scene.initial_state if state is None else state
        policy = scene.acceleration
        if warmup:  # compile outside the timed loop
            np.asarray(policy(d.qpos.copy(), d.qvel.copy(), 0.0, state)[0])

        S, rate = self.substeps, self.rate
        h = 1.0 / (rate * S)
        ts = np.arange(n * S + 1) * h
        mug_all = np.asarray([scene.mug_position(float(t)) for t in ts], dtype=np.float64)
        if mug_all.shape != (n * S + 1, 3) or not np.all(np.isfinite(mug_all)):
            raise NonFiniteError("mug_position(t) must return a finite (3,) point")
        mug = mug_all[::S]
        aborted: str | None = None

        rec_q = np.empty((n + 1, 7))
        rec_qd = np.empty((n + 1, 7))
        qdd_cmd = np.empty((n, 7))
        tau_rec = np.empty((n, 7))
        tauc_rec = np.zeros((n, 7))
        taum_rec = np.zeros((n, 7))
        t_pol = np.empty(n)
        t_step = np.empty(n)
        c_pol = np.empty(n)
        c_step = np.empty(n)
        c_obs = np.zeros(n + 1, dtype=np.int64)
        c_self = np.zeros(n + 1, dtype=np.int64)
        clear = np.full(n + 1, np.inf)
        lim = np.zeros(n + 1, dtype=np.int64)
        events: list[ContactEvent] = []
        has_mode = hasattr(state, "mode")
        modes = np.full(n, -1, dtype=np.int64)

        fl = sim.frictionloss
        use_ff = self.compensation in ("feedforward", "feedforward+observer")
        use_obs = self.compensation in ("observer", "feedforward+observer")
        gain, v_eps = self.observer_gain, self.v_eps
        u_max = 2.0 * fl + 0.1
        u_obs = np.zeros(7)
        Mv = np.empty(7)
        mocap = sim.mug_mocap
        scan = self._scan_contacts
        step1, step2, mulM = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_mulM
        perf, cpu = time.perf_counter, time.process_time
        # Views into MjData (its buffers never move): no attribute look-ups in the loop.
        qpos, qvel, mocap_pos = d.qpos, d.qvel, d.mocap_pos
        bias, passive, applied, gravcomp = (
            d.qfrc_bias,
            d.qfrc_passive,
            d.qfrc_applied,
            d.qfrc_gravcomp,
        )
        zeros = np.zeros(7)
        tau_lim = self.torque_limits
        lims = self.limits
        if lims is not None:
            # a hair inside the jerk limit: the reported jerk, (qdd_k - qdd_k-1) * rate,
            # then stays <= the limit after rounding (it was 1 + 2e-16 of it)
            amax, jerk = lims.numpy("acceleration"), (1.0 - 1e-9) * lims.numpy("jerk")
        qdd_prev = np.zeros(7)
        saturated = np.zeros(n, dtype=bool)
        bar = progress.bar(n, f"simulating {duration:.2f} s at {rate:.0f} Hz")
        bar.on = bar.on and show_progress
        tick = bar.update
        wall0 = perf()

        for k in range(n):
            t0, u0 = perf(), cpu()
            tk = k / rate
            mocap_pos[mocap] = mug[k]
            step1(m, d)
            q = qpos.copy()
            qd = qvel.copy()
            t1, u1 = perf(), cpu()
            try:
                qdd_j, state = policy(q, qd, tk, state)
                qdd = np.asarray(qdd_j, dtype=np.float64)
                if has_mode:
                    modes[k] = int(np.asarray(state.mode))
            except PBDSError as e:  # e.g. the measured state left the joint limits
                aborted = f"t = {tk:.3f} s: {type(e).__name__}: {e}"
            else:
                if not np.all(np.isfinite(qdd)):
                    aborted = f"t = {tk:.3f} s: the policy returned a non-finite acceleration"
                elif lims is not None:  # jerk (rate) and acceleration limits of the command
                    qdd = qdd_prev = rate_limit(qdd, qdd_prev, jerk, 1.0 / rate, amax)
            t2, u2 = perf(), cpu()
            if aborted is not None:
                if not abort_on_error:
                    raise SimulationAborted(aborted)
                n = k
                break
            mulM(m, d, Mv, qdd)
            tau = Mv + bias - passive
            if use_obs and k > 0:
                mulM(m, d, Mv, (qd - rec_qd[k - 1]) * rate - qdd_cmd[k - 1])
                u_obs = np.clip(u_obs - gain * Mv, -u_max, u_max)
            u = u_obs if use_obs else zeros
            if use_ff:
                u = u + fl * np.tanh((qd + qdd / rate) / v_eps)
            tau += u
            if tau_lim is not None:
                motor = tau + gravcomp
                if np.any(np.abs(motor) > tau_lim):
                    saturated[k] = True
                    tau = np.clip(motor, -tau_lim, tau_lim) - gravcomp
            applied[:] = tau
            step2(m, d)
            # Contacts and limits found in step1 belong to the state at t_k.
            c_obs[k], c_self[k], clear[k] = scan(d, k, tk, events)
            lim[k] = d.nl
            for s in range(1, S):
                mocap_pos[mocap] = mug_all[k * S + s]
                step1(m, d)
                applied[:] = tau
                step2(m, d)
                a, b, c = scan(d, k, (k * S + s) * h, events)
                c_obs[k] += a
                c_self[k] += b
                clear[k] = min(clear[k], c)
                lim[k] += d.nl
            rec_q[k], rec_qd[k] = q, qd
            qdd_cmd[k], tau_rec[k], tauc_rec[k] = qdd, tau, u
            taum_rec[k] = tau + gravcomp
            t3, u3 = perf(), cpu()
            t_pol[k] = t2 - t1
            t_step[k] = (t1 - t0) + (t3 - t2)
            c_pol[k] = u2 - u1
            c_step[k] = (u1 - u0) + (u3 - u2)
            tick()
        wall = perf() - wall0
        bar.close()
        if aborted is None:
            d.mocap_pos[mocap] = mug_all[-1]
            mujoco.mj_forward(m, d)
        # else: d is at the state the policy refused (step1 already ran there).
        rec_q[n], rec_qd[n] = d.qpos, d.qvel
        c_obs[n], c_self[n], clear[n] = scan(d, n, n / rate, events)
        lim[n] = d.nl
        rec_qd = rec_qd[: n + 1]
        return SimRecord(
            rate=rate,
            substeps=S,
            t=np.arange(n) / rate,
            q=rec_q[: n + 1],
            qd=rec_qd,
            qdd_cmd=qdd_cmd[:n],
            qdd_real=np.diff(rec_qd, axis=0) * rate,
            tau=tau_rec[:n],
            tau_compensation=tauc_rec[:n],
            tau_motor=taum_rec[:n],
            policy_time=t_pol[:n],
            step_time=t_step[:n],
            policy_cpu=c_pol[:n],
            step_cpu=c_step[:n],
            mug=mug[: n + 1],
            contacts_obstacle=c_obs[: n + 1],
            contacts_self=c_self[: n + 1],
            clearance=np.minimum(clear[: n + 1], sim.clearance_margin),
            limit_active=lim[: n + 1],
            mode=modes[:n],
            saturated=saturated[:n],
            aborted=aborted,
            events=events,
            state=state,
            friction=sim.friction,
            compensation=self.compensation,
            wall_time=wall,
        )


def check_trajectory(
    sim: SimModel, t: Any, q: Any, mug: Any
) -> tuple[np.ndarray, np.ndarray, list[ContactEvent]]:
    """MuJoCo's collision check along a given joint trajectory (no dynamics): e.g. the
    kinematic rollout, to tell contacts the policy's own geometry allows from contacts the
    simulated deviation causes. ``t`` (N,), ``q`` (N, 7), ``mug`` (N, 3) bottom centres.
    Returns active robot-obstacle contacts per sample (N,), the reported clearance (N,)
    (capped at the model's margin) and the contact events (``step`` = sample index)."""
    import mujoco

    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    mug = np.asarray(mug, dtype=np.float64)
    m = sim.model
    d = mujoco.MjData(m)
    scanner = Simulator.__new__(Simulator)
    scanner.sim = sim
    counts = np.zeros(len(t), dtype=np.int64)
    clear = np.full(len(t), np.inf)
    events: list[ContactEvent] = []
    for k in range(len(t)):
        d.qpos[:] = q[k]
        d.mocap_pos[sim.mug_mocap] = mug[k]
        mujoco.mj_fwdPosition(m, d)
        counts[k], _, clear[k] = scanner._scan_contacts(d, k, float(t[k]), events)
    return counts, np.minimum(clear, sim.clearance_margin), events


def simulate(scene: Any, **kwargs: Any) -> SimRecord:
    """One closed-loop run: ``Simulator(scene, **options).run()`` (see :class:`Simulator`)."""
    run_keys = {"duration", "q0", "qd0", "state", "warmup", "abort_on_error"}
    run_kw = {k: kwargs.pop(k) for k in list(kwargs) if k in run_keys}
    return Simulator(scene, **kwargs).run(**run_kw)
