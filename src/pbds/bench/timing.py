"""Timing of repeated calls, shared by ``pbds bench perf`` and its ablation rows
(:mod:`pbds.bench.perf`, :mod:`pbds.bench.ablation`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

__all__ = ["time_calls", "time_pair"]


def time_calls(fn: Callable[[], Any], n: int, warmup: int = 20) -> dict[str, float]:
    """Median, p10, p90 of ``fn()`` in microseconds (results blocked on)."""
    return time_pair(fn, None, n, warmup)[0]


def time_pair(
    fn: Callable[[], Any], other: Callable[[], Any] | None, n: int, warmup: int = 20
) -> tuple[dict[str, float], dict[str, float] | None]:
    """:func:`time_calls` of ``fn`` and ``other`` with their calls alternated (call i of
    each back to back), so that a ratio of the two is measured under the same load: timed
    one after the other, a machine shared with other work drifted between them by more
    than the ratios the benchmark judges (Fig. 5a: 1.39x to 2.23x in three runs)."""
    fns = (fn,) if other is None else (fn, other)
    for _ in range(warmup):
        for f in fns:
            jax.block_until_ready(f())
    ts = np.empty((len(fns), n))
    for i in range(n):
        for k, f in enumerate(fns):
            t0 = time.perf_counter_ns()
            jax.block_until_ready(f())
            ts[k, i] = (time.perf_counter_ns() - t0) / 1e3
    stats = [
        {
            "median_us": float(np.median(t)),
            "p10_us": float(np.percentile(t, 10)),
            "p90_us": float(np.percentile(t, 90)),
            "calls": int(n),
        }
        for t in ts
    ]
    return stats[0], (stats[1] if other is not None else None)
