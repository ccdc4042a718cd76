"""The Panda mug scene under perturbations (the arm part of the robustness suite).

Three perturbation classes of ``pbds.scenes.mug_grasp`` (custom placements, the scene's own
policy, state machine and closed-loop RK4 rollout at its control period), drawn from a seeded
generator (``numpy.random.default_rng([seed, class id, index])``):

- ``random_start``: start configurations uniform inside the joint limits (strictly: at least
  ``CONFIG["joint_margin"]`` from each limit), collision-free with at least
  ``CONFIG["start_clearance"]`` to the table, the boxes and the mug and between links
  (rejection sampling), at rest; the mug fixed at scenario 1's place (0.5, 0.5, 0);
- ``placement``: the mug at rest at a random place on the table within the arm's reach
  (distance 0.3-0.75 m from the base, in the table's quadrant) with its footprint at least
  ``CONFIG["mug_box_gap"]`` from every box; the default start (mid-range joints);
- ``moving``: the mug sliding on the table along a straight line (0.1-0.5 m, in a random
  direction, both ends such places and the path clear of the boxes) with the logistic time
  warp of the scene file, a peak speed drawn uniformly in 0.05..``CONFIG["max_mug_speed"]``
  (0.3 m/s), starting at t = 0.2 s and lasting at most ``CONFIG["slide_time"]`` (5 s, so
  that the mug is at rest before the end); the default start.

All scenes share one structure, so they run in one compiled, ``vmap``ped rollout (``duration``
15 s at the scene's dt = 0.01 s). Counted per class: non-finite runs; runs with any sample with
obstacle clearance <= 0 (table, boxes, mug: ``scene.evaluate``'s exact geometry of our
spheres), self clearance <= 0, or joint margin <= 0; the largest joint speed against the
Panda's rated joint velocity limits (``VELOCITY_LIMITS``, Franka datasheet: the stated speed
bound; the policy itself does not know them); the largest hand speed; and the grasp success
of ``scene.evaluate`` with the failure reason of each unsuccessful run.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds._pytree import stack
from pbds.errors import ConstraintViolationError
from pbds.scenes import mug_grasp
from pbds.scenes.mug_core import MugState
from pbds.scenes.mug_grasp import SUCCESS, MugTrajectory
from pbds.scenes.mug_motion import SplineMug

__all__ = [
    "CLASSES",
    "CONFIG",
    "VELOCITY_LIMITS",
    "PandaCase",
    "format_table",
    "generate",
    "run",
    "summarize",
]

CLASSES = ("random_start", "placement", "moving")
CONFIG: dict[str, Any] = {
    "per_class": (12, 10, 10),
    "duration": 15.0,
    "rest_speed": 0.05,
    "joint_margin": 0.05,
    "start_clearance": 0.005,
    "mug_box_gap": 0.03,
    "reach": (0.3, 0.75),
    "max_mug_speed": 0.3,
    "min_mug_speed": 0.05,
    "slide_time": 5.0,
}
VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""Rated joint velocity limits of the Franka Panda [rad/s] (datasheet)."""
HAND_SPEED_LIMIT = 1.7
"""Rated Cartesian speed limit of the Panda's end effector [m/s] (datasheet)."""
SCENARIO_1_MUG = np.array([0.5, 0.5, 0.0])
NOTES = (
    "In collision: any sample with clearance <= 0 between a moving collision sphere and the "
    "table, a box or the open mug (exact geometry of `scene.evaluate`), or between link "
    "spheres. Joint limit reached: joint margin <= 0. Speed: the largest |qd_i| over the run "
    "divided by the Panda's rated joint velocity (2.175 rad/s joints 1-4, 2.61 rad/s joints "
    "5-7; the policy has no velocity-limit task, so this is a measured figure, not a "
    "guarantee); hand speed by finite differences of the hand centre. Grasp success: "
    "`scene.evaluate` (rim within 5 mm, approach and closing angles within 10 degrees at the "
    "end, all clearances and margins > 0)."
)


class PandaCase:
    """One perturbed scene: class, name, the mug motion, start state and the scene object."""

    def __init__(self, cls: str, name: str, mug: SplineMug, q0: np.ndarray, info: dict):
        self.cls, self.name, self.mug, self.q0, self.info = cls, name, mug, q0, info
        self.scene = mug_grasp(mug_position=mug, duration=CONFIG["duration"], q0=q0)


def _box_footprint_gap(p: np.ndarray, boxes: Sequence[Any], radius: float, height: float) -> float:
    """Smallest distance from the mug's axis (5 points, bottom to top) to any box, minus the
    mug radius (> 0: the mug stands clear)."""
    pts = p + np.linspace(0.0, height, 5)[:, None] * np.array([0.0, 0.0, 1.0])
    gap = np.inf
    for name, c, R, h in boxes:
        if name == "table":
            continue
        d = [float(geometry.box_distance(jnp.asarray(x), c, R, h)) for x in pts]
        gap = min(gap, min(d) - radius)
    return gap


def _place(rng: np.random.Generator, template: Any) -> np.ndarray:
    lo, hi = CONFIG["reach"]
    for _ in range(1000):
        r = rng.uniform(lo, hi)
        a = rng.uniform(0.0, np.pi / 2)
        p = np.array([r * np.cos(a), r * np.sin(a), 0.0])
        if min(p[0], p[1]) < template.mug_radius + 0.05:  # on the table, away from its edges
            continue
        gap = _box_footprint_gap(p, template.obstacle_boxes, template.mug_radius, 0.105)
        if gap > CONFIG["mug_box_gap"]:
            return p
    raise RuntimeError("no free mug placement found")


def _segment_clear(p1, p2, template) -> bool:
    for s in np.linspace(0.0, 1.0, 11):
        p = p1 + s * (p2 - p1)
        if _box_footprint_gap(p, template.obstacle_boxes, template.mug_radius, 0.105) <= 0.01:
            return False
    return True


def _sliding_mug(p1: np.ndarray, p2: np.ndarray, peak: float, t_start: float = 0.2) -> SplineMug:
    """p1 -> p2 along a line, s(t) the logistic warp from t_start: peak speed ``peak``."""
    eps = 0.01
    L = float(np.linalg.norm(p2 - p1))
    # s' peaks at k / 4 with k = 2 log((1 - eps) / eps) / T (s from 0 to 1 over T)
    T = 2.0 * np.log((1 - eps) / eps) * L / (4.0 * peak)
    return SplineMug.warped((0.0, 1.0), p1, p2 - p1, p2, (t_start, t_start + T), (0.0, 1.0), eps)


def _free_start(rng: np.random.Generator, template: Any, fig_fn) -> np.ndarray:
    lo, hi = template.robot.joint_limits
    m = CONFIG["joint_margin"]
    need = CONFIG["start_clearance"]
    p = jnp.asarray(SCENARIO_1_MUG)[None]
    for _ in range(200):
        Q = rng.uniform(lo + m, hi - m, size=(64, 7))
        f = fig_fn(jnp.asarray(Q), jnp.broadcast_to(p, (64, 3)))
        ok = (np.asarray(f["obstacle_clearance"]) > need) & (np.asarray(f["self_clearance"]) > need)
        if ok.any():
            return Q[int(np.argmax(ok))]
    raise RuntimeError("no collision-free start found")


def generate(seed: int = 0, per_class: Sequence[int] | None = None) -> list[PandaCase]:
    """The perturbed scenes (class order of ``CLASSES``)."""
    per = tuple(per_class or CONFIG["per_class"])
    template = mug_grasp(1)
    fig_fn = template._core.figures
    default_q0 = template.q0
    cases: list[PandaCase] = []
    for ci, cls in enumerate(CLASSES):
        for i in range(per[ci]):
            rng = np.random.default_rng([int(seed), ci, i])
            name = f"{cls}-{seed}-{i}"
            for _ in range(200):
                if cls == "random_start":
                    q0 = _free_start(rng, template, fig_fn)
                    mug, info = SplineMug.fixed(SCENARIO_1_MUG), {"mug": SCENARIO_1_MUG.tolist()}
                elif cls == "placement":
                    p = _place(rng, template)
                    q0, mug, info = default_q0, SplineMug.fixed(p), {"mug": p.tolist()}
                else:
                    # the slide lasts at most ``slide_time``, so the mug is at rest well
                    # before the end and the grasp can follow: length <= peak T / 2.3
                    peak = rng.uniform(CONFIG["min_mug_speed"], CONFIG["max_mug_speed"])
                    p1 = _place(rng, template)
                    a = rng.uniform(0.0, 2.0 * np.pi)
                    longest = peak * CONFIG["slide_time"] / (0.5 * np.log(99.0))
                    length = rng.uniform(0.1, 0.5) if longest > 0.5 else min(0.5, longest)
                    p2 = p1 + length * np.array([np.cos(a), np.sin(a), 0.0])
                    r2 = np.linalg.norm(p2[:2])
                    lo_r, hi_r = CONFIG["reach"]
                    on = lo_r < r2 < hi_r and min(p2[0], p2[1]) > template.mug_radius + 0.05
                    if not (on and _segment_clear(p1, p2, template)):
                        continue
                    q0, mug = default_q0, _sliding_mug(p1, p2, peak)
                    info = {"from": p1.tolist(), "to": p2.tolist(), "peak_speed": float(peak)}
                try:
                    cases.append(PandaCase(cls, name, mug, q0, info))
                    break
                except ConstraintViolationError:  # the mug placed onto the arm: draw again
                    continue
            else:
                raise RuntimeError(f"could not draw {name}")
    return cases


def rollout_cases(cases: Sequence[PandaCase]) -> tuple[dict[str, np.ndarray], float]:
    """Every case's closed loop in one vmapped, compiled rollout: (arrays (B, N, ...), s)."""
    core = cases[0].scene._core
    if any(c.scene._core is not core for c in cases):
        raise ValueError("all cases must share the scene structure (design and obstacles)")
    dt = cases[0].scene.dt
    n = max(1, round(CONFIG["duration"] / dt))
    # the scene's own closed loop (state machine + RK4 per control period), vmapped over
    # mug motions, starts and initial states (the scene's rollout_fn is jitted on its own)
    one = functools.partial(core._rollout, n=n)
    fn = jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, None)))
    mugs = stack([c.mug for c in cases])
    q0 = jnp.asarray(np.stack([c.q0 for c in cases]))
    qd0 = jnp.zeros_like(q0)
    st0 = MugState(jnp.asarray(np.stack([np.asarray(c.scene.initial_state.data) for c in cases])))
    t0 = time.perf_counter()
    outs = jax.block_until_ready(fn(mugs, q0, qd0, st0, dt))
    elapsed = time.perf_counter() - t0
    keys = ("q", "qd", "a", "mode", "mug", "azimuth")
    return {k: np.asarray(o) for k, o in zip(keys, outs, strict=True)}, elapsed


def _failure(res: dict[str, Any], mode_end: int) -> str:
    if not res["finite"]:
        return "non-finite"
    if res["min_obstacle_clearance"] <= 0 or res["min_self_clearance"] <= 0:
        return "collision"
    if res["min_joint_margin"] <= 0:
        return "joint limit"
    if mode_end != 1:
        return "never switched to grasp mode (above-mug goal not reached and aligned)"
    if res["rim_distance"] > SUCCESS["rim_distance"]:
        return "grasp mode, rim not reached in time"
    return "grasp mode, approach or closing angle off"


def evaluate_case(case: PandaCase, out: dict[str, np.ndarray], j: int) -> dict[str, Any]:
    """The record of lane j of ``rollout_cases``' output."""
    sc = case.scene
    n = out["q"].shape[1]
    t = np.arange(n) * sc.dt
    traj = MugTrajectory(
        t, out["q"][j], out["qd"][j], out["a"][j], out["mode"][j].astype(np.int64),
        out["mug"][j], out["azimuth"][j],
    )  # fmt: skip
    res = sc.evaluate(traj)
    finite = bool(np.all(np.isfinite(traj.x)) and np.all(np.isfinite(traj.v)))
    ratio = np.abs(traj.v) / VELOCITY_LIMITS
    hand = sc.evaluate_states(traj.x, t)["hand"]
    hand_speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) / sc.dt
    mode_end = int(traj.mode[-1])
    rec = {
        "name": case.name,
        "cls": case.cls,
        "info": case.info,
        "finite": finite,
        "min_obstacle_clearance": res["min_obstacle_clearance"],
        "min_box_clearance": res["min_box_clearance"],
        "min_mug_clearance": res["min_mug_clearance"],
        "min_self_clearance": res["min_self_clearance"],
        "min_joint_margin": res["min_joint_margin"],
        "max_joint_speed": float(np.max(np.abs(traj.v))) if finite else float("nan"),
        "max_speed_ratio": float(np.max(ratio)) if finite else float("nan"),
        "max_hand_speed": float(np.max(hand_speed)) if finite else float("nan"),
        "rim_distance": res["rim_distance"],
        "approach_angle_deg": res["approach_angle_deg"],
        "closing_angle_deg": res["closing_angle_deg"],
        "grasp_time": res["grasp_time"],
        "success": res["success"],
        "mode_end": mode_end,
    }
    rec["inside"] = bool(res["min_obstacle_clearance"] <= 0 or res["min_self_clearance"] <= 0)
    rec["joint_limit"] = bool(res["min_joint_margin"] <= 0)
    rec["over_bound"] = bool(finite and rec["max_speed_ratio"] >= 1.0)
    rec["failure"] = None if res["success"] else _failure(res, mode_end)
    final_speed = float(np.linalg.norm(traj.v[-1])) if finite else float("nan")
    rec["final_joint_speed"] = final_speed
    rec["goal_or_rest"] = bool(res["success"] or (finite and final_speed < CONFIG["rest_speed"]))
    return rec


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    def worst(key, fn):
        vals = [r[key] for r in records if np.isfinite(r[key])]
        return float(fn(vals)) if vals else float("nan")

    fails: dict[str, int] = {}
    for r in records:
        if r["failure"]:
            fails[r["failure"]] = fails.get(r["failure"], 0) + 1
    return {
        "n": len(records),
        "nonfinite": sum(not r["finite"] for r in records),
        "inside": sum(r["inside"] for r in records),
        "joint_limit": sum(r["joint_limit"] for r in records),
        "over_bound": sum(r["over_bound"] for r in records),
        "min_obstacle_clearance": worst("min_obstacle_clearance", min),
        "min_self_clearance": worst("min_self_clearance", min),
        "min_joint_margin": worst("min_joint_margin", min),
        "max_speed_ratio": worst("max_speed_ratio", max),
        "max_hand_speed": worst("max_hand_speed", max),
        "success": sum(r["success"] for r in records),
        "goal_or_rest": sum(r["goal_or_rest"] for r in records),
        "failures": fails,
    }


def run(seed: int = 0, per_class: Sequence[int] | None = None) -> dict[str, Any]:
    """Generate, roll out (one vmapped call) and count. Returns ``summary[class]`` (and
    ``"all"``), ``records``, ``cases``, ``timing``."""
    t0 = time.perf_counter()
    cases = generate(seed, per_class)
    t_gen = time.perf_counter() - t0
    out, t_roll = rollout_cases(cases)
    t1 = time.perf_counter()
    records = [evaluate_case(c, out, j) for j, c in enumerate(cases)]
    t_eval = time.perf_counter() - t1
    summary = {c: summarize([r for r in records if r["cls"] == c]) for c in CLASSES}
    summary["all"] = summarize(records)
    return {
        "cases": cases,
        "seed": int(seed),
        "n_cases": len(cases),
        "duration": CONFIG["duration"],
        "summary": summary,
        "records": records,
        "timing": {"generate": t_gen, "rollout": t_roll, "evaluate": t_eval},
    }


def format_table(result: dict[str, Any]) -> str:
    """The per-class table of the Panda part as markdown."""
    s = result["summary"]
    lines = [
        f"**Panda mug scene under perturbations** ({result['n_cases']} scenes, seed "
        f"{result['seed']}, {result['duration']:g} s each at dt = 0.01 s in one vmapped "
        f"rollout, {result['timing']['rollout']:.0f} s including compilation)",
        "",
        "| class | scenes | NaN/inf | in collision | joint limit reached | min clearance (m)"
        " | min joint margin (rad) | max joint speed / rated | max hand speed (m/s)"
        " | grasp success | grasp or rest |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in [*CLASSES, "all"]:
        r = s[c]
        clr = min(r["min_obstacle_clearance"], r["min_self_clearance"])
        cells = [
            c,
            str(r["n"]),
            str(r["nonfinite"]),
            str(r["inside"]),
            str(r["joint_limit"]),
            f"{clr:.3g}",
            f"{r['min_joint_margin']:.3g}",
            f"{r['max_speed_ratio']:.2f}",
            f"{r['max_hand_speed']:.2f}",
            f"{r['success']} / {r['n']}",
            f"{r['goal_or_rest']} / {r['n']}",
        ]
        if c == "all":
            cells = [f"**{x}**" for x in cells]
        lines.append("| " + " | ".join(cells) + " |")
    fails = s["all"]["failures"]
    if fails:
        lines += ["", "Unsuccessful grasps: " + "; ".join(f"{k}: {v}" for k, v in fails.items())]
    lines += [
        "",
        f"Rest: final joint speed |qd| < {CONFIG['rest_speed']:g} rad/s (a run that does not"
        " grasp has come to rest, not wandered off).",
    ]
    return "\n".join(lines)
