"""Small-vector arithmetic over the last axis, written out component by component.

The sphere-distance families evaluate hundreds of members at once, each on 3-vectors. Written
with ``jnp.sum(..., axis=-1)``, ``jnp.max``, ``argmax`` or a batched ``einsum`` of 3x3
matrices, every such step is a separate XLA kernel (a reduction or a batched dot). The same
formulas written over the components (``a[..., 0] * b[..., 0] + ...``) are elementwise and XLA
fuses them into a few loops. Values are those of the ``jnp`` forms up to the order of the
additions.

A reduction or a dot is also where XLA stores a value; without them a long elementwise chain
is fused into every consumer and recomputed for every element of a broadcast output (a
family's box arithmetic once per column of its (K, m) Jacobian rows, measured 3x slower).
:func:`materialise` stores a value where that matters. Measured on the public Panda policy
(``pbds.bench.panda_public``, docs/BENCHMARKS.md): the sphere-box family written with these and
materialised before its rows, 5-8% off the single call, batched throughput unchanged; the
sphere-pair family and the screw rows kept their reductions (unrolled, the batched call lost
10-15%).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

__all__ = ["box_distance_rates", "dot", "materialise", "matvec", "max_last", "rmatvec"]

Array = jax.Array


def dot(a: Array, b: Array) -> Array:
    """``sum_i a[..., i] b[..., i]`` (..., n) x (..., n) -> (...), unrolled."""
    return functools.reduce(jnp.add, [a[..., i] * b[..., i] for i in range(a.shape[-1])])


def max_last(a: Array) -> Array:
    """``max_i a[..., i]`` (..., n) -> (...), unrolled."""
    return functools.reduce(jnp.maximum, [a[..., i] for i in range(a.shape[-1])])


def matvec(A: Array, v: Array) -> Array:
    """``A v`` for (..., n, n) matrices and (..., n) vectors, unrolled."""
    return jnp.stack([dot(A[..., i, :], v) for i in range(A.shape[-2])], axis=-1)


def rmatvec(A: Array, v: Array) -> Array:
    """``A^T v`` for (..., n, n) matrices and (..., n) vectors, unrolled."""
    return jnp.stack([dot(A[..., :, i], v) for i in range(A.shape[-1])], axis=-1)


def materialise(tree):
    """``tree`` unchanged, computed once and stored: broadcast consumers read it instead of
    recomputing its producers per element (``jax.lax.optimization_barrier`` does not do this
    on the CPU: XLA's CPU pipeline removes barriers before fusion)."""
    return jax.tree.map(_stored, tree)


def _stored(x: Array) -> Array:
    # XLA's CPU pipeline drops optimisation barriers before fusion, and it fuses cheap
    # elementwise producers into consumers that broadcast them; it never fuses an expensive
    # one (a division) there. Hence x / 1, with the 1 written so that it does not fold:
    # min(|x|, 0) is 0 (NaN for NaN x, which stays NaN; inf / 1 stays inf).
    return x / (1.0 + jnp.minimum(jnp.abs(x), 0.0))


def box_distance_rates(
    c: Array, u: Array, centre: Array, R: Array, h: Array
) -> tuple[Array, Array]:
    """(d, ddot) (K,): the signed distances of K points c (3, K) (component-major) to K
    oriented boxes (``centre`` (K, 3), ``R`` (K, 3, 3) box-to-world, half extents ``h``
    (K, 3)) and their rates at point velocities u (3, K): in box coordinates p = R^T (c -
    centre), q = |p| - h, outside (max q > 0) d = |max(q, 0)| and ddot = sign(p) max(q, 0)
    . R^T u / d; inside d = max q and ddot the nearest face's (the first largest q) rate.
    |m| is max m |m / max m| (``pbds.geometry.safe_norm``: no under- or overflow). Every
    step is over (K,) components; the two results are stored as one (K, 2) array, one loop
    (two would repeat the chain). Measured on the public Panda policy's 880 members (same
    process, interleaved): 59 -> 56 us for the values alone, 8 -> 7 kernels."""
    dc = [c[i] - centre[:, i] for i in range(3)]
    p = [sum(dc[i] * R[:, i, j] for i in range(3)) for j in range(3)]
    pu = [sum(u[i] * R[:, i, j] for i in range(3)) for j in range(3)]
    q = [jnp.abs(p[j]) - h[:, j] for j in range(3)]
    qmax = jnp.maximum(jnp.maximum(q[0], q[1]), q[2])
    outside = qmax > 0.0
    sgu = [jnp.where(p[j] >= 0.0, pu[j], -pu[j]) for j in range(3)]  # sign(p) R^T u
    inv = 1.0 / jnp.where(outside, qmax, 1.0)
    s = [jnp.maximum(q[j], 0.0) * inv for j in range(3)]
    ns = jnp.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    f0 = (q[0] >= q[1]) & (q[0] >= q[2])
    f1 = q[1] >= q[2]
    dd_in = jnp.where(f0, sgu[0], jnp.where(f1, sgu[1], sgu[2]))
    dd_out = (s[0] * sgu[0] + s[1] * sgu[1] + s[2] * sgu[2]) / jnp.where(outside, ns, 1.0)
    d = jnp.where(outside, qmax * ns, qmax)
    both = materialise(jnp.stack([d, jnp.where(outside, dd_out, dd_in)], -1))
    return both[:, 0], both[:, 1]
