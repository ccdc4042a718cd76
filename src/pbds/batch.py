"""Evaluating a function of one state on many states fast on a CPU: chunks and threads.

Two measured facts shape it (docs/BENCHMARKS.md):

- one ``vmap`` over a thousand policy states is memory-bound (its working set leaves the
  cache): :func:`chunked` maps a vmapped function over chunks of ``chunk`` states with
  ``lax.map`` instead, 3x faster per state on the mug scene;
- XLA runs one program's kernels mostly one after another, so two programs on two cores
  give ~1.9x the throughput of one (against ~1.5x for XLA's own threading of one program):
  :func:`on_threads` splits the batch into equal slices, one per thread, all served by the
  one compiled program (slices are padded to one size).
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["chunked", "on_threads"]


def chunked(fn: Callable[..., Any], chunk: int) -> Callable[..., Any]:
    """``vmap(fn)`` over a leading batch axis B of every argument, evaluated as
    ``lax.map`` over ceil(B / chunk) chunks of ``chunk`` states (the last padded by
    repeating the last state); outputs have leading axis B. Jit the result."""

    def run(*args: Any) -> Any:
        B = jax.tree.leaves(args)[0].shape[0]
        C = max(1, min(int(chunk), B))
        n = -(-B // C)

        def padded(a: Any) -> Any:
            a = jnp.asarray(a)
            a = jnp.concatenate([a, jnp.repeat(a[-1:], n * C - B, axis=0)])
            return a.reshape(n, C, *a.shape[1:])

        out = jax.lax.map(lambda xs: jax.vmap(fn)(*xs), jax.tree.map(padded, args))
        return jax.tree.map(lambda o: o.reshape(n * C, *o.shape[2:])[:B], out)

    return run


def on_threads(
    fn: Callable[..., Any], arrays: tuple[np.ndarray, ...], workers: int, min_states: int = 1
) -> Any:
    """``fn(*arrays)`` (a compiled batched function, leading axis B) evaluated on
    ``workers`` equal slices of the batch at once, one per thread, each slice at least
    ``min_states`` long; outputs concatenated along the batch axis."""
    arrays = tuple(np.asarray(a) for a in arrays)
    B = arrays[0].shape[0]
    W = max(1, min(int(workers), B // max(1, int(min_states))))
    if W == 1:
        return jax.block_until_ready(fn(*arrays))
    H = -(-B // W)
    pad = W * H - B

    def part(a: np.ndarray, i: int) -> np.ndarray:
        a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)]) if pad else a
        return a[i * H : (i + 1) * H]

    def one(i: int) -> Any:
        return jax.block_until_ready(fn(*(part(a, i) for a in arrays)))

    with concurrent.futures.ThreadPoolExecutor(W, thread_name_prefix="pbds-batch") as pool:
        outs = list(pool.map(one, range(W)))
    return jax.tree.map(lambda *o: jnp.concatenate(o)[:B], *outs)
