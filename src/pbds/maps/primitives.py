r"""Robot spheres against the slots of a :class:`pbds.world.World`: masked distance families.

Each family maps the flat output of :class:`pbds.maps.robot.ArmKinematics` (``layout``) to
the R = S x K signed distances ``d_kind(p_sk, size_k) - r_s`` between S robot spheres
(centres c_s, radii r_s) and the K slots of one kind, rows sphere-major (row ``s K + k``),
with ``p_sk = R_k^T (c_s - o_k)`` the sphere centre in slot k's object frame. The slots
(:class:`pbds.world.Slots`: poses, sizes, velocities, masks) are array leaves, so a new world
of the same capacity is a replaced leaf, never a recompile.

Masks: a row is *inactive* when its slot is empty (``mask = 0``) or the sphere's contact
groups (``groups``, static bits) meet the slot's ``allow`` bits (allowed contacts). An inactive
row returns the distance :data:`INACTIVE_DISTANCE` with zero rate, zero second-order term
and a zero Jacobian row: every weight of ``tasks.Obstacle`` is exactly 0 there (its toggle
needs a decreasing distance below beta) and its metric terms stay finite, so the row adds
exactly nothing to the policy's sums.

Moving slots: with ``v_k`` the slot's velocity (a translation), the row's rate is the exact
time derivative ``g . R_k^T (cdot_s - v_k)`` and its second-order term
``g . R_k^T cddot_s + pdot^T H pdot`` with the relative ``pdot``; for a constant velocity the
time-dependent task map has no further terms (``Slots.at(t)`` moves the origins).

Closed forms per kind (object frame, ``g`` the unit gradient, ``H`` the Hessian of the
distance; singular sets get finite zero substitutes, no NaN):

- ``sphere``: ``|p| - rho``; ``H = (I - g g^T) / |p|``. C-infinity off the centre (singular:
  the centre, gradient 0).
- ``box`` (half extents h): exact signed distance, C^{1,1} outside (``H = (diag(active) -
  g g^T) / d`` at edges and corners, 0 on faces), inside the nearest face's normal and no
  curvature; C^1 across the face interiors, not differentiable on the inner medial set.
- ``cylinder`` (radius rho0, half length h, axis z, capped): the rectangle's signed distance
  in the meridian plane (rho, |z|); in-plane Hessian as the box's, plus the revolution term
  ``(dd/drho) |pdot_azimuthal|^2 / rho``. C^{1,1} outside, C^1 across the faces; singular: the
  inner medial set and the axis inside where the wall is nearest (radial gradient 0).
- ``capsule`` (radius rho0, half length h): ``|p - clip(z, -h, h) e_z| - rho0``;
  ``H = (P - g g^T) / |v|`` with P = I beyond the end planes and ``I - e_z e_z^T`` between them.
  C^{1,1} (the Hessian jumps at the end planes); singular: the segment itself (gradient 0).
- ``halfspace``: ``z``; ``g = e_z``, ``H = 0``. C-infinity, no singular set.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds._pytree import FrozenIndex, pytree, static
from pbds.errors import DomainError
from pbds.maps.base import as_array
from pbds.maps.jacobian import Dense
from pbds.maps.robot import KinematicsLayout, LayoutFamily
from pbds.world import Slots

__all__ = [
    "INACTIVE_DISTANCE",
    "SphereBoxSlots",
    "SphereCapsuleSlots",
    "SphereCylinderSlots",
    "SphereHalfSpaceSlots",
    "SphereSlotDistances",
    "SphereSphereSlots",
]

Array = jax.Array

INACTIVE_DISTANCE = 1e6
"""The distance reported by an inactive row (an empty slot or an allowed contact): beyond any
activation distance beta, so its weight is exactly 0; finite, so no term overflows."""


def _unit(v: Array, n: Array) -> Array:
    """v / n where n > 0, else 0 (the safe substitute of a unit direction)."""
    return jnp.where(n > 0, v / jnp.where(n > 0, n, 1.0), 0.0)


def _point_distance(v: Array, pu: Array, pv: Array) -> tuple[Array, Array, Array]:
    """(|v|, g = v / |v|, pu^T H pu) for the distance |v| to a nearest point, v moving at
    ``pv`` (= pu minus the nearest point's own rate): H = (P - g g^T) / |v| with pv = P pu;
    zero substitutes at v = 0."""
    n = geometry.safe_norm(v)
    g = _unit(v, n)
    curv = jnp.where(n > 0, (pv @ pv - (g @ pu) ** 2) / jnp.where(n > 0, n, 1.0), 0.0)
    return n, g, curv


def _to_object(R: Array, v: Array) -> Array:
    """``R_k^T v_sk`` (S, K, 3) for rotations R (K, 3, 3): a broadcast product and sum, one
    fused loop on the CPU where a batched 3 x 3 dot is an XLA dot call per batch."""
    return jnp.sum(R[None] * v[..., :, None], axis=-2)


@pytree
class SphereSlotDistances(LayoutFamily):
    """The masked S x K family of the module docstring; subclasses give the kind's geometry
    (:meth:`local`). ``sphere`` (S,) indexes the layout's spheres, ``radius`` (S,) their
    radii, ``groups`` (S,) their contact-group bits (0: none), ``slots`` the world's block of
    :attr:`kind`."""

    radius: Array
    slots: Any
    sphere: FrozenIndex = static()
    groups: FrozenIndex = static()
    layout: KinematicsLayout = static()

    kind = ""

    def __init__(self, layout, sphere, radius, slots: Slots, groups=None) -> None:
        idx = np.asarray(sphere, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= layout.num_spheres):
            raise DomainError(f"sphere must index the {layout.num_spheres} spheres of the layout")
        r = np.broadcast_to(as_array(radius, "radius"), idx.shape).copy()
        if np.any(r < 0):
            raise DomainError(f"sphere radii must be >= 0, got {r}")
        bits = np.zeros(idx.size, np.int64) if groups is None else np.asarray(groups, np.int64)
        if bits.shape != idx.shape or np.any(bits < 0):
            raise DomainError("groups needs one non-negative bit set per sphere")
        if slots.kind != self.kind:
            raise DomainError(f"{type(self).__name__} needs {self.kind} slots, got {slots.kind}")
        object.__setattr__(self, "radius", jnp.asarray(r))
        object.__setattr__(self, "slots", slots)
        object.__setattr__(self, "sphere", FrozenIndex(idx))
        object.__setattr__(self, "groups", FrozenIndex(bits))
        object.__setattr__(self, "layout", layout)

    # -- the kind's geometry (one row; object frame) ----------------------------------------
    def local(self, p: Array, size: Array, pu: Array) -> tuple[Array, Array, Array]:
        """(d, g, pu^T H pu) at p (3,) for size (3,) and a relative velocity pu (3,)."""
        raise NotImplementedError

    # -- the family --------------------------------------------------------------------------
    @property
    def num_slots(self) -> int:
        return int(self.slots.mask.shape[0])

    @property
    def batch(self) -> int:
        return len(self.sphere) * self.num_slots

    def _active(self) -> Array:
        """(S, K): the occupied slots whose ``allow`` bits miss the sphere's groups."""
        sl = self.slots
        bits = jnp.asarray(self.groups.array, jnp.int32)
        return (sl.mask[None, :] > 0) & (jnp.bitwise_and(sl.allow[None, :], bits[:, None]) == 0)

    def _local(self, c: Array, cu: Array, ck: Array) -> tuple[Array, ...]:
        """(p, pu, pk), each (S, K, 3): the sphere centres (S, 3), their rates relative to the
        slots and their second-order terms, in every slot's object frame (a broadcast, no
        gathers)."""
        sl = self.slots
        p = _to_object(sl.R_world_obj, c[:, None, :] - sl.p_world_obj[None])
        pu = _to_object(sl.R_world_obj, cu[:, None, :] - sl.v_world_obj[None])
        pk = _to_object(sl.R_world_obj, jnp.broadcast_to(ck[:, None, :], p.shape))
        return p, pu, pk

    def _geometry(self, p: Array, pu: Array) -> tuple[Array, Array, Array]:
        """:meth:`local` over spheres x slots: (d (S, K), g (S, K, 3), curvature (S, K))."""
        per_slot = jax.vmap(self.local, in_axes=(0, 0, 0))
        return jax.vmap(per_slot, in_axes=(0, None, 0))(p, self.slots.size, pu)

    def __call__(self, x: Array) -> Array:
        c = self.layout.centres(x)[self.sphere.array]
        p, _, _ = self._local(c, jnp.zeros_like(c), jnp.zeros_like(c))
        d, _, _ = self._geometry(p, jnp.zeros_like(p))
        y = jnp.where(self._active(), d - self.radius[:, None], INACTIVE_DISTANCE)
        return y.reshape(-1, 1)

    def jet(self, jet: tuple) -> tuple:
        """Closed-form push of the parent's jet (module docstring); rows along the world
        gradient ``R_k g`` from the parent Jacobian's ``block_rows``."""
        x, u, kk, J = jet
        idx = self.sphere.array
        c, cu, ck = (self.layout.centres(t)[idx] for t in (x, u, kk))
        p, pu, pk = self._local(c, cu, ck)
        d, g, curv = self._geometry(p, pu)
        on = self._active()
        y = jnp.where(on, d - self.radius[:, None], INACTIVE_DISTANCE)
        yd = jnp.where(on, jnp.sum(g * pu, -1), 0.0)
        k2 = jnp.where(on, jnp.sum(g * pk, -1) + curv, 0.0)
        g_world = jnp.where(
            on[..., None], jnp.einsum("kij,skj->ski", self.slots.R_world_obj, g), 0.0
        )
        K = self.num_slots
        P = jnp.broadcast_to(c[:, None, :], g_world.shape).reshape(-1, 3)
        rows = J.block_rows(np.repeat(idx, K), g_world.reshape(-1, 3), P)
        col = lambda a: a.reshape(-1, 1)  # noqa: E731  (rows sphere-major)
        return col(y), col(yd), col(k2), Dense(rows[:, None, :])


@pytree
class SphereSphereSlots(SphereSlotDistances):
    """Robot spheres against world balls (``size = (radius, 0, 0)``)."""

    kind = "sphere"

    def local(self, p, size, pu):
        n, g, curv = _point_distance(p, pu, pu)
        return n - size[0], g, curv


@pytree
class SphereBoxSlots(SphereSlotDistances):
    """Robot spheres against oriented boxes (``size`` = half extents)."""

    kind = "box"

    def local(self, p, size, pu):
        q = jnp.abs(p) - size
        sgn = jnp.where(p >= 0.0, 1.0, -1.0)
        m = jnp.maximum(q, 0.0)
        dout = geometry.safe_norm(m)
        g_out = sgn * _unit(m, dout)
        g_in = sgn * jax.nn.one_hot(jnp.argmax(q), 3, dtype=p.dtype)
        outside = jnp.max(q) > 0.0
        g = jnp.where(outside, g_out, g_in)
        d = jnp.where(outside, dout, jnp.max(q))
        gu = g @ pu
        active = (q > 0.0).astype(p.dtype)
        ds = jnp.where(dout > 0, dout, 1.0)
        curv = jnp.where(outside & (dout > 0), (jnp.sum(active * pu * pu) - gu**2) / ds, 0.0)
        return d, g, curv


def _meridian(p: Array) -> tuple[Array, Array, Array]:
    """(rho, e_rho (3,), s_z): the distance from the z axis, its unit direction (0 on the
    axis) and sign(z) (+1 at z = 0)."""
    radial = p * jnp.array([1.0, 1.0, 0.0])
    rho = geometry.safe_norm(radial)
    return rho, _unit(radial, rho), jnp.where(p[2] >= 0.0, 1.0, -1.0)


@pytree
class SphereCylinderSlots(SphereSlotDistances):
    """Robot spheres against solid capped cylinders (``size = (radius, half_length, 0)``,
    axis the object z)."""

    kind = "cylinder"

    def local(self, p, size, pu):
        rho, e_rho, sz = _meridian(p)
        ez = jnp.array([0.0, 0.0, 1.0])
        q = jnp.stack([rho - size[0], jnp.abs(p[2]) - size[1]])
        qmax = jnp.max(q)
        outside = qmax > 0.0
        m = jnp.maximum(q, 0.0)
        dout = geometry.safe_norm(m)
        n_out = _unit(m, dout)
        n_in = jax.nn.one_hot(jnp.argmax(q), 2, dtype=p.dtype)
        n2 = jnp.where(outside, n_out, n_in)  # (dd/drho, dd/d|z|)
        d = jnp.where(outside, dout, qmax)
        g = n2[0] * e_rho + n2[1] * sz * ez
        w = jnp.stack([pu @ e_rho, sz * pu[2]])  # pdot in the meridian plane (rho, |z|)
        ds = jnp.where(dout > 0, dout, 1.0)
        active = (q > 0.0).astype(p.dtype)
        plane = jnp.where(outside & (dout > 0), (jnp.sum(active * w * w) - (n2 @ w) ** 2) / ds, 0.0)
        az2 = jnp.maximum(pu @ pu - w @ w, 0.0)
        revol = jnp.where(rho > 0, n2[0] * az2 / jnp.where(rho > 0, rho, 1.0), 0.0)
        return d, g, plane + revol


@pytree
class SphereCapsuleSlots(SphereSlotDistances):
    """Robot spheres against capsules (``size = (radius, half_length, 0)``, axis the
    object z)."""

    kind = "capsule"

    def local(self, p, size, pu):
        h = size[1]
        between = jnp.abs(p[2]) < h
        v = p - jnp.array([0.0, 0.0, 1.0]) * jnp.clip(p[2], -h, h)
        n, g, curv = _point_distance(v, pu, jnp.where(between, pu * jnp.array([1.0, 1.0, 0.0]), pu))
        return n - size[0], g, curv


@pytree
class SphereHalfSpaceSlots(SphereSlotDistances):
    """Robot spheres against half-spaces ``{z <= 0}`` of the object frames."""

    kind = "halfspace"

    def local(self, p, size, pu):
        return p[2], jnp.array([0.0, 0.0, 1.0], p.dtype), jnp.zeros((), p.dtype)
