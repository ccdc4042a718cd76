"""Built-in task maps: identity, coordinates, distances, angular positions, joint limits.

Distance maps accept a single shape (parameters without a leading axis) or a family (a
leading axis of length K on every parameter), giving outputs (1,) or (K, 1).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds._pytree import pytree, static
from pbds._validate import MAX_LENGTH, float_array, int_at_least, real_scalar
from pbds.errors import DomainError, ShapeError
from pbds.manifolds import Euclidean, Manifold, Sphere
from pbds.maps.base import Map, family_call
from pbds.maps.jacobian import Dense, is_zero

__all__ = [
    "DEFAULT_POINT_SMOOTHING",
    "AngularPositionAroundPoint",
    "Coordinate",
    "DistanceToBox",
    "DistanceToCylinder",
    "DistanceToPoint",
    "DistanceToSegment",
    "DistanceToSphere",
    "Identity",
    "JointLimitDistances",
    "SphereDistances",
]

Array = jax.Array

DEFAULT_POINT_SMOOTHING = 1e-2
"""Default eps of ``DistanceToPoint``: y = sqrt(|x - c|^2 + eps^2).

The exact distance has J = (x - c)/|x - c| (undefined at c) and J-dot q-dot = |v_perp|^2 / d,
unbounded as d -> 0 with tangential velocity; an attractor on it can blow up right at its
goal. With eps > 0, |J| <= 1, J -> 0 at the goal and |J-dot q-dot| <= |v|^2 / eps, while
J^T grad(y^2) = 2 (x - c) is unchanged. The relative change of y is below eps^2 / (2 d^2),
i.e. 5e-5 at d = 1. Pass ``smoothing=0.0`` for the exact distance."""


def _geom(value, name: str, ndim: tuple[int, ...] | None = None) -> np.ndarray:
    """A geometric parameter: real, finite, non-empty, magnitudes <= MAX_LENGTH."""
    return float_array(value, name, ndim=ndim, max_abs=MAX_LENGTH)


def _unit_axes(axis: np.ndarray, what: str) -> np.ndarray:
    """Rows of ``axis`` normalised; DomainError naming ``what`` for a zero-length axis."""
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm <= 1e-12 * np.maximum(1.0, np.max(np.abs(axis)))):
        raise DomainError(f"{what} has zero length (got {axis.tolist()}); it needs a direction")
    return axis / norm


def _family_size(arr: np.ndarray, single_ndim: int, name: str) -> int | None:
    if arr.ndim == single_ndim:
        return None
    if arr.ndim == single_ndim + 1:
        return int(arr.shape[0])
    raise ShapeError(f"{name} must have ndim {single_ndim} or {single_ndim + 1}, got {arr.shape}")


def _broadcast(arr: np.ndarray, batch: int | None, single_shape: tuple[int, ...], name: str):
    if batch is None:
        if arr.shape != single_shape:
            raise ShapeError(f"{name} must have shape {single_shape}, got {arr.shape}")
        return arr
    if arr.shape == single_shape:
        return np.broadcast_to(arr, (batch, *single_shape)).copy()
    if arr.shape != (batch, *single_shape):
        raise ShapeError(f"{name} must have shape {(batch, *single_shape)}, got {arr.shape}")
    return arr


class _DistanceFamily(Map):
    """A scalar distance map (codomain R) whose family size and ambient dimension are read
    off one parameter array (``_anchor``): shape (d,) for one map, (K, d) for a family."""

    _anchor = "center"

    @property
    def codomain(self) -> Manifold:
        return Euclidean(1)

    @property
    def domain_dim(self) -> int:
        return int(getattr(self, self._anchor).shape[-1])

    @property
    def batch(self) -> int | None:
        a = getattr(self, self._anchor)
        return None if a.ndim == 1 else int(a.shape[0])


@pytree
class Identity(Map):
    """Id_M: the task manifold is M itself (e.g. damping on S^2)."""

    manifold: Manifold = static()

    def __post_init__(self) -> None:
        if not isinstance(self.manifold, Manifold):
            raise DomainError(f"Identity needs a pbds Manifold, got {self.manifold!r}")

    @property
    def codomain(self) -> Manifold:
        return self.manifold

    @property
    def domain_dim(self) -> int:
        return self.manifold.embed_dim

    def __call__(self, x: Array) -> Array:
        return x


@pytree
class Coordinate(Map):
    """x -> x[indices] in R^len(indices) (``Coordinate(i)`` for one coordinate)."""

    indices: tuple[int, ...] = static()
    dim: int | None = static(default=None)

    def __init__(self, indices: int | tuple[int, ...], dim: int | None = None) -> None:
        if np.isscalar(indices) or (isinstance(indices, np.ndarray) and indices.ndim == 0):
            indices = (indices,)
        try:
            items = list(indices)
        except TypeError as exc:
            raise DomainError(f"Coordinate indices must be integers, got {indices!r}") from exc
        idx = tuple(int_at_least(i, "Coordinate index", 0) for i in items)
        if dim is not None:
            dim = int_at_least(dim, "Coordinate dim", 1)
        if not idx or min(idx) < 0 or (dim is not None and max(idx) >= dim):
            raise DomainError(f"Coordinate indices {idx} out of range for dimension {dim}")
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "dim", dim)

    @property
    def codomain(self) -> Manifold:
        return Euclidean(len(self.indices))

    @property
    def domain_dim(self) -> int | None:
        return self.dim

    def check_domain(self, embed_dim: int, where: str = "") -> None:
        super().check_domain(embed_dim, where)
        if max(self.indices) >= embed_dim:
            raise DomainError(
                f"Coordinate{self.indices} out of range for dimension {embed_dim} ({where})"
            )

    def __call__(self, x: Array) -> Array:
        return x[jnp.asarray(self.indices)]


@pytree
class DistanceToPoint(_DistanceFamily):
    """y = sqrt(|x - c|^2 + eps^2) (eps = ``smoothing``; exact |x - c| when 0).

    See ``DEFAULT_POINT_SMOOTHING`` for why the default is not 0.
    """

    center: Array
    smoothing: float = static(default=DEFAULT_POINT_SMOOTHING)

    def __init__(self, center: Array, smoothing: float = DEFAULT_POINT_SMOOTHING) -> None:
        c = _geom(center, "DistanceToPoint center", (1, 2))
        smoothing = real_scalar(
            smoothing, "DistanceToPoint smoothing", allow_zero=True, high=MAX_LENGTH
        )
        object.__setattr__(self, "center", jnp.asarray(c))
        object.__setattr__(self, "smoothing", float(smoothing))

    def __call__(self, x: Array) -> Array:
        eps = self.smoothing

        def one(x, c):
            if eps > 0.0:
                return geometry.smooth_norm(x - c, eps)[None]
            return geometry.safe_norm(x - c)[None]

        return family_call(one, self.batch, x, self.center)


@pytree
class DistanceToSphere(_DistanceFamily):
    """y = |x - c| - r (ambient Euclidean distance to a ball's surface; < 0 inside)."""

    center: Array
    radius: Array

    def __init__(self, center: Array, radius: Array) -> None:
        c = _geom(center, "DistanceToSphere center", (1, 2))
        batch = _family_size(c, 1, "center")
        r = _broadcast(_geom(radius, "DistanceToSphere radius"), batch, (), "radius")
        if np.any(r <= 0):
            raise DomainError(f"sphere radius must be positive, got {r}")
        object.__setattr__(self, "center", jnp.asarray(c))
        object.__setattr__(self, "radius", jnp.asarray(r))

    def __call__(self, x: Array) -> Array:
        def one(x, c, r):
            return geometry.sphere_distance(x, c, r)[None]

        return family_call(one, self.batch, x, self.center, self.radius)


@pytree
class DistanceToBox(_DistanceFamily):
    """Signed distance to an oriented box (rectangle in 2-D): exact outside, C1 across the
    Voronoi regions of faces/edges/corners; with ``rounding > 0`` the distance to a box with
    rounded edges of that radius (same outer size), which is smooth outside."""

    center: Array
    half_extents: Array
    rotation: Array
    rounding: float = static(default=0.0)

    def __init__(
        self,
        center: Array,
        half_extents: Array,
        rotation: Array | None = None,
        rounding: float = 0.0,
    ) -> None:
        c = _geom(center, "DistanceToBox center", (1, 2))
        batch = _family_size(c, 1, "center")
        d = c.shape[-1]
        if d not in (2, 3):
            raise ShapeError(f"DistanceToBox works in 2-D or 3-D, got dimension {d}")
        h = _geom(half_extents, "DistanceToBox half_extents")
        h = _broadcast(h, batch, (d,), "half_extents")
        if np.any(h <= 0):
            raise DomainError(f"box half extents must be positive, got {h}")
        R = np.eye(d) if rotation is None else float_array(rotation, "DistanceToBox rotation")
        R = _broadcast(R, batch, (d, d), "rotation")
        if not np.allclose(np.einsum("...ji,...jk->...ik", R, R), np.eye(d), atol=1e-8):
            raise DomainError("box rotation must be orthonormal")
        rounding = real_scalar(rounding, "DistanceToBox rounding", allow_zero=True)
        if rounding < 0 or np.any(rounding >= h):
            raise DomainError(f"rounding must be in [0, min half extent), got {rounding}")
        object.__setattr__(self, "center", jnp.asarray(c))
        object.__setattr__(self, "half_extents", jnp.asarray(h))
        object.__setattr__(self, "rotation", jnp.asarray(R))
        object.__setattr__(self, "rounding", float(rounding))

    def __call__(self, x: Array) -> Array:
        rounding = self.rounding

        def one(x, c, h, R):
            if rounding > 0.0:
                return geometry.box_distance_smooth(x, c, R, h, rounding)[None]
            return geometry.box_distance(x, c, R, h)[None]

        return family_call(one, self.batch, x, self.center, self.half_extents, self.rotation)


@pytree
class DistanceToCylinder(_DistanceFamily):
    """Signed distance to a solid capped cylinder (base centre, unit axis, radius, height)."""

    _anchor = "base"
    base: Array
    axis: Array
    radius: Array
    height: Array

    def __init__(self, base: Array, axis: Array, radius: Array, height: Array) -> None:
        b = _geom(base, "DistanceToCylinder base", (1, 2))
        batch = _family_size(b, 1, "base")
        if b.shape[-1] != 3:
            raise ShapeError(
                f"DistanceToCylinder works in 3-D: base must have 3 coordinates, got {b.shape}"
            )
        a = _broadcast(_geom(axis, "DistanceToCylinder axis"), batch, (3,), "axis")
        a = _unit_axes(a, "DistanceToCylinder axis")
        r = _broadcast(_geom(radius, "DistanceToCylinder radius"), batch, (), "radius")
        h = _broadcast(_geom(height, "DistanceToCylinder height"), batch, (), "height")
        if np.any(r <= 0) or np.any(h <= 0):
            raise DomainError("cylinder radius and height must be positive")
        for k, v in (("base", b), ("axis", a), ("radius", r), ("height", h)):
            object.__setattr__(self, k, jnp.asarray(v))

    def __call__(self, x: Array) -> Array:
        def one(x, b, a, r, h):
            return geometry.cylinder_distance(x, b, a, r, h)[None]

        return family_call(one, self.batch, x, self.base, self.axis, self.radius, self.height)


@pytree
class DistanceToSegment(_DistanceFamily):
    """Distance to the segment [a, b] minus ``radius`` (a capsule when radius > 0)."""

    _anchor = "a"
    a: Array
    b: Array
    radius: Array

    def __init__(self, a: Array, b: Array, radius: Array = 0.0) -> None:
        a_ = _geom(a, "DistanceToSegment a", (1, 2))
        batch = _family_size(a_, 1, "a")
        b_ = _broadcast(_geom(b, "DistanceToSegment b"), batch, a_.shape[-1:], "b")
        r = _broadcast(_geom(radius, "DistanceToSegment radius"), batch, (), "radius")
        if np.any(r < 0):
            raise DomainError(f"DistanceToSegment radius must be >= 0, got {r}")
        _unit_axes(b_ - a_, "DistanceToSegment axis b - a")  # a == b: use DistanceToSphere
        object.__setattr__(self, "a", jnp.asarray(a_))
        object.__setattr__(self, "b", jnp.asarray(b_))
        object.__setattr__(self, "radius", jnp.asarray(r))

    def __call__(self, x: Array) -> Array:
        def one(x, a, b, r):
            return geometry.capsule_distance(x, a, b, r)[None]

        return family_call(one, self.batch, x, self.a, self.b, self.radius)


@pytree
class AngularPositionAroundPoint(Map):
    """x -> (x - c) / |x - c|: R^2 -> S^1 or R^3 -> S^2 (undefined at c: finite there,
    the direction (0, ..., 0, 1) is substituted)."""

    center: Array

    def __init__(self, center: Array) -> None:
        c = _geom(center, "AngularPositionAroundPoint center", (1,))
        if c.shape[0] not in (2, 3):
            raise ShapeError(
                f"AngularPositionAroundPoint works in R^2 or R^3, got center shape {c.shape}"
            )
        object.__setattr__(self, "center", jnp.asarray(c))

    @property
    def codomain(self) -> Manifold:
        return Sphere(int(self.center.shape[0]) - 1)

    @property
    def domain_dim(self) -> int:
        return int(self.center.shape[0])

    def __call__(self, x: Array) -> Array:
        d = x - self.center
        n2 = d @ d
        ok = n2 > 1e-24
        e = jnp.zeros_like(d).at[-1].set(1.0)
        return jnp.where(ok, d / jnp.sqrt(jnp.where(ok, n2, 1.0)), e)


@pytree
class JointLimitDistances(Map):
    """q -> (q - lower, upper - q): a family of 2n distances to the joint limits."""

    lower: Array
    upper: Array

    def __init__(self, lower: Array, upper: Array) -> None:
        lo = _geom(lower, "joint limits lower", (1,))
        hi = _geom(upper, "joint limits upper", (1,))
        if lo.shape != hi.shape:
            raise ShapeError(
                f"joint limits lower and upper need equal shapes, got {lo.shape} and {hi.shape}"
            )
        if np.any(hi <= lo):
            bad = np.flatnonzero(hi <= lo).tolist()
            raise DomainError(f"joint limits need lower < upper; fails at indices {bad}")
        object.__setattr__(self, "lower", jnp.asarray(lo))
        object.__setattr__(self, "upper", jnp.asarray(hi))

    @property
    def codomain(self) -> Manifold:
        return Euclidean(1)

    @property
    def domain_dim(self) -> int:
        return int(self.lower.shape[0])

    @property
    def batch(self) -> int:
        return 2 * int(self.lower.shape[0])

    def __call__(self, x: Array) -> Array:
        return jnp.concatenate([x - self.lower, self.upper - x])[:, None]

    def jet(self, jet: tuple) -> tuple:
        """Closed form (the map is affine): (y, (u, -u), (k, -k), (J, -J)) per member; a
        NumPy zero k (a Euclidean root's, ``pbds.maps.jacobian.is_zero``) stays one."""
        x, u, k, J = jet
        D = J.dense()
        n = 2 * D.shape[0]
        kk = np.zeros((n, 1)) if is_zero(k) else jnp.concatenate([k, -k])[:, None]
        return (
            self(x),
            jnp.concatenate([u, -u])[:, None],
            kk,
            Dense(jnp.concatenate([D, -D])[:, None, :]),
        )


@pytree
class SphereDistances(Map):
    """Distances between pairs of spheres whose centres are given by the parent.

    The parent point is a flat array of S sphere centres (3 S,) (e.g. a robot's collision
    spheres from one kinematics pass); for each pair k the map gives
    |c[i_k] - o_k| - r_k, with o_k either another parent sphere (``other_index``) or a fixed
    point (``other_center``), r_k the summed radii. Used for arm-obstacle and self-collision
    families in a task tree (kinematics computed once, pairs vectorised).
    """

    index: Array  # (K,) int
    other_index: Array  # (K,) int, -1 where a fixed point is used
    other_center: Array  # (K, 3)
    radius_sum: Array  # (K,)
    num_spheres: int = static()

    @property
    def codomain(self) -> Manifold:
        return Euclidean(1)

    @property
    def domain_dim(self) -> int:
        return 3 * self.num_spheres

    @property
    def batch(self) -> int:
        return int(self.index.shape[0])

    def __call__(self, x: Array) -> Array:
        c = x.reshape(self.num_spheres, 3)
        a = c[self.index]
        b = jnp.where(
            (self.other_index >= 0)[:, None],
            c[jnp.maximum(self.other_index, 0)],
            self.other_center,
        )
        return (jax.vmap(geometry.safe_norm)(a - b) - self.radius_sum)[:, None]
