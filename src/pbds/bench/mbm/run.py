"""The ``pbds bench mbm`` runner: every requested problem through each controller, judged on
the meshes, written as trajectories, ``summary.json`` and ``summary.md``.

Per controller and problem (``Settings``: duration 10 s, dt 0.01 s):

1. the grasped object: the one nearest the hand centre at the goal (:class:`MeshJudge`);
2. ``controller.rollout(q_start, world, q_goal, duration, dt, allowed)`` (protocol in
   :mod:`pbds.bench.mbm.controllers`), from rest;
3. the trajectory written at once as ``OUT/<scenario>_<NNNN>.npz`` (baselines:
   ``OUT/<controller>/<scenario>_<NNNN>.npz``): ``t`` (N,) and ``q`` (N, 7) sampled at dt from
   the start, the samples actually executed (a diverged run up to its last finite sample, a
   refused start as its one sample), with ``qd``, ``q_goal`` and ``status``;
4. judged: collisions on the meshes at every 5th sample (:mod:`pbds.bench.mbm.judge`), and
   classified.

Outcome of a run (exactly one): ``success`` (final ``|q - q_goal|_inf`` < 0.05 rad and no
collision), ``collision`` (a judged collision, at the goal or not), ``diverged`` (NaN or a
``pbds.DivergenceError``), ``stuck`` (at rest away from the goal: final ``|qd|_inf`` <
0.02 rad/s), ``unfinished`` (still moving at the end), ``refused`` (the controller's own
model put the start inside a constraint) or ``ill_posed``. Figures per scenario: the counts,
the median time to goal (the first sample after which the error stays below the tolerance,
over the successes), joint-speed use (``max_t max_j |qd_j| / rated_j`` per run, rated the
Panda's published joint speeds; median and max over runs), the controller's compile time and
its per-call time (rollout wall time / (4 RK4 stages x steps), median over runs). Each record
in ``summary.json`` also has the final joint error, the final speed, the hand-centre distance
to its goal position (``hand_error``, m) and whether the goal lies outside the robot's joint
limits (``goal_outside_limits``: 3 of the 350 goals of problems 1-50 put joint 4 up to
0.087 rad above the Panda's -0.0698).
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pbds import progress
from pbds.bench._json import jsonable
from pbds.bench.mbm.judge import MeshJudge
from pbds.bench.mbm.loader import SCENARIOS, Problem, ProblemSet
from pbds.files import atomic_path, check_output_file

__all__ = [
    "OUTCOMES",
    "RATED_SPEED",
    "Settings",
    "evaluate",
    "format_tables",
    "output_files",
    "run",
]

RATED_SPEED = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""The Panda's published joint speed limits (rad/s)."""
OUTCOMES = ("success", "collision", "diverged", "stuck", "unfinished", "refused", "ill_posed")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Rollout and judging settings of a run (module docstring)."""

    duration: float = 10.0
    dt: float = 0.01
    goal_tolerance: float = 0.05
    rest_speed: float = 0.02
    finger_opening: float = 0.04
    judge_tolerance: float = 1e-3
    judge_stride: int = 5


def output_files(out: Path, selection: Sequence[tuple[str, int]], names: Sequence[str]):
    """Every file a run writes: (per controller name, the npz of each problem), then
    ``summary.json`` and ``summary.md``. The first controller writes into ``out``, the
    others into ``out/<name>``."""
    files = {}
    for k, name in enumerate(names):
        folder = out if k == 0 else out / name
        files[name] = [folder / f"{s}_{i:04d}.npz" for s, i in selection]
    return files, out / "summary.json", out / "summary.md"


def _time_to_goal(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    """The first time after which err stays below tol (NaN if the last sample is not)."""
    inside = err < tol
    if not inside.size or not inside[-1]:
        return float("nan")
    outside = np.flatnonzero(~inside)
    return float(t[outside[-1] + 1] if outside.size else t[0])


def evaluate(problem: Problem, rollout: Any, verdict: Any, settings: Settings) -> dict:
    """The record of one run: outcome (module docstring) and figures."""
    q, qd, t = rollout.q, rollout.qd, rollout.t
    err = np.max(np.abs(q - problem.q_goal), axis=1)
    final_err = float(err[-1])
    final_speed = float(np.max(np.abs(qd[-1])))
    at_goal = final_err < settings.goal_tolerance
    if rollout.status == "start_refused":
        outcome = "refused"
    elif verdict.collided:
        outcome = "collision"
    elif rollout.status in ("diverged", "ill_posed"):
        outcome = rollout.status
    elif at_goal:
        outcome = "success"
    elif final_speed < settings.rest_speed:
        outcome = "stuck"
    else:
        outcome = "unfinished"
    steps = max(len(t) - 1, 1)
    return {
        "problem": problem.name,
        "scenario": problem.scenario,
        "index": problem.index,
        "outcome": outcome,
        "success": outcome == "success",
        "collided": verdict.collided,
        "collision": verdict.describe() if verdict.collided else "",
        "max_depth_mm": 1e3 * verdict.max_depth,
        "status": rollout.status,
        "message": rollout.message,
        "final_error": final_err,
        "final_speed": final_speed,
        "time_to_goal": _time_to_goal(t, err, settings.goal_tolerance),
        "speed_use": float(np.max(np.abs(qd) / RATED_SPEED)) if len(qd) else float("nan"),
        "samples": len(t),
        "rollout_s": rollout.seconds,
        "per_call_us": 1e6 * rollout.seconds / (4 * steps) if rollout.seconds else float("nan"),
        "allowed": verdict.allowed,
    } | dict(rollout.info)


def _aggregate(records: list[dict]) -> dict:
    def med(key: str, rows: list[dict]) -> float:  # a refused start has no plan figures
        v = [r[key] for r in rows if np.isfinite(r.get(key, np.nan))]
        return float(np.median(v)) if v else float("nan")

    out: dict[str, Any] = {"problems": len(records)}
    out.update({k: sum(r["outcome"] == k for r in records) for k in OUTCOMES})
    out["collided"] = sum(r["collided"] for r in records)
    out["goal_outside_limits"] = sum(r.get("goal_outside_limits", False) for r in records)
    out["time_to_goal_median"] = med("time_to_goal", records)
    out["speed_use_median"] = med("speed_use", records)
    out["speed_use_max"] = max((r["speed_use"] for r in records), default=float("nan"))
    out["per_call_us_median"] = med("per_call_us", records)
    if any("planning_s" in r for r in records):
        plan_s = [r["planning_s"] for r in records if np.isfinite(r.get("planning_s", np.nan))]
        out["planning_s_median"] = float(np.median(plan_s)) if plan_s else float("nan")
        out["planning_s_p95"] = float(np.percentile(plan_s, 95)) if plan_s else float("nan")
        out["plan_failed"] = sum(r.get("plan_status") == "failed" for r in records)
        out["replans"] = int(sum(r.get("replans", 0) for r in records))
        out["path_length_median"] = med("path_length", records)
    return out


def _write_npz(path: Path, problem: Problem, rollout: Any) -> None:
    with atomic_path(path) as tmp:
        np.savez(
            tmp,
            t=rollout.t,
            q=rollout.q,
            qd=rollout.qd,
            q_start=problem.q_start,
            q_goal=problem.q_goal,
            status=np.asarray(rollout.status),
        )


def run(
    problems: ProblemSet,
    selection: Sequence[tuple[str, int]],
    out: str | Path,
    controllers: Sequence[str] = ("pbds",),
    settings: Settings | None = None,
    robot: Any = None,
    make_controller: Callable[[Any, str], Any] | None = None,
    command: str = "",
) -> dict:
    """Run ``selection`` ((scenario, index) pairs of ``problems``) through each controller
    (names for ``make_controller(robot, name)``, default
    :func:`pbds.bench.mbm.controllers.make_controller`; robot default
    :func:`~pbds.bench.mbm.controllers.open_hand_panda` at the judge's finger opening) and
    write the files of :func:`output_files`. Returns the summary (also in summary.json)."""
    from pbds.bench.mbm import controllers as ctl

    S = settings or Settings()
    out = Path(out)
    make = make_controller or ctl.make_controller
    robot = ctl.open_hand_panda(S.finger_opening) if robot is None else robot
    files, summary_json, summary_md = output_files(out, selection, list(controllers))
    for p in [*(f for fs in files.values() for f in fs), summary_json, summary_md]:
        check_output_file(p)
    lo, hi = (np.asarray(a) for a in robot.joint_limits)
    judge = MeshJudge(S.finger_opening, S.judge_tolerance, S.judge_stride)
    loaded = [problems.load(s, i) for s, i in selection]
    for p in loaded:
        over = np.maximum(lo - p.q_goal, p.q_goal - hi)
        if np.any(over > 0):
            j = int(np.argmax(over))
            warnings.warn(
                f"{p.name}: the goal is outside the robot's joint limits (joint {j + 1} by "
                f"{over[j]:.3g} rad); it runs and counts (goal_outside_limits in summary.json)",
                stacklevel=2,
            )
    grasped = [judge.grasped_object(p.world, p.q_goal) for p in loaded]
    t_start = time.perf_counter()
    result: dict[str, Any] = {
        "command": command,
        "settings": dataclasses.asdict(S),
        "problems": [p.name for p in loaded],
        "controllers": {},
    }
    for name in controllers:
        controller = make(robot, name)
        t0 = time.perf_counter()
        with progress.bar(len(loaded) + 1, f"mbm {name}") as bar:
            bar.stage("compiling")
            compile_s = controller.compile(S.duration, S.dt)
            records, judge_s = [], 0.0
            for p, allowed, path in zip(loaded, grasped, files[name], strict=True):
                bar.stage(p.name)
                r = controller.rollout(p.q_start, p.world, p.q_goal, S.duration, S.dt, allowed)
                _write_npz(path, p, r)
                tj = time.perf_counter()
                verdict = judge.judge(p.world, r.q, r.t, allowed)
                judge_s += time.perf_counter() - tj
                rec = evaluate(p, r, verdict, S)
                hand = judge.hand_centre(r.q[-1]) - judge.hand_centre(p.q_goal)
                rec["hand_error"] = float(np.linalg.norm(hand))
                rec["goal_outside_limits"] = bool(np.any(p.q_goal < lo) or np.any(p.q_goal > hi))
                records.append(rec | {"file": str(path)})
                # the records so far, after every problem: a run stopped part-way (a crash,
                # Ctrl-C, a time limit) keeps what it measured ("complete": false)
                result["controllers"][name] = _summary(records, compile_s, t0, judge_s)
                _write_json(summary_json, result | {"complete": False})
    result["wall_s"] = time.perf_counter() - t_start
    result["files"] = [str(f) for fs in files.values() for f in fs] + [
        str(summary_json),
        str(summary_md),
    ]
    result["complete"] = True
    _write_json(summary_json, result)
    with atomic_path(summary_md) as tmp:
        tmp.write_text(format_tables(result) + "\n")
    return result


def _summary(records: list[dict], compile_s: float, t0: float, judge_s: float) -> dict:
    """One controller's entry of summary.json: its records and their aggregates."""
    scen = {s: _aggregate([r for r in records if r["scenario"] == s]) for s in SCENARIOS}
    return {
        "compile_s": compile_s,
        "wall_s": time.perf_counter() - t0,
        "judge_s": judge_s,
        "total": _aggregate(records),
        "scenarios": {s: a for s, a in scen.items() if a["problems"]},
        "records": records,
    }


def _write_json(path: Path, result: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(jsonable(result), indent=1))


def _fmt(v: float, spec: str) -> str:
    return format(v, spec) if np.isfinite(v) else "-"


def format_tables(result: dict) -> str:
    """Markdown: one table per controller (a row per scenario and the total) and, with
    several controllers, the successes side by side."""
    lines = []
    cols = "success | collided | stuck | diverged | unfinished | refused"
    for name, c in result["controllers"].items():
        lines += [
            f"**{name}** (compile {c['compile_s']:.1f} s, wall {c['wall_s']:.0f} s, "
            f"judge {c['judge_s']:.0f} s)",
            "",
            f"| scenario | n | {cols} | t goal (s) | speed use med / max | per call (us) |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        rows = [*c["scenarios"].items(), ("total", c["total"])]
        for s, a in rows:
            counts = " | ".join(
                str(a[k])
                for k in ("success", "collided", "stuck", "diverged", "unfinished", "refused")
            )
            lines.append(
                f"| {s} | {a['problems']} | {counts} | {_fmt(a['time_to_goal_median'], '.2f')} "
                f"| {_fmt(a['speed_use_median'], '.2f')} / {_fmt(a['speed_use_max'], '.2f')} "
                f"| {_fmt(a['per_call_us_median'], '.0f')} |"
            )
        lines.append("")
        if "planning_s_median" in c["total"]:
            lines += [
                "| scenario | plan (s) median / p95 | plans failed | replans | path (rad) |",
                "|---|---|---|---|---|",
            ]
            for s, a in rows:
                lines.append(
                    f"| {s} | {_fmt(a['planning_s_median'], '.2f')} / "
                    f"{_fmt(a['planning_s_p95'], '.2f')} | {a['plan_failed']} | {a['replans']} "
                    f"| {_fmt(a['path_length_median'], '.2f')} |"
                )
            lines.append("")
    names = list(result["controllers"])
    if len(names) > 1:
        lines += [
            "successes: " + ", ".join(names),
            "",
            "| scenario | " + " | ".join(names) + " |",
            "|---|" + "---|" * len(names),
        ]
        first = result["controllers"][names[0]]
        for s in [*first["scenarios"], "total"]:
            cells = []
            for n in names:
                c = result["controllers"][n]
                a = c["total"] if s == "total" else c["scenarios"][s]
                cells.append(f"{a['success']} / {a['problems']}")
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines).rstrip()
