r"""The world as data: obstacles in fixed-capacity arrays with masks, for policies that do not
recompile when the world changes.

A :class:`World` holds five kinds of primitives, each in a :class:`Slots` block of a fixed
capacity K (``World.capacity``, a :class:`Capacity`). Every block has the same layout (all
float64 but ``allow``; coordinates explicit in the names, the object frame ``obj`` of each
slot):

========================  ============  ==================================================
field                     shape         meaning
========================  ============  ==================================================
``p_world_obj``           (K, 3)        origin of the object frame in world coordinates
``R_world_obj``           (K, 3, 3)     object-to-world rotation (columns: the object axes)
``size``                  (K, 3)        kind-dependent sizes (below), >= 0
``v_world_obj``           (K, 3)        linear velocity of the object (world), for moving
                                        obstacles: ``p_world_obj(t) = p + v t``
``mask``                  (K,)          1.0 for an occupied slot, 0.0 for an empty one
``allow``                 (K,) int32    bit g set: the robot's contact group g may touch
                                        this object (rows masked, e.g. fingers and the
                                        grasped object)
========================  ============  ==================================================

Sizes and shapes per kind (object frame):

- ``sphere``: ``size = (radius, 0, 0)``, centred at the origin;
- ``box``: ``size = half extents``, ``{|p_i| <= h_i}``;
- ``cylinder``: ``size = (radius, half_length, 0)``, solid and capped, axis = object z,
  ``{rho <= r, |z| <= h}``;
- ``capsule``: ``size = (radius, half_length, 0)``, the points within ``radius`` of the
  segment from ``-h e_z`` to ``+h e_z``;
- ``halfspace``: ``size = 0``; the obstacle is ``{z <= 0}``: the object z axis is the
  outward normal of the boundary plane through ``p_world_obj`` (the free side is z > 0).

Everything here that *changes* a world (poses, sizes, masks, velocities, allowed contacts)
keeps every array's shape, so a policy compiled for one world serves all worlds of the same
capacity (``pbds.scenes.reach``). Host-side constructors validate (``NonFiniteError`` for NaN
or inf, ``DomainError`` for negative sizes, improper rotations, unknown kinds and slots
beyond the capacity, each naming the object); :meth:`World.at` and :meth:`Slots.at` are
trace-safe and do not.

:class:`Sphere`, :class:`Box`, :class:`Cylinder`, :class:`Capsule` and :class:`HalfSpace`
describe single objects (with a ``name`` for error messages) for :meth:`World.from_primitives`;
:func:`primitive` converts MoveIt/URDF shape conventions (full side lengths, ``(height,
radius)`` cylinders, ``(x, y, z, w)`` quaternions).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import MAX_LENGTH, float_array, int_at_least
from pbds.errors import DomainError, NonFiniteError, ShapeError

__all__ = [
    "KINDS",
    "Box",
    "Capacity",
    "Capsule",
    "Cylinder",
    "HalfSpace",
    "Primitive",
    "Slots",
    "Sphere",
    "World",
    "primitive",
    "rotation_from_quaternion",
]

Array = jax.Array

KINDS = ("sphere", "box", "cylinder", "capsule", "halfspace")
"""The primitive kinds, in the order of :class:`World`'s blocks."""

MAX_GROUPS = 31
"""Contact groups are the bits 0..30 of ``Slots.allow`` (int32)."""


# -- capacity ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Capacity:
    """Number of slots per kind (part of a compiled policy's structure)."""

    sphere: int = 0
    box: int = 0
    cylinder: int = 0
    capsule: int = 0
    halfspace: int = 0

    def __post_init__(self) -> None:
        for k in KINDS:
            int_at_least(getattr(self, k), f"Capacity.{k}", 0)

    @classmethod
    def of(cls, capacity: Any) -> Capacity:
        """``capacity`` as a Capacity: a Capacity, or an int (that many slots of every kind)."""
        if isinstance(capacity, Capacity):
            return capacity
        n = int_at_least(capacity, "world capacity", 0)
        return cls(n, n, n, n, n)

    def __getitem__(self, kind: str) -> int:
        return getattr(self, _kind(kind))


def _kind(kind: Any) -> str:
    if not isinstance(kind, str) or kind not in KINDS:
        raise DomainError(f"unknown primitive kind {kind!r}; kinds: {KINDS}")
    return kind


# -- host-side validation ------------------------------------------------------------------------
def _vector(value: Any, what: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = float_array(value, what, nonfinite=NonFiniteError, max_abs=MAX_LENGTH)
    if arr.ndim == 0 and shape == (1,):
        arr = arr.reshape(1)
    if arr.shape != shape:
        raise ShapeError(f"{what} must have shape {shape}, got {arr.shape}")
    return arr


def _rotation(value: Any, what: str) -> np.ndarray:
    if value is None:
        return np.eye(3)
    R = _vector(value, what, (3, 3))
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise DomainError(f"{what} must be a proper rotation matrix (R^T R = I, det R = 1)")
    return R


def _sizes(value: Any, what: str, n: int) -> np.ndarray:
    s = _vector(value, what, (n,))
    if np.any(s < 0):
        raise DomainError(f"{what} must be >= 0, got {s.tolist()}")
    return s


def _frame_from_normal(n_world: Any, what: str) -> np.ndarray:
    """A rotation whose z column is the unit vector along ``n_world`` (3,)."""
    n = _vector(n_world, what, (3,))
    norm = float(np.linalg.norm(n))
    if not norm > 0:
        raise DomainError(f"{what} must be a non-zero vector")
    z = n / norm
    a = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def rotation_from_quaternion(q_xyzw: Any, what: str = "quaternion") -> np.ndarray:
    """The rotation matrix (3, 3) of a quaternion given as ``(x, y, z, w)`` (ROS/MoveIt order),
    normalised (DomainError for the zero quaternion)."""
    q = _vector(q_xyzw, what, (4,))
    norm = float(np.linalg.norm(q))
    if not norm > 0:
        raise DomainError(f"{what} must be a non-zero quaternion (x, y, z, w)")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# -- single objects (host side) ------------------------------------------------------------------
class Primitive:
    """One obstacle described on the host; ``slot_data`` validates it (errors name it)."""

    kind: str
    name: str

    def slot_data(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_world_obj (3,), R_world_obj (3, 3), size (3,), v_world_obj (3,)), validated."""
        raise NotImplementedError

    def _what(self, field: str) -> str:
        return f"{self.kind} {self.name!r}: {field}"

    def _pose(self, p: Any, R: Any, v: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            _vector(p, self._what("p_world_obj"), (3,)),
            _rotation(R, self._what("R_world_obj")),
            _vector(v, self._what("v_world_obj"), (3,)),
        )


@dataclasses.dataclass(frozen=True)
class Sphere(Primitive):
    """A ball of ``radius`` centred at ``p_world_obj``."""

    radius: Any
    p_world_obj: Any = (0.0, 0.0, 0.0)
    v_world_obj: Any = (0.0, 0.0, 0.0)
    name: str = "sphere"
    kind = "sphere"

    def slot_data(self):
        p, R, v = self._pose(self.p_world_obj, None, self.v_world_obj)
        r = _sizes(self.radius, self._what("radius"), 1)
        return p, R, np.array([r[0], 0.0, 0.0]), v


@dataclasses.dataclass(frozen=True)
class Box(Primitive):
    """An oriented box ``{p + R x : |x_i| <= half_extents_i}``."""

    half_extents: Any
    p_world_obj: Any = (0.0, 0.0, 0.0)
    R_world_obj: Any = None
    v_world_obj: Any = (0.0, 0.0, 0.0)
    name: str = "box"
    kind = "box"

    def slot_data(self):
        p, R, v = self._pose(self.p_world_obj, self.R_world_obj, self.v_world_obj)
        return p, R, _sizes(self.half_extents, self._what("half_extents"), 3), v


@dataclasses.dataclass(frozen=True)
class _Axial(Primitive):
    """A shape of revolution about the object z axis: ``radius`` and ``half_length``."""

    radius: Any
    half_length: Any
    p_world_obj: Any = (0.0, 0.0, 0.0)
    R_world_obj: Any = None
    v_world_obj: Any = (0.0, 0.0, 0.0)
    name: str = "axial"

    def slot_data(self):
        p, R, v = self._pose(self.p_world_obj, self.R_world_obj, self.v_world_obj)
        r = _sizes(self.radius, self._what("radius"), 1)[0]
        h = _sizes(self.half_length, self._what("half_length"), 1)[0]
        return p, R, np.array([r, h, 0.0]), v


@dataclasses.dataclass(frozen=True)
class Cylinder(_Axial):
    """A solid capped cylinder ``{rho <= radius, |z| <= half_length}`` (object frame: axis
    z, centred at ``p_world_obj``)."""

    name: str = "cylinder"
    kind = "cylinder"


@dataclasses.dataclass(frozen=True)
class Capsule(_Axial):
    """The points within ``radius`` of the segment ``p +- half_length z_obj``."""

    name: str = "capsule"
    kind = "capsule"


@dataclasses.dataclass(frozen=True)
class HalfSpace(Primitive):
    """The obstacle ``{x : n . (x - p) <= 0}``: ``n_world`` is the outward normal of the
    boundary plane through ``p_world_obj`` (a table top: n = +z, p on the top face)."""

    n_world: Any = (0.0, 0.0, 1.0)
    p_world_obj: Any = (0.0, 0.0, 0.0)
    v_world_obj: Any = (0.0, 0.0, 0.0)
    name: str = "halfspace"
    kind = "halfspace"

    def slot_data(self):
        p, _, v = self._pose(self.p_world_obj, None, self.v_world_obj)
        return p, _frame_from_normal(self.n_world, self._what("n_world")), np.zeros(3), v


def primitive(
    kind: str,
    dimensions: Any,
    p_world_obj: Any = (0.0, 0.0, 0.0),
    q_world_obj_xyzw: Any = (0.0, 0.0, 0.0, 1.0),
    name: str | None = None,
) -> Primitive:
    """A primitive from MoveIt / URDF shape conventions (``kind`` case-insensitive):
    ``box`` dimensions = full side lengths (x, y, z); ``sphere`` = (radius,); ``cylinder`` and
    ``capsule`` = (height, radius) along the object z axis (MoveIt's order: the length first);
    ``plane``/``halfspace`` = (a, b, c, d) of ``a x + b y + c z + d = 0`` in the object frame
    (the obstacle is the side the normal (a, b, c) points away from). The orientation is a
    quaternion ``(x, y, z, w)``. DomainError naming the object for an unknown kind."""
    label = kind if name is None else name
    key = str(kind).lower() if isinstance(kind, str) else kind
    what = f"primitive {label!r}"
    R = rotation_from_quaternion(q_world_obj_xyzw, f"{what}: orientation")
    p = _vector(p_world_obj, f"{what}: position", (3,))
    dims = float_array(dimensions, f"{what}: dimensions", ndim=(1,), nonfinite=NonFiniteError)
    need = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "plane": 4, "halfspace": 4}
    if key not in need:
        raise DomainError(
            f"{what}: unknown primitive type {kind!r} (known: box, sphere, cylinder, capsule, "
            "plane)"
        )
    if dims.shape != (need[key],):
        raise ShapeError(f"{what}: a {key} needs {need[key]} dimensions, got {dims.tolist()}")
    nm = str(label)
    if key == "box":
        return Box(0.5 * dims, p, R, name=nm)
    if key == "sphere":
        return Sphere(dims[0], p, name=nm)
    if key in ("cylinder", "capsule"):
        cls = Cylinder if key == "cylinder" else Capsule
        return cls(dims[1], 0.5 * dims[0], p, R, name=nm)
    n = dims[:3]
    nn = float(np.linalg.norm(n))
    if not nn > 0:
        raise DomainError(f"{what}: a plane needs a non-zero normal (a, b, c)")
    return HalfSpace(R @ n, p - R @ n * (dims[3] / nn**2), name=nm)


# -- the runtime arrays ----------------------------------------------------------------------------
@pytree
class Slots:
    """K slots of one primitive kind (layout in the module docstring)."""

    p_world_obj: Array
    R_world_obj: Array
    size: Array
    v_world_obj: Array
    mask: Array
    allow: Array
    kind: str = static()

    @classmethod
    def empty(cls, kind: str, capacity: int) -> Slots:
        """K empty slots (masks 0, identity rotations, zero poses and sizes)."""
        k = int_at_least(capacity, f"{kind} capacity", 0)
        return cls(
            jnp.zeros((k, 3)),
            jnp.asarray(np.broadcast_to(np.eye(3), (k, 3, 3))),
            jnp.zeros((k, 3)),
            jnp.zeros((k, 3)),
            jnp.zeros(k),
            jnp.zeros(k, jnp.int32),
            _kind(kind),
        )

    @property
    def capacity(self) -> int:
        return int(self.mask.shape[0])

    def at(self, t: Any) -> Slots:
        """The slots at time t: every origin moved by ``v_world_obj t`` (trace-safe)."""
        p = self.p_world_obj + self.v_world_obj * jnp.asarray(t, self.p_world_obj.dtype)
        return dataclasses.replace(self, p_world_obj=p)

    def _slot(self, slot: Any, what: str) -> int:
        i = int_at_least(slot, f"{what}: slot", 0)
        if i >= self.capacity:
            raise DomainError(
                f"{what}: slot {i} is beyond the world's capacity of {self.capacity} "
                f"{self.kind} slots (give a larger capacity)"
            )
        return i

    def _set(self, i: int, **fields: np.ndarray) -> Slots:
        new = {}
        for name, value in fields.items():
            arr = np.array(getattr(self, name))
            arr[i] = value
            new[name] = jnp.asarray(arr)
        return dataclasses.replace(self, **new)

    def with_primitive(self, slot: Any, obj: Primitive) -> Slots:
        """These slots with ``obj`` (of this kind) in ``slot`` (validated, mask set to 1)."""
        what = f"{obj.kind} {obj.name!r}"
        if obj.kind != self.kind:
            raise DomainError(f"{what} cannot go into a {self.kind} slot")
        i = self._slot(slot, what)
        p, R, s, v = obj.slot_data()
        return self._set(i, p_world_obj=p, R_world_obj=R, size=s, v_world_obj=v, mask=1.0)

    def without(self, slot: Any) -> Slots:
        """These slots with ``slot`` emptied (mask 0; its data kept)."""
        return self._set(self._slot(slot, f"{self.kind} slot"), mask=0.0)

    def with_allowed_contact(self, slot: Any, group: Any = 0, allowed: bool = True) -> Slots:
        """These slots with contact group ``group``'s bit of ``slot`` set (or cleared)."""
        i = self._slot(slot, f"{self.kind} slot")
        g = int_at_least(group, "contact group", 0)
        if g >= MAX_GROUPS:
            raise DomainError(f"contact group must be < {MAX_GROUPS}, got {g}")
        bits = int(np.asarray(self.allow)[i])
        bits = bits | (1 << g) if allowed else bits & ~(1 << g)
        return self._set(i, allow=bits)

    def check(self) -> None:
        """Host-side check of concrete slots: finite arrays, sizes >= 0, orthonormal rotations
        (NonFiniteError / DomainError naming the kind and slot)."""
        if self.capacity == 0:
            return
        for name in ("p_world_obj", "R_world_obj", "size", "v_world_obj", "mask"):
            arr = np.asarray(getattr(self, name))
            bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1)
            if bad.any():
                raise NonFiniteError(
                    f"world {self.kind} slot {int(np.argmax(bad))}: {name} is not finite"
                )
        neg = (np.asarray(self.size) < 0).any(axis=1)
        if neg.any():
            raise DomainError(f"world {self.kind} slot {int(np.argmax(neg))}: negative size")
        R = np.asarray(self.R_world_obj)
        err = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).reshape(len(R), -1).max(1)
        if (err > 1e-6).any():
            raise DomainError(
                f"world {self.kind} slot {int(np.argmax(err > 1e-6))}: R_world_obj is not a "
                "rotation"
            )


@pytree
class World:
    """Obstacles in fixed-capacity blocks, one :class:`Slots` per kind (module docstring)."""

    spheres: Slots
    boxes: Slots
    cylinders: Slots
    capsules: Slots
    halfspaces: Slots

    @classmethod
    def empty(cls, capacity: Any) -> World:
        """A world of empty slots: ``capacity`` a :class:`Capacity` or an int (that many
        slots of every kind)."""
        c = Capacity.of(capacity)
        return cls(*(Slots.empty(k, c[k]) for k in KINDS))

    @classmethod
    def from_primitives(cls, objects: Sequence[Primitive], capacity: Any = None) -> World:
        """A world holding ``objects`` (filled into the slots of their kind in order); the
        remaining slots empty. ``capacity`` None: exactly the objects' counts."""
        if isinstance(objects, Primitive) or not isinstance(objects, Sequence):
            raise DomainError(
                f"World.from_primitives needs a list of primitives, got {type(objects).__name__}"
            )
        objects = list(objects)
        for obj in objects:
            if not isinstance(obj, Primitive):
                raise DomainError(
                    f"unknown primitive type {type(obj).__name__} ({obj!r:.80}); give "
                    "pbds.world.Sphere, Box, Cylinder, Capsule or HalfSpace objects (or "
                    "pbds.world.primitive(kind, ...))"
                )
        counts = {k: sum(o.kind == k for o in objects) for k in KINDS}
        world = cls.empty(Capacity(**counts) if capacity is None else capacity)
        used = dict.fromkeys(KINDS, 0)
        for obj in objects:
            world = world.with_primitive(used[obj.kind], obj)
            used[obj.kind] += 1
        return world

    @property
    def capacity(self) -> Capacity:
        return Capacity(*(self.slots(k).capacity for k in KINDS))

    @staticmethod
    def _field(kind: str) -> str:
        """The field holding the block of ``kind`` (one of :data:`KINDS`)."""
        return "boxes" if _kind(kind) == "box" else kind + "s"

    def slots(self, kind: str) -> Slots:
        """The block of ``kind`` (one of :data:`KINDS`)."""
        return getattr(self, self._field(kind))

    def with_slots(self, slots: Slots) -> World:
        """This world with its block of ``slots.kind`` replaced by ``slots``."""
        return dataclasses.replace(self, **{self._field(slots.kind): slots})

    def with_primitive(self, slot: Any, obj: Primitive) -> World:
        """This world with ``obj`` in ``slot`` of its kind (validated; DomainError naming the
        object when the slot is beyond the capacity)."""
        if not isinstance(obj, Primitive):
            raise DomainError(f"unknown primitive type {type(obj).__name__}")
        return self.with_slots(self.slots(obj.kind).with_primitive(slot, obj))

    def with_sphere(self, slot, radius, p_world_obj, v_world_obj=(0, 0, 0), name=None) -> World:
        """This world with a ball in sphere slot ``slot``."""
        return self.with_primitive(slot, Sphere(radius, p_world_obj, v_world_obj, name or "sphere"))

    def with_box(
        self, slot, half_extents, p_world_obj, R_world_obj=None, v_world_obj=(0, 0, 0), name=None
    ) -> World:
        """This world with an oriented box in box slot ``slot``."""
        obj = Box(half_extents, p_world_obj, R_world_obj, v_world_obj, name or f"box slot {slot}")
        return self.with_primitive(slot, obj)

    def with_cylinder(
        self,
        slot,
        radius,
        half_length,
        p_world_obj,
        R_world_obj=None,
        v_world_obj=(0, 0, 0),
        name=None,
    ) -> World:
        """This world with a capped cylinder (axis: the object z) in cylinder slot ``slot``."""
        obj = Cylinder(
            radius, half_length, p_world_obj, R_world_obj, v_world_obj, name or "cylinder"
        )
        return self.with_primitive(slot, obj)

    def with_capsule(
        self,
        slot,
        radius,
        half_length,
        p_world_obj,
        R_world_obj=None,
        v_world_obj=(0, 0, 0),
        name=None,
    ) -> World:
        """This world with a capsule (axis: the object z) in capsule slot ``slot``."""
        obj = Capsule(radius, half_length, p_world_obj, R_world_obj, v_world_obj, name or "capsule")
        return self.with_primitive(slot, obj)

    def with_halfspace(self, slot, n_world, p_world_obj, v_world_obj=(0, 0, 0), name=None) -> World:
        """This world with the half-space ``{n . (x - p) <= 0}`` in half-space slot ``slot``."""
        obj = HalfSpace(n_world, p_world_obj, v_world_obj, name or "halfspace")
        return self.with_primitive(slot, obj)

    def without(self, kind: str, slot: Any) -> World:
        """This world with slot ``slot`` of ``kind`` emptied."""
        return self.with_slots(self.slots(kind).without(slot))

    def with_allowed_contact(
        self, kind: str, slot: Any, group: Any = 0, allowed: bool = True
    ) -> World:
        """This world with the robot's contact group ``group`` allowed to touch (``allowed``
        False: no longer allowed) object ``slot`` of ``kind``: those rows are masked."""
        return self.with_slots(self.slots(kind).with_allowed_contact(slot, group, allowed))

    def at(self, t: Any) -> World:
        """The world at time t (every object moved by its velocity; trace-safe)."""
        return World(*(self.slots(k).at(t) for k in KINDS))

    def check(self) -> None:
        """Host-side validation of a concrete world (see :meth:`Slots.check`)."""
        for k in KINDS:
            self.slots(k).check()

    def stub(self) -> World:
        """A world of NumPy zeros of the same layout (a compile-time placeholder)."""
        return jax.tree.map(lambda a: np.zeros(np.shape(a), np.asarray(a).dtype), self)

    @property
    def moving(self) -> Array:
        """True when an occupied slot has a non-zero velocity (trace-safe)."""
        return jnp.any(
            jnp.stack(
                [
                    jnp.any((s.mask[:, None] > 0) & (s.v_world_obj != 0.0))
                    for s in (self.slots(k) for k in KINDS)
                ]
            )
        )
