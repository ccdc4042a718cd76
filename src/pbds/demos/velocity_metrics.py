r"""Sec. IV-B: a velocity limit by a velocity-barrier metric vs. by a toggled weight.

A point on the line (M = R, every task map Id_R, uniform weights as in the paper's Id_R
example) is driven by a spring attractor towards x = 5 m under a speed limit of 1 m/s. At
t = 3 s the goal jumps behind the robot to x = -3 m: it has to stop, reverse and settle.

- **Tangent-bundle design** (``pbds.tangent``): attractor + a velocity-barrier task with the
  metric g(v) = exp(a / (b s^b) - a / b), s = 1 - v^2 / vmax^2, weight 1. The policy is
  qdd = sum (1 + Xi^v)(...) / sum (1 + Xi^v)^2 with Xi^v = 1/2 g^-1 g'(v) v, so in continuous
  time the limit holds however hard the attractor pushes (a fixed-step integrator needs
  dt |qdd| small against the remaining margin), but the denominator (the total "mass") grows
  like s^(-2b-2): near the limit *every* acceleration is suppressed, braking included, and
  even at rest the barrier task halves the attractor's acceleration (mass 2 instead of 1).
- **Base PBDS design** (``pbds.Policy``): the same attractor + a limiter task Id_R with the
  identity metric, dissipation F = -c v and a speed-toggled weight pseudometric (0 below
  ``v_on``, ``kappa`` above ``v_full``, C1 in between). Velocity dependence sits in the weight
  (observation O2), which prioritises without changing any task's dynamics: when the goal
  flips, the limiter's braking and the attractor agree and the robot turns quickly. Its limit
  is soft: it holds while kappa c v beats the other tasks' accelerations (the stress row).

Measured (``run``): peak speed, speed and total mass at the switch, time to stop and to reach
-0.5 vmax after the switch, overshoot past the new goal, settling time, the peak speed with a
30x stiffer attractor. ``run(out_dir)`` writes ``velocity_metrics.png``; ``format_table``
renders the numbers. Units: m, s, m/s, m/s^2.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds._pytree import pytree, static
from pbds.files import atomic_path
from pbds.tangent import TangentPolicy, TangentTask, VelocityBarrierMetric
from pbds.tasks.components import LinearDamping, Potential, Weight, smooth_step

__all__ = ["Params", "SpeedToggleWeight", "SpringPotential", "format_table", "policies", "run"]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class Params:
    """Scenario and design parameters (SI units)."""

    vmax: float = 1.0  # speed limit, m/s
    goal_a: float = 5.0  # first goal, m
    goal_b: float = -3.0  # goal after the switch, m
    t_switch: float = 3.0  # s
    duration: float = 25.0  # s
    dt: float = 0.005  # s
    stiffness: float = 1.0  # attractor k, 1/s^2 (Phi = k (x - goal)^2 / 2)
    damping: float = 2.0  # attractor dissipation d, 1/s (critical for k = 1)
    barrier: tuple[float, float] = (1.0, 1.0)  # (a, b) of the velocity barrier
    limiter_gain: float = 4.0  # c of the limiter's dissipation F = -c v, 1/s
    v_on: float = 0.88  # toggle starts, m/s
    v_full: float = 0.99  # toggle fully on, m/s
    kappa: float = 20.0  # weight of the limiter when on
    reverse_speed: float = 0.5  # "reversed" once v <= -reverse_speed * vmax
    settle_tol: float = 0.05  # goal reached: |x - goal| < tol (m) and |v| < tol (m/s)
    stress_factor: float = 30.0  # attractor stiffness multiplier of the stress test


@pytree
class SpringPotential(Potential):
    """Phi(y) = k |y - goal|^2 / 2 with goal and k as data (no recompilation per goal)."""

    goal: Array = None
    k: Array = None
    fn: Any = static(default=None)
    coords: str = static(default="embedding")

    def __init__(self, goal: Any, k: Any) -> None:
        object.__setattr__(self, "goal", jnp.asarray(goal, dtype=jnp.float64).reshape(-1))
        object.__setattr__(self, "k", jnp.asarray(float(k)))
        object.__setattr__(self, "fn", None)
        object.__setattr__(self, "coords", "embedding")

    def __call__(self, y: Array) -> Array:
        return 0.5 * self.k * jnp.sum((y - self.goal) ** 2)


@pytree
class SpeedToggleWeight(Weight):
    """w = kappa * s((|ydot| - v_on) / (v_full - v_on)), s the C1 smoothstep on [0, 1].

    A velocity-dependent weight pseudometric that switches a task on near a speed limit
    (the speed analogue of eq. 13's distance toggle).
    """

    v_on: Array
    v_full: Array
    kappa: Array
    coords: str = static(default="embedding")

    def __call__(self, y: Array, ydot: Array) -> Array:
        s = smooth_step((jnp.linalg.norm(ydot) - self.v_on) / (self.v_full - self.v_on))
        return self.kappa * s * jnp.eye(ydot.shape[-1])


def policies(p: Params, goal: float, stiffness: float | None = None) -> dict[str, Any]:
    """The two designs for one goal: {"tangent": TangentPolicy, "base": pbds.Policy}."""
    R = manifolds.Euclidean(1)
    k = p.stiffness if stiffness is None else stiffness
    attractor = tasks.Task(
        maps.Identity(R),
        potential=SpringPotential([goal], k),
        dissipation=LinearDamping(p.damping),
        weight=1.0,
        name="attractor",
    )
    barrier = TangentTask(
        maps.Identity(R),
        VelocityBarrierMetric(p.vmax, p.barrier),
        weight=1.0,
        name="velocity_barrier",
    )
    limiter = tasks.Task(
        maps.Identity(R),
        dissipation=LinearDamping(p.limiter_gain),
        weight=SpeedToggleWeight(jnp.asarray(p.v_on), jnp.asarray(p.v_full), jnp.asarray(p.kappa)),
        name="speed_limiter",
    )
    return {
        "tangent": TangentPolicy(R, [attractor, barrier]),
        "base": pbds.Policy(R, [attractor, limiter]),
    }


def _switched_rollout(p: Params, design: str, stiffness: float | None = None):
    """(t, x, v) of a run whose goal jumps from goal_a to goal_b at t_switch."""
    first = policies(p, p.goal_a, stiffness)[design]
    second = policies(p, p.goal_b, stiffness)[design]
    n1 = round(p.t_switch / p.dt)
    tr1 = pbds.rollout(first, [0.0], [0.0], (n1 + 1) * p.dt, p.dt)
    x1, v1 = tr1.x[-1], tr1.v[-1]
    tr2 = pbds.rollout(second, x1, v1, p.duration - n1 * p.dt, p.dt)
    x = np.concatenate([tr1.x[:-1, 0], tr2.x[:, 0]])
    v = np.concatenate([tr1.v[:-1, 0], tr2.v[:, 0]])
    t = np.arange(x.size) * p.dt
    return t, x, v


def _crossing(t: np.ndarray, y: np.ndarray, level: float, start: float) -> float:
    """First time >= start at which y falls to ``level`` (linear interpolation), else nan."""
    idx = np.nonzero((t >= start) & (y <= level))[0]
    if idx.size == 0:
        return float("nan")
    k = int(idx[0])
    if k == 0 or t[k - 1] < start:
        return float(t[k])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (y0 - level) / (y0 - y1) * (t[k] - t[k - 1]))


def _settle_time(p: Params, t: np.ndarray, x: np.ndarray, v: np.ndarray) -> float:
    """First time after the switch from which |x - goal_b| and |v| stay below settle_tol."""
    ok = (np.abs(x - p.goal_b) < p.settle_tol) & (np.abs(v) < p.settle_tol) & (t >= p.t_switch)
    bad = np.nonzero(~ok & (t >= p.t_switch))[0]
    if bad.size == 0:
        return float(p.t_switch)
    last_bad = int(bad[-1])
    return float(t[last_bad + 1]) if last_bad + 1 < t.size else float("nan")


def _curves(policy: Any, x: float, speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(total mass, deceleration) at position x for each speed (1-D, chart 0).

    The mass is sum C^T w C (tangent design) or sum J^T W J (base design); the deceleration
    is -qdd, the policy's braking while moving forward.
    """

    def one(s):
        q, qd = jnp.asarray([x]), jnp.reshape(s, (1,))
        P, _ = policy.chart_terms(0, q, qd)
        qdd, _ = policy.chart_acceleration(0, q, qd)
        return P[0, 0], -qdd[0]

    mass, brake = jax.jit(jax.vmap(one))(jnp.asarray(speeds))
    return np.asarray(mass), np.asarray(brake)


def _measure(p: Params, design: str) -> dict[str, Any]:
    t, x, v = _switched_rollout(p, design)
    k_sw = round(p.t_switch / p.dt)
    back = np.sign(x[k_sw] - p.goal_b) or 1.0  # +1: the new goal lies in the -x direction
    ahead = back * v  # velocity along the direction of travel before the switch
    t_stop = _crossing(t, ahead, 0.0, p.t_switch) - p.t_switch
    t_rev = _crossing(t, ahead, -p.reverse_speed * p.vmax, p.t_switch) - p.t_switch
    t_goal = _settle_time(p, t, x, v) - p.t_switch
    after = policies(p, p.goal_b)[design]
    _, _, vs = _switched_rollout(p, design, p.stiffness * p.stress_factor)
    mass, brake = _curves(after, 0.0, _SPEEDS * p.vmax)
    m_sw, _ = _curves(after, float(x[k_sw]), np.array([v[k_sw]]))
    past = -back * (x - p.goal_b)
    return {
        "t": t,
        "x": x,
        "v": v,
        "peak_speed": float(np.max(np.abs(v))),
        "speed_at_switch": float(abs(v[k_sw])),
        "time_to_stop": t_stop,
        "time_to_reverse": t_rev,
        "time_to_goal": t_goal,
        "final_error": float(abs(x[-1] - p.goal_b)),
        "overshoot": float(max(0.0, np.max(past[k_sw:]))),
        "mass_at_switch": float(m_sw[0]),
        "mass": mass,
        "brake": brake,
        "stress_peak_speed": float(np.max(np.abs(vs))),
    }


_SPEEDS = np.linspace(0.0, 0.995, 200)


def run(
    out_dir: str | Path | None = None, params: Params | None = None, figure: bool = True
) -> dict[str, Any]:
    """Run both designs, write ``velocity_metrics.png`` into ``out_dir`` and return the numbers.

    The result has ``rows`` (label, value) for the table, ``files``, and per design
    (``"tangent"``, ``"base"``) the traces and figures: peak_speed, speed_at_switch,
    time_to_stop, time_to_reverse, time_to_goal (s after the switch), final_error,
    mass_at_switch, stress_peak_speed (attractor ``stress_factor`` times stiffer).
    """
    p = Params() if params is None else params
    res: dict[str, Any] = {"params": dataclasses.asdict(p)}
    for design in ("tangent", "base"):
        res[design] = _measure(p, design)
    rows = []
    labels = {"tangent": "velocity-barrier metric (TB)", "base": "toggled weight (base PBDS)"}
    fmt = [
        ("peak_speed", "peak speed [m/s]", "{:.4f}"),
        ("speed_at_switch", "speed at goal switch [m/s]", "{:.4f}"),
        ("mass_at_switch", "total mass sum C^T w C (base: J) at switch [-]", "{:.3g}"),
        ("time_to_stop", "time to stop after switch [s]", "{:.3f}"),
        ("time_to_reverse", f"time to reach -{p.reverse_speed:g} vmax [s]", "{:.3f}"),
        ("overshoot", "overshoot past the new goal [m]", "{:.3f}"),
        ("time_to_goal", "time to settle at new goal [s]", "{:.3f}"),
        ("final_error", f"distance to goal at t = {p.duration:g} s [m]", "{:.2e}"),
        ("stress_peak_speed", f"peak speed, attractor x{p.stress_factor:g} [m/s]", "{:.4f}"),
    ]
    for key, label, f in fmt:
        for design in ("tangent", "base"):
            rows.append((f"{labels[design]}: {label}", f.format(res[design][key])))
    rows.insert(0, ("speed limit vmax [m/s]", f"{p.vmax:g}"))
    res["rows"] = rows
    res["files"] = []
    if figure and out_dir is not None:
        res["files"].append(str(_figure(p, res, Path(out_dir))))
    return res


def format_table(result: dict[str, Any]) -> str:
    """The measured numbers as an aligned two-column table."""
    rows = result.get("rows", [])
    width = max((len(k) for k, _ in rows), default=0)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)


def _figure(p: Params, res: dict[str, Any], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"tangent": "#d62728", "base": "#1f77b4"}
    names = {
        "tangent": "velocity-barrier metric (tangent bundle)",
        "base": "toggled weight (base PBDS)",
    }
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax_v, ax_x, ax_m, ax_b = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    for d in ("tangent", "base"):
        r = res[d]
        ax_v.plot(r["t"], r["v"], color=colors[d], label=names[d])
        ax_x.plot(r["t"], r["x"], color=colors[d], label=names[d])
        ax_m.semilogy(_SPEEDS * p.vmax, r["mass"], color=colors[d], label=names[d])
        ax_b.plot(_SPEEDS * p.vmax, r["brake"], color=colors[d], label=names[d])
        for key, mk in (("time_to_stop", "o"), ("time_to_reverse", "s")):
            tt = r[key]
            if np.isfinite(tt):
                level = 0.0 if key == "time_to_stop" else -p.reverse_speed * p.vmax
                sign = np.sign(r["v"][round(p.t_switch / p.dt)]) or 1.0
                ax_v.plot(p.t_switch + tt, sign * level, mk, color=colors[d], ms=6)
    for ax in (ax_v, ax_x):
        ax.axvline(p.t_switch, color="k", ls=":", lw=1)
        ax.set_xlabel("time t [s]")
    for s in (p.vmax, -p.vmax):
        ax_v.axhline(s, color="k", ls="--", lw=1)
    ax_v.text(0.2, p.vmax * 1.03, "speed limit", fontsize=8)
    ax_v.set_ylabel("velocity v [m/s]")
    ax_v.set_title(
        "velocity (goal flips at the dotted line; o stopped, s at -0.5 vmax)", fontsize=10
    )
    ax_x.axhline(p.goal_a, color="g", ls="--", lw=1)
    ax_x.axhline(p.goal_b, color="g", ls="--", lw=1)
    ax_x.set_ylabel("position x [m]")
    ax_x.set_title("position (dashed: goals)")
    ax_m.set_xlabel("speed |v| [m/s]")
    ax_m.set_ylabel(r"total mass $\sum C^T w\, C$ (base: $\sum J^T W J$) [-]")
    ax_m.set_title("policy mass vs. speed")
    ax_b.set_xlabel("speed v [m/s]")
    ax_b.set_ylabel("deceleration [m/s^2]")
    ax_b.set_title(f"braking with the goal {abs(p.goal_b):g} m behind")
    ax_b.axhline(0.0, color="k", lw=0.5)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    handles, labels = ax_v.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=9, frameon=False)
    fig.suptitle("Sec. IV-B: velocity limit by a velocity-dependent metric vs. a toggled weight")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    path = out / "velocity_metrics.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path


def main() -> None:  # pragma: no cover - convenience entry point
    import sys

    out = sys.argv[1] if len(sys.argv) > 1 else "out/velocity-metrics"
    res = run(out)
    print(format_table(res))
    for f in res["files"]:
        print(f"wrote {f}")


if __name__ == "__main__":  # pragma: no cover
    main()
