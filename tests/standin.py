"""A stand-in for a mug scene in the tests: same interface, a joint-space PD attractor.

Used by the unit tests of the control loop (tracking, friction, recording) without the cost
of the full PBDS mug policy, and to build the obstacle layout of ``scenes/mug_grasp.md``
independently of :mod:`pbds.scenes` (a cross-check of ``scene.obstacle_boxes``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

INCH, FOOT = 0.0254, 0.3048


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def mug_scene_boxes() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Table and the six boxes of ``scenes/mug_grasp.md`` as (name, centre, R, half extents)."""
    table_size = np.array([9.0, 12.0, 1.0]) * FOOT
    table = ("table", np.array([0.0, 0.0, -FOOT]) + table_size / 2, np.eye(3), table_size / 2)
    small = np.array([5.25, 10.5, 5.0]) * INCH
    large = np.array([10.75, 10.5, 5.0]) * INCH
    h, w = 5.0 * INCH, 10.5 * INCH
    boxes = [
        ("box1", (0.2, 0.5, h / 2), _rz(np.pi / 4), small),
        ("box2", (0.2, 0.5, 3 * h / 2), _rz(-np.pi / 8), small),
        ("box3", (0.5, 0.2, w / 2), _rz(-np.pi / 10) @ _rx(np.pi / 2), small),
        ("box4", (0.6, 0.7, w / 2), _rz(-np.pi / 3) @ _rx(np.pi / 2), small),
        ("box5", (0.8, 0.4, h / 2), _rz(2 * np.pi / 10), large),
        ("box6", (0.8, 0.4, 3 * h / 2), _rz(np.pi / 10), large),
    ]
    return [table] + [(n, np.asarray(c, float), R, s / 2) for n, c, R, s in boxes]


@dataclasses.dataclass
class StandInTrajectory:
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray


class PDScene:
    """``qdd = -kp (q - q_goal) - kd qd`` (+ a small time-varying term to exercise ``t``);
    the state counts policy calls, to check the loop threads it through."""

    mug_radius = 0.04
    mug_height = 0.105

    def __init__(
        self,
        q_goal: Any = None,
        *,
        duration: float = 2.0,
        dt: float = 0.01,
        kp: float = 20.0,
        kd: float = 9.0,
        mug: Any = (0.5, 0.5, 0.0),
    ) -> None:
        from pbds.robots import Panda

        self.robot = Panda()
        lo, hi = self.robot.joint_limits
        self.q0 = (lo + hi) / 2
        self.qd0 = np.zeros(7)
        self.q_goal = (
            self.q0 + np.array([0.4, 0.3, -0.3, 0.4, 0.3, -0.3, 0.5])
            if q_goal is None
            else np.asarray(q_goal, float)
        )
        self.duration, self.dt = float(duration), float(dt)
        self.kp, self.kd = float(kp), float(kd)
        self._mug = np.asarray(mug, float)
        self.obstacle_boxes = mug_scene_boxes()
        self.initial_state = jnp.zeros((), dtype=jnp.int64)
        goal, kp_, kd_ = jnp.asarray(self.q_goal), self.kp, self.kd

        def accel(q, qd, t, state):
            wobble = 0.5 * jnp.sin(3.0 * t) * jnp.ones(7)
            return -kp_ * (q - goal) - kd_ * qd + wobble, state + 1

        self.acceleration = jax.jit(accel)

    def mug_position(self, t: float) -> np.ndarray:
        return self._mug.copy()

    def rollout(self) -> StandInTrajectory:
        """RK4 at ``dt`` (N = round(duration / dt) samples, the first the initial state)."""
        n = round(self.duration / self.dt)
        h = self.dt

        def f(y, t):
            q, qd = y[:7], y[7:]
            a, _ = self.acceleration(q, qd, t, self.initial_state)
            return jnp.concatenate([qd, a])

        def step(y, t):
            k1 = f(y, t)
            k2 = f(y + h / 2 * k1, t + h / 2)
            k3 = f(y + h / 2 * k2, t + h / 2)
            k4 = f(y + h * k3, t + h)
            return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), y

        ts = jnp.arange(n) * h
        _, ys = jax.lax.scan(step, jnp.concatenate([self.q0, self.qd0]), ts)
        ys = np.asarray(ys)
        return StandInTrajectory(t=np.asarray(ts), x=ys[:, :7], v=ys[:, 7:])
