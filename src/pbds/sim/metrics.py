"""Figures of a simulated run: grasp geometry, tracking against the kinematic rollout,
contacts, joint-limit margins, loop timing."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from pbds.robots.limits import PANDA_LIMITS as _PANDA
from pbds.robots.limits import PANDA_TORQUE_RATE
from pbds.scenes.mug_grasp import MugTrajectory
from pbds.sim.record import SimRecord


@dataclasses.dataclass(frozen=True)
class SimTrajectory(MugTrajectory):
    """A recorded run in the shape of the scene's rollout (what ``scene.evaluate`` reads):
    ``t`` (N,), joints ``x`` and ``v`` (N, 7), commanded acceleration ``a`` (N, 7) (the last
    sample repeats the last command), state-machine ``mode`` (N,), mug bottom centre ``mug``
    (N, 3); ``azimuth`` (N, 2) is NaN (the simulator does not record the grasp azimuth)."""


def as_trajectory(record: SimRecord, dt: float | None = None) -> SimTrajectory:
    """The run sampled every ``dt`` (a multiple of the control period; None: every step),
    always ending with the final state (sample at t = n / rate)."""
    n = record.n_steps
    if dt is None:
        idx = np.arange(n + 1)
    else:
        stride = max(1, round(dt * record.rate))
        idx = np.arange(0, n + 1, stride)
        if idx[-1] != n:
            idx = np.append(idx, n)
    k = np.minimum(idx, n - 1)
    return SimTrajectory(
        t=idx / record.rate,
        x=record.q[idx],
        v=record.qd[idx],
        a=record.qdd_cmd[k],
        mode=record.mode[k],
        mug=record.mug[idx],
        azimuth=np.full((len(idx), 2), np.nan),
    )


_POSES: dict[int, Any] = {}


def _hand_poses(robot: Any, Q: np.ndarray) -> np.ndarray:
    f = _POSES.get(id(robot))
    if f is None:
        f = _POSES[id(robot)] = (robot, jax.jit(jax.vmap(robot.hand_pose)))
    return np.asarray(f[1](np.asarray(Q, dtype=np.float64)))


def grasp_figures(
    robot: Any, Q: np.ndarray, mug: np.ndarray, radius: float = 0.04, height: float = 0.105
) -> dict[str, np.ndarray]:
    """Per sample: ``rim_distance`` (m) from the hand centre to the rim circle,
    ``approach_deg`` angle between the approach axis (hand z) and straight down the mug axis,
    ``closing_deg`` angle between the finger-closing line (hand y, either sign) and the
    radial line through the hand centre. ``Q`` (N, 7), ``mug`` (N, 3) bottom centres."""
    T = _hand_poses(robot, np.atleast_2d(Q))
    p, z, y = T[:, :3, 3], T[:, :3, 2], T[:, :3, 1]
    c = np.atleast_2d(mug) + np.array([0.0, 0.0, height])
    dxy = p[:, :2] - c[:, :2]
    rho = np.linalg.norm(dxy, axis=1)
    rim = np.hypot(rho - radius, p[:, 2] - c[:, 2])
    approach = np.degrees(np.arccos(np.clip(-z[:, 2], -1.0, 1.0)))
    radial = np.zeros_like(p)
    radial[:, :2] = dxy / np.maximum(rho, 1e-12)[:, None]
    closing = np.degrees(np.arccos(np.clip(np.abs(np.sum(y * radial, axis=1)), 0.0, 1.0)))
    return {"rim_distance": rim, "approach_deg": approach, "closing_deg": closing}


def _first_switch(t: np.ndarray, mode: Any) -> float:
    if mode is None:
        return float("nan")
    mode = np.asarray(mode)
    k = np.flatnonzero(np.diff(mode) != 0)
    return float(t[k[0] + 1]) if k.size else float("nan")


def tracking_error(record: SimRecord, kin: Any, robot: Any | None = None) -> dict[str, Any]:
    """Compare the simulated joints with a kinematic rollout (``kin.t``, ``kin.x``, optional
    ``kin.mode``) at the rollout's sample times: ``max_joint`` (rad, over joints and time),
    ``per_joint`` (7,), ``rms_joint``, ``final_joint``; with ``robot`` also ``max_hand`` /
    ``final_hand`` (m) hand-centre position differences and ``t_max_hand``. When both carry
    a state-machine mode: ``switch`` / ``switch_reference`` (s) the first mode change of each
    and ``max_hand_before_switch`` (m) over the samples before the earlier of the two (after
    a switch that happens a few ms apart, the two runs briefly follow different attractors)."""
    t = np.asarray(kin.t, dtype=np.float64)
    X = np.asarray(kin.x, dtype=np.float64)
    idx = np.round(t * record.rate).astype(int)
    keep = idx <= record.n_steps
    idx, X, t = idx[keep], X[keep], t[keep]
    E = record.q[idx] - X
    out: dict[str, Any] = {
        "max_joint": float(np.abs(E).max()),
        "per_joint": np.abs(E).max(axis=0),
        "rms_joint": float(np.sqrt(np.mean(E**2))),
        "final_joint": float(np.abs(E[-1]).max()),
        "samples": len(idx),
    }
    ref_mode = getattr(kin, "mode", None)
    has_modes = ref_mode is not None and np.all(record.mode >= 0)
    if has_modes:
        t_sim = np.arange(record.n_steps) / record.rate
        out["switch"] = _first_switch(t_sim, record.mode)
        out["switch_reference"] = _first_switch(t, np.asarray(ref_mode)[keep])
    if robot is not None:
        Ps = _hand_poses(robot, record.q[idx])[:, :3, 3]
        Pk = _hand_poses(robot, X)[:, :3, 3]
        dp = np.linalg.norm(Ps - Pk, axis=1)
        out["max_hand"] = float(dp.max())
        out["t_max_hand"] = float(t[int(np.argmax(dp))])
        out["final_hand"] = float(dp[-1])
        if has_modes:
            first = np.nanmin([out["switch"], out["switch_reference"], np.inf])
            before = t < first
            out["max_hand_before_switch"] = float(dp[before].max()) if before.any() else 0.0
    return out


def acceleration_tracking(record: SimRecord) -> dict[str, Any]:
    """How well the torque loop realises the commanded acceleration: per joint median and
    99th percentile of ``|qdd_real - qdd_cmd|`` (rad/s^2) and the overall worst."""
    R = np.abs(record.qdd_real - record.qdd_cmd)
    return {
        "median": np.median(R, axis=0),
        "p99": np.quantile(R, 0.99, axis=0),
        "max": float(R.max()) if R.size else 0.0,
    }


def joint_limit_margin(record: SimRecord, lower: np.ndarray, upper: np.ndarray) -> float:
    """Smallest distance (rad) of any recorded joint to its limit (negative: beyond)."""
    return float(np.minimum(record.q - lower, upper - record.q).min())


# Franka Emika Panda joint-space limits (Franka Control Interface documentation, "Robot and
# interface specifications"; the data live in pbds.robots.limits): the values a torque
# controller on the real arm must respect.
PANDA_LIMITS = {
    **{k: _PANDA.numpy(k) for k in ("velocity", "acceleration", "jerk", "torque")},
    "torque_rate": PANDA_TORQUE_RATE,  # Nm/s
}


def hardware_usage(record: SimRecord, limits: dict[str, np.ndarray] | None = None) -> dict:
    """Largest fraction of each Panda limit used over the run (1 = at the limit): measured
    joint velocity, commanded acceleration, its jerk (first difference), motor torque
    (gravity included) and its rate. Per limit ``{"max_ratio", "joint", "t"}``."""
    lim = PANDA_LIMITS if limits is None else limits
    rate = record.rate
    series = {
        "velocity": record.qd,
        "acceleration": record.qdd_cmd,
        "jerk": np.diff(record.qdd_cmd, axis=0) * rate,
        "torque": record.tau_motor,
        "torque_rate": np.diff(record.tau_motor, axis=0) * rate,
    }
    out: dict[str, dict[str, float]] = {}
    for name, X in series.items():
        if len(X) == 0:
            continue
        R = np.abs(X) / lim[name]
        k, j = np.unravel_index(int(np.argmax(R)), R.shape)
        out[name] = {"max_ratio": float(R[k, j]), "joint": int(j) + 1, "t": float(k / rate)}
    return out
