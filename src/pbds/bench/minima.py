"""Local-minima benchmark: PBDS vs APF vs RMPflow for a planar point robot among circles.

Scenes: ``pbds.bench.scenes2d`` (seeded random scenes of 8 circles plus classic traps).
Methods, all on R^2, from rest, integrated by ``pbds``'s RK4 rollout core for T = 30 s at
dt = 0.02 (1500 samples):

- **PBDS**: attractor with Phi = y^2 on the goal distance (``maps.DistanceToPoint``, default
  smoothing), damping gain 3 on R^2, one obstacle task per circle with the barrier metric
  (20, 2), i.e. g = exp(10 / x^2), and the toggle weight of eq. 13 with beta = 5.
- **RMPflow**: ``pbds.baselines.RMPflow`` on the same tasks (GDS metric of an obstacle = its
  toggle weight times its barrier metric; see that module).
- **APF**: ``pbds.baselines.APF`` with its textbook defaults: quadratic attraction k_att = 2
  (the same attractive force as PBDS), FIRAS eta = 1 within rho0 = 1, damping 3.

Metrics per scene and method: ``success`` (the last sample within 5 cm of the goal),
``collision`` (any sample strictly inside a circle), ``diverged`` (non-finite state),
``time_to_goal`` (the first sample time after which the robot stays within 5 cm; NaN when it
does not succeed), ``path_length`` (sum of sample-to-sample distances), ``min_clearance`` (the
smallest signed distance to a surface over the samples), ``final_error`` and ``final_speed``.
A failure is labelled ``collision``, ``diverged``, ``stuck`` (at rest, |v| < 1e-2, away from
the goal: a local minimum or a spurious equilibrium) or ``moving`` (still moving at T).

Batching: the policies of all scenes with the same number of circles differ only in their
arrays, so they are stacked into one pytree and the rollout is ``vmap``ped over scenes (one
compilation per method and circle count). Scenes with fewer than 8 circles (the traps) are
padded to 8 with circles 1000 m away, which no method ever activates (PBDS and RMPflow toggle
them off beyond beta = 5, FIRAS beyond rho0 = 1); metrics use the real circles only.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from pbds import manifolds, maps, tasks
from pbds._pytree import stack
from pbds.baselines import APF, RMPflow
from pbds.bench._json import jsonable as _jsonable
from pbds.bench.scenes2d import Scene2D, classic_traps, random_scenes
from pbds.files import atomic_path
from pbds.policy import Policy
from pbds.rollout import rollout_policies

__all__ = [
    "CONFIG",
    "METHODS",
    "build_policy",
    "evaluate",
    "format_table",
    "plot_examples",
    "rollout_scenes",
    "run",
]

METHODS = ("PBDS", "APF", "RMPflow")
CONFIG: dict[str, Any] = {
    "duration": 30.0,
    "dt": 0.02,
    "goal_tolerance": 0.05,
    "stuck_speed": 1e-2,
    "pbds": {
        "potential": "Phi = y^2, y = sqrt(|x - goal|^2 + eps^2) (DistanceToPoint)",
        "distance_smoothing_eps": maps.DEFAULT_POINT_SMOOTHING,
        "damping_gain": 3.0,
        "barrier": [20.0, 2.0],
        "beta": 5.0,
        "weight": "toggle (eq. 13)",
    },
    "rmpflow": "same tasks as PBDS; obstacle GDS metric = toggle weight x barrier metric",
    "apf": {"k_att": 2.0, "eta": 1.0, "rho0": 1.0, "k_v": 3.0},
    "min_circles": 8,
}
COLOURS = {"PBDS": "tab:blue", "APF": "tab:orange", "RMPflow": "tab:green"}
_FAR = 1000.0


def _square(y):
    return y[0] ** 2


def _pbds_tasks(
    centres: np.ndarray, radii: np.ndarray, goal: np.ndarray, stiffness: float | None = None
) -> list[tasks.Task]:
    """The task list; ``stiffness`` None: the default weight of ``tasks.Obstacle``."""
    R2 = manifolds.Euclidean(2)
    p = CONFIG["pbds"]
    extra = {} if stiffness is None else {"stiffness": stiffness}
    return [
        tasks.Attractor(maps.DistanceToPoint(goal), potential=_square),
        tasks.Damping(maps.Identity(R2), gain=p["damping_gain"]),
        tasks.Obstacle(
            maps.DistanceToSphere(centres, radii),
            barrier=tuple(p["barrier"]),
            beta=p["beta"],
            **extra,
        ),
    ]


def _padded(scene: Scene2D, k: int) -> tuple[np.ndarray, np.ndarray]:
    extra = k - scene.n_circles
    if extra <= 0:
        return scene.centres, scene.radii
    far = np.stack([_FAR + 10.0 * np.arange(extra), np.full(extra, _FAR)], axis=1)
    return np.concatenate([scene.centres, far]), np.concatenate([scene.radii, np.full(extra, 0.5)])


def build_policy(method: str, scene: Scene2D, n_circles: int | None = None) -> Any:
    """The ``method`` policy for ``scene`` (circles padded to ``n_circles``)."""
    centres, radii = _padded(scene, n_circles or scene.n_circles)
    goal = np.asarray(scene.goal, dtype=np.float64)
    if method == "PBDS":
        return Policy(manifolds.Euclidean(2), _pbds_tasks(centres, radii, goal))
    if method == "RMPflow":
        # RMPflow as in the paper: the barrier metric times eq. 13's toggle (RMPflow folds a
        # weight into its metric, so the stiffness-bounded factor would change its GDS)
        return RMPflow(manifolds.Euclidean(2), _pbds_tasks(centres, radii, goal, np.inf))
    if method == "APF":
        return APF.circles(goal, centres, radii, **CONFIG["apf"])
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


def rollout_scenes(
    method: str,
    scenes: Sequence[Scene2D],
    n_circles: int | None = None,
    duration: float | None = None,
    dt: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (B, N, 2) of ``method`` on ``scenes`` in one vmapped rollout.

    The scenes' policies are stacked into one pytree (circles padded to ``n_circles``, default
    the largest count) and ``pbds.rollout``'s RK4 scan is ``vmap``ped over it: one compilation
    per method, circle count and batch size.
    """
    duration = CONFIG["duration"] if duration is None else duration
    dt = CONFIG["dt"] if dt is None else dt
    k = n_circles or max(s.n_circles for s in scenes)
    policies = [build_policy(method, s, k) for s in scenes]
    stacked = stack(policies)
    X0 = jnp.asarray(np.stack([s.start for s in scenes]))
    V0 = jnp.asarray(np.stack([s.v0 for s in scenes]))
    traj = rollout_policies(stacked, X0, V0, duration, dt, charts=0)
    return traj.x, traj.v


def evaluate(
    scene: Scene2D, x: np.ndarray, v: np.ndarray, dt: float | None = None
) -> dict[str, Any]:
    """The metrics of one trajectory (positions x (N, 2), velocities v (N, 2))."""
    dt = CONFIG["dt"] if dt is None else dt
    tol = CONFIG["goal_tolerance"]
    finite = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(v), axis=1)
    diverged = not bool(finite.all())
    n_ok = int(np.argmin(finite)) if diverged else len(x)
    xs, vs = x[:n_ok], v[:n_ok]
    clearance = scene.clearance(xs) if n_ok else np.array([np.nan])
    err = np.linalg.norm(xs - scene.goal, axis=1) if n_ok else np.array([np.inf])
    collision = bool(np.any(clearance < 0.0))
    success = (not diverged) and bool(err[-1] < tol)
    if success:
        outside = np.nonzero(err >= tol)[0]
        k = 0 if outside.size == 0 else int(outside[-1]) + 1
        t_goal = k * dt
    else:
        t_goal = float("nan")
    speed = float(np.linalg.norm(vs[-1])) if n_ok else float("nan")
    if success:
        failure = None
    elif collision:
        failure = "collision"
    elif diverged:
        failure = "diverged"
    elif speed < CONFIG["stuck_speed"]:
        failure = "stuck"
    else:
        failure = "moving"
    return {
        "success": success,
        "collision": collision,
        "diverged": diverged,
        "failure": failure,
        "final_error": float(err[-1]),
        "final_speed": speed,
        "time_to_goal": t_goal,
        "path_length": float(np.sum(np.linalg.norm(np.diff(xs, axis=0), axis=1))),
        "min_clearance": float(np.min(clearance)),
    }


def _aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(records)

    def med(key, only_success=False):
        vals = [r[key] for r in records if (r["success"] or not only_success)]
        vals = [v for v in vals if np.isfinite(v)]
        return float(np.median(vals)) if vals else float("nan")

    failures: dict[str, int] = {}
    for r in records:
        if r["failure"]:
            failures[r["failure"]] = failures.get(r["failure"], 0) + 1
    clear = [r["min_clearance"] for r in records if np.isfinite(r["min_clearance"])]
    return {
        "n": n,
        "success": sum(r["success"] for r in records),
        "success_rate": sum(r["success"] for r in records) / n if n else float("nan"),
        "collisions": sum(r["collision"] for r in records),
        "diverged": sum(r["diverged"] for r in records),
        "failures": failures,
        "median_time_to_goal": med("time_to_goal", True),
        "median_path_length": med("path_length", True),
        "median_min_clearance": med("min_clearance"),
        "worst_min_clearance": float(np.min(clear)) if clear else float("nan"),
    }


def run(
    n_scenes: int = 200,
    seed: int = 0,
    out_dir: str | Path | None = "bench_minima",
    quick: bool = False,
    methods: Sequence[str] = METHODS,
) -> dict[str, Any]:
    """Run the benchmark; write ``minima.json`` and ``minima.png`` to ``out_dir`` (if given).

    ``quick=True`` skips the classic traps (random scenes only). Returns the result dict:
    ``config``, ``scenes`` (definitions), ``records`` (method -> per-scene metrics, in scene
    order), ``summary`` (method -> aggregate over the random scenes), ``traps`` (trap ->
    method -> metrics), ``timing`` (seconds per method) and ``files``.
    """
    scenes = random_scenes(n_scenes, seed) + ([] if quick else classic_traps())
    buckets: dict[int, list[int]] = {}
    for i, s in enumerate(scenes):
        buckets.setdefault(max(s.n_circles, CONFIG["min_circles"]), []).append(i)
    records: dict[str, list[dict[str, Any]]] = {}
    paths: dict[str, list[np.ndarray]] = {}
    timing: dict[str, float] = {}
    for method in methods:
        t0 = time.perf_counter()
        recs: list[Any] = [None] * len(scenes)
        xs: list[Any] = [None] * len(scenes)
        for k, idx in buckets.items():
            X, V = rollout_scenes(method, [scenes[i] for i in idx], k)
            for j, i in enumerate(idx):
                recs[i] = evaluate(scenes[i], X[j], V[j])
                xs[i] = X[j]
        timing[method] = time.perf_counter() - t0
        records[method] = recs
        paths[method] = xs
    rand = [i for i, s in enumerate(scenes) if s.kind == "random"]
    summary = {m: _aggregate([records[m][i] for i in rand]) for m in methods}
    traps = {
        scenes[i].name: {m: records[m][i] for m in methods}
        for i, s in enumerate(scenes)
        if s.kind == "trap"
    }
    result: dict[str, Any] = {
        "benchmark": "minima",
        "n_scenes": int(n_scenes),
        "seed": int(seed),
        "quick": bool(quick),
        "config": CONFIG,
        "methods": list(methods),
        "scenes": [s.to_dict() for s in scenes],
        "records": records,
        "summary": summary,
        "traps": traps,
        "timing": timing,
        "files": {},
    }
    if out_dir is not None:
        out = Path(out_dir)
        png = plot_examples(scenes, paths, records, out / "minima.png")
        result["files"] = {"json": str(out / "minima.json"), "png": str(png)}
        with atomic_path(out / "minima.json") as tmp:
            tmp.write_text(json.dumps(_jsonable(result), indent=1))
    return result


def _fmt(v: float, unit: str = "", digits: int = 3) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}g}{unit}"


def format_table(result: dict[str, Any]) -> str:
    """The benchmark table as plain text (random-scene summary, then the classic traps)."""
    cfg = result["config"]
    lines = [
        f"Local-minima benchmark: {result['n_scenes']} random scenes (seed {result['seed']}), "
        f"8 circles, T = {cfg['duration']:g} s, dt = {cfg['dt']:g}, success = within "
        f"{100 * cfg['goal_tolerance']:g} cm of the goal at T",
        "",
        f"{'method':<8} {'success':>14} {'collisions':>10} {'diverged':>8} {'stuck':>6} "
        f"{'moving':>6} {'t_goal med':>10} {'length med':>10} {'clear med':>9} "
        f"{'clear min':>9} {'wall s':>7}",
    ]
    for m in result["methods"]:
        s = result["summary"][m]
        rate = f"{s['success']}/{s['n']} ({100 * s['success_rate']:.1f}%)" if s["n"] else "-"
        lines.append(
            f"{m:<8} {rate:>14} {s['collisions']:>10} {s['diverged']:>8} "
            f"{s['failures'].get('stuck', 0):>6} {s['failures'].get('moving', 0):>6} "
            f"{_fmt(s['median_time_to_goal'], ' s'):>10} {_fmt(s['median_path_length']):>10} "
            f"{_fmt(s['median_min_clearance']):>9} {_fmt(s['worst_min_clearance']):>9} "
            f"{result['timing'].get(m, float('nan')):>7.1f}"
        )
    if result["traps"]:
        lines += [
            "",
            "Classic traps:",
            f"{'scene':<17} {'method':<8} {'result':<10} {'final err':>9} {'t_goal':>8} "
            f"{'length':>7} {'clearance':>9}",
        ]
        for name, per in result["traps"].items():
            for m, r in per.items():
                res = "success" if r["success"] else r["failure"]
                if r["success"] and r["collision"]:
                    res = "succ+coll"
                lines.append(
                    f"{name:<17} {m:<8} {res:<10} {_fmt(r['final_error']):>9} "
                    f"{_fmt(r['time_to_goal'], ' s'):>8} {_fmt(r['path_length']):>7} "
                    f"{_fmt(r['min_clearance']):>9}"
                )
    return "\n".join(lines)


def _pick_examples(scenes, records, methods, n_panels: int) -> list[int]:
    traps = [i for i, s in enumerate(scenes) if s.kind == "trap"]
    rand = [i for i, s in enumerate(scenes) if s.kind == "random"]

    def fails(i, m):
        r = records[m][i]
        return (not r["success"]) or r["collision"]

    order = (
        [i for i in rand if "PBDS" in methods and fails(i, "PBDS")]
        + [i for i in rand if any(fails(i, m) for m in methods)]
        + rand
    )
    picked = list(traps)
    for i in order:
        if len(picked) >= n_panels:
            break
        if i not in picked:
            picked.append(i)
    return picked[:n_panels]


def plot_examples(
    scenes: Sequence[Scene2D],
    paths: dict[str, list[np.ndarray]],
    records: dict[str, list[dict[str, Any]]],
    path: str | Path,
    n_panels: int = 12,
) -> Path:
    """A grid of scenes with every method's trajectory; failures marked and named."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    methods = list(paths)
    picked = _pick_examples(scenes, records, methods, n_panels)
    cols = 4
    rows = max(1, -(-len(picked) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows), dpi=100, squeeze=False)
    for ax in axes.flat[len(picked) :]:
        ax.axis("off")
    for ax, i in zip(axes.flat, picked, strict=False):
        s = scenes[i]
        for c, r in zip(s.centres, s.radii, strict=True):
            ax.add_patch(Circle(c, r, color="0.55", alpha=0.6, lw=0))
        failed = []
        for m in methods:
            x = np.asarray(paths[m][i])
            x = x[np.all(np.isfinite(x), axis=1)]
            rec = records[m][i]
            ax.plot(x[:, 0], x[:, 1], color=COLOURS.get(m, "k"), lw=1.4, label=m)
            if not rec["success"] or rec["collision"]:
                failed.append(f"{m}: {rec['failure'] or 'collision'}")
                if len(x):
                    ax.plot(*x[-1], marker="X", ms=9, color=COLOURS.get(m, "k"), mec="k", mew=0.6)
        ax.plot(*s.start, "o", color="k", ms=6)
        ax.plot(*s.goal, "*", color="gold", mec="k", ms=13)
        pts = np.concatenate(
            [
                s.centres - s.radii[:, None],
                s.centres + s.radii[:, None],
                s.start[None],
                s.goal[None],
            ]
        )
        lo, hi = pts.min(0) - 0.8, pts.max(0) + 0.8
        ctr, half = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(ctr[0] - half, ctr[0] + half)
        ax.set_ylim(ctr[1] - half, ctr[1] + half)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        title = s.name if not failed else s.name + "\nfailed: " + "; ".join(failed)
        ax.set_title(title, fontsize=8, color="k" if not failed else "firebrick")
    handles = [plt.Line2D([], [], color=COLOURS.get(m, "k"), lw=2) for m in methods]
    extra = [
        plt.Line2D([], [], ls="", marker="o", color="k"),
        plt.Line2D([], [], ls="", marker="*", color="gold", mec="k", ms=12),
        plt.Line2D([], [], ls="", marker="X", color="0.4", mec="k", ms=9),
    ]
    fig.legend(
        handles + extra,
        [*methods, "start", "goal", "end of a failed run"],
        loc="lower center",
        ncol=len(methods) + 3,
        fontsize=9,
    )
    fig.suptitle(
        "Local-minima benchmark: example scenes (classic traps first, then failures, then others)",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
