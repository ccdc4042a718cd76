"""pbds.world (the world as fixed-capacity data) and pbds.maps.primitives (the masked
sphere-vs-primitive families): layout, validation, values against pbds.geometry, the closed-form
jets against finite differences, masks, moving slots and the singular points."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pbds import geometry
from pbds.errors import DomainError, NonFiniteError, PBDSError, ShapeError
from pbds.maps.base import push_jet
from pbds.maps.jacobian import Dense
from pbds.maps.primitives import (
    INACTIVE_DISTANCE,
    SphereBoxSlots,
    SphereCapsuleSlots,
    SphereCylinderSlots,
    SphereHalfSpaceSlots,
    SphereSphereSlots,
)
from pbds.maps.robot import KinematicsLayout
from pbds.world import (
    Box,
    Capacity,
    Capsule,
    Cylinder,
    HalfSpace,
    Sphere,
    World,
    primitive,
    rotation_from_quaternion,
)


def rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


R1 = rot((1, 2, 3), 0.7)
R2 = rot((-1, 0.5, 0.2), 1.9)


def example_world(capacity=None):
    return World.from_primitives(
        [
            Sphere(0.1, (0.3, 0.1, 0.2), name="ball"),
            Box((0.1, 0.2, 0.05), (0.5, 0.0, 0.3), R1, name="shelf"),
            Box((0.05, 0.05, 0.3), (-0.2, 0.4, 0.1), R2, name="post"),
            Cylinder(0.04, 0.12, (0.1, -0.3, 0.2), R2, name="bottle"),
            Capsule(0.05, 0.2, (-0.3, -0.2, 0.4), R1, name="pipe"),
            HalfSpace((0.1, 0.0, 1.0), (0.0, 0.0, -0.05), name="table"),
        ],
        capacity,
    )


# -- the layout and the constructors --------------------------------------------------------
def test_layout_and_capacity():
    w = World.empty(Capacity(box=3, cylinder=2))
    assert w.capacity == Capacity(0, 3, 2, 0, 0)
    b = w.boxes
    assert b.p_world_obj.shape == (3, 3) and b.R_world_obj.shape == (3, 3, 3)
    assert b.size.shape == (3, 3) and b.v_world_obj.shape == (3, 3)
    assert b.mask.shape == (3,) and b.allow.dtype == jnp.int32
    assert not np.any(np.asarray(b.mask))
    np.testing.assert_array_equal(np.asarray(b.R_world_obj[1]), np.eye(3))
    assert World.empty(2).capacity == Capacity(2, 2, 2, 2, 2)
    w = example_world()
    assert w.capacity == Capacity(1, 2, 1, 1, 1)
    np.testing.assert_array_equal(np.asarray(w.boxes.mask), [1.0, 1.0])
    np.testing.assert_allclose(np.asarray(w.boxes.size[0]), [0.1, 0.2, 0.05])
    np.testing.assert_allclose(np.asarray(w.cylinders.size[0]), [0.04, 0.12, 0.0])
    np.testing.assert_allclose(np.asarray(w.spheres.size[0]), [0.1, 0.0, 0.0])
    n = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
    Rh = np.asarray(w.halfspaces.R_world_obj[0])
    np.testing.assert_allclose(Rh[:, 2], n, atol=1e-12)
    np.testing.assert_allclose(Rh.T @ Rh, np.eye(3), atol=1e-12)
    assert np.linalg.det(Rh) > 0


def test_slot_updates_keep_the_layout():
    w = example_world(capacity=4)
    shapes = [(a.shape, a.dtype) for a in jax.tree.leaves(w)]
    w2 = w.with_box(3, (0.1, 0.1, 0.1), (1.0, 2.0, 3.0), R2, v_world_obj=(0.1, 0, 0))
    assert [(a.shape, a.dtype) for a in jax.tree.leaves(w2)] == shapes
    assert jax.tree.structure(w2) == jax.tree.structure(w)
    np.testing.assert_array_equal(np.asarray(w2.boxes.mask), [1, 1, 0, 1])
    np.testing.assert_allclose(np.asarray(w2.boxes.p_world_obj[3]), [1, 2, 3])
    w3 = w2.without("box", 0)
    np.testing.assert_array_equal(np.asarray(w3.boxes.mask), [0, 1, 0, 1])
    w4 = w3.with_allowed_contact("cylinder", 0, group=2).with_allowed_contact("cylinder", 0, 0)
    assert int(w4.cylinders.allow[0]) == 0b101
    assert int(w4.with_allowed_contact("cylinder", 0, 2, allowed=False).cylinders.allow[0]) == 1
    # moving slots: at(t) is trace-safe and moves origins only
    at = jax.jit(lambda world, t: world.at(t))(w2, 2.0)
    np.testing.assert_allclose(np.asarray(at.boxes.p_world_obj[3]), [1.2, 2.0, 3.0])
    np.testing.assert_allclose(np.asarray(at.boxes.p_world_obj[:2]), w2.boxes.p_world_obj[:2])
    assert bool(w2.moving) and not bool(w.moving)
    assert not bool(w2.without("box", 3).moving)  # an empty slot does not move anything


def test_primitive_conventions():
    q = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))  # 90 deg about z, (x, y, z, w)
    np.testing.assert_allclose(rotation_from_quaternion(q), rot((0, 0, 1), np.pi / 2), atol=1e-12)
    b = primitive("BOX", (0.2, 0.4, 0.1), (1, 2, 3), q, name="crate")
    assert isinstance(b, Box) and b.name == "crate"
    np.testing.assert_allclose(b.half_extents, [0.1, 0.2, 0.05])
    c = primitive("cylinder", (0.3, 0.05), (0, 0, 0), q)
    assert isinstance(c, Cylinder) and (c.radius, c.half_length) == (0.05, 0.15)
    s = primitive("sphere", (0.07,))
    assert isinstance(s, Sphere) and s.radius == 0.07
    h = primitive("plane", (0, 0, 2.0, -1.0))  # 2 z - 1 = 0: the plane z = 0.5
    p, R, _, _ = h.slot_data()
    np.testing.assert_allclose(p, [0, 0, 0.5])
    np.testing.assert_allclose(R[:, 2], [0, 0, 1])


@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternions_give_rotations(q):
    R = rotation_from_quaternion(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1) < 1e-12


def _one(*objects, capacity=None):
    return lambda: World.from_primitives(objects, capacity)


BAD = [
    (_one(Box((0.1, 0.1, np.nan), name="shelf")), NonFiniteError, "shelf"),
    (_one(Box((0.1, 0.1, 0.1), (0, np.inf, 0), name="shelf")), NonFiniteError, "shelf"),
    (_one(Cylinder(-0.1, 0.2, name="can")), DomainError, "can"),
    (_one(Box((0.1, -0.1, 0.1), name="b7")), DomainError, "b7"),
    (_one(Box((0.1,) * 3, R_world_obj=2 * np.eye(3), name="sq")), DomainError, "sq"),
    (_one({"type": "box"}), DomainError, "unknown primitive type"),
    (lambda: primitive("cone", (0.1, 0.2), name="party_hat"), DomainError, "party_hat"),
    (lambda: primitive("box", (0.1, 0.2), name="flat"), ShapeError, "flat"),
    (
        _one(Box((0.1,) * 3), Box((0.1,) * 3, name="extra"), capacity=Capacity(box=1)),
        DomainError,
        "extra",
    ),
    (lambda: World.empty(1).with_box(1, (0.1,) * 3, (0, 0, 0)), DomainError, "capacity"),
    (lambda: World.empty(1).without("cone", 0), DomainError, "unknown primitive kind"),
    (lambda: World.empty(-1), DomainError, "capacity"),
    (lambda: HalfSpace((0, 0, 0), name="floor").slot_data(), DomainError, "floor"),
    (lambda: World.empty(1).with_allowed_contact("box", 0, 40), DomainError, "group"),
]


@pytest.mark.parametrize("make, error, words", BAD)
def test_bad_input_names_the_object(make, error, words):
    with pytest.raises(error, match=words):
        make()


def test_check_catches_values_injected_without_validation():
    w = example_world()
    bad = dataclasses.replace(w, boxes=dataclasses.replace(w.boxes, size=-w.boxes.size))
    with pytest.raises(DomainError, match="box slot 0"):
        bad.check()
    nan = w.boxes.p_world_obj.at[1, 2].set(jnp.nan)
    with pytest.raises(NonFiniteError, match="box slot 1"):
        dataclasses.replace(w, boxes=dataclasses.replace(w.boxes, p_world_obj=nan)).check()
    w.check()  # a valid world passes


# -- the families: a layout of free sphere centres ---------------------------------------------
S = 5
LAYOUT = KinematicsLayout(S)
RADII = np.array([0.02, 0.03, 0.0, 0.05, 0.01])
FAMILIES = {
    "sphere": SphereSphereSlots,
    "box": SphereBoxSlots,
    "cylinder": SphereCylinderSlots,
    "capsule": SphereCapsuleSlots,
    "halfspace": SphereHalfSpaceSlots,
}


def family(world, kind, groups=None):
    return FAMILIES[kind](LAYOUT, np.arange(S), RADII, world.slots(kind), groups)


def flat(centres):
    return jnp.concatenate([jnp.asarray(centres).reshape(-1), jnp.zeros(9)])


def reference(world, kind, c):
    """(S, K) distances from pbds.geometry (the independent formulas)."""
    sl = world.slots(kind)
    out = np.zeros((S, sl.capacity))
    for k in range(sl.capacity):
        p, R, size = (np.asarray(a[k]) for a in (sl.p_world_obj, sl.R_world_obj, sl.size))
        z = R[:, 2]
        for s in range(S):
            x = c[s]
            if kind == "sphere":
                d = geometry.sphere_distance(x, p, size[0])
            elif kind == "box":
                d = geometry.box_distance(x, p, R, size)
            elif kind == "cylinder":
                d = geometry.cylinder_distance(x, p - size[1] * z, z, size[0], 2 * size[1])
            elif kind == "capsule":
                d = geometry.capsule_distance(x, p - size[1] * z, p + size[1] * z, size[0])
            else:
                d = z @ (x - p)
            out[s, k] = float(d) - RADII[s]
    return out


@pytest.fixture(scope="module")
def world():
    return example_world(capacity=Capacity(2, 3, 2, 2, 2))  # some slots empty


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(0)
    return [rng.uniform(-0.5, 0.7, (S, 3)) for _ in range(6)]


@pytest.mark.parametrize("kind", list(FAMILIES))
def test_values_equal_the_geometry_and_empty_slots_are_inactive(world, points, kind):
    f = family(world, kind)
    sl = world.slots(kind)
    K = sl.capacity
    mask = np.asarray(sl.mask) > 0
    assert f.batch == S * K and f.codomain.dim == 1
    call = jax.jit(lambda fam, x: fam(x))
    for c in points:
        got = np.asarray(call(f, flat(c))).reshape(S, K)
        np.testing.assert_allclose(got[:, mask], reference(world, kind, c)[:, mask], atol=1e-12)
        assert np.all(got[:, ~mask] == INACTIVE_DISTANCE)


def _generic(world, kind, c, margin=2e-3):
    """True when no centre is within ``margin`` of a region boundary or singular set of a
    slot (finite differences straddle the Hessian's jumps there)."""
    sl = world.slots(kind)
    for k in np.flatnonzero(np.asarray(sl.mask) > 0):
        p, R, size = (np.asarray(a[k]) for a in (sl.p_world_obj, sl.R_world_obj, sl.size))
        loc = (c - p) @ R
        if kind == "box":
            edge = np.abs(np.abs(loc) - size)
            if np.any(edge < margin):
                return False
            inside = np.all(np.abs(loc) < size, axis=1)
            q = np.sort(np.abs(loc) - size, axis=1)
            if np.any(inside & (q[:, 2] - q[:, 1] < margin)):
                return False
        if kind in ("cylinder", "capsule"):
            rho = np.linalg.norm(loc[:, :2], axis=1)
            if np.any(np.abs(np.abs(loc[:, 2]) - size[1]) < margin) or np.any(rho < margin):
                return False
            if kind == "cylinder" and np.any(np.abs(rho - size[0]) < margin):
                return False
            q = np.stack([rho - size[0], np.abs(loc[:, 2]) - size[1]], 1)
            if kind == "cylinder" and np.any((q.max(1) < 0) & (np.abs(q[:, 0] - q[:, 1]) < margin)):
                return False
        if kind == "sphere" and np.any(np.linalg.norm(loc, axis=1) < margin):
            return False
    return True


@functools.partial(jax.jit, static_argnums=0)
def _jet_and_differences(kind, w, x, u, k, h):
    """The closed-form jet of the family of ``kind`` at x (velocity u, second-order term k)
    and, by central differences of its value with the slots moving (``w.at(t)``): ydot along
    x + u t + k t^2 / 2, the second-order term along the same path, the Jacobian columns."""
    y, yd, kk, J = family(w, kind).jet((x, u, k, Dense(jnp.eye(x.size))))

    def value(xx, t):
        return family(w.at(t), kind)(xx).reshape(-1)

    def path(t):
        return value(x + u * t + 0.5 * k * t * t, t)

    yp, y0, ym = path(h), path(0.0), path(-h)
    E = jnp.eye(x.size) * h
    Jfd = jax.vmap(lambda e: (value(x + e, 0.0) - value(x - e, 0.0)) / (2 * h))(E).T
    fd = ((yp - ym) / (2 * h), (yp - 2 * y0 + ym) / h**2, Jfd)
    return (y.reshape(-1), yd.reshape(-1), kk.reshape(-1), J.dense()[:, 0, :]), (y0, *fd)


@pytest.mark.parametrize("kind", list(FAMILIES))
def test_jet_matches_finite_differences(world, kind):
    """Value, rate, second-order term (J-dot q-dot) and Jacobian rows of the closed-form jet
    against central differences at generic points, with still and moving slots (the rate is
    relative to the slot's motion)."""
    rng = np.random.default_rng(1)
    sl = world.slots(kind)
    v = jnp.asarray(rng.normal(size=sl.v_world_obj.shape))
    moving = dataclasses.replace(world, **{_field(kind): dataclasses.replace(sl, v_world_obj=v)})
    checked = 0
    for w in (world, moving):
        for _ in range(30):
            c = rng.uniform(-0.5, 0.7, (S, 3))
            if not _generic(w, kind, c):
                continue
            x = flat(c)
            u, k = (jnp.asarray(rng.normal(size=x.size)) for _ in range(2))
            (y, yd, kk, J), (y0, yd_fd, kk_fd, J_fd) = _jet_and_differences(kind, w, x, u, k, 1e-5)
            np.testing.assert_allclose(y, y0, atol=1e-12)
            np.testing.assert_allclose(yd, yd_fd, atol=1e-6)
            np.testing.assert_allclose(kk, kk_fd, atol=2e-3, rtol=1e-3)
            np.testing.assert_allclose(J, J_fd, atol=1e-6)
            checked += 1
    assert checked >= 16


def _field(kind):
    return "boxes" if kind == "box" else kind + "s"


def test_masks_and_allowed_contacts_zero_the_rows_exactly(world):
    rng = np.random.default_rng(2)
    c = rng.uniform(-0.3, 0.5, (S, 3))
    u, k = (jnp.asarray(rng.normal(size=3 * S + 9)) for _ in range(2))
    jet = (flat(c), u, k, Dense(jnp.eye(3 * S + 9)))
    groups = np.array([0, 1, 2, 3, 0])  # sphere 1 in group 0, sphere 2 in group 1, sphere 3 in both
    w = world.with_allowed_contact("box", 1, group=1)
    box_jet = jax.jit(lambda w, groups: family(w, "box", groups).jet(jet), static_argnums=1)
    y, yd, kk, J = box_jet(w, tuple(groups))
    K = w.boxes.capacity
    off = np.zeros((S, K), bool)
    off[:, 2] = True  # the empty slot
    off[[2, 3], 1] = True  # group 1 may touch box 1
    y, yd, kk = (np.asarray(a).reshape(S, K) for a in (y, yd, kk))
    J = np.asarray(J.dense()).reshape(S, K, -1)
    assert np.all(y[off] == INACTIVE_DISTANCE) and np.all(yd[off] == 0) and np.all(kk[off] == 0)
    assert np.all(J[off] == 0)
    ref, _, _, _ = box_jet(world, None)  # the same rows without the allowed contact
    ref = np.asarray(ref).reshape(S, K)
    np.testing.assert_array_equal(y[~off], ref[~off])


@pytest.mark.parametrize(
    "kind, p_local",
    [
        ("sphere", (0.0, 0.0, 0.0)),  # the ball's centre
        ("box", (0.0, 0.0, 0.0)),  # the box's centre (inner medial set)
        ("box", (0.1, 0.0, 0.0)),  # a face centre (on the surface)
        ("box", (0.1, 0.2, 0.05)),  # a corner
        ("cylinder", (0.0, 0.0, 0.0)),  # on the axis, inside, the wall nearest
        ("cylinder", (0.0, 0.0, 0.5)),  # on the axis, outside
        ("cylinder", (0.04, 0.0, 0.12)),  # on the rim
        ("capsule", (0.0, 0.0, 0.1)),  # on the segment
        ("capsule", (0.0, 0.0, 0.2)),  # the segment's end point
        ("halfspace", (0.3, -0.2, 0.0)),  # on the plane
    ],
)
def test_singular_points_are_finite(kind, p_local):
    sizes = {
        "sphere": Sphere(0.1, (0.1, 0.2, 0.3)),
        "box": Box((0.1, 0.2, 0.05), (0.1, 0.2, 0.3), R1),
        "cylinder": Cylinder(0.04, 0.12, (0.1, 0.2, 0.3), R1),
        "capsule": Capsule(0.05, 0.2, (0.1, 0.2, 0.3), R1),
        "halfspace": HalfSpace(R1[:, 2], (0.1, 0.2, 0.3)),
    }
    w = World.from_primitives([sizes[kind]])
    sl = w.slots(kind)
    c = np.asarray(sl.p_world_obj[0]) + np.asarray(sl.R_world_obj[0]) @ np.asarray(p_local)
    x = flat(np.tile(c, (S, 1)))
    rng = np.random.default_rng(3)
    u, k = (jnp.asarray(rng.normal(size=x.size)) for _ in range(2))
    for a in jax.tree.leaves(_singular_outputs(kind, w, x, u, k)):
        assert np.all(np.isfinite(np.asarray(a)))


@functools.partial(jax.jit, static_argnums=0)
def _singular_outputs(kind, w, x, u, k):
    """The family's value, closed-form jet and the plain-autodiff jet of its value."""
    f = family(w, kind)
    y, yd, kk, J = f.jet((x, u, k, Dense(jnp.eye(x.size))))
    return f(x), (y, yd, kk, J.dense()), push_jet(f, (x, u, k, jnp.eye(x.size)))


def test_family_rejects_wrong_slots(world):
    with pytest.raises(DomainError, match="box slots"):
        SphereBoxSlots(LAYOUT, np.arange(S), RADII, world.cylinders)
    with pytest.raises(DomainError, match="index"):
        SphereBoxSlots(LAYOUT, [S], 0.1, world.boxes)
    with pytest.raises(PBDSError):
        SphereBoxSlots(LAYOUT, np.arange(S), -RADII - 1, world.boxes)
