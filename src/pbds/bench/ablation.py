"""What each engine change bought, before and after measured in the same run (``pbds bench
perf`` prints these rows beside the figures; see docs/BENCHMARKS.md).

- XLA's CPU schedule: one mug-scene call (``scene.acceleration``'s compiled core) compiled
  with XLA's default (concurrency-optimised) schedule against :data:`pbds.policy.
  SEQUENTIAL_SCHEDULE` (memory-optimised: kernels mostly in sequence; see there);
- closed-form map jets in the engine: ``policy.chart_terms`` of the mug policy with every
  map pushed by nested ``jvp`` (the generic ``Map.jet``, :func:`pbds.maps.base.push_jet`)
  against the maps' own ``jet`` (analytic arm kinematics and sphere-distance families);
- the batched call with the grasp selection run only for the states that need it, against
  the plain ``vmap`` of the single call (whose ``lax.cond`` becomes a select that runs the
  selection for every state): 256 states, one in five due for a new selection (as along a
  trajectory in mode 0 with the mug moving: every 50 ms at a 10 ms period).

- the arm Jacobian in screw form (``pbds.maps.arm_jacobian``) against the dense (3 S + 9, 7)
  matrix read by the sphere-distance families, and barrier exponents folded into products
  (``pbds.tasks.components.power``) against XLA's general ``pow``: ``policy.chart_terms`` of
  the mug policy, one state and vmapped over 256 states;
- XLA's loop emitters and no YNN fusions (:data:`pbds.compile.LOOP_EMITTERS`,
  :data:`pbds.compile.NO_YNN_FUSION`) for the single call and for batched programs, and the
  1024-state batch split over one thread per CPU (``scene.batched_acceleration(workers=)``).

The alternatives are compiled side by side and timed interleaved (5 rounds of n calls; the
median of the round medians), so the ratios hold on a loaded machine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import realtime
from pbds.bench.timing import time_calls

__all__ = ["run"]


def _interleaved(fns: dict[str, Callable[[], Any]], n: int, rounds: int = 5) -> dict[str, float]:
    res: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            res[k].append(time_calls(f, n, 10)["median_us"])
    return {k: float(np.median(v)) for k, v in res.items()}


def _generic_jets(children: tuple, jet: tuple) -> dict[str, tuple]:
    """The jets of every node of the tree pushed by the generic ``Map.jet`` (nested forward
    mode), by node name: the engine without the maps' closed forms at the nodes."""
    from pbds.fold import Node
    from pbds.maps.base import Map

    out: dict[str, tuple] = {}
    for c in children:
        if isinstance(c, Node):
            out[c.name] = Map.jet(c.map, jet)
            out.update(_generic_jets(c.children, out[c.name]))
    return out


def _row(change: str, before: float, after: float, what: str) -> dict[str, Any]:
    return {
        "change": change,
        "before_us": before,
        "after_us": after,
        "speedup": before / after,
        "what": what,
    }


class _Setup:
    """The mug scene, one state and a 256-state batch shared by both parts."""

    def __init__(self) -> None:
        from pbds.scenes import MugState, mug_grasp

        self.scene = scene = mug_grasp(5)
        self.core, self.mug, self.pol = scene._core, scene._mug, scene.policy
        rng = np.random.default_rng(0)
        self.rng = rng
        self.q = jnp.asarray(scene.q0 + 0.05 * rng.normal(size=7))
        self.qd = jnp.asarray(0.1 * rng.normal(size=7))
        q, qd = np.asarray(self.q), np.asarray(self.qd)
        _, st = scene.acceleration(q, qd, 2.99, scene.initial_state)
        self.st = MugState(jnp.asarray(st.data))
        self.t = jnp.asarray(3.0)
        B = self.B = 256
        tb = self.tb = jnp.linspace(0.5, 5.0, B)
        p0 = np.asarray(jax.vmap(self.mug.position)(tb))
        stale = np.arange(B) % 5 == 0
        at = np.where(stale[:, None], p0 - np.array([0.01, 0.0, 0.0]), p0)
        az = np.tile(np.asarray(self.st.azimuth), (B, 1))
        cols = [np.zeros((B, 1)), az, at, np.asarray(tb)[:, None] - 0.1]
        self.data = jnp.asarray(np.concatenate(cols, 1))
        self.Q = jnp.asarray(scene.q0 + 0.05 * rng.normal(size=(B, 7)))
        self.QD = jnp.asarray(0.1 * rng.normal(size=(B, 7)))

    def terms(self, policy: Any, dense: bool) -> Callable:
        """``policy.chart_terms``; ``dense``: the kinematics jet with a dense Jacobian."""
        from pbds.maps.jacobian import Dense, Identity

        node = policy.children[-1]

        def f(a, b):
            if not dense:
                return policy.chart_terms(0, a, b)
            y, u, k, J = node.map.jet((a, b, jnp.zeros_like(a), Identity(a.shape[0])))
            return policy.chart_terms(0, a, b, pushed={node.name: (y, u, k, Dense(J.dense()))})

        return f


def single_rows(quick: bool = False) -> list[dict[str, Any]]:
    """The single-state rows (run them in the process configuration being reported)."""
    from pbds import policy as pp

    n = 100 if quick else 500
    S = _Setup()
    core, mug, pol, q, qd, t, st = S.core, S.mug, S.pol, S.q, S.qd, S.t, S.st
    variants = {
        "default": jax.jit(core._accel),
        "tuned": jax.jit(core._accel, compiler_options=pp.SEQUENTIAL_SCHEDULE),
        "noynn": jax.jit(core._accel, compiler_options=pp.CPU_COMPILE_OPTIONS),
        "full": jax.jit(core._accel, compiler_options=pp.ARM_COMPILE_OPTIONS),
    }
    for f in variants.values():
        jax.block_until_ready(f(mug, q, qd, t, st))
    sched = _interleaved({k: (lambda f=f: f(mug, q, qd, t, st)[0]) for k, f in variants.items()}, n)
    from pbds.maps.jacobian import Identity

    def generic(a, b):
        root = (a, b, jnp.zeros_like(a), Identity(a.shape[0]))
        return pol.chart_terms(0, a, b, pushed=_generic_jets(pol.children, root))

    fns = {
        "old": pp.jit(generic),
        "new": pp.jit(lambda a, b: pol.chart_terms(0, a, b)),
        "dense": pp.jit(S.terms(pol, True)),
    }
    for f in fns.values():
        jax.block_until_ready(f(q, qd))
    eng = _interleaved({k: (lambda f=f: f(q, qd)) for k, f in fns.items()}, n)
    return [
        _row(
            "XLA CPU schedule: memory-optimised (pbds.compile.SEQUENTIAL_SCHEDULE), single calls",
            sched["default"],
            sched["tuned"],
            "one mug-scene call (compiled core of scene.acceleration)",
        ),
        _row(
            "no YNN fusions (pbds.compile.NO_YNN_FUSION; CPU_COMPILE_OPTIONS)",
            sched["tuned"],
            sched["noynn"],
            "the same call, both with the memory-optimised schedule",
        ),
        _row(
            "XLA loop emitters on top (pbds.compile.LOOP_EMITTERS; ARM_COMPILE_OPTIONS)",
            sched["noynn"],
            sched["full"],
            "the same call",
        ),
        _row(
            "engine: maps' closed-form jets (Map.jet overrides) instead of nested jvp",
            eng["old"],
            eng["new"],
            f"policy.chart_terms of the mug policy ({S.scene.info['num_tasks']} tasks)",
        ),
        _row(
            "arm Jacobian in screw form (pbds.maps.arm_jacobian) instead of dense",
            eng["dense"],
            eng["new"],
            "policy.chart_terms of the mug policy, one state",
        ),
    ]


def batched_rows(quick: bool = False) -> list[dict[str, Any]]:
    """The batched rows (run them with every CPU available)."""
    from pbds import policy as pp
    from pbds.scenes import MugState

    S = _Setup()
    core, mug, pol, B = S.core, S.mug, S.pol, S.B
    Q, QD, tb, data = S.Q, S.QD, S.tb, S.data
    reps = 3 if quick else 10
    opts = pp.BATCHED_COMPILE_OPTIONS

    def batched(**kw):
        return jax.jit(
            lambda Q_, QD_, T_, D_: core._batched(mug, Q_, QD_, T_, MugState(D_), 64), **kw
        )

    plain = jax.jit(
        lambda Q_, QD_, T_, D_: jax.lax.map(
            lambda a: core._accel(mug, a[0], a[1], a[2], MugState(a[3])),
            (Q_, QD_, T_, D_),
            batch_size=64,
        )
    )
    progs = {"plain": plain, "ynn": batched(), "tuned": batched(compiler_options=opts)}
    for f in progs.values():
        jax.block_until_ready(f(Q, QD, tb, data))
    bat = _interleaved({k: (lambda f=f: f(Q, QD, tb, data)[0]) for k, f in progs.items()}, reps, 3)
    pow_pol = jax.tree.map(lambda x: jnp.asarray(x) if isinstance(x, np.ndarray) else x, pol)
    many = {
        "dense": jax.jit(jax.vmap(S.terms(pol, True)), compiler_options=opts),
        "screw": jax.jit(jax.vmap(S.terms(pol, False)), compiler_options=opts),
        "pow": jax.jit(jax.vmap(S.terms(pow_pol, False)), compiler_options=opts),
    }
    for f in many.values():
        jax.block_until_ready(f(Q, QD))
    vm = _interleaved({k: (lambda f=f: f(Q, QD)) for k, f in many.items()}, reps, 3)
    B2 = 1024
    Q2 = np.asarray(S.scene.q0) + 0.05 * S.rng.normal(size=(B2, 7))
    QD2 = 0.1 * S.rng.normal(size=(B2, 7))
    T2 = np.linspace(0.5, 5.0, B2)
    workers = realtime.usable_cpus()

    def batch(w):
        return lambda: S.scene.batched_acceleration(Q2, QD2, T2, S.st, workers=w)[0]

    for w in (1, workers):
        jax.block_until_ready(batch(w)())
    thr = _interleaved({"one": batch(1), "all": batch(workers)}, 2 if quick else 5, 3)
    return [
        _row(
            "batched call: grasp selection only for the states due for one (not all)",
            bat["plain"] / B,
            bat["ynn"] / B,
            "per state of a 256-state batched mug-scene call, 1 in 5 due",
        ),
        _row(
            "arm Jacobian in screw form, batched",
            vm["dense"] / B,
            vm["screw"] / B,
            "per state of policy.chart_terms vmapped over 256 states",
        ),
        _row(
            "barrier exponents folded into products (pbds.tasks.components.power)",
            vm["pow"] / B,
            vm["screw"] / B,
            "per state of policy.chart_terms vmapped over 256 states",
        ),
        _row(
            "batched programs: pbds.compile.BATCHED_COMPILE_OPTIONS (no YNN, loop emitters)",
            bat["ynn"] / B,
            bat["tuned"] / B,
            "per state of a 256-state batched mug-scene call",
        ),
        _row(
            f"batch split over {workers} threads (scene.batched_acceleration workers)",
            thr["one"] / B2,
            thr["all"] / B2,
            "per state of a 1024-state scene.batched_acceleration call",
        ),
    ]


_PINNED = """
import json
import pbds.realtime
pbds.realtime.pin_cpu()
from pbds.bench.ablation import single_rows
print(json.dumps(single_rows({quick})))
"""


def run(quick: bool = False) -> list[dict[str, Any]]:
    """Rows {change, before_us, after_us, speedup, what}: the single-state rows in a fresh
    process pinned to one CPU (the control-loop configuration; in this process if that
    child fails), the batched ones here with every CPU."""
    from pbds.bench.mug_perf import _child

    pinned = _child(_PINNED.format(quick=bool(quick)), timeout=900)
    if pinned is None:
        pinned = single_rows(quick)
    else:
        for r in pinned:
            r["what"] += " (pinned to one CPU)"
    return pinned + batched_rows(quick)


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
