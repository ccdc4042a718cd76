r"""Distance functions for obstacle task maps: pure, float64, ``jit``/``vmap``/``grad``-safe.

Every function takes one point ``x`` (shape ``(n,)``) and the shape parameters as arrays and
returns a scalar; batch with :func:`jax.vmap`. Nothing branches in Python on traced values, so
all of them can be traced, differentiated (forward and reverse, to any order) and batched, also
with respect to the shape parameters (moving obstacles).

Smoothness and singular sets
----------------------------
A Euclidean distance is not differentiable everywhere: it has kinks on its zero set (for the
unsigned distances), on the medial set (points with more than one nearest surface point: the
centre of a sphere, the axis of a cylinder wall, the diagonal planes inside a box) and the
Hessian of an exact distance jumps across the boundaries of the face / edge / corner regions of a
polytope. At the kinks these functions return the exact value and a finite *safe substitute*
for the derivatives instead of NaN (built from :func:`safe_norm`: ``|v|`` with zero gradient and
zero Hessian at ``v == 0``, and ``jnp.where`` guards on both branches): values, gradients
(w.r.t. the point and the shape parameters), Hessians and Hessian-vector products are finite
at the singular points themselves. Near a medial set the exact Hessian grows like one over the
distance to it (e.g. ``1 / rho`` near a cylinder axis); that is geometry, not round-off.

Summary (sign; smoothness away from the listed singular sets; singular sets):

- :func:`sphere_distance`: signed; C-infinity; the centre.
- :func:`segment_distance`: unsigned; C^{1,1} (Hessian jumps at the end planes); the segment.
- :func:`capsule_distance`: signed; as :func:`segment_distance`; the segment.
- :func:`box_distance`: signed; C^{1,1} outside, C^1 across the face interiors; edges and
  corners (on the surface) and the inner medial set.
- :func:`box_distance_smooth`: signed, approximate (bounded error); C^2 outside; inner set only.
- :func:`cylinder_distance`: signed; as :func:`box_distance` in the meridian plane; the rims
  and the inner medial set (including the axis where the lateral wall is nearest).
- :func:`cup_distance`: unsigned; C^{1,1}; the surface, the axis where the wall is nearest and
  the inner medial set (wall and bottom equally near).

Away from those sets the exact distances have gradient norm exactly 1.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from pbds.errors import ShapeError

__all__ = [
    "box_distance",
    "box_distance_smooth",
    "capsule_distance",
    "cup_distance",
    "cylinder_distance",
    "safe_norm",
    "segment_distance",
    "smooth_norm",
    "sphere_distance",
]

_F = jnp.float64
# Lengths below this (1e-50, in the units of the inputs) count as zero where a length divides:
# a segment shorter than it is a point, a rounding smaller than it is no rounding. This keeps the
# intermediate derivatives of 1 / length finite (no inf * 0 = NaN) up to second order.
_TINY_LENGTH = 1e-50


def _arr(a, name: str, shape: tuple[int, ...] | None = None) -> jnp.ndarray:
    """``a`` as a float64 array; static shape check (shapes are static under ``jit``)."""
    a = jnp.asarray(a, dtype=_F)
    if shape is not None and a.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {a.shape}")
    return a


def _point(x, dims: tuple[int, ...] = (2, 3)) -> jnp.ndarray:
    x = jnp.asarray(x, dtype=_F)
    if x.ndim != 1 or x.shape[0] not in dims:
        want = " or ".join(f"({d},)" for d in dims)
        raise ShapeError(f"x must have shape {want} (use jax.vmap to batch), got {x.shape}")
    return x


# --------------------------------------------------------------------------------------------
# norms
# --------------------------------------------------------------------------------------------


def safe_norm(v) -> jnp.ndarray:
    r"""Euclidean norm over the last axis, ``|v|``, with finite derivatives at ``v = 0``.

    At ``v = 0`` the value is 0 and the gradient and Hessian are zero (the safe substitute for
    the undefined derivatives of ``|v|`` there); elsewhere all derivatives are exact. The norm
    is computed as ``m * |v / m|`` with ``m = max_i |v_i|`` held constant under
    differentiation (``|v|`` does not depend on ``m``), so neither the value nor the
    derivatives under- or overflow for tiny or huge ``v`` (e.g. ``v = (1e-200, 0, 0)`` has an
    exact gradient and a finite Hessian ``(I - u u^T) / |v|``).
    """
    v = jnp.asarray(v, dtype=_F)
    m = lax.stop_gradient(jnp.max(jnp.abs(v), axis=-1, keepdims=True))
    nonzero = m > 0.0
    m_safe = jnp.where(nonzero, m, 1.0)
    s = v / m_safe
    sq = jnp.sum(s * s, axis=-1)
    nz = nonzero[..., 0]
    n = m_safe[..., 0] * jnp.sqrt(jnp.where(nz, sq, 1.0))
    return jnp.where(nz, n, 0.0)


def smooth_norm(v, eps) -> jnp.ndarray:
    r"""``sqrt(|v|^2 + eps^2)`` over the last axis: C-infinity in ``v`` for ``eps != 0``.

    Its gradient ``v / smooth_norm`` has norm < 1 and its Hessian is bounded by ``1 / |eps|``,
    which keeps ``J-dot q-dot`` of a distance-to-goal map bounded at the goal. Computed as
    :func:`safe_norm` of ``(v, eps)``, so ``eps = 0`` degrades gracefully to :func:`safe_norm`;
    for an ``eps`` known at trace time and non-zero, directly (the same value to rounding).
    """
    v = jnp.asarray(v, dtype=_F)
    try:  # a constant eps != 0: no underflow to guard against, so no scaling (4 kernels less
        e2 = float(eps) ** 2  # per norm and derivative order); overflows only for |v| > 1e154
    except (TypeError, jax.errors.ConcretizationTypeError):
        e2 = 0.0
    if e2 > 0.0:
        return jnp.sqrt(jnp.sum(v * v, axis=-1) + e2)
    e = jnp.broadcast_to(jnp.asarray(eps, dtype=_F), v.shape[:-1])[..., None]
    return safe_norm(jnp.concatenate([v, e], axis=-1))


# --------------------------------------------------------------------------------------------
# sphere, segment, capsule
# --------------------------------------------------------------------------------------------


def sphere_distance(x, center, radius) -> jnp.ndarray:
    r"""Signed distance ``|x - c| - r`` to a ball (any dimension; a disc in 2-D).

    At ``x == c`` the gradient w.r.t. ``x`` is zero (safe substitute) and the Hessian is zero.
    """
    x = _point(x)
    c = _arr(center, "center", x.shape)
    r = _arr(radius, "radius", ())
    return safe_norm(x - c) - r


def _segment_closest(x, a, b) -> jnp.ndarray:
    ab = b - a
    ap = x - a
    l2 = jnp.dot(ab, ab)
    pos = l2 > _TINY_LENGTH**2
    t = jnp.where(pos, jnp.dot(ap, ab) / jnp.where(pos, l2, 1.0), 0.0)
    t = jnp.clip(t, 0.0, 1.0)
    return ap - t * ab


def segment_distance(x, a, b) -> jnp.ndarray:
    r"""Unsigned distance from ``x`` to the segment ``[a, b]`` (2-D or 3-D).

    Exact, also for the degenerate segment ``a == b`` (then ``|x - a|``; segments shorter than
    1e-50 are treated as the point ``a``, an error below 1e-50). C^{1,1} off the
    segment (the Hessian jumps across the planes through the end points normal to the segment);
    on the segment the value is 0 and the gradient is the zero substitute.
    """
    x = _point(x)
    a = _arr(a, "a", x.shape)
    b = _arr(b, "b", x.shape)
    return safe_norm(_segment_closest(x, a, b))


def capsule_distance(x, a, b, radius) -> jnp.ndarray:
    r"""Signed distance to the capsule ``{y : dist(y, [a, b]) <= radius}`` (2-D or 3-D).

    ``segment_distance(x, a, b) - radius``; exact inside and outside.
    """
    r = _arr(radius, "radius", ())
    return segment_distance(x, a, b) - r


# --------------------------------------------------------------------------------------------
# boxes
# --------------------------------------------------------------------------------------------


def _rect_sdf(q) -> jnp.ndarray:
    """Signed distance from per-axis excesses ``q_i = |p_i| - h_i`` (exact box SDF).

    ``jnp.where`` (not ``|q+| + min(max q, 0)``) so that on the surface the gradient is the
    face normal and not half of it.
    """
    qmax = jnp.max(q, axis=-1)
    outside = safe_norm(jnp.maximum(q, 0.0))
    return jnp.where(qmax > 0.0, outside, qmax)


def _box_local(x, center, R_world_box, half_extents):
    x = _point(x)
    n = x.shape[0]
    c = _arr(center, "center", (n,))
    R = _arr(R_world_box, "R_world_box", (n, n))
    h = _arr(half_extents, "half_extents", (n,))
    return R.T @ (x - c), h


def box_distance(x, center, R_world_box, half_extents) -> jnp.ndarray:
    r"""Signed distance to the oriented box ``{c + R p : |p_i| <= h_i}`` (3-D, or a 2-D rectangle).

    ``R_world_box`` (n, n) maps box coordinates to world coordinates (its columns are the box
    axes in the world frame), ``half_extents`` (n,) are the half side lengths.

    Outside: the exact Euclidean distance to the box, C^{1,1} (C^1 with Lipschitz gradient; the
    Hessian jumps between face, edge and corner regions). Inside: minus the distance to the
    nearest face (exact), non-differentiable on the medial set (where two faces are nearest),
    with an averaged finite gradient there. The function is C^1 across the face interiors.
    """
    p, h = _box_local(x, center, R_world_box, half_extents)
    return _rect_sdf(jnp.abs(p) - h)


def _smooth_relu(s, b) -> jnp.ndarray:
    r"""C^2 ramp: ``max(s, 0)`` for ``|s| >= b``, a quartic in between (``b = 0``: the ramp).

    Second derivative ``3 / (4 b) (1 - (s / b)^2)`` on ``(-b, b)``; ``max(s, 0) <= ramp <=
    max(s, 0) + 3 b / 16``, slope in ``[0, 1]``. The quartic only ever sees ``|s| <= b`` (so
    the unused branch of the ``where`` cannot overflow and poison gradients with ``0 * inf``).
    """
    pos = b > _TINY_LENGTH
    b_safe = jnp.where(pos, b, 1.0)
    u = jnp.clip(s, -b_safe, b_safe) / b_safe
    poly = b_safe / 16.0 * (3.0 + u * (8.0 + u * (6.0 - u * u)))
    return jnp.where(pos & (jnp.abs(s) < b), poly, jnp.maximum(s, 0.0))


def box_distance_smooth(x, center, R_world_box, half_extents, rounding) -> jnp.ndarray:
    r"""Signed distance-like function of a box that is C^2 outside the box (3-D or 2-D).

    Construction (``rho = rounding``, local coordinates ``p``, ``q_i = |p_i| - (h_i - rho)``
    the excesses of the box shrunk by ``rho``)::

        d_s = | S(q) | - rho + min(max_i q_i, 0),   S = C^2 ramp of half width rho applied per axis

    where ``S(t) = max(t, 0)`` for ``|t| >= rho`` and a quartic blend in between. Without the
    blend (``S = max(., 0)``) this is the exact signed distance of the rounded box of the same
    outer size (the shrunk box grown by a ball of radius ``rho``).

    *Smooth outside* means: ``d_s`` is C^2 (its Hessian is Lipschitz) on an open set containing
    the closed exterior ``{d_s >= 0}`` - precisely, wherever ``max_i q_i > 0`` - provided
    ``0 < rounding < min(half_extents) / 2``. Its Hessian norm is bounded there by
    ``1 / (d_s + rho) + 3 / (4 rho) <= 7 / (4 rho)``, and its gradient norm is <= 1 there
    (= 1 in the face regions). Inside the box it is continuous, negative and piecewise smooth
    like :func:`box_distance`, with a kink where ``max_i q_i = 0`` and gradient norm <= 3/2.

    Error vs the exact box distance ``d`` (:func:`box_distance`), everywhere::

        0 <= d_s - d <= (sqrt(n) - 1 + 3 sqrt(n) / 16) * rho     (n = 2 or 3 the dimension)

    i.e. ``<= 1.0575 rho`` in 3-D and ``<= 0.6794 rho`` in 2-D; ``d_s`` never under-reports the
    distance (its zero set lies inside the box). ``d_s == d`` exactly outside the box in the
    face regions at least ``2 rho`` from the edges (one ``q_i >= rho``, every other
    ``q_j <= -rho``) and inside at least ``2 rho`` from the surface (every ``q_j <= -rho``);
    an error of ``(sqrt(n) - 1) rho`` is attained on the diagonals through the corners.
    ``rounding = 0`` gives :func:`box_distance` exactly.
    """
    p, h = _box_local(x, center, R_world_box, half_extents)
    rho = _arr(rounding, "rounding", ())
    q = jnp.abs(p) - (h - rho)
    qmax = jnp.max(q, axis=-1)
    # qmax branch at qmax == 0 so that rounding = 0 reproduces box_distance's gradient there
    return safe_norm(_smooth_relu(q, rho)) - rho + jnp.where(qmax > 0.0, 0.0, qmax)


# --------------------------------------------------------------------------------------------
# cylinder and cup
# --------------------------------------------------------------------------------------------


def _axial_radial(x, base_center, axis):
    """Axial coordinate ``z`` and radial distance ``rho`` (safe at the axis) of ``x``."""
    x = _point(x, dims=(3,))
    c = _arr(base_center, "base_center", (3,))
    a = _arr(axis, "axis", (3,))
    p = x - c
    z = jnp.dot(p, a)
    rho = safe_norm(p - z * a)
    return z, rho


def cylinder_distance(x, base_center, axis, radius, height) -> jnp.ndarray:
    r"""Signed distance to the solid capped cylinder (3-D).

    The cylinder is ``{base + z a + w : 0 <= z <= height, w . a = 0, |w| <= radius}``; ``axis``
    ``a`` must be a unit vector. Exact inside and outside: the signed distance of the rectangle
    ``[0, r] x [0, h]`` in the meridian half-plane ``(rho, z)``. Smoothness as
    :func:`box_distance` (C^{1,1} outside, C^1 across the flat and curved faces); on the axis
    inside (where the lateral wall is nearest) the gradient uses the zero substitute for the
    radial direction.
    """
    z, rho = _axial_radial(x, base_center, axis)
    r = _arr(radius, "radius", ())
    h = _arr(height, "height", ())
    q = jnp.stack([rho - r, jnp.abs(z - 0.5 * h) - 0.5 * h])
    return _rect_sdf(q)


def cup_distance(x, base_center, axis, radius, height) -> jnp.ndarray:
    r"""Unsigned distance to an open, zero-thickness cup (3-D).

    The cup surface is the lateral cylinder ``{rho = radius, 0 <= z <= height}`` (``z`` along
    the unit ``axis`` from ``base_center``) together with the bottom disc ``{z = 0,
    rho <= radius}``; the top is open. The distance is to the *surface* (a point inside the cup
    is at positive distance from the wall), computed exactly as the 2-D distance from
    ``(rho, z)`` to the L-shaped meridian polyline ``(0, 0) - (r, 0) - (r, h)``.

    Singular set (kinks; finite safe derivatives there, no NaN): the surface itself (gradient 0),
    the axis where the wall is the nearest part (radial derivative 0), and the medial set inside
    the cup where the disc and the wall are equally near (``z = r - rho``; averaged gradient).
    Elsewhere C^{1,1} with gradient norm 1.
    """
    z, rho = _axial_radial(x, base_center, axis)
    r = _arr(radius, "radius", ())
    h = _arr(height, "height", ())
    dr = rho - r
    d_wall = safe_norm(jnp.stack([dr, z - jnp.clip(z, 0.0, h)]))
    d_disc = safe_norm(jnp.stack([jnp.maximum(dr, 0.0), z]))
    return jnp.minimum(d_wall, d_disc)
