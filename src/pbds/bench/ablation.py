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

- the arm Jacobian in screw form (``pbds.maps.arm_jacobian``) against the dense (3 S + 9, 7)
  matrix read by the sphere-distance families, and barrier exponents folded into products
  (``pbds.tasks.components.power``) against XLA's general ``pow``: ``fast_terms`` of the mug
  policy, one state and vmapped over 256 states;
- XLA's loop emitters and no YNN fusions (:data:`pbds.policy.LOOP_EMITTERS`,
  :data:`pbds.policy.NO_YNN_FUSION`) for the single call and for batched programs, and the
  1024-state batch split over one thread per CPU (``scene.batched_acceleration(workers=)``).

The alternatives are compiled side by side and timed interleaved (5 rounds of n calls; the
median of the round medians), so the ratios hold on a loaded machine.
"""

from __future__ import annotations

import os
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
    full = jax.jit(core._accel, compiler_options=pp.CPU_COMPILE_OPTIONS)
    for f in (default, tuned, full):
        jax.block_until_ready(f(mug, q, qd, t, st))
    sched = _interleaved(
        {
            "default": lambda: default(mug, q, qd, t, st)[0],
            "tuned": lambda: tuned(mug, q, qd, t, st)[0],
            "full": lambda: full(mug, q, qd, t, st)[0],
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

    node = pol.children[-1]
    dense_jet = lambda a, b: node.map.jet((a, b, jnp.zeros_like(a), None))  # noqa: E731

    pow_pol = jax.tree.map(lambda x: jnp.asarray(x) if isinstance(x, np.ndarray) else x, pol)

    def terms(p, dense):
        def f(a, b):
            pushed = {"kinematics": dense_jet(a, b)} if dense else None
            return fast_terms(p, a, b, pushed)

        return f

    opts = pp.BATCHED_COMPILE_OPTIONS
    single = {
        "dense": pp.jit(terms(pol, True)),
        "screw": pp.jit(terms(pol, False)),
    }
    many = {
        "dense": jax.jit(jax.vmap(terms(pol, True)), compiler_options=opts),
        "screw": jax.jit(jax.vmap(terms(pol, False)), compiler_options=opts),
        "pow": jax.jit(jax.vmap(terms(pow_pol, False)), compiler_options=opts),
    }
    for f in single.values():
        jax.block_until_ready(f(q, qd))
    for f in many.values():
        jax.block_until_ready(f(Q, QD))
    one = _interleaved({k: (lambda f=f: f(q, qd)) for k, f in single.items()}, n)
    vm = _interleaved({k: (lambda f=f: f(Q, QD)) for k, f in many.items()}, 3 if quick else 10, 3)
    ynn = jax.jit(lambda Q_, QD_, T_, D_: core._batched(mug, Q_, QD_, T_, MugState(D_), 64))
    noynn = jax.jit(
        lambda Q_, QD_, T_, D_: core._batched(mug, Q_, QD_, T_, MugState(D_), 64),
        compiler_options=opts,
    )
    for f in (ynn, noynn):
        jax.block_until_ready(f(Q, QD, tb, data))
    yn = _interleaved(
        {
            "ynn": lambda: ynn(Q, QD, tb, data)[0],
            "noynn": lambda: noynn(Q, QD, tb, data)[0],
        },
        3 if quick else 10,
        3,
    )
    B2 = 1024
    Q2 = np.asarray(scene.q0) + 0.05 * rng.normal(size=(B2, 7))
    QD2 = 0.1 * rng.normal(size=(B2, 7))
    T2 = np.linspace(0.5, 5.0, B2)
    workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1

    def batch(w):
        return lambda: scene.batched_acceleration(Q2, QD2, T2, st, workers=w)[0]

    for w in (1, workers):
        jax.block_until_ready(batch(w)())
    thr = _interleaved({"one": batch(1), "all": batch(workers)}, 2 if quick else 5, 3)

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
            "XLA loop emitters, no YNN fusions (pbds.policy.LOOP_EMITTERS, NO_YNN_FUSION)",
            sched["tuned"],
            sched["full"],
            "the same call, both with the memory-optimised schedule",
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
        row(
            "arm Jacobian in screw form (pbds.maps.arm_jacobian) instead of dense",
            one["dense"],
            one["screw"],
            "fast_terms of the mug policy, one state",
        ),
        row(
            "arm Jacobian in screw form, batched",
            vm["dense"] / B,
            vm["screw"] / B,
            "per state of fast_terms vmapped over 256 states",
        ),
        row(
            "barrier exponents folded into products (pbds.tasks.components.power)",
            vm["pow"] / B,
            vm["screw"] / B,
            "per state of fast_terms vmapped over 256 states",
        ),
        row(
            "batched programs: pbds.policy.BATCHED_COMPILE_OPTIONS (no YNN, loop emitters)",
            yn["ynn"] / B,
            yn["noynn"] / B,
            "per state of a 256-state batched mug-scene call",
        ),
        row(
            f"batch split over {workers} threads (scene.batched_acceleration workers)",
            thr["one"] / B2,
            thr["all"] / B2,
            "per state of a 1024-state scene.batched_acceleration call",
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
