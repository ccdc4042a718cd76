"""Timing of repeated calls, shared by ``pbds bench perf`` and its ablation rows
(:mod:`pbds.bench.perf`, :mod:`pbds.bench.ablation`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

__all__ = ["time_calls"]


def time_calls(fn: Callable[[], Any], n: int, warmup: int = 20) -> dict[str, float]:
    """Median, p10, p90 of ``fn()`` in microseconds (results blocked on)."""
    for _ in range(warmup):
        jax.block_until_ready(fn())
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        jax.block_until_ready(fn())
        ts[i] = (time.perf_counter_ns() - t0) / 1e3
    return {
        "median_us": float(np.median(ts)),
        "p10_us": float(np.percentile(ts, 10)),
        "p90_us": float(np.percentile(ts, 90)),
        "calls": int(n),
    }
