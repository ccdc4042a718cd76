"""Timing of the mug scene: ``python -m pbds.scenes.mug_timing [N]`` (run in a fresh process).

Prints, for scenario 5: build to first acceleration (trace + compile), the per-call time of
``scene.acceleration`` (median and 10th/90th percentiles of N calls after warm-up, default
1000; with the state carried from call to call as a control loop does, at a time when the
mug moves, and with the grasp-point selection forced at every call, its worst case), the
same policy evaluated by the engine (``policy.chart_terms``) and by
``pbds.scenes.fast_tree`` alone, and the batched throughput (1024 states).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np


def _stats(fn, n: int) -> dict[str, float]:
    import jax

    for _ in range(20):
        jax.block_until_ready(fn())
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts[i] = time.perf_counter() - t0
    us = ts * 1e6
    return {
        "median": float(np.median(us)),
        "p10": float(np.percentile(us, 10)),
        "p90": float(np.percentile(us, 90)),
    }


def main(n: int = 1000) -> dict[str, object]:
    t0 = time.perf_counter()
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    import jax.numpy as jnp

    from pbds.scenes import mug_grasp
    from pbds.scenes.fast_tree import fast_terms

    t1 = time.perf_counter()
    scene = mug_grasp(5)
    t2 = time.perf_counter()
    qdd, state = scene.acceleration(scene.q0, scene.qd0, 0.0, scene.initial_state)
    jax.block_until_ready(qdd)
    t3 = time.perf_counter()
    out: dict[str, object] = {
        "import_s": t1 - t0,
        "build_s": t2 - t1,
        "first_acceleration_s": t3 - t2,
        "build_to_first_s": t3 - t1,
    }
    rng = np.random.default_rng(0)
    q = scene.q0 + 0.05 * rng.normal(size=7)
    qd = 0.1 * rng.normal(size=7)
    # steady state: the state of the previous call, t = 3 s (mug moving at ~0.4 m/s)
    _, st = scene.acceleration(q, qd, 2.99, state)
    out["acceleration_us"] = _stats(lambda: scene.acceleration(q, qd, 3.0, st)[0], n)
    stale = scene.initial_state  # mug far from its t = 0 position: selection at every call
    out["acceleration_with_selection_us"] = _stats(
        lambda: scene.acceleration(q, qd, 3.0, stale)[0], n
    )
    pol = scene.policy
    qj, qdj = jnp.asarray(q), jnp.asarray(qd)
    eng = jax.jit(lambda a, b: pol.chart_terms(0, a, b))
    fast = jax.jit(lambda a, b: fast_terms(pol, a, b))
    out["engine_chart_terms_us"] = _stats(lambda: eng(qj, qdj), n)
    out["fast_terms_us"] = _stats(lambda: fast(qj, qdj), n)
    B = 1024
    Q = scene.q0 + 0.05 * rng.normal(size=(B, 7))
    QD = 0.1 * rng.normal(size=(B, 7))
    batch = _stats(lambda: scene.batched_acceleration(Q, QD, 3.0, st)[0], max(10, n // 100))
    out["batched_1024_evals_per_s"] = B / (batch["median"] * 1e-6)
    out["load_average"] = os.getloadavg()
    return out


if __name__ == "__main__":
    res = main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
    for k, v in res.items():
        if isinstance(v, dict):
            print(f"{k:34s} median {v['median']:8.1f}  p10 {v['p10']:8.1f}  p90 {v['p90']:8.1f}")
        elif isinstance(v, float):
            print(f"{k:34s} {v:10.2f}")
        else:
            print(f"{k:34s} {v}")
