"""What a closed-loop run records (:class:`SimRecord`, :class:`ContactEvent`), apart from the
loop that fills it (:mod:`pbds.sim.loop`) and the figures read from it (:mod:`pbds.sim.metrics`,
:mod:`pbds.sim.render`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["ContactEvent", "SimRecord"]


@dataclasses.dataclass
class ContactEvent:
    """One active MuJoCo contact between a robot geom and an obstacle; ``dist`` (<= 0) is
    the penetration into the obstacle's surface (for the mug: past its zero-thickness wall)."""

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
    included), ``tau_compensation`` (n, 7) the friction-compensation part of it,
    ``tau_motor`` (n, 7) the joint torque the motors produce (``tau`` plus the gravity
    torque the model's gravcomp supplies); ``policy_time`` and ``step_time`` (n,) wall
    seconds of the policy call (to a NumPy array) and of the rest of
    the period (torque, physics, recording), ``policy_cpu``/``step_cpu`` the same in process
    CPU time (all threads; less sensitive to other load on the machine); ``mug`` (n+1, 3)
    mug bottom centre;
    ``contacts_obstacle`` (n+1,) active robot-obstacle contacts seen at each state,
    ``contacts_self`` (n+1,) active robot-robot contacts, ``clearance`` (n+1,) smallest
    robot-obstacle mesh distance MuJoCo reported (capped at the model's clearance margin),
    ``limit_active`` (n+1,) active joint-limit constraints; ``mode`` (n,) the policy state's
    ``mode`` after each call (the mode that call used; -1 when the state has none);
    ``saturated`` (n,) whether the motor torque was clipped at that step (``torque_limits``);
    ``aborted`` None, or why the run stopped early (then n is the step it stopped at);
    ``events`` every active robot-obstacle contact; ``state`` the policy state after the
    last call.
    """

    rate: float
    substeps: int
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd_cmd: np.ndarray
    qdd_real: np.ndarray
    tau: np.ndarray
    tau_compensation: np.ndarray
    tau_motor: np.ndarray
    policy_time: np.ndarray
    step_time: np.ndarray
    policy_cpu: np.ndarray
    step_cpu: np.ndarray
    mug: np.ndarray
    contacts_obstacle: np.ndarray
    contacts_self: np.ndarray
    clearance: np.ndarray
    limit_active: np.ndarray
    mode: np.ndarray
    saturated: np.ndarray
    aborted: str | None
    events: list[ContactEvent]
    state: Any
    friction: bool
    compensation: str
    wall_time: float

    @property
    def n_steps(self) -> int:
        return int(self.qdd_cmd.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array field by name (``t`` (n,): the times of the calls; see ``t_all``)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {k: v for k, v in values.items() if isinstance(v, np.ndarray)}

    @property
    def t_all(self) -> np.ndarray:
        """(n+1,) times of ``q``/``qd`` samples."""
        return np.arange(self.n_steps + 1) / self.rate

    def timing(self) -> dict[str, float]:
        """Median / 99th percentile / worst policy, step and loop (policy + step) wall times
        (s), medians of the CPU times, the periods overrun, and the real-time factor
        (simulated time / wall time of the loop)."""
        out: dict[str, float] = {}
        loop = self.policy_time + self.step_time
        for name, x in (("policy", self.policy_time), ("step", self.step_time), ("loop", loop)):
            out[f"{name}_median"] = float(np.median(x))
            out[f"{name}_p99"] = float(np.quantile(x, 0.99))
            out[f"{name}_worst"] = float(np.max(x))
        loop_cpu = self.policy_cpu + self.step_cpu
        out["policy_cpu_median"] = float(np.median(self.policy_cpu))
        out["loop_cpu_median"] = float(np.median(loop_cpu))
        out["loop_cpu_p99"] = float(np.quantile(loop_cpu, 0.99))
        out["rate_median_hz"] = 1.0 / out["loop_median"]
        out["overruns"] = int(np.sum(loop > 1.0 / self.rate))
        out["realtime_factor"] = float(self.n_steps / self.rate / np.sum(loop))
        return out
