"""Robustness stress suite: generated adversarial scenes, rolled out, counted per class.

Scenes: ``pbds.bench.stress_scenes`` (9 classes on R^2 and S^2; ``n_per_class`` = 56 of
each, 1,008 scenes; ``quick``: 7 of each, 126 scenes). Every scene is rolled out in three
configurations:

- ``recommended``: the stiffness-bounded constraint weight (``pbds.safe.Obstacle``, the
  proposed default) and the safe rollout mode (``pbds.safe.rollout``): what the docs
  recommend for unattended use, and what the acceptance counts are about;
- ``fixed-step``: the same policy with the default fixed-step RK4 (``pbds.rollout``);
- ``paper``: eq. 13's weight (w = 1 while approaching: ``pbds.safe.Obstacle(...,
  stiffness=np.inf)``, identical to today's ``tasks.Obstacle``) with fixed-step RK4.

All at the scene's dt (0.02) and duration (40 s; 10 s for the degenerate class).
Time-varying scenes (moving obstacles) are rolled out by the same ``pbds.rollout_policies``
(fixed-step RK4 on ``pbds.integrate.fixed_step``, each stage at its own time). Scenes of one
structure are stacked into one pytree and rolled out in vmapped scans, in chunks of
``CONFIG["chunk"]``.

Counts per class and configuration:

- ``nonfinite``: rollouts with any NaN/inf sample;
- ``inside``: rollouts with any sample inside an obstacle (signed distance <= 0, moving
  obstacles at the sample's time), and ``inside_steps`` the number of such samples;
- ``over_bound``: rollouts whose maximum speed exceeds the bound. Static scenes:
  ``sqrt(2 E(0))`` of ``pbds.safe.speed_bound`` (derived there: E is non-increasing in
  continuous time, E >= |v|^2/2). Moving obstacles do work on the robot, so E is not
  monotone there; the bound used is ``sqrt(2 E(0)) + 2 max |cdot|`` (an empirical bound with
  margin: fleeing an obstacle needs at most its speed; the measured worst ratio is reported);
- ``goal_or_rest``: the last sample within ``goal_tolerance`` of the goal, or at rest
  (speed below ``rest_speed``); ``unsettled`` counts the others;
- ``ill_posed``: rollouts in which (A2) failed (rcond <= the policy's limit) - expected for
  every ``degenerate`` scene, where a rollout must raise IllPosedPolicyError - and
  ``flag_first``: those flagged no later than their first non-finite sample;
- for the safe mode, the sub-steps per sample (mean and max) and wall time.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import safe
from pbds._pytree import stack
from pbds.bench import stress_scenes as ss
from pbds.bench._json import jsonable as _jsonable
from pbds.energy import embedding_lyapunov
from pbds.files import atomic_path
from pbds.rollout import rollout_policies

__all__ = [
    "CONFIG",
    "CONFIGURATIONS",
    "MARK_BEGIN",
    "MARK_END",
    "evaluate",
    "format_table",
    "markdown_section",
    "run",
    "run_scenes",
    "write_markdown_section",
]

MARK_BEGIN = (
    "<!-- robustness:begin (written by `pbds bench robustness --markdown PATH`; "
    "edits are overwritten) -->"
)
MARK_END = "<!-- robustness:end -->"

CONFIGURATIONS = ("recommended", "fixed-step", "paper")
CONFIG: dict[str, Any] = {
    "n_per_class": 56,
    "quick_per_class": 7,
    "goal_tolerance": 0.05,
    "rest_speed": 1e-2,
    "moving_bound_factor": 2.0,
    "safe_options": dict(safe._SAFE_DEFAULTS),
    "safe_dt": 0.05,
    "chunk": 32,
}


# -- rollouts -------------------------------------------------------------------------------------
@jax.jit
def _energies(policies, X0, V0):
    def one(p, x, v):
        base = p.base if isinstance(p, ss.MovingObstaclePolicy) else p
        return embedding_lyapunov(base, x, v)

    return jax.vmap(one)(policies, X0, V0)


def _group_key(s: ss.StressScene) -> tuple:
    # static and moving scenes share one structure (static ones get parked moving balls), so
    # that one compilation per manifold serves both; (A2)-violating scenes have no damping task
    return (s.manifold, s.degenerate, s.duration, s.dt)


def _chunks(idx: list[int], chunk: int) -> list[list[int]]:
    """Equal chunks of at most ``chunk`` (one compiled shape per group)."""
    k = -(-len(idx) // chunk)
    size = -(-len(idx) // k)
    return [idx[lo : lo + size] for lo in range(0, len(idx), size)]


def run_scenes(
    scenes: Sequence[ss.StressScene],
    configurations: Sequence[str] = CONFIGURATIONS,
    safe_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Roll every scene out in every configuration; per-scene records and timings.

    The recommended configuration samples every ``CONFIG["safe_dt"]`` (its sub-steps are
    chosen by error control and the barrier guard, and the per-interval statistics cover
    every accepted sub-step in between); the fixed-step ones integrate at the scene's dt.
    """
    opts = {**CONFIG["safe_options"], **(safe_options or {})}
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(scenes):
        groups.setdefault(_group_key(s), []).append(i)
    records: dict[str, list[Any]] = {c: [None] * len(scenes) for c in configurations}
    timing: dict[str, float] = dict.fromkeys(configurations, 0.0)
    for key, idx_all in groups.items():
        _, degenerate, duration, dt = key
        slots = 0 if degenerate else ss.K_MOVING
        for idx in _chunks(idx_all, int(CONFIG["chunk"])):
            size = -(-len(idx_all) // -(-len(idx_all) // int(CONFIG["chunk"])))
            sub = [scenes[i] for i in idx]
            sub += [sub[0]] * (size - len(sub))  # pad the last chunk with repeats
            X0 = jnp.asarray(np.stack([s.start for s in sub]))
            V0 = jnp.asarray(np.stack([s.v0 for s in sub]))
            for conf in configurations:
                form = "paper" if conf == "paper" else "fixed"
                stacked = stack([ss.build_policy(s, form, slots) for s in sub])
                E0 = np.asarray(_energies(stacked, X0, V0))
                t0 = time.perf_counter()
                stats = None
                if conf == "recommended":
                    sdt = float(CONFIG["safe_dt"])
                    traj, stats = safe.rollout_policies(
                        stacked, X0, V0, duration, sdt, on_error="return", return_stats=True, **opts
                    )
                    outs, step = (traj.x, traj.v, traj.rcond), sdt
                else:
                    traj = rollout_policies(stacked, X0, V0, duration, float(dt))
                    outs, step = (traj.x, traj.v, traj.rcond), float(dt)
                timing[conf] += time.perf_counter() - t0
                x, v, rc = (np.asarray(a) for a in outs)
                for j, i in enumerate(idx):
                    st = None if stats is None else {k: a[j] for k, a in stats.items()}
                    rec = evaluate(scenes[i], x[j], v[j], rc[j], float(E0[j]), st, step)
                    records[conf][i] = rec
    return {"records": records, "timing": timing}


# -- metrics --------------------------------------------------------------------------------------
def speed_bound(scene: ss.StressScene, E0: float) -> float:
    """The speed bound of the module docstring for one scene."""
    b = float(np.sqrt(2.0 * max(E0, 0.0)))
    if scene.moving:
        if scene.manifold == "R2":
            cdot = np.linalg.norm(scene.moving_p1, axis=-1)
        else:
            cdot = np.abs(scene.moving_omega)
        b += CONFIG["moving_bound_factor"] * float(np.max(cdot, initial=0.0))
    return b


def evaluate(
    scene: ss.StressScene,
    x: np.ndarray,
    v: np.ndarray,
    rcond: np.ndarray,
    E0: float,
    stats: dict[str, np.ndarray] | None = None,
    dt: float | None = None,
) -> dict[str, Any]:
    """Metrics of one rollout (samples x, v (N, d) every ``dt``, default the scene's; rcond
    (N,)). With the safe mode's ``stats``, the sub-steps between samples count too: a
    sub-step endpoint inside an obstacle counts as an inside step, and the largest speed
    over all accepted sub-steps is the run's maximum speed."""
    with np.errstate(over="ignore", invalid="ignore"):  # blown-up (finite, huge) fixed steps
        return _evaluate(scene, x, v, rcond, E0, stats, dt)


def _evaluate(scene, x, v, rcond, E0, stats, dt) -> dict[str, Any]:
    finite = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(v), axis=1)
    nonfinite = not bool(finite.all())
    t = np.arange(len(x)) * (scene.dt if dt is None else dt)
    xs = np.where(finite[:, None], x, scene.start)
    clr = scene.clearance(xs, t)
    inside_steps = int(np.sum(finite & (clr <= 0.0)))
    speed = np.linalg.norm(np.where(finite[:, None], v, 0.0), axis=1)
    bound = speed_bound(scene, E0)
    vmax = float(np.max(speed)) if finite.any() else float("nan")
    sub_min = float("inf")
    if stats is not None:
        dmin = np.asarray(stats["min_distance"])
        sub_min = float(np.min(dmin, initial=np.inf))
        inside_steps += int(np.sum(dmin <= 0.0))
        if finite.any():
            vmax = max(vmax, float(np.max(stats["max_speed"], initial=0.0)))
    last = int(np.nonzero(finite)[0][-1]) if finite.any() else 0
    err = float(np.linalg.norm(x[last] - scene.goal)) if finite.any() else float("inf")
    final_speed = float(speed[last])
    goal = (not nonfinite) and err < CONFIG["goal_tolerance"]
    rest = (not nonfinite) and final_speed < CONFIG["rest_speed"]
    flagged = rcond <= 1e-10
    ill_posed = bool(np.any(flagged))
    n = len(x)
    k_flag = int(np.argmax(flagged)) if ill_posed else n
    k_nan = int(np.argmax(~finite)) if nonfinite else n
    # without a damping task neither the speed bound nor convergence is claimed
    applies = not scene.degenerate
    rec = {
        "name": scene.name,
        "cls": scene.cls,
        "manifold": scene.manifold,
        "variant": scene.variant,
        "nonfinite": nonfinite,
        "inside_steps": inside_steps,
        "inside": inside_steps > 0,
        "min_clearance": float(min(np.min(clr[finite]), sub_min)) if finite.any() else float("nan"),
        "max_speed": vmax,
        "speed_bound": bound,
        "over_bound": applies and ((not nonfinite) and vmax > bound),
        "goal": applies and goal,
        "rest": applies and rest,
        "goal_or_rest": (goal or rest) if applies else None,
        "final_error": err,
        "final_speed": final_speed,
        "ill_posed": ill_posed,
        # (A2) detected no later than the first non-finite sample: the error a rollout with
        # on_error="raise" reports names the cause
        "flag_first": ill_posed and k_flag <= k_nan,
    }
    if stats is not None:
        rec["substeps_mean"] = float(np.mean(stats["accepted"] + stats["rejected"]))
        rec["substeps_max"] = int(np.max(stats["accepted"] + stats["rejected"]))
        rec["safe_failed"] = bool(np.any(stats["failed"]))
    return rec


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts over a list of records (one class or all)."""
    n = len(records)
    out = {
        "n": n,
        "nonfinite": sum(r["nonfinite"] for r in records),
        "inside": sum(r["inside"] for r in records),
        "inside_steps": sum(r["inside_steps"] for r in records),
        "over_bound": sum(r["over_bound"] for r in records),
        "goal": sum(r["goal"] for r in records),
        "rest": sum((r["rest"] and not r["goal"]) for r in records),
        "goal_or_rest": sum(bool(r["goal_or_rest"]) for r in records),
        "unsettled": sum(r["goal_or_rest"] is False for r in records),
        "claims": sum(r["goal_or_rest"] is not None for r in records),
        "ill_posed": sum(r["ill_posed"] for r in records),
        "flag_first": sum(r["flag_first"] for r in records),
    }
    ratios = [
        r["max_speed"] / r["speed_bound"]
        for r in records
        if r["goal_or_rest"] is not None and np.isfinite(r["max_speed"]) and r["speed_bound"] > 0
    ]
    out["worst_speed_ratio"] = float(max(ratios)) if ratios else float("nan")
    clear = [r["min_clearance"] for r in records if np.isfinite(r["min_clearance"])]
    out["min_clearance"] = float(min(clear)) if clear else float("nan")
    if records and "substeps_mean" in records[0]:
        out["substeps_mean"] = float(np.mean([r["substeps_mean"] for r in records]))
        out["substeps_max"] = int(max(r["substeps_max"] for r in records))
        out["safe_failed"] = sum(r["safe_failed"] for r in records)
    return out


def run(
    out_dir: str | Path | None = "bench_robustness",
    quick: bool = False,
    seed: int = 0,
    n_per_class: int | None = None,
    configurations: Sequence[str] = CONFIGURATIONS,
) -> dict[str, Any]:
    """Generate the scenes, roll them out, count; write ``robustness.json`` and
    ``robustness.md`` to ``out_dir`` (if given). Returns the result dict (``config``,
    ``summary[configuration][class]``, ``records``, ``timing``, ``files``)."""
    per = n_per_class or (CONFIG["quick_per_class"] if quick else CONFIG["n_per_class"])
    t0 = time.perf_counter()
    scenes = ss.generate(per, seed)
    t_gen = time.perf_counter() - t0
    res = run_scenes(scenes, configurations)
    summary: dict[str, dict[str, Any]] = {}
    for conf in configurations:
        recs = res["records"][conf]
        summary[conf] = {c: summarize([r for r in recs if r["cls"] == c]) for c in ss.CLASSES}
        summary[conf]["all"] = summarize(recs)
    result: dict[str, Any] = {
        "benchmark": "robustness",
        "seed": int(seed),
        "quick": bool(quick),
        "n_per_class": int(per),
        "n_scenes": len(scenes),
        "config": CONFIG,
        "configurations": list(configurations),
        "summary": summary,
        "records": res["records"],
        "timing": {"generate": t_gen, **res["timing"]},
        "files": {},
    }
    if out_dir is not None:
        out = Path(out_dir)
        with atomic_path(out / "robustness.md") as tmp:
            tmp.write_text(format_table(result) + "\n")
        with atomic_path(out / "robustness.json") as tmp:
            tmp.write_text(json.dumps(_jsonable(result), indent=1))
        result["files"] = {"json": str(out / "robustness.json"), "md": str(out / "robustness.md")}
    return result


def format_table(result: dict[str, Any]) -> str:
    """The per-class table(s) as markdown."""
    confs = result["configurations"]
    lines = [
        f"Robustness stress suite: {result['n_scenes']} scenes ({result['n_per_class']} per "
        f"class and manifold, R^2 and S^2, seed {result['seed']}), {ss.DURATION:g} s each "
        f"(degenerate: 10 s); fixed-step RK4 at dt = 0.02, the safe mode sampled every "
        f"{CONFIG['safe_dt']:g} s (its sub-steps in between are counted too).",
        "",
    ]
    for conf in confs:
        title = {
            "recommended": "Recommended: default policy (stiffness-bounded weight of "
            "`tasks.Obstacle`) + safe rollout (`pbds.safe.rollout`)",
            "fixed-step": "Default policy + default fixed-step RK4 (`pbds.rollout`)",
            "paper": "Paper's eq. 13 weight (w = 1 while approaching) + default fixed-step RK4",
        }[conf]
        s = result["summary"][conf]
        extra = "recommended" == conf and "substeps_mean" in s["all"]
        head = (
            "| class | scenes | NaN/inf | inside (runs / samples) | min clearance |"
            " over speed bound | max speed / bound | goal | rest | goal or rest |"
            " (A2) flagged (before any NaN) |"
        )
        sep = "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        if extra:
            head += " sub-steps per sample (mean / max) |"
            sep += "---:|"
        lines += [f"**{title}** ({result['timing'].get(conf, float('nan')):.0f} s)", "", head, sep]
        for c in [*ss.CLASSES, "all"]:
            r = s[c]
            claims = r["claims"] > 0
            na = "n/a"
            cells = [
                c,
                str(r["n"]),
                str(r["nonfinite"]),
                f"{r['inside']} / {r['inside_steps']}",
                _fmt(r["min_clearance"]),
                str(r["over_bound"]) if claims else na,
                _fmt(r["worst_speed_ratio"]) if claims else na,
                str(r["goal"]) if claims else na,
                str(r["rest"]) if claims else na,
                f"{r['goal_or_rest']} / {r['claims']}" if claims else na,
                f"{r['ill_posed']} ({r['flag_first']})",
            ]
            if extra:
                cells.append(f"{r['substeps_mean']:.2f} / {r['substeps_max']}")
            if c == "all":
                cells = [f"**{x}**" for x in cells]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += [
        "Speed bound: sqrt(2 E(0)) with E the weighted energy of `pbds.energy` (static scenes, "
        "derived); plus 2 x the fastest obstacle's speed with moving obstacles (empirical). "
        "Goal: within 0.05 at the end; rest: final speed < 0.01 (goal or rest counted over the "
        "scenes that claim it). The degenerate class violates (A2) on purpose (no damping "
        "task, start at rest): every run must be flagged before any NaN, so that a rollout "
        "raises IllPosedPolicyError; speed bound and convergence are not claimed there. "
        "Elsewhere a flag only follows a blow-up (inf in the summed metric). Inside: samples "
        "with signed distance <= 0 plus, for the safe mode, accepted sub-steps ending inside; "
        "max speed: over samples and (safe mode) every accepted sub-step.",
    ]
    return "\n".join(lines)


def _fmt(v: float) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.3g}"


def markdown_section(result: dict[str, Any], panda: dict[str, Any] | None, command: str) -> str:
    """The robustness section of BENCHMARKS.md: the command line, the per-class tables of the
    stress suite and (if run) of the Panda mug scene under perturbations."""
    from pbds.bench import panda_robustness

    parts = [
        f"Command: `{command}` (wall times on this machine, 2 cores shared, float64 on CPU).",
        "",
        format_table(result),
    ]
    if panda is not None:
        parts += ["", panda_robustness.format_table(panda), "", panda_robustness.NOTES]
    return "\n".join(parts)


def write_markdown_section(path: str | Path, text: str) -> None:
    """Replace the text between ``MARK_BEGIN`` and ``MARK_END`` in ``path`` (nothing else).

    Raises ``OSError`` if the file cannot be read or written and ``ValueError`` if the
    markers are missing, repeated or out of order.
    """
    p = Path(path)
    content = p.read_text()
    i, j = content.find(MARK_BEGIN), content.find(MARK_END)
    if i < 0 or j < 0 or content.count(MARK_BEGIN) != 1 or content.count(MARK_END) != 1 or j < i:
        raise ValueError(
            f"{str(p)!r} has no single '{MARK_BEGIN[:24]}...' / '{MARK_END}' marker pair"
        )
    new = content[: i + len(MARK_BEGIN)] + "\n" + text.rstrip() + "\n" + content[j:]
    with atomic_path(p) as tmp:
        tmp.write_text(new)
