"""``pbds bench perf``: per-call speed, batching and scaling, each figure beside a reference
measured in the same run (ratios survive a noisy shared machine).

Every timing is the median (and 10th/90th percentiles) of many calls after warm-up, with the
result blocked on, in one process, float64.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds.bench.reference import NumpyPlanarPBDS, NumpyPlanarRMPflow, NumpySphereAttractor
from pbds.bench.timing import time_calls, time_pair
from pbds.files import atomic_path
from pbds.policy import jit

__all__ = ["format_table", "run", "time_calls"]

GOAL_5A = np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
PLANAR_GOAL = np.array([4.0, 1.0])
PLANAR_CIRCLES = (np.array([[1.0, 0.5], [2.0, -1.0], [2.5, 1.5]]), np.array([0.4, 0.5, 0.3]))


def _square(y):
    return y[0] ** 2


def _sphere_policy() -> pbds.Policy:
    S2 = manifolds.Sphere(2)
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL_5A), potential=_square),
            tasks.Damping(maps.Identity(S2), gain=4.0),
        ],
    )


def _planar_policy() -> pbds.Policy:
    R2 = manifolds.Euclidean(2)
    c, r = PLANAR_CIRCLES
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.DistanceToPoint(PLANAR_GOAL), potential=_square),
            tasks.Damping(maps.Identity(R2), gain=3.0),
            tasks.Obstacle(maps.DistanceToSphere(c, r), barrier=(20.0, 2.0), beta=5.0),
        ],
    )


def bench_sphere(n: int) -> list[dict[str, Any]]:
    x = -GOAL_5A
    v = np.array([2.0, 1.0, 1.0])
    v -= (v @ x) * x
    policy = _sphere_policy()
    fast = policy.jit()
    xj, vj = jnp.asarray(x), jnp.asarray(v)
    ref = NumpySphereAttractor(GOAL_5A)
    ours, checked = time_pair(lambda: fast(xj, vj), lambda: policy.acceleration(x, v), n)
    numpy_ref = time_calls(lambda: ref.acceleration(x, v), n)
    return [
        _row("S^2 attractor + damping (Fig. 5a), one call", ours, 20.0, "plain NumPy", numpy_ref),
        _over_row("  the same through policy.acceleration (validated)", checked, ours, 2.0),
    ]


def _over_row(figure: str, ours: dict, base: dict, at_most: float) -> dict[str, Any]:
    """A row for a call that must cost at most ``at_most`` times ``base`` (same run)."""
    ratio = ours["median_us"] / base["median_us"]
    return {
        "figure": figure,
        "value": _fmt(ours),
        "target": f"<= {at_most:g}x policy.jit()",
        "reference": f"policy.jit(): {_fmt(base)}",
        "ratio": f"{ratio:.2f}x the compiled call",
        "ok": bool(ratio <= at_most),
        "ours": ours,
        "ref": base,
    }


def bench_panda_public(n: int, quick: bool) -> list[dict[str, Any]]:
    """The public-API Panda policy of MotionBenchMaker size (``pbds.bench.panda_public``):
    the compiled call, the validated call and 1024 batched states."""
    from pbds.bench.panda_public import public_panda_policy, public_panda_states

    policy = public_panda_policy()
    Q, QD = public_panda_states(1024)
    fast = policy.jit()
    q, qd = jnp.asarray(Q[0]), jnp.asarray(QD[0])
    ours, checked = time_pair(lambda: fast(q, qd), lambda: policy.acceleration(Q[0], QD[0]), n)
    batched = time_calls(lambda: policy.batched_acceleration(Q, QD), 3 if quick else 20, 2)
    rate = 1024 / (batched["median_us"] * 1e-6)
    rows = {t.name: t.map.batch for t in policy.tasks}
    boxes, pairs = rows["arm_vs_boxes"], rows["self"]  # the two sphere families
    what = (
        f"Panda public API: {boxes} sphere-box + {pairs} self-collision rows, joint goal and limits"
    )
    return [
        {
            "figure": f"{what}, one policy.jit() call",
            "value": _fmt(ours),
            "target": "<= 60 us",
            "reference": "PBDS.jl mug scene 2000-3300 us",
            "ratio": f"{2000.0 / ours['median_us']:.0f}x faster",
            "ok": bool(ours["median_us"] <= 60.0),
            "ours": ours,
            "ref": {},
        },
        _over_row("  the same through policy.acceleration (validated)", checked, ours, 1.5),
        {
            "figure": "  1024 states in one policy.batched_acceleration",
            "value": f"{rate:,.0f} evals/s",
            "target": ">= 25,000 evals/s",
            "reference": f"1024 single jit calls: {1e6 / ours['median_us']:,.0f} evals/s",
            "ratio": f"{rate * ours['median_us'] * 1e-6:.1f}x",
            "ok": bool(rate >= 25_000),
            "ours": batched,
            "ref": ours,
        },
    ]


def _fabrics_reference(n: int, scene: str = "point") -> dict[str, float] | None:
    """The same scene (``"point"`` or ``"panda"``) in Optimization Fabrics, timed by
    ``fabrics_reference.py`` in its own venv (if present)."""
    py = os.environ.get("PBDS_FABRICS_PYTHON", "/tmp/fabrics_venv/bin/python")
    script = Path(__file__).with_name("fabrics_reference.py")
    if not (Path(py).exists() and script.exists()):
        return None
    try:
        cmd = [py, str(script), scene, str(n)]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        return json.loads(res.stdout.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError):
        return None


def bench_planar(n: int, with_fabrics: bool) -> list[dict[str, Any]]:
    x, v = np.array([0.0, 0.0]), np.array([0.5, 0.1])
    fast = _planar_policy().jit()
    xj, vj = jnp.asarray(x), jnp.asarray(v)
    c, r = PLANAR_CIRCLES
    ours = time_calls(lambda: fast(xj, vj), n)
    rows = [
        _row(
            "2-D point, goal + 3 circles, one call",
            ours,
            20.0,
            "NumPy RMPflow",
            time_calls(lambda: NumpyPlanarRMPflow(PLANAR_GOAL, c, r).acceleration(x, v), n),
        )
    ]
    rows.append(
        _row(
            "  (same call)",
            ours,
            20.0,
            "NumPy PBDS",
            time_calls(lambda: NumpyPlanarPBDS(PLANAR_GOAL, c, r).acceleration(x, v), n),
        )
    )
    fab = _fabrics_reference(n) if with_fabrics else None
    if fab is not None:
        rows.append(_row("  (same call)", ours, 20.0, "Optimization Fabrics", fab))
    return rows


def bench_fig5c_batch(quick: bool) -> list[dict[str, Any]]:
    from pbds.demos.paper import START, obstacles_5c, sphere_policy

    policy = sphere_policy()
    v0 = np.array([2.0, 1.0, 1.0])
    v0 -= (v0 @ START) * START
    axis = START / np.linalg.norm(START)
    V0 = np.array(
        [v0 * np.cos(a) + np.cross(axis, v0) * np.sin(a) for a in np.arange(50) * np.pi / 25]
    )
    X0 = np.tile(START, (50, 1))
    _ = obstacles_5c
    pbds.rollout_batch(policy, X0, V0, 18.0, 0.05)  # compile
    reps = 1 if quick else 5
    batch = [_wall(lambda: pbds.rollout_batch(policy, X0, V0, 18.0, 0.05)) for _ in range(reps)]
    pbds.rollout(policy, X0[0], V0[0], 18.0, 0.05)
    single = _wall(lambda: [pbds.rollout(policy, X0[k], V0[k], 18.0, 0.05) for k in range(50)])
    return [
        {
            "figure": "Fig. 5c: 50 trajectories x 360 samples, one call",
            "value": f"{np.median(batch):.3f} s",
            "target": "<= 1 s",
            "reference": f"50 separate rollouts: {single:.3f} s",
            "ratio": f"{single / np.median(batch):.1f}x faster",
            "ok": bool(np.median(batch) <= 1.0),
        }
    ]


def _wall(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t0


def _row(figure, ours, target_us, ref_name, ref) -> dict[str, Any]:
    return {
        "figure": figure,
        "value": _fmt(ours),
        "target": f"<= {target_us:g} us",
        "reference": f"{ref_name}: {_fmt(ref)}",
        "ratio": f"{ref['median_us'] / ours['median_us']:.1f}x faster",
        "ok": bool(ours["median_us"] <= target_us),
        "ours": ours,
        "ref": ref,
    }


def _fmt(t: dict[str, float]) -> str:
    return f"{t['median_us']:.1f} us [{t['p10_us']:.1f}, {t['p90_us']:.1f}]"


# -- the Panda: small scene and scaling (the mug figures: pbds.bench.mug_perf) -----------
def panda_obstacle_policy(k: int, seed: int = 0) -> pbds.Policy:
    """The Panda with k sphere-obstacle tasks (one family) under one kinematics node, plus
    joint damping and joint limits."""
    panda = pbds.robots.Panda()
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, panda.num_spheres, size=k)
    pts = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.0], size=(k, 3))
    pts[:, 0] += 1.5  # obstacles well away from the arm: every task active, none violated
    return _panda_tree(panda, idx, pts, 0.05)


def panda_small_policy() -> pbds.Policy:
    """The Panda scene of ``fabrics_reference.py`` in PBDS: hand goal, 3 spheres vs every
    moving collision sphere, joint limits, joint damping (kinematics once, families)."""
    panda = pbds.robots.Panda()
    spheres = np.array([[0.5, 0.3, 0.4], [0.3, -0.5, 0.8], [0.7, 0.0, 0.1]])
    sr = np.array([0.1, 0.12, 0.08])
    moving = np.asarray(getattr(panda, "moving_spheres", np.arange(panda.num_spheres)))
    idx = np.repeat(moving, 3)
    obs = np.tile(np.arange(3), len(moving))
    hand = maps.FunctionMap(lambda q, p=panda: p.hand_pose(q)[:3, 3], 3, domain_dim=7)
    goal = jnp.array([0.5, -0.3, 0.4])
    attractor = tasks.Attractor(hand, potential=lambda y: 10.0 * jnp.sum((y - goal) ** 2))
    return _panda_tree(panda, idx, spheres[obs], sr[obs], attractor)


def _panda_tree(panda: Any, idx: Any, points: Any, margin: Any, *extra: Any) -> pbds.Policy:
    """Joint damping, joint limits, ``extra`` tasks and one kinematics node (the collision
    sphere centres) with one obstacle family: sphere ``idx[j]`` against the point
    ``points[j]`` at its radius plus ``margin`` (scalar or per pair)."""
    S = panda.num_spheres
    radii = np.asarray(panda.collision_spheres(np.asarray(panda.q0))[1])
    dists = maps.SphereDistances(
        jnp.asarray(idx, jnp.int32),
        -jnp.ones(len(idx), jnp.int32),
        jnp.asarray(points),
        jnp.asarray(radii[idx] + margin),
        S,
    )
    centres = maps.FunctionMap(
        lambda q, p=panda: p.collision_spheres(q)[0].reshape(-1), 3 * S, domain_dim=7
    )
    R7 = manifolds.Euclidean(7)
    lo, hi = panda.joint_limits
    return pbds.TaskTree(
        R7,
        [
            tasks.Damping(maps.Identity(R7), gain=np.array([25, 25, 18, 18, 16, 14, 18.0])),
            tasks.JointLimit(lo, hi),
            *extra,
            pbds.Node(centres, [tasks.Obstacle(dists, barrier=(0.1, 2.0), weight="smooth")]),
        ],
    )


def bench_panda_small(n: int, with_fabrics: bool) -> list[dict[str, Any]]:
    pol = panda_small_policy()
    q = jnp.asarray(pbds.robots.Panda().q0)
    qd = 0.1 * jnp.ones(7)
    f = jit(lambda q_, qd_: pol.chart_acceleration(0, q_, qd_)[0])
    ours = time_calls(lambda: f(q, qd), n)
    fab = _fabrics_reference(n, "panda") if with_fabrics else None
    if fab is None:
        return []
    return [
        _row(
            "Panda, goal + 3 spheres + joint limits, one call",
            ours,
            100.0,
            "Optimization Fabrics",
            fab,
        )
    ]


def bench_scaling(quick: bool, out_dir: Path | None) -> dict[str, Any]:
    """Per-call time against the number of sphere-obstacle tasks (one family under one
    kinematics node) and against the batch size of one vmapped call (100 tasks)."""
    counts = [1, 10, 100] if quick else [1, 10, 100, 1000]
    sizes = [1, 16, 256] if quick else [1, 4, 16, 64, 256, 1024, 4096]
    q = np.asarray(pbds.robots.Panda().q0)
    qd = 0.1 * np.ones(7)
    per_task, compile_s = [], []
    for k in counts:
        pol = panda_obstacle_policy(k)
        f = jit(lambda q_, qd_, p=pol: p.chart_acceleration(0, q_, qd_)[0])
        compile_s.append(_wall(lambda f=f: f(q, qd)))
        per_task.append(time_calls(lambda f=f: f(q, qd), 100 if quick else 500))
    pol = panda_obstacle_policy(100)
    fb = jax.jit(jax.vmap(lambda q_, qd_: pol.chart_acceleration(0, q_, qd_)[0]))
    per_batch = []
    rng = np.random.default_rng(1)
    for B in sizes:
        Q = jnp.asarray(q + 0.05 * rng.normal(size=(B, 7)))
        QD = jnp.asarray(np.tile(qd, (B, 1)))
        reps = 20 if quick else max(10, min(50, 20000 // B))
        per_batch.append(time_calls(lambda Q=Q, QD=QD: fb(Q, QD), reps, 3))
    t = [x["median_us"] for x in per_task]
    res = {
        "tasks": counts,
        "per_call_us_vs_tasks": t,
        "p10_us_vs_tasks": [x["p10_us"] for x in per_task],
        "p90_us_vs_tasks": [x["p90_us"] for x in per_task],
        "first_call_s_vs_tasks": compile_s,
        "us_per_task": [(t[i + 1] - t[i]) / (counts[i + 1] - counts[i]) for i in range(len(t) - 1)],
        "batch": sizes,
        "per_call_us_vs_batch": [x["median_us"] for x in per_batch],
    }
    if out_dir is not None:
        res["plot"] = str(_scaling_plot(res, out_dir / "scaling.png"))
    return res


def _scaling_plot(res: dict[str, Any], path: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    k = np.asarray(res["tasks"], float)
    t = np.asarray(res["per_call_us_vs_tasks"])
    a1.loglog(k, t, "o-", label="measured (median)")
    lin = t[0] + (t[-1] - t[0]) / (k[-1] - k[0]) * (k - k[0])
    a1.loglog(k, lin, ":", color="gray", label="linear through the end points")
    a1.set_xlabel("sphere-obstacle tasks on the Panda (one family)")
    a1.set_ylabel("time per policy call [us]")
    a1.legend()
    a1.grid(True, which="both", alpha=0.3)
    b = np.asarray(res["batch"])
    tb = np.asarray(res["per_call_us_vs_batch"])
    a2.loglog(b, tb / b, "o-", label="per state")
    a2.loglog(b, tb, "s--", label="per batched call")
    a2.set_xlabel("batch size (states per vmapped call, 100 tasks)")
    a2.set_ylabel("time [us]")
    a2.legend()
    a2.grid(True, which="both", alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    return path


def machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "numpy": np.__version__,
        "x64": bool(jax.config.jax_enable_x64),
        "load": _load(),
        "trivial_jit_us": trivial_jit_us(),
    }


TRIVIAL_JIT_IDLE_US = 5.0
"""A trivial jitted call (``x + 1`` on 3 numbers) on an idle machine of the kind the targets
were set on (DESIGN.md); the table's header gives this run's figure, so that absolute
targets can be read against the machine's speed that day."""


def _load() -> float:
    """The one-minute load average (NaN where the platform has none)."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return float("nan")


def trivial_jit_us(n: int = 2000) -> float:
    """Median time of a trivial jitted call (``x + 1``, a JAX array in), in microseconds."""
    f = jax.jit(lambda a: a + 1.0)
    x = jnp.ones(3)
    return time_calls(lambda: f(x), n)["median_us"]


def run(
    quick: bool = False, json_path: str | None = None, out_dir: str | None = None
) -> dict[str, Any]:
    """All figures; ``quick`` uses fewer calls and skips the slow ones."""
    n = 300 if quick else 3000
    rows = bench_sphere(n) + bench_planar(n, with_fabrics=not quick)
    rows += bench_panda_small(n if not quick else 200, with_fabrics=not quick)
    rows += bench_panda_public(n if not quick else 100, quick)
    from pbds.bench.mug_perf import bench_mug

    rows += bench_mug(n if not quick else 200, quick)
    if not quick:
        rows += bench_fig5c_batch(quick)
    out = Path(out_dir) if out_dir else None
    scaling = bench_scaling(quick, out)
    from pbds.bench import ablation

    result = {
        "machine": machine(),
        "rows": rows,
        "scaling": scaling,
        "ablation": ablation.run(quick),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "quick": quick,
    }
    if json_path:
        with atomic_path(json_path) as tmp:
            tmp.write_text(json.dumps(result, indent=2, default=float))
    return result


def machine_line(m: dict[str, Any]) -> str:
    """The table's first line: the machine, its load and its speed that day."""
    return (
        f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, JAX {m['jax']}, "
        f"float64={m['x64']}; load {m.get('load', float('nan')):.1f}; a trivial jax.jit call "
        f"{m.get('trivial_jit_us', float('nan')):.1f} us (about {TRIVIAL_JIT_IDLE_US:g} us on "
        "an idle machine of this kind: absolute figures scale with it)"
    )


def format_table(result: dict[str, Any]) -> str:
    lines = [
        machine_line(result["machine"]),
        "",
        "| figure | pbds | target | reference (same run) | ratio |",
        "|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        mark = "" if r["ok"] else " (misses)"
        lines.append(
            f"| {r['figure']} | {r['value']}{mark} | {r['target']} | {r['reference']} | "
            f"{r['ratio']} |"
        )
    s = result["scaling"]
    lines += [
        "",
        "| sphere-obstacle tasks | per call [us] [p10, p90] | us per added task | first call [s] |",
        "|---|---|---|---|",
    ]
    inc = ["", *(f"{x:.3f}" for x in s["us_per_task"])]
    for i, k in enumerate(s["tasks"]):
        lines.append(
            f"| {k} | {s['per_call_us_vs_tasks'][i]:.1f} [{s['p10_us_vs_tasks'][i]:.1f}, "
            f"{s['p90_us_vs_tasks'][i]:.1f}] | {inc[i]} | {s['first_call_s_vs_tasks'][i]:.2f} |"
        )
    lines += ["", "| batch size (100 tasks) | per call [us] | per state [us] |", "|---|---|---|"]
    lines += [
        f"| {b} | {t:.1f} | {t / b:.2f} |"
        for b, t in zip(s["batch"], s["per_call_us_vs_batch"], strict=True)
    ]
    if result.get("ablation"):
        from pbds.bench.ablation import format_rows

        lines += ["", "What each change bought (before/after in this run):", ""]
        lines += format_rows(result["ablation"])
    lines += ["", f"peak RSS of the harness process: {result['peak_rss_mb']:.0f} MB"]
    return "\n".join(lines)
