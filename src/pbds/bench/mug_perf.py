"""The mug-scene figures of ``pbds bench perf``: per-call time along a real trajectory, build to
first acceleration, batched throughput and the peak memory of ``pbds demo mug``.

A control loop calls ``scene.acceleration(q, qd, t, state)`` once per period and passes the
state returned by the previous call to the next one. The per-call figure replays exactly that
along the scene's own closed-loop trajectory (scenario 5: the mug moves for most of it, so the
grasp point is re-chosen every 50 ms in mode 0 and the state machine switches to mode 1 near
the end): the states of the rollout, the time of each sample and the carried state. The
batched figure evaluates 1024 of those states (each with its own time and state) in one
``scene.batched_acceleration`` call.

The per-call figures are measured twice: in a fresh process pinned to one CPU before JAX
starts (``pbds.realtime.pin_cpu``, how a control loop runs; see there why it matters) and in
the harness process with XLA's default thread pool on every CPU.

Build-to-first-acceleration and peak memory are measured in fresh subprocesses (a process that
has already compiled other policies would understate the first, and its peak would mix in
everything else the harness did).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from typing import Any

import jax
import numpy as np

__all__ = [
    "bench_mug",
    "first_acceleration",
    "peak_memory_demo_mug",
    "pinned_replay",
    "replay_figures",
    "replay_states",
]

SCENARIO = 5


def replay_states(scene: Any, traj: Any) -> list[Any]:
    """The state passed to each call of a control loop that replays ``traj`` (carried from
    the previous call, the scene's initial state at the first)."""
    state = scene.initial_state
    states = []
    for k in range(len(traj)):
        states.append(state)
        _, state = scene.acceleration(traj.x[k], traj.v[k], float(traj.t[k]), state)
    return states


def _replay_timed(scene: Any, traj: Any, n: int, period: float | None = None) -> np.ndarray:
    """Latencies [us] of n calls along the trajectory (restarted at its end); ``period``
    [s]: sleep until the next tick of a loop at that period before each call."""
    N = len(traj)
    out = np.empty(n)
    state = scene.initial_state
    tick = time.perf_counter()
    for i in range(n):
        k = i % N
        if k == 0:
            state = scene.initial_state
        if period is not None:
            tick += period
            pause = tick - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
        t0 = time.perf_counter_ns()
        qdd, state = scene.acceleration(traj.x[k], traj.v[k], float(traj.t[k]), state)
        jax.block_until_ready(qdd)
        out[i] = (time.perf_counter_ns() - t0) / 1e3
    return out


def _stats(us: np.ndarray) -> dict[str, float]:
    return {
        "median_us": float(np.median(us)),
        "p10_us": float(np.percentile(us, 10)),
        "p90_us": float(np.percentile(us, 90)),
        "calls": int(us.size),
    }


def _fmt(t: dict[str, float]) -> str:
    return f"{t['median_us']:.1f} us [{t['p10_us']:.1f}, {t['p90_us']:.1f}]"


_FIRST = """
import json, time
t0 = time.perf_counter()
import jax
from pbds.scenes.mug_grasp import timed_first_acceleration
t1 = time.perf_counter()
build, first = timed_first_acceleration({scenario})
print(json.dumps({{"import_s": t1 - t0, "build_s": build, "first_acceleration_s": first}}))
"""

_PEAK = """
import json, resource, runpy, sys
sys.argv = ["pbds", "demo", "mug", "--scenario", "{scenario}", "--out", {out!r}]
code = 0
try:
    runpy.run_module("pbds.cli", run_name="__main__")
except SystemExit as e:
    code = e.code or 0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps({{"exit": code, "peak_rss_mb": peak}}))
"""


_PINNED = """
import json
import pbds.realtime
cpu = pbds.realtime.pin_cpu()
from pbds.bench.mug_perf import replay_figures
print(json.dumps(dict(replay_figures({n}, {paced}), cpu=cpu)))
"""


def replay_figures(n: int, paced: int) -> dict[str, Any]:
    """{"one": stats of n back-to-back calls, "paced": stats of ``paced`` calls at 1 kHz}
    along the scenario's closed-loop trajectory, the state carried (after a warm-up)."""
    from pbds import scenes

    scene = scenes.mug_grasp(SCENARIO)
    traj = scene.rollout()
    _replay_timed(scene, traj, min(200, len(traj)))  # warm-up
    one = _stats(_replay_timed(scene, traj, n))
    return {"one": one, "paced": _stats(_replay_timed(scene, traj, paced, period=1e-3))}


def pinned_replay(n: int, paced: int) -> dict[str, Any] | None:
    """``replay_figures`` in a fresh process pinned to one CPU before JAX starts
    (``pbds.realtime.pin_cpu``: the configuration of a control loop); None if it failed."""
    return _child(_PINNED.format(n=int(n), paced=int(paced)), timeout=900)


def _child(code: str, timeout: float) -> dict[str, Any] | None:
    try:
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout
        )
        return json.loads(res.stdout.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError):
        return None


def first_acceleration(scenario: int = SCENARIO) -> dict[str, Any] | None:
    """Build to first acceleration in a fresh process: {import_s, build_s,
    first_acceleration_s} (None if the child failed)."""
    return _child(_FIRST.format(scenario=int(scenario)), timeout=600)


def peak_memory_demo_mug(scenario: int = SCENARIO) -> dict[str, Any] | None:
    """Peak resident memory of ``pbds demo mug --scenario N`` in its own process (its
    ``ru_maxrss``), writing to a temporary directory: {exit, peak_rss_mb, wall_s}."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = _child(_PEAK.format(scenario=int(scenario), out=tmp), timeout=1800)
        if out is not None:
            out["wall_s"] = time.perf_counter() - t0
        return out


def bench_mug(n: int, quick: bool) -> list[dict[str, Any]]:
    """Rows of the mug figures (see the module docstring)."""
    from pbds import scenes

    rows: list[dict[str, Any]] = []
    first = first_acceleration()
    if first is not None:
        s = first["build_s"] + first["first_acceleration_s"]
        rows.append(
            {
                "figure": "mug scene: build to first acceleration (trace + compile)",
                "value": f"{s:.2f} s",
                "target": "<= 10 s",
                "reference": f"fresh process (import {first['import_s']:.1f} s not counted)",
                "ratio": "",
                "ok": bool(s <= 10.0),
                "seconds": s,
            }
        )
    n_paced = min(n, 300 if quick else 2000)
    pinned = pinned_replay(n, n_paced)
    default = replay_figures(n, n_paced)
    if pinned is not None:
        rows += _call_rows(
            pinned, "control process pinned to one CPU (pbds.realtime.pin_cpu)", "pinned"
        )
    rows += _call_rows(
        default, "default threads (not pinned; XLA's pool on every CPU)", "default threads"
    )
    scene = scenes.mug_grasp(SCENARIO)
    traj = scene.rollout()
    rows.append(_batched_row(scene, traj, quick))
    if not quick:
        mem = peak_memory_demo_mug()
        if mem is not None:
            rows.append(
                {
                    "figure": f"peak memory of `pbds demo mug --scenario {SCENARIO}`",
                    "value": f"{mem['peak_rss_mb']:.0f} MB",
                    "target": "<= 1.5 GB",
                    "reference": f"its own process (ru_maxrss), {mem['wall_s']:.0f} s wall",
                    "ratio": "",
                    "ok": bool(mem["exit"] == 0 and mem["peak_rss_mb"] <= 1536.0),
                    "peak_rss_mb": mem["peak_rss_mb"],
                }
            )
    return rows


def _call_rows(figs: dict[str, Any], config: str, short: str) -> list[dict[str, Any]]:
    """The back-to-back and paced rows of ``replay_figures`` output in one configuration."""
    one, paced = figs["one"], figs["paced"]
    call = f"mug scene (scenario {SCENARIO}, all tasks): one scene.acceleration call, state carried"
    return [
        {
            "figure": f"{call}, {config}",
            "value": _fmt(one),
            "target": "<= 250 us (stretch 100 us)",
            "reference": "PBDS.jl (paper): 2000-3300 us",
            "ratio": f"{2000.0 / one['median_us']:.0f}-{3300.0 / one['median_us']:.0f}x faster",
            "ok": bool(one["median_us"] <= 250.0),
            "ours": one,
        },
        {
            "figure": f"  ({short}, paced at 1 kHz: the process sleeps between calls)",
            "value": _fmt(paced),
            "target": "",
            "reference": f"{short} back-to-back calls above",
            "ratio": f"{paced['median_us'] / one['median_us']:.2f}x",
            "ok": True,
            "ours": paced,
        },
    ]


def _batched_row(scene: Any, traj: Any, quick: bool) -> dict[str, Any]:
    from pbds.scenes import MugState

    B = 1024
    states = replay_states(scene, traj)
    idx = np.linspace(0, len(traj) - 1, B).round().astype(int)
    Q, QD, T = traj.x[idx], traj.v[idx], traj.t[idx]
    S = MugState(np.stack([np.asarray(states[k].data) for k in idx]))
    jax.block_until_ready(scene.batched_acceleration(Q, QD, T, S)[0])
    reps = 3 if quick else 10
    tb = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(scene.batched_acceleration(Q, QD, T, S)[0])
        tb.append(time.perf_counter() - t0)
    rate = B / float(np.median(tb))
    t0 = time.perf_counter()
    for j, k in enumerate(idx):
        qdd, _ = scene.acceleration(Q[j], QD[j], float(T[j]), states[k])
    jax.block_until_ready(qdd)
    single = B / (time.perf_counter() - t0)
    return {
        "figure": "mug scene: 1024 trajectory states in one scene.batched_acceleration call",
        "value": f"{rate:,.0f} evals/s",
        "target": ">= 20,000 evals/s",
        "reference": f"1024 single calls: {single:,.0f} evals/s",
        "ratio": f"{rate / single:.1f}x",
        "ok": bool(rate >= 20_000),
        "evals_per_s": rate,
        "single_evals_per_s": single,
    }
