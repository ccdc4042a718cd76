"""What each engine change bought, before and after measured in the same run (``pbds bench
perf`` prints these rows beside the figures; see docs/BENCHMARKS.md).

- XLA's CPU schedule: one mug-scene call (``scene.acceleration``'s compiled core) compiled
  with XLA's default (concurrency-optimised) schedule against :data:`pbds.policy.
  SEQUENTIAL_SCHEDULE` (memory-optimised: kernels mostly in sequence; see there);
- closed-form map jets in the engine: ``policy.chart_terms`` of the mug policy with every
  map pushed by nested ``jvp`` (``pbds.policy.push_jet``) against ``pbds.policy.push`` (the
  maps' own ``jet``: analytic arm kinematics and sphere-distance families, and no product
  with the identity root Jacobian);
- the scene's hand-fused evaluator ``pbds.scenes.fast_tree`` against the engine (both with
  map jets);
- the batched call with the grasp selection run only for the states that need it, against
  the plain ``vmap`` of the single call (whose ``lax.cond`` becomes a select that runs the
  selection for every state): 256 states, one in five due for a new selection (as along a
  trajectory in mode 0 with the mug moving: every 50 ms at a 10 ms period).

The alternatives are compiled side by side and timed interleaved (5 rounds of n calls; the
median of the round medians), so the ratios hold on a loaded machine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["run"]


def _interleaved(fns: dict[str, Callable[[], Any]], n: int, rounds: int = 5) -> dict[str, float]:
    from pbds.bench.perf import time_calls

    res: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            res[k].append(time_calls(f, n, 10)["median_us"])
    return {k: float(np.median(v)) for k, v in res.items()}


def _nested_jvp_push(f: Any, jet: tuple) -> tuple:
    from pbds import policy as pp

    y, u, k, J = jet
    if J is None:
        J = jnp.eye(y.shape[0], dtype=y.dtype)
    return pp.push_jet(f, (y, u, k, J))


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Rows {change, before_us, after_us, speedup, what}."""
    from pbds import policy as pp
    from pbds.scenes import MugState, mug_grasp
    from pbds.scenes.fast_tree import fast_terms

    n = 100 if quick else 500
    scene = mug_grasp(5)
    core = scene._core
    mug = scene._mug
    rng = np.random.default_rng(0)
    q = jnp.asarray(scene.q0 + 0.05 * rng.normal(size=7))
    qd = jnp.asarray(0.1 * rng.normal(size=7))
    _, st = scene.acceleration(np.asarray(q), np.asarray(qd), 2.99, scene.initial_state)
    st = MugState(jnp.asarray(st.data))
    t = jnp.asarray(3.0)
    default = jax.jit(core._accel)
    tuned = jax.jit(core._accel, compiler_options=pp.SEQUENTIAL_SCHEDULE)
    for f in (default, tuned):
        jax.block_until_ready(f(mug, q, qd, t, st))
    sched = _interleaved(
        {
            "default": lambda: default(mug, q, qd, t, st)[0],
            "tuned": lambda: tuned(mug, q, qd, t, st)[0],
        },
        n,
    )
    pol = scene.policy
    new_push = pp.push
    try:
        pp.push = _nested_jvp_push
        eng_old = pp.jit(lambda a, b: pol.chart_terms(0, a, b))
        jax.block_until_ready(eng_old(q, qd))
    finally:
        pp.push = new_push
    eng_new = pp.jit(lambda a, b: pol.chart_terms(0, a, b))
    fast = pp.jit(lambda a, b: fast_terms(pol, a, b))
    for f in (eng_new, fast):
        jax.block_until_ready(f(q, qd))
    eng = _interleaved(
        {
            "old": lambda: eng_old(q, qd),
            "new": lambda: eng_new(q, qd),
            "fast": lambda: fast(q, qd),
        },
        n,
    )

    B = 256
    tb = jnp.linspace(0.5, 5.0, B)
    p0 = np.asarray(jax.vmap(mug.position)(tb))
    stale = np.arange(B) % 5 == 0
    at = np.where(stale[:, None], p0 - np.array([0.01, 0.0, 0.0]), p0)
    az = np.tile(np.asarray(st.azimuth), (B, 1))
    data = jnp.asarray(np.concatenate([np.zeros((B, 1)), az, at, np.asarray(tb)[:, None] - 0.1], 1))
    Q = jnp.asarray(scene.q0 + 0.05 * rng.normal(size=(B, 7)))
    QD = jnp.asarray(0.1 * rng.normal(size=(B, 7)))
    plain = jax.jit(
        lambda Q_, QD_, T_, D_: jax.lax.map(
            lambda a: core._accel(mug, a[0], a[1], a[2], MugState(a[3])),
            (Q_, QD_, T_, D_),
            batch_size=64,
        )
    )
    chunked = jax.jit(lambda Q_, QD_, T_, D_: core._batched(mug, Q_, QD_, T_, MugState(D_), 64))
    for f in (plain, chunked):
        jax.block_until_ready(f(Q, QD, tb, data))
    bat = _interleaved(
        {
            "plain": lambda: plain(Q, QD, tb, data)[0],
            "chunked": lambda: chunked(Q, QD, tb, data)[0],
        },
        3 if quick else 10,
        3,
    )

    def row(change, before, after, what):
        return {
            "change": change,
            "before_us": before,
            "after_us": after,
            "speedup": before / after,
            "what": what,
        }

    return [
        row(
            "XLA CPU schedule: memory-optimised (pbds.policy.SEQUENTIAL_SCHEDULE) for single calls",
            sched["default"],
            sched["tuned"],
            "one mug-scene call (compiled core of scene.acceleration)",
        ),
        row(
            "engine: maps' closed-form jets (pbds.policy.push) instead of nested jvp",
            eng["old"],
            eng["new"],
            f"policy.chart_terms of the mug policy ({scene.info['num_tasks']} tasks)",
        ),
        row(
            "hand-fused evaluator (pbds.scenes.fast_tree) instead of the engine",
            eng["new"],
            eng["fast"],
            "the same (P, r), both with closed-form jets",
        ),
        row(
            "batched call: grasp selection only for the states due for one (not all)",
            bat["plain"] / B,
            bat["chunked"] / B,
            "per state of a 256-state batched mug-scene call, 1 in 5 due",
        ),
    ]


def format_rows(rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| change | what is timed | before [us] | after [us] | speedup |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['change']} | {r['what']} | {r['before_us']:.1f} | {r['after_us']:.1f} | "
            f"{r['speedup']:.2f}x |"
        )
    return lines
