"""Issue 19: every bad input to a public constructor or validated entry point is a clear error.

A systematic walk over input classes (wrong types, wrong shapes, NaN/inf, huge values, empty
arrays, negative/zero parameters) of the map, manifold, task and robot entry points. Each case
is classified as ``error`` (a PBDSError subclass whose message names the offending argument),
``unnamed`` (a PBDSError that does not name it), ``raw`` (any other exception) or ``silent``
(accepted). The summary at the end counts the whole walk and requires 0 raw and 0 silent
results; valid variants (lists, ints, float32, JAX arrays, read-only and strided NumPy arrays)
must keep working.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pbds import manifolds, maps, tasks
from pbds.errors import DomainError, NonFiniteError, PBDSError, ShapeError
from pbds.robots import Panda, from_urdf

R1, R2, R3, S2 = (
    manifolds.Euclidean(1),
    manifolds.Euclidean(2),
    manifolds.Euclidean(3),
    manifolds.Sphere(2),
)
NAN, INF = np.nan, np.inf

URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="a"/>
  <link name="tip"/>
  <link name="side"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="a"/><child link="tip"/><origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="free" type="prismatic">
    <parent link="a"/><child link="side"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def _urdf_path() -> pathlib.Path:
    import tempfile

    folder = pathlib.Path(tempfile.mkdtemp(prefix="pbds_bad_input_"))
    path = folder / "two.urdf"
    path.write_text(URDF)
    return path


_PANDA: list[Panda] = []


def panda() -> Panda:
    if not _PANDA:
        _PANDA.append(Panda())
    return _PANDA[0]


def square(y):
    return jnp.sum(y**2)


# -- the bad-input cases ---------------------------------------------------------------------
# (case id, thunk, substring the message must contain: the offending argument)
Case = tuple[str, Callable[[], Any], str]

BAD_ARRAYS: list[tuple[str, Any]] = [
    ("str", "abc"),
    ("None", None),
    ("empty", []),
    ("nan", [NAN, 0.0, 0.0]),
    ("inf", [0.0, INF, 0.0]),
    ("huge", [1e200, 0.0, 0.0]),
    ("complex", np.array([1 + 1j, 0, 0])),
    ("bool", np.array([True, False, True])),
    ("ragged", [[1.0, 2.0], [3.0]]),
    ("object", [object(), 1.0, 2.0]),
    ("3d", np.zeros((2, 2, 3))),
]


def _map_cases() -> list[Case]:
    out: list[Case] = []
    for tag, bad in BAD_ARRAYS:
        out += [
            (
                f"DistanceToSphere center {tag}",
                lambda b=bad: maps.DistanceToSphere(b, 0.5),
                "center",
            ),
            (f"DistanceToPoint center {tag}", lambda b=bad: maps.DistanceToPoint(b), "center"),
            (
                f"DistanceToBox center {tag}",
                lambda b=bad: maps.DistanceToBox(b, [1, 1, 1]),
                "center",
            ),
            (
                f"DistanceToCylinder axis {tag}",
                lambda b=bad: maps.DistanceToCylinder([0, 0, 0], b, 0.1, 0.2),
                "axis",
            ),
            (
                f"DistanceToSegment b {tag}",
                lambda b=bad: maps.DistanceToSegment([0, 0, 1.0], b, 0.1),
                "b",
            ),
            (
                f"AngularPositionAroundPoint center {tag}",
                lambda b=bad: maps.AngularPositionAroundPoint(b),
                "center",
            ),
            (f"JointLimit lower {tag}", lambda b=bad: tasks.JointLimit(b, [1, 1, 1]), "lower"),
        ]
    for tag, r in [
        ("neg", -0.1),
        ("zero", 0.0),
        ("nan", NAN),
        ("inf", INF),
        ("str", "r"),
        ("huge", 1e200),
        ("None", None),
        ("shape", np.ones(3)),
    ]:
        out.append(
            (
                f"DistanceToSphere radius {tag}",
                lambda r=r: maps.DistanceToSphere([0, 0], r),
                "radius",
            )
        )
        out.append(
            (
                f"DistanceToCylinder radius {tag}",
                lambda r=r: maps.DistanceToCylinder([0, 0, 0], [0, 0, 1], r, 0.2),
                "radius",
            )
        )
        out.append(
            (
                f"DistanceToCylinder height {tag}",
                lambda r=r: maps.DistanceToCylinder([0, 0, 0], [0, 0, 1], 0.1, r),
                "height",
            )
        )
    out += [
        (
            "DistanceToSphere empty family",
            lambda: maps.DistanceToSphere(np.zeros((0, 3)), []),
            "center",
        ),
        (
            "DistanceToSphere radii mismatch",
            lambda: maps.DistanceToSphere(np.zeros((2, 3)), np.ones(3)),
            "radius",
        ),
        ("DistanceToPoint smoothing neg", lambda: maps.DistanceToPoint([0, 0], -1.0), "smoothing"),
        ("DistanceToPoint smoothing nan", lambda: maps.DistanceToPoint([0, 0], NAN), "smoothing"),
        ("DistanceToPoint smoothing str", lambda: maps.DistanceToPoint([0, 0], "x"), "smoothing"),
        ("DistanceToPoint smoothing inf", lambda: maps.DistanceToPoint([0, 0], INF), "smoothing"),
        (
            "DistanceToBox half_extents zero",
            lambda: maps.DistanceToBox([0, 0, 0], [1, 0, 1]),
            "half extents",
        ),
        (
            "DistanceToBox half_extents nan",
            lambda: maps.DistanceToBox([0, 0, 0], [1, NAN, 1]),
            "half_extents",
        ),
        (
            "DistanceToBox half_extents shape",
            lambda: maps.DistanceToBox([0, 0, 0], [1, 1]),
            "half_extents",
        ),
        (
            "DistanceToBox half_extents str",
            lambda: maps.DistanceToBox([0, 0, 0], "abc"),
            "half_extents",
        ),
        ("DistanceToBox 4-D", lambda: maps.DistanceToBox(np.zeros(4), np.ones(4)), "dimension"),
        (
            "DistanceToBox rotation skew",
            lambda: maps.DistanceToBox([0, 0], [1, 1], [[1, 1], [0, 1]]),
            "rotation",
        ),
        ("DistanceToBox rotation str", lambda: maps.DistanceToBox([0, 0], [1, 1], "R"), "rotation"),
        (
            "DistanceToBox rotation nan",
            lambda: maps.DistanceToBox([0, 0], [1, 1], np.full((2, 2), NAN)),
            "rotation",
        ),
        (
            "DistanceToBox rounding neg",
            lambda: maps.DistanceToBox([0, 0], [1, 1], rounding=-0.1),
            "rounding",
        ),
        (
            "DistanceToBox rounding big",
            lambda: maps.DistanceToBox([0, 0], [1, 1], rounding=1.0),
            "rounding",
        ),
        (
            "DistanceToBox rounding str",
            lambda: maps.DistanceToBox([0, 0], [1, 1], rounding="x"),
            "rounding",
        ),
        (
            "DistanceToCylinder zero axis",
            lambda: maps.DistanceToCylinder([0, 0, 0], [0, 0, 0], 0.1, 0.2),
            "zero length",
        ),
        (
            "DistanceToCylinder 2-D base",
            lambda: maps.DistanceToCylinder([0, 0], [0, 1], 0.1, 0.2),
            "base",
        ),
        (
            "DistanceToSegment zero length",
            lambda: maps.DistanceToSegment([0, 0, 1], [0, 0, 1], 0.1),
            "zero length",
        ),
        (
            "DistanceToSegment radius neg",
            lambda: maps.DistanceToSegment([0, 0], [1, 0], -0.1),
            "radius",
        ),
        ("DistanceToSegment b shape", lambda: maps.DistanceToSegment([0, 0], [1, 0, 0]), "b"),
        (
            "AngularPositionAroundPoint 4-D",
            lambda: maps.AngularPositionAroundPoint(np.zeros(4)),
            "R^2 or R^3",
        ),
        (
            "JointLimitDistances crossed",
            lambda: maps.JointLimitDistances([0, 1], [1, 0]),
            "lower < upper",
        ),
        (
            "JointLimitDistances shapes",
            lambda: maps.JointLimitDistances([0, 1], [1, 2, 3]),
            "shapes",
        ),
        ("Coordinate str", lambda: maps.Coordinate("a"), "index"),
        ("Coordinate neg", lambda: maps.Coordinate(-1), "index"),
        ("Coordinate float", lambda: maps.Coordinate(1.5), "index"),
        ("Coordinate empty", lambda: maps.Coordinate(()), "indices"),
        ("Coordinate None", lambda: maps.Coordinate(None), "indices"),
        ("Coordinate out of range", lambda: maps.Coordinate(3, dim=2), "out of range"),
        ("Coordinate dim zero", lambda: maps.Coordinate(0, dim=0), "dim"),
        ("Identity str", lambda: maps.Identity("R2"), "Manifold"),
    ]
    return out


def _manifold_cases() -> list[Case]:
    out: list[Case] = []
    for cls in (manifolds.Euclidean, manifolds.Sphere):
        for tag, n in [
            ("zero", 0),
            ("neg", -1),
            ("float", 2.5),
            ("str", "3"),
            ("None", None),
            ("bool", True),
            ("array", np.ones(2)),
        ]:
            out.append((f"{cls.__name__}(n) {tag}", lambda c=cls, n=n: c(n), "n must be"))
    out += [
        ("Product empty", lambda: manifolds.Product(), "Manifold"),
        ("Product str", lambda: manifolds.Product("R2"), "Manifold"),
    ]
    return out


def _task_cases() -> list[Case]:
    I2 = maps.Identity(R2)
    d1 = maps.DistanceToPoint([0.0, 0.0])
    out: list[Case] = []
    for tag, g in [
        ("str", "abc"),
        ("None", None),
        ("neg", -1.0),
        ("zero", 0.0),
        ("nan", NAN),
        ("inf", INF),
        ("huge", 1e200),
        ("vector (3,)", np.ones(3)),
        ("vector zero entry", np.array([1.0, 0.0])),
        ("matrix (3, 3)", np.eye(3)),
        ("matrix (2, 3)", np.ones((2, 3))),
        ("matrix negative", -np.eye(2)),
        ("matrix singular", np.diag([1.0, 0.0])),
        ("matrix non-symmetric", np.array([[1.0, 2.0], [0.0, 1.0]])),
        ("3-D array", np.ones((2, 2, 2))),
        ("empty", []),
    ]:
        out.append((f"Damping gain {tag}", lambda g=g: tasks.Damping(I2, gain=g), "gain"))
    out.append(
        (
            "Damping gain on S2 (2,)",
            lambda: tasks.Damping(maps.Identity(S2), gain=np.ones(2)),
            "gain",
        )
    )
    for tag, pot in [
        ("shape (3,)", lambda y: jnp.zeros(3)),
        ("shape (2,)", lambda y: y),
        ("shape (1, 1)", lambda y: jnp.zeros((1, 1))),
        ("NaN", lambda y: jnp.nan * y[0]),
        ("inf", lambda y: jnp.inf + y[0]),
        ("raises", lambda y: y @ jnp.ones(5)),
        ("returns str", lambda y: "phi"),
        ("not callable", 5.0),
        ("None", None),
    ]:
        out.append(
            (f"Attractor potential {tag}", lambda p=pot: tasks.Attractor(I2, p), "potential")
        )
    out.append(
        (
            "Attractor potential (3,) on S2",
            lambda: tasks.Attractor(maps.Identity(S2), lambda y: y),
            "potential",
        )
    )
    out += [
        ("Task map str", lambda: tasks.Task("map"), "map"),
        ("Task map None", lambda: tasks.Task(None), "map"),
        ("Task name int", lambda: tasks.Task(I2, name=3), "name"),
        ("Task metric str", lambda: tasks.Task(I2, metric="abc"), "metric"),
        ("Task metric (3, 3) on R2", lambda: tasks.Task(I2, metric=np.eye(3)), "metric"),
        ("Task metric scalar on R2", lambda: tasks.Task(I2, metric=2.0), "metric"),
        (
            "Task metric not SPD",
            lambda: tasks.Task(I2, metric=np.diag([1.0, -1.0])),
            "ConstantMetric G",
        ),
        (
            "Task metric nan",
            lambda: tasks.Task(I2, metric=np.full((2, 2), NAN)),
            "ConstantMetric G",
        ),
        ("Task metric huge", lambda: tasks.Task(I2, metric=1e200 * np.eye(2)), "ConstantMetric G"),
        ("Task metric fn shape", lambda: tasks.Task(I2, metric=lambda y: jnp.eye(3)), "metric"),
        ("Task weight str", lambda: tasks.Task(I2, weight="abc"), "weight"),
        ("Task weight neg", lambda: tasks.Task(I2, weight=-1.0), "W"),
        ("Task weight nan", lambda: tasks.Task(I2, weight=NAN), "W"),
        ("Task weight (3, 3)", lambda: tasks.Task(I2, weight=np.eye(3)), "weight"),
        ("Task weight (2,)", lambda: tasks.Task(I2, weight=np.ones(2)), "W"),
        ("Task weight not PSD", lambda: tasks.Task(I2, weight=np.diag([1.0, -1.0])), "W"),
        ("Task weight fn shape", lambda: tasks.Task(I2, weight=lambda y, v: jnp.eye(1)), "weight"),
        ("Task dissipation int", lambda: tasks.Task(I2, dissipation=5), "dissipation"),
        (
            "Task dissipation fn shape",
            lambda: tasks.Task(I2, dissipation=lambda y, v: jnp.zeros(3)),
            "dissipation",
        ),
        (
            "Task dissipation fn scalar",
            lambda: tasks.Task(I2, dissipation=lambda y, v: v @ v),
            "dissipation",
        ),
        (
            "Task dissipation fn raises",
            lambda: tasks.Task(I2, dissipation=lambda y: y),
            "dissipation",
        ),
    ]
    barriers = [
        ("a huge", (1e200, 2.0)),
        ("b huge", (2.0, 1e200)),
        ("b 30", (2.0, 30.0)),
        ("a zero", (0.0, 2.0)),
        ("b zero", (2.0, 0.0)),
        ("a neg", (-1.0, 2.0)),
        ("a nan", (NAN, 2.0)),
        ("b inf", (2.0, INF)),
        ("str", "ab"),
        ("None", None),
        ("one", (1.0,)),
        ("three", (1.0, 2.0, 3.0)),
        ("a str", ("a", 2.0)),
        ("a tiny", (1e-300, 2.0)),
        ("b tiny", (1.0, 1e-300)),
    ]
    for tag, bar in barriers:
        out.append(
            (f"Obstacle barrier {tag}", lambda b=bar: tasks.Obstacle(d1, barrier=b), "barrier")
        )
        out.append(
            (
                f"JointLimit barrier {tag}",
                lambda b=bar: tasks.JointLimit([0], [1], barrier=b),
                "barrier",
            )
        )
    for arg, vals in [
        ("beta", [-1.0, 0.0, NAN, -INF, "x", None, np.ones(2)]),
        ("stiffness", [-1.0, 0.0, NAN, "x", None]),
        ("max_weight", [0.5, 0.0, NAN, "x"]),
        ("smooth_width", [3.0, "ab", (0.1,), (NAN, 0.1), None]),
    ]:
        for v in vals:
            kw = {arg: v, "weight": "smooth"} if arg == "smooth_width" else {arg: v}
            out.append((f"Obstacle {arg}={v!r}", lambda kw=kw: tasks.Obstacle(d1, **kw), arg))
    out += [
        (
            "Obstacle smooth_width zero",
            lambda: tasks.Obstacle(d1, weight="smooth", smooth_width=(0, 0.1)),
            "smooth_width",
        ),
        ("Obstacle weight bogus", lambda: tasks.Obstacle(d1, weight="bogus"), "weight"),
        ("Obstacle weight int", lambda: tasks.Obstacle(d1, weight=3), "weight"),
        ("Obstacle map str", lambda: tasks.Obstacle("d"), "map"),
        ("Obstacle map not a distance", lambda: tasks.Obstacle(I2), "distance"),
        ("Obstacle name int", lambda: tasks.Obstacle(d1, name=3), "name"),
        ("JointLimit crossed", lambda: tasks.JointLimit([1.0], [0.0]), "lower < upper"),
        ("JointLimit shapes", lambda: tasks.JointLimit([0.0], [1.0, 2.0]), "shapes"),
        ("BarrierMetric huge", lambda: tasks.BarrierMetric(1e200, 2.0), "barrier"),
        ("stiffness_reference nan", lambda: tasks.stiffness_reference(2.0, 2.0, NAN), "stiffness"),
        ("LinearDamping str", lambda: tasks.LinearDamping("k"), "gain"),
        ("LinearDamping neg", lambda: tasks.LinearDamping(-1.0), "gain"),
        ("LinearDamping matrix non-PSD", lambda: tasks.LinearDamping(-np.eye(2)), "gain"),
        ("ConstantMetric (2, 3)", lambda: tasks.ConstantMetric(np.ones((2, 3))), "G"),
        ("ConstantWeight str", lambda: tasks.ConstantWeight("w"), "W"),
    ]
    return out


BAD_Q: list[tuple[str, Any]] = [
    ("nan", np.full(7, NAN)),
    ("inf", np.r_[np.zeros(6), INF]),
    ("-inf", np.r_[-INF, np.zeros(6)]),
    ("str", "abc"),
    ("None", None),
    ("(6,)", np.zeros(6)),
    ("(2, 7)", np.zeros((2, 7))),
    ("scalar", 0.0),
    ("empty", []),
    ("huge", np.full(7, 1e200)),
    ("complex", np.zeros(7, complex)),
    ("bool", np.zeros(7, bool)),
    ("object", [object()] * 7),
    ("ragged", [[0.0] * 7, [0.0]]),
]


def _robot_cases() -> list[Case]:
    methods = [
        ("collision_spheres", lambda p, q: p.collision_spheres(q)),
        ("hand_pose", lambda p, q: p.hand_pose(q)),
        ("link_poses", lambda p, q: p.link_poses(q)),
        ("forward", lambda p, q: p.forward(q)),
        ("self_collision_distances", lambda p, q: p.self_collision_distances(q)),
        ("hand_position", lambda p, q: p.hand_position(q)),
        ("finger_poses", lambda p, q: p.finger_poses(q)),
        ("validate_configuration", lambda p, q: p.validate_configuration(q)),
    ]
    out: list[Case] = []
    for mname, call in methods:
        for tag, q in BAD_Q:
            out.append((f"Panda.{mname} q {tag}", lambda c=call, q=q: c(panda(), q), "q"))
    out.append(
        (
            "Panda.collision_spheres q= nan",
            lambda: panda().collision_spheres(q=np.full(7, NAN)),
            "q",
        )
    )
    R = np.eye(4)
    R[:3, :3] = [[1, 1, 0], [0, 1, 0], [0, 0, 1]]
    out += [
        ("Panda.frame_pose name", lambda: panda().frame_pose(panda().q0, "nope"), "frame"),
        (
            "Panda.validate_configuration limits",
            lambda: panda().validate_configuration(np.full(7, 3.5)),
            "joint limits",
        ),
        ("Panda T_world_base str", lambda: Panda("T"), "transform"),
        ("Panda T_world_base nan", lambda: Panda(np.full((4, 4), NAN)), "transform"),
        ("Panda T_world_base (3, 3)", lambda: Panda(np.eye(3)), "transform"),
        ("Panda T_world_base skew", lambda: Panda(R), "rotation"),
        ("Panda.with_base str", lambda: panda().with_base("T"), "transform"),
    ]
    path = _urdf_path()
    out += [
        (
            "from_urdf missing file",
            lambda: from_urdf(path.parent / "missing.urdf"),
            "does not exist",
        ),
        ("from_urdf folder", lambda: from_urdf(path.parent), "folder"),
        ("from_urdf path None", lambda: from_urdf(None), "path"),
        (
            "from_urdf not a URDF",
            lambda: from_urdf(_write(path.parent / "x.urdf", "<robot")),
            "cannot read",
        ),
        ("from_urdf unknown tip", lambda: from_urdf(path, tip="hand"), "tip"),
        ("from_urdf unknown root", lambda: from_urdf(path, tip="tip", root="world"), "root"),
        ("from_urdf tip int", lambda: from_urdf(path, tip=3), "tip"),
        (
            "from_urdf unknown joint",
            lambda: from_urdf(path, tip="tip", joint_positions={"fre": 0.1}),
            "fre",
        ),
        (
            "from_urdf chain joint",
            lambda: from_urdf(path, tip="tip", joint_positions={"j1": 0.1}),
            "j1",
        ),
        (
            "from_urdf joint value nan",
            lambda: from_urdf(path, tip="tip", joint_positions={"free": NAN}),
            "free",
        ),
        (
            "from_urdf joint value str",
            lambda: from_urdf(path, tip="tip", joint_positions={"free": "x"}),
            "free",
        ),
        (
            "from_urdf joint_positions list",
            lambda: from_urdf(path, tip="tip", joint_positions=[0.1]),
            "joint_positions",
        ),
    ]
    return out


def _write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text)
    return path


def all_cases() -> list[Case]:
    return _map_cases() + _manifold_cases() + _task_cases() + _robot_cases()


def classify(thunk: Callable[[], Any], needle: str) -> tuple[str, str]:
    """(outcome, detail): error / unnamed / raw / silent."""
    try:
        out = thunk()
    except PBDSError as exc:
        msg = str(exc)
        if needle.lower() in msg.lower():
            return "error", f"{type(exc).__name__}: {msg}"
        return "unnamed", f"{type(exc).__name__}: {msg} (does not name {needle!r})"
    except Exception as exc:
        return "raw", f"{type(exc).__name__}: {exc}"
    return "silent", f"accepted: {type(out).__name__}"


CASES = all_cases()


def test_case_ids_are_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)), sorted({i for i in ids if ids.count(i) > 1})


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_a_clear_error(case):
    name, thunk, needle = case
    outcome, detail = classify(thunk, needle)
    assert outcome == "error", f"{name}: {outcome}: {detail}"


# -- property tests: random bad shapes and injected non-finite values ------------------------
shapes = st.lists(st.integers(0, 4), min_size=0, max_size=3).map(tuple)


@settings(max_examples=40, deadline=None)
@given(shape=shapes)
def test_random_centre_shapes(shape):
    c = np.zeros(shape)
    try:
        m = maps.DistanceToSphere(c, 0.5)
    except ShapeError as exc:
        assert "center" in str(exc)
        return
    # accepted: a single centre (d,) or a family (K, d), non-empty
    assert len(shape) in (1, 2) and all(s > 0 for s in shape)
    assert m.domain_dim == shape[-1]


@settings(max_examples=40, deadline=None)
@given(shape=shapes)
def test_random_gain_shapes(shape):
    """Damping on R^2: a gain of shape (), (2,) or (2, 2) is accepted, anything else is a
    ShapeError naming the gain."""
    square = len(shape) == 2 and shape[0] == shape[1]
    K = np.eye(shape[0]) if square else np.ones(shape)
    try:
        tasks.Damping(maps.Identity(R2), gain=K)
    except (ShapeError, DomainError) as exc:
        assert "gain" in str(exc)
        assert shape not in ((), (2,), (2, 2))
        return
    assert shape in ((), (2,), (2, 2))


@settings(max_examples=25, deadline=None)
@given(
    index=st.integers(0, 6),
    bad=st.sampled_from([NAN, INF, -INF]),
)
def test_random_non_finite_configuration(index, bad):
    q = np.array(panda().q0, dtype=float)
    q[index] = bad
    for call in (panda().collision_spheres, panda().hand_pose):
        with pytest.raises(NonFiniteError, match="q must be finite"):
            call(q)


@settings(max_examples=25, deadline=None)
@given(shape=shapes)
def test_random_configuration_shapes(shape):
    q = np.zeros(shape)
    if shape == (7,):
        c, _ = panda().collision_spheres(q)
        assert np.all(np.isfinite(np.asarray(c)))
        return
    with pytest.raises(ShapeError, match=r"q must have shape \(7,\)"):
        panda().collision_spheres(q)


# -- valid variants keep working -------------------------------------------------------------
def _variants(x: Any) -> list[tuple[str, Any]]:
    a = np.asarray(x, dtype=np.float64)
    ro = a.copy()
    ro.setflags(write=False)
    big = np.repeat(a[..., None], 2, axis=-1)  # a strided view: big[..., 0]
    out = [
        ("list", a.tolist()),
        ("float32", a.astype(np.float32)),
        ("jax", jnp.asarray(a)),
        ("read-only", ro),
        ("strided", big[..., 0]),
    ]
    if np.all(a == np.round(a)):
        out.append(("ints", a.astype(np.int64).tolist()))
    return out


VALID: list[tuple[str, Callable[[Any], Any], Any]] = [
    ("DistanceToSphere center", lambda c: maps.DistanceToSphere(c, 1), [1.0, 2.0]),
    ("DistanceToSphere family", lambda c: maps.DistanceToSphere(c, [1, 2]), [[1, 2, 3], [0, 0, 1]]),
    ("DistanceToPoint center", lambda c: maps.DistanceToPoint(c), [0.0, 0.0, 1.0]),
    ("DistanceToBox half_extents", lambda h: maps.DistanceToBox([0, 0, 0], h), [1, 2, 3]),
    ("DistanceToCylinder axis", lambda a: maps.DistanceToCylinder([0, 0, 0], a, 1, 2), [0, 0, 2]),
    ("DistanceToSegment b", lambda b: maps.DistanceToSegment([0, 0, 0], b, 0.1), [1, 0, 0]),
    ("AngularPositionAroundPoint", lambda c: maps.AngularPositionAroundPoint(c), [0, 0, 0]),
    ("JointLimit lower", lambda lo: tasks.JointLimit(lo, [1, 1]), [-1, -1]),
    ("Damping gain vector", lambda g: tasks.Damping(maps.Identity(R2), gain=g), [1, 2]),
    ("Damping gain matrix", lambda g: tasks.Damping(maps.Identity(R2), gain=g), [[2, 1], [1, 2]]),
    ("Task metric", lambda G: tasks.Task(maps.Identity(R2), metric=G), [[2, 0], [0, 1]]),
    ("Panda collision_spheres", lambda q: panda().collision_spheres(q), [0, -0.5, 0, -2, 0, 2, 0]),
    ("Panda hand_pose", lambda q: panda().hand_pose(q), [0, -0.5, 0, -2, 0, 2, 0]),
    ("Panda T_world_base", lambda T: Panda(T), np.eye(4)),
]


def _leaves_finite(out: Any) -> bool:
    leaves = [x for x in jax.tree_util.tree_leaves(out) if hasattr(x, "dtype")]
    return all(np.all(np.isfinite(np.asarray(x))) for x in leaves)


@pytest.mark.parametrize("valid", VALID, ids=[v[0] for v in VALID])
def test_valid_variants_still_work(valid):
    name, make, value = valid
    ref = make(value)
    for tag, v in _variants(value):
        out = make(v)
        if isinstance(ref, (tuple, jax.Array)):  # robot results: finite, same for every variant
            assert _leaves_finite(out), (name, tag)
            pairs = zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(out), strict=True)
            for a, b in pairs:
                np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-6, atol=1e-6)


def test_valid_scalars_and_defaults():
    """Python ints and floats, numpy and JAX 0-d arrays, inf where allowed; the defaults."""
    d = maps.DistanceToPoint([0.0, 0.0])
    for v in (2, 2.0, np.float32(2.0), np.asarray(2.0), jnp.asarray(2.0)):
        tasks.Damping(maps.Identity(R2), gain=v)
        tasks.Obstacle(d, barrier=(v, v), beta=v, stiffness=v, max_weight=v)
        maps.DistanceToSphere([0, 0], v)
    tasks.Obstacle(d, beta=INF, stiffness=INF, max_weight=INF)
    tasks.Obstacle(d, weight="smooth", smooth_width=[0.1, 0.2])
    tasks.JointLimit(*panda().joint_limits)
    tasks.Attractor(d, potential=lambda y: y[0] ** 2)
    tasks.Attractor(
        maps.Identity(S2), potential=lambda x: jnp.sum((x - jnp.array([0, 0, 1.0])) ** 2)
    )
    tasks.Attractor(d, potential=lambda y: jnp.log(y[0]))  # finite at a representative point
    tasks.Attractor(d, potential=lambda y: y)  # shape (1,) is a scalar
    tasks.Damping(maps.Identity(S2), gain=np.ones(3))  # embedding coordinates of S^2
    tasks.Damping(maps.Identity(S2), gain=tasks.LinearDamping(np.array([1.0, 0.0, 1.0])))
    tasks.Task(maps.Identity(R2), weight=0.0)
    tasks.Task(maps.Identity(R2), dissipation=lambda y, v: -v)
    for n in (1, 3, np.int64(2), 2.0):
        manifolds.Euclidean(n)
        manifolds.Sphere(n)
    assert manifolds.Euclidean(2.0) == manifolds.Euclidean(2)
    maps.Coordinate(np.int64(1), dim=2)
    maps.Coordinate([0, 1])
    maps.DistanceToSegment([0, 0], [1, 0])


def test_traced_paths_stay_traceable():
    """The validated eager entry points still trace (jit, vmap, jacfwd); under a trace values
    are not inspected (documented), so NaN propagates there instead of raising."""
    p = panda()
    Q = np.stack([p.q0, p.q0 + 0.1])
    assert jax.jit(p.collision_spheres)(p.q0)[0].shape == (p.num_spheres, 3)
    assert jax.vmap(p.hand_pose)(Q).shape == (2, 4, 4)
    assert jax.jacfwd(lambda q: p.collision_spheres(q)[0])(p.q0).shape == (p.num_spheres, 3, 7)
    assert np.isnan(np.asarray(jax.jit(p.hand_pose)(np.full(7, NAN)))).any()
    with pytest.raises(ShapeError):
        jax.jit(p.hand_pose)(np.zeros(6))  # static checks also apply under a trace


def test_tasks_built_inside_a_trace():
    """A potential closing over traced values: shape-checked only (no values under a trace)."""

    @jax.jit
    def build(goal):
        t = tasks.Attractor(maps.Identity(R2), potential=lambda y: jnp.sum((y - goal) ** 2))
        return t.energy(0, goal, jnp.zeros(2))[1]

    assert float(build(jnp.ones(2))) == 0.0


def test_summary_of_the_walk():
    """Counts the whole walk: 0 raw exceptions, 0 silent results, every message on target."""
    results = [(name, *classify(thunk, needle)) for name, thunk, needle in all_cases()]
    counts = {k: sum(r[1] == k for r in results) for k in ("error", "unnamed", "raw", "silent")}
    bad = [r for r in results if r[1] != "error"]
    print(f"\nbad-input walk: {len(results)} cases, {counts}")
    assert counts["raw"] == 0, [r for r in bad if r[1] == "raw"]
    assert counts["silent"] == 0, [r for r in bad if r[1] == "silent"]
    assert counts["unnamed"] == 0, [r for r in bad if r[1] == "unnamed"]
    assert counts["error"] == len(results) >= 390
