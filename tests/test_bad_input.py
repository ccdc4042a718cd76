"""Issue 19: every bad input to the public API is a clear error: the walk and its counts.

A systematic walk over input classes (wrong types, wrong shapes, NaN/inf, huge values, empty
arrays, negative/zero parameters, off-manifold states, states inside constraints, absurd
results, command-line flags and file-system cases) of the map, manifold, task, robot,
policy, rollout, mug-scene and command-line entry points. Each case is classified as

- ``error``: a PBDSError of the expected class whose message names the offending argument;
- ``misleading``: a PBDSError of another class, one that does not name the argument, or one
  that blames something else (e.g. "(A2) fails ... add a damping task" for a NaN);
- ``raw``: any other exception (a traceback the user has to decode);
- ``silent``: accepted (a wrong or meaningless result returned without a word).

``test_summary_of_the_walk`` prints the counts per group and requires 0 raw, 0 silent and 0
misleading results; the cases that need the mug scene's compiled call (10+ s of compile) run
in ``test_summary_of_the_slow_walk`` (``pytest -m slow``). Valid variants (lists, ints,
float32, JAX arrays, read-only and strided NumPy arrays) must keep working.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import os
import pathlib
import tempfile
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pbds
from pbds import manifolds, maps, tasks
from pbds.errors import (
    CommandBoundError,
    ConstraintViolationError,
    DomainError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)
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


@dataclasses.dataclass(frozen=True)
class Bad:
    """One bad input: ``thunk()`` must raise ``expect`` (PBDSError subclasses) whose message
    contains ``needle`` (case-insensitive) and none of ``forbidden``."""

    name: str
    thunk: Callable[[], Any]
    needle: str
    expect: Any = PBDSError
    forbidden: tuple[str, ...] = ()


NOT_A2 = ("(A2)", "add a damping task")
DEFAULT = object()  # "use the scene's own value" in the scene-call cases
"""What a message must not say when the cause is not an (A2) failure."""


def _bad(cases: list[Case]) -> list[Bad]:
    return [Bad(n, t, needle) for n, t, needle in cases]


# -- maps and policies: argument types, NaN maps, states inside constraints --------------------
R2_GOAL = np.array([1.0, 1.0])


@functools.cache
def plane_policy() -> pbds.Policy:
    """R^2: damping, an attractor, two balls (a family named "balls")."""
    I2 = maps.Identity(R2)
    balls = maps.DistanceToSphere([[0.5, 0.5], [2.0, 0.0]], [0.2, 0.3])
    return pbds.Policy(
        R2,
        [
            tasks.Damping(I2),
            tasks.Attractor(I2, lambda y: jnp.sum((y - R2_GOAL) ** 2)),
            tasks.Obstacle(balls, name="balls"),
        ],
    )


@functools.cache
def nan_policy() -> pbds.Policy:
    """R^2 with a damping task and a map that is NaN for x_0 < 5 (sqrt of a negative)."""
    root = maps.FunctionMap(lambda y: jnp.sqrt(y[:1] - 5.0), 1, 2)
    return pbds.Policy(
        R2, [tasks.Damping(maps.Identity(R2)), tasks.Attractor(root, square, name="rooted")]
    )


@functools.cache
def sphere_policy() -> pbds.Policy:
    return pbds.Policy(S2, [tasks.Damping(maps.Identity(S2))])


@functools.cache
def limit_policy() -> pbds.Policy:
    """R^2 with joint limits [-1, 1]^2 (a constraint task named "joint_limits")."""
    return pbds.Policy(R2, [tasks.Damping(maps.Identity(R2)), tasks.JointLimit([-1, -1], [1, 1])])


def _map_arg_cases() -> list[Bad]:
    I2 = maps.Identity(R2)
    fn = lambda y: y  # noqa: E731
    return [
        Bad("FunctionMap fn None", lambda: maps.FunctionMap(None, 2), "function"),
        Bad("FunctionMap fn str", lambda: maps.FunctionMap("f", 2), "function"),
        Bad("FunctionMap codomain str", lambda: maps.FunctionMap(fn, "a"), "codomain"),
        Bad("FunctionMap codomain 0", lambda: maps.FunctionMap(fn, 0), "codomain"),
        Bad("FunctionMap codomain 1.5", lambda: maps.FunctionMap(fn, 1.5), "codomain"),
        Bad("FunctionMap domain_dim str", lambda: maps.FunctionMap(fn, 2, "x"), "domain_dim"),
        Bad("FunctionMap domain_dim 0", lambda: maps.FunctionMap(fn, 2, 0), "domain_dim"),
        Bad("FunctionMap domain_dim 1.5", lambda: maps.FunctionMap(fn, 2, 1.5), "domain_dim"),
        Bad("FunctionMap batch 0", lambda: maps.FunctionMap(fn, 2, 2, 0), "batch"),
        Bad("FunctionMap batch str", lambda: maps.FunctionMap(fn, 2, 2, "x"), "batch"),
        Bad("compose str first", lambda: maps.compose("a", I2), "argument 0"),
        Bad("compose str last", lambda: maps.compose(I2, "b"), "argument 1"),
        Bad("compose None", lambda: maps.compose(None), "argument 0"),
        Bad("compose nothing", lambda: maps.compose(), "at least one"),
        Bad(
            "compose dimensions",
            lambda: maps.compose(maps.Identity(manifolds.Euclidean(3)), I2),
            "R^3",
        ),
        Bad("Compose str", lambda: maps.Compose("a", I2), "outer"),
        Bad("ProductMap str", lambda: maps.ProductMap("a", I2), "factor 0"),
        Bad("ProductMap empty", lambda: maps.ProductMap(), "at least one"),
        Bad("Node map str", lambda: pbds.Node("a", [tasks.Damping(I2)]), "map"),
        Bad("Node children str", lambda: pbds.Node(I2, "x"), "children"),
        Bad("Node empty", lambda: pbds.Node(I2, []), "empty"),
        Bad("Policy tasks None", lambda: pbds.Policy(R2, None), "list of tasks"),
        Bad("Policy tasks str", lambda: pbds.Policy(R2, "damping"), "list of tasks"),
        Bad("Policy task str", lambda: pbds.Policy(R2, ["a"]), "Task or Node"),
        Bad("Policy tasks empty", lambda: pbds.Policy(R2, []), "empty"),
        Bad("Policy manifold str", lambda: pbds.Policy("R2", [tasks.Damping(I2)]), "Manifold"),
        Bad(
            "Policy dimension mismatch",
            lambda: pbds.Policy(manifolds.Euclidean(3), [tasks.Damping(I2)]),
            "R^2",
        ),
        Bad("Policy rcond nan", lambda: pbds.Policy(R2, [tasks.Damping(I2)], rcond=NAN), "rcond"),
        Bad("Policy rcond -1", lambda: pbds.Policy(R2, [tasks.Damping(I2)], rcond=-1), "rcond"),
        Bad("Policy rcond 1", lambda: pbds.Policy(R2, [tasks.Damping(I2)], rcond=1.0), "rcond"),
        Bad("Policy rcond str", lambda: pbds.Policy(R2, [tasks.Damping(I2)], rcond="x"), "rcond"),
        Bad(
            "TangentPolicy rcond nan",
            lambda: pbds.tangent.TangentPolicy(R2, [tasks.Damping(I2)], rcond=NAN),
            "rcond",
        ),
        Bad(
            "RMPflow rcond nan",
            lambda: pbds.baselines.RMPflow(R2, [tasks.Damping(I2)], rcond=NAN),
            "rcond",
        ),
        Bad(
            "RMPflow resolve_rcond -1",
            lambda: pbds.baselines.RMPflow(R2, [tasks.Damping(I2)], resolve_rcond=-1.0),
            "resolve_rcond",
        ),
    ]


def _state_cases(call: Callable[[Any, Any], Any], what: str) -> list[Bad]:
    """Bad (x, v) for a validated call on R^2 (plane_policy): types, shapes, NaN/inf, huge."""
    z = np.zeros(2)
    bad = [
        ("x str", "ab", z, ShapeError, "x"),
        ("x None", None, z, ShapeError, "x"),
        ("v None", z, None, ShapeError, "v"),
        ("x (3,)", np.zeros(3), z, ShapeError, "shape"),
        ("v (1,)", z, np.zeros(1), ShapeError, "shape"),
        ("x (2, 2)", np.zeros((2, 2)), z, ShapeError, "shape"),
        ("x empty", [], z, ShapeError, "shape"),
        ("x scalar", 0.0, z, ShapeError, "shape"),
        ("x nan", [NAN, 0.0], z, NonFiniteError, "non-finite"),
        ("v inf", z, [INF, 0.0], NonFiniteError, "non-finite"),
        ("x -inf", [-INF, 0.0], z, NonFiniteError, "non-finite"),
        ("x 1e200", [1e200, 0.0], z, DomainError, "1e+150"),
        ("v 1e200", z, [0.0, 1e200], DomainError, "1e+150"),
        ("x complex", np.array([1j, 0.0]), z, ShapeError, "x"),
        ("x object", [object(), 1.0], z, ShapeError, "x"),
    ]
    return [
        Bad(f"{what} {tag}", lambda x=x, v=v: call(x, v), needle, expect)
        for tag, x, v, expect, needle in bad
    ]


def _policy_call_cases() -> list[Bad]:
    P = plane_policy
    out = _state_cases(lambda x, v: P().acceleration(x, v), "Policy.acceleration")
    out += _state_cases(lambda x, v: P().lyapunov(x, v), "Policy.lyapunov")
    inside = [
        ("inside at rest", [0.5, 0.5], [0.0, 0.0]),
        ("inside moving in", [0.5, 0.6], [0.0, -1.0]),
        ("on the surface", [0.5, 0.7], [0.0, -1.0]),
        ("inside the second ball", [2.0, 0.1], [1.0, 0.0]),
    ]
    for tag, x, v in inside:
        out.append(
            Bad(
                f"Policy.acceleration {tag}",
                lambda x=x, v=v: P().acceleration(x, v),
                "task 'balls' (member",
                ConstraintViolationError,
            )
        )
    out += [
        Bad(
            "Policy.lyapunov inside",
            lambda: P().lyapunov([0.5, 0.5], [0.0, -1.0]),
            "task 'balls'",
            ConstraintViolationError,
        ),
        Bad(
            "Policy.batched_acceleration inside",
            lambda: P().batched_acceleration([[0.0, 0.0], [0.5, 0.5]], np.zeros((2, 2))),
            "state 1 of the batch",
            ConstraintViolationError,
        ),
        Bad(
            "Policy.acceleration beyond a joint limit",
            lambda: limit_policy().acceleration([1.5, 0.0], [0.0, 0.0]),
            "task 'joint_limits' (member",
            ConstraintViolationError,
        ),
        Bad(
            "Policy.acceleration v 1e150 (result overflows)",
            lambda: P().acceleration([0.0, 0.0], [1e150, 0.0]),
            "beyond 1e+150",
            CommandBoundError,
        ),
        Bad(
            "Policy.acceleration NaN map",
            lambda: nan_policy().acceleration([0.0, 0.0], [0.0, 0.0]),
            "task 'rooted'",
            NonFiniteError,
            NOT_A2,
        ),
        Bad(
            "Policy.acceleration off the sphere",
            lambda: sphere_policy().acceleration([0.0, 0.0, 2.0], np.zeros(3)),
            "from Sphere(2)",
            OffManifoldError,
        ),
        Bad(
            "Policy.acceleration at the origin of R^3 (S^2)",
            lambda: sphere_policy().acceleration(np.zeros(3), np.zeros(3)),
            "from Sphere(2)",
            OffManifoldError,
        ),
        Bad(
            "Policy.acceleration v not tangent",
            lambda: sphere_policy().acceleration([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
            "not tangent",
            OffManifoldError,
        ),
        Bad(
            "Policy.acceleration chart bogus",
            lambda: sphere_policy().acceleration([0, 0, 1.0], np.zeros(3), chart="bogus"),
            "no chart 'bogus'",
        ),
        Bad(
            "Policy.acceleration chart 99",
            lambda: sphere_policy().acceleration([0, 0, 1.0], np.zeros(3), chart=99),
            "charts 0..1",
        ),
        Bad(
            "Policy.acceleration chart 1.5",
            lambda: sphere_policy().acceleration([0, 0, 1.0], np.zeros(3), chart=1.5),
            "chart",
        ),
        Bad(
            "Policy.acceleration chart True",
            lambda: sphere_policy().acceleration([0, 0, 1.0], np.zeros(3), chart=True),
            "chart",
        ),
        Bad(
            "Policy.acceleration task_charts 5",
            lambda: P().acceleration(np.zeros(2), np.zeros(2), task_charts=5),
            "charts 0..0",
        ),
        Bad(
            "Policy.acceleration task_charts too few",
            lambda: P().acceleration(np.zeros(2), np.zeros(2), task_charts=(None,)),
            "3 entries",
        ),
        Bad(
            "Policy.acceleration task_charts dict",
            lambda: P().acceleration(np.zeros(2), np.zeros(2), task_charts={}),
            "task_charts",
        ),
        Bad(
            "Policy.batched_acceleration empty",
            lambda: P().batched_acceleration(np.zeros((0, 2)), np.zeros((0, 2))),
            "B >= 1",
        ),
        Bad(
            "Policy.batched_acceleration (2,)",
            lambda: P().batched_acceleration(np.zeros(2), np.zeros(2)),
            "(B, 2)",
        ),
        Bad(
            "Policy.batched_acceleration str",
            lambda: P().batched_acceleration("ab", "cd"),
            "arrays of states",
        ),
        Bad(
            "Policy.batched_acceleration chunk 0",
            lambda: P().batched_acceleration(np.zeros((1, 2)), np.zeros((1, 2)), chunk=0),
            "chunk",
        ),
        Bad(
            "Policy.batched_acceleration workers 0",
            lambda: P().batched_acceleration(np.zeros((1, 2)), np.zeros((1, 2)), workers=0),
            "workers",
        ),
        Bad(
            "Policy.batched_acceleration workers str",
            lambda: P().batched_acceleration(np.zeros((1, 2)), np.zeros((1, 2)), workers="x"),
            "workers",
        ),
        Bad(
            "Policy.batched_acceleration nan",
            lambda: P().batched_acceleration([[0.0, NAN]], np.zeros((1, 2))),
            "state 0 of the batch",
            NonFiniteError,
        ),
    ]
    return out


def _rollout_cases() -> list[Bad]:
    P = plane_policy
    z = np.zeros(2)

    def fixed(s: tuple = (z, z), **kw: Any) -> Any:
        return pbds.rollout(P(), *s, **{"duration": 0.1, "dt": 0.01, **kw})

    def safe(s: tuple = (z, z), **kw: Any) -> Any:
        return pbds.safe.rollout(P(), *s, **{"duration": 0.1, "dt": 0.01, **kw})

    out: list[Bad] = []
    for mode, run in (("rollout", fixed), ("safe.rollout", safe)):
        bad = [
            ("dt str", {"dt": "x"}, "dt"),
            ("dt None", {"dt": None}, "dt"),
            ("dt 0", {"dt": 0.0}, "dt > 0"),
            ("dt -1", {"dt": -1.0}, "dt > 0"),
            ("dt nan", {"dt": NAN}, "dt"),
            ("dt inf", {"dt": INF}, "dt"),
            ("duration -1", {"duration": -1.0}, "duration > 0"),
            ("duration 0", {"duration": 0.0}, "duration > 0"),
            ("duration nan", {"duration": NAN}, "duration"),
            ("duration str", {"duration": "x"}, "duration"),
            ("duration 1e9", {"duration": 1e9}, "exceeds the limit"),
            ("duration 1e7 (output size)", {"duration": 1e7}, "GiB"),
            ("on_error typo", {"on_error": "rasie"}, "on_error"),
            ("on_error None", {"on_error": None}, "on_error"),
            ("charts bogus", {"charts": "bogus"}, "no chart 'bogus'"),
            ("charts 1.5", {"charts": 1.5}, "charts"),
            ("charts 7", {"charts": 7}, "charts 0..0"),
            ("log_tasks str", {"log_tasks": "no"}, "log_tasks"),
            ("x0 nan", {"s": ([NAN, 0.0], z)}, "non-finite"),
            ("x0 1e200", {"s": ([1e200, 0.0], z)}, "1e+150"),
            ("v0 (3,)", {"s": (z, np.zeros(3))}, "shape"),
            ("x0 str", {"s": ("ab", z)}, "x"),
        ]
        out += [Bad(f"{mode} {tag}", lambda kw=kw, run=run: run(**kw), n) for tag, kw, n in bad]
        out.append(
            Bad(
                f"{mode} start inside an obstacle",
                lambda run=run: run(s=([0.5, 0.5], z)),
                "inside the constraint of task 'balls'",
                ConstraintViolationError,
            )
        )
        out.append(Bad(f"{mode} policy None", lambda m=mode: _roll(m, None), "policy"))
        out.append(Bad(f"{mode} policy str", lambda m=mode: _roll(m, "p"), "policy"))
    for tag, kw, needle in [
        ("rtol -1", {"rtol": -1.0}, "rtol"),
        ("rtol str", {"rtol": "x"}, "rtol"),
        ("atol nan", {"atol": NAN}, "atol"),
        ("guard 1.5", {"guard": 1.5}, "guard"),
        ("guard nan", {"guard": NAN}, "guard"),
        ("max_substeps 0", {"max_substeps": 0}, "max_substeps"),
        ("max_substeps 2.5", {"max_substeps": 2.5}, "max_substeps"),
        ("max_substeps str", {"max_substeps": "x"}, "max_substeps"),
        ("return_stats str", {"return_stats": "yes"}, "return_stats"),
    ]:
        out.append(Bad(f"safe.rollout {tag}", lambda kw=kw: safe(**kw), needle))
    X = np.zeros((1, 2))
    out += [
        Bad(
            "rollout_batch empty",
            lambda: pbds.rollout_batch(P(), np.zeros((0, 2)), np.zeros((0, 2)), 0.1, 0.01),
            "empty",
        ),
        Bad("rollout_batch (2,)", lambda: pbds.rollout_batch(P(), z, z, 0.1, 0.01), "(B, d)"),
        Bad("rollout_batch policy None", lambda: pbds.rollout_batch(None, X, X, 1, 0.1), "policy"),
        Bad(
            "rollout_batch start inside",
            lambda: pbds.rollout_batch(P(), [[0.5, 0.5]], X, 0.1, 0.01),
            "inside the constraint of task 'balls'",
            ConstraintViolationError,
        ),
        Bad(
            "safe.rollout_batch unknown option",
            lambda: pbds.safe.rollout_batch(P(), X, X, 0.1, 0.01, rtoll=1e-3),
            "rtoll",
        ),
        Bad(
            "safe.rollout_batch guard 0",
            lambda: pbds.safe.rollout_batch(P(), X, X, 0.1, 0.01, guard=0.0),
            "guard",
        ),
        Bad(
            "rollout NaN map (not an (A2) failure)",
            lambda: pbds.rollout(nan_policy(), z, z, 0.05, 0.01),
            "non-finite",
            NonFiniteError,
            NOT_A2,
        ),
        Bad(
            "safe.rollout NaN map (not an (A2) failure)",
            lambda: pbds.safe.rollout(nan_policy(), z, z, 0.05, 0.01),
            "failed",
            NonFiniteError,
            NOT_A2,
        ),
        Bad("barrier_distances None", lambda: pbds.barrier_distances(P(), None), "x"),
        Bad("barrier_distances str", lambda: pbds.barrier_distances(P(), "ab"), "x"),
        Bad(
            "rollout_policies policy None",
            lambda: pbds.rollout_policies(None, X, X, 0.1, 0.01),
            "policy",
        ),
        Bad(
            "safe.rollout_policies policy str",
            lambda: pbds.safe.rollout_policies("p", X, X, 0.1, 0.01),
            "policy",
        ),
    ]
    return out


def _roll(mode: str, policy: Any) -> Any:
    fn = pbds.rollout if mode == "rollout" else pbds.safe.rollout
    return fn(policy, np.zeros(2), np.zeros(2), 0.1, 0.01)


# -- the mug scene: construction, placements, the control-loop call's arguments ---------------
@functools.cache
def mug_scene() -> Any:
    from pbds.scenes import mug_grasp

    return mug_grasp(1)


def _mug(**kw: Any) -> Any:
    from pbds.scenes import mug_grasp

    args = {"mug_position": (0.5, 0.5, 0.0), "duration": 1.0, **kw}
    return mug_grasp(**args)


def _state(data: Any) -> Any:
    from pbds.scenes import MugState

    return MugState(np.asarray(data, dtype=np.float64))


def _scene_cases() -> list[Bad]:
    from pbds.scenes import mug_grasp

    S = mug_scene
    table = (0.5, 0.5, 0.0)
    out = [
        Bad(f"mug_grasp scenario {v!r}", lambda v=v: mug_grasp(v), "scenario")
        for v in (0, 6, "1", 1.5, True, -1)
    ]
    out += [
        Bad("mug_grasp nothing", lambda: mug_grasp(), "scenario"),
        Bad("mug_grasp both", lambda: mug_grasp(1, mug_position=table), "not both"),
        Bad("mug_grasp no duration", lambda: mug_grasp(mug_position=table), "duration"),
    ]
    for tag, kw, needle in [
        ("duration str", {"duration": "x"}, "duration"),
        ("duration -1", {"duration": -1.0}, "duration"),
        ("duration nan", {"duration": NAN}, "duration"),
        ("duration inf", {"duration": INF}, "duration"),
        ("dt 0", {"dt": 0.0}, "dt"),
        ("dt > duration", {"dt": 2.0}, "dt"),
        ("dt str", {"dt": "x"}, "dt"),
        ("mug_position nan", {"mug_position": (NAN, 0.5, 0.0)}, "mug_position"),
        ("mug_position (2,)", {"mug_position": (0.5, 0.5)}, "mug_position"),
        ("mug_position str", {"mug_position": "table"}, "mug_position"),
        ("mug inside box 1", {"mug_position": (0.2, 0.5, 0.0)}, "'box1'"),
        ("mug half into box 3", {"mug_position": (0.5, 0.28, 0.0)}, "'box3'"),
        ("mug 20 cm into the table", {"mug_position": (0.5, 0.5, -0.2)}, "'table'"),
        ("mug 2 cm into the table", {"mug_position": (0.5, 0.5, -0.02)}, "'table'"),
        ("mug floating 30 cm", {"mug_position": (0.5, 0.5, 0.3)}, "stands on nothing"),
        ("mug floating 2 cm", {"mug_position": (0.5, 0.5, 0.02)}, "stands on nothing"),
        ("mug on the robot base", {"mug_position": (0.0, 0.0, 0.0)}, "robot's base"),
        ("mug off the table", {"mug_position": (-0.5, -0.5, 0.0)}, "stands on nothing"),
        ("mug far away", {"mug_position": (5.0, 5.0, 0.0)}, "stands on nothing"),
        ("mug on box 2, sunk", {"mug_position": (0.2, 0.5, 0.2)}, "'box2'"),
        (
            "mug function floating",
            {"mug_position": lambda t: np.array([0.5, 0.5, 0.3])},
            "stands on nothing",
        ),
        (
            "mug moving through box 5",
            {"mug_position": lambda t: np.array([0.5 + 0.6 * t, 0.4, 0.0])},
            "'box5'",
        ),
        ("mug function nan", {"mug_position": lambda t: np.full(3, NAN)}, "mug_position"),
        ("mug function (2,)", {"mug_position": lambda t: np.zeros(2)}, "mug_position"),
        ("q0 beyond limits", {"q0": np.full(7, 3.5)}, "joint limits"),
        ("q0 nan", {"q0": np.full(7, NAN)}, "q"),
        ("q0 (6,)", {"q0": np.zeros(6)}, "shape"),
        ("qd0 (3,)", {"qd0": np.zeros(3)}, "qd0"),
        ("qd0 nan", {"qd0": np.full(7, NAN)}, "qd0"),
        ("qd0 1e200", {"qd0": np.full(7, 1e200)}, "qd0"),
        ("qd0 str", {"qd0": "fast"}, "qd0"),
        ("design str", {"design": "fast"}, "MugDesign"),
        ("obstacles str", {"obstacles": "boxes"}, "obstacles"),
        ("obstacles empty", {"obstacles": []}, "at least one"),
        ("obstacles 3-tuple", {"obstacles": [("t", np.zeros(3), np.eye(3))]}, "obstacle 0"),
        ("obstacles dict", {"obstacles": [{"centre": np.zeros(3)}]}, "half_extents"),
        (
            "obstacles nan centre",
            {"obstacles": [("t", [NAN, 0, 0], np.eye(3), np.ones(3))]},
            "centre",
        ),
        (
            "obstacles zero size",
            {"obstacles": [("t", [0, 0, -1], np.eye(3), [1, 1, 0])]},
            "positive",
        ),
        (
            "obstacles skew R",
            {"obstacles": [("t", [0, 0, -1], 2 * np.eye(3), [1, 1, 1])]},
            "rotation",
        ),
        (
            "obstacles str centre",
            {"obstacles": [("t", "abc", np.eye(3), [1, 1, 1])]},
            "centre",
        ),
    ]:
        out.append(Bad(f"mug_grasp {tag}", lambda kw=kw: _mug(**kw), needle))
    # a start in collision: the arm folded onto the table is in collision with it
    folded = np.array([0.0, 1.7, 0.0, -0.07, 0.0, 1.8, 0.0])
    out.append(
        Bad(
            "mug_grasp q0 in collision",
            lambda: _mug(q0=folded),
            "collision",
            ConstraintViolationError,
        )
    )
    st0 = lambda: S().initial_state  # noqa: E731
    q0 = lambda: S().q0  # noqa: E731

    def acc(q: Any = DEFAULT, qd: Any = DEFAULT, t: Any = 0.0, st: Any = DEFAULT) -> Any:
        q = q0() if q is DEFAULT else q
        return S().acceleration(
            q, np.zeros(7) if qd is DEFAULT else qd, t, st0() if st is DEFAULT else st
        )

    rated = np.array([2.175] * 4 + [2.61] * 3)
    for tag, kw, needle, expect in [
        ("q nan", {"q": np.full(7, NAN)}, "q", NonFiniteError),
        ("q (6,)", {"q": np.zeros(6)}, "shape", ShapeError),
        ("q str", {"q": "abc"}, "q", ShapeError),
        ("q beyond limits", {"q": np.full(7, 3.5)}, "joint limits", DomainError),
        ("qd nan", {"qd": np.full(7, NAN)}, "qd", NonFiniteError),
        ("qd inf", {"qd": np.full(7, INF)}, "qd", NonFiniteError),
        ("qd 1e200", {"qd": np.full(7, 1e200)}, "qd", DomainError),
        ("qd 11x rated", {"qd": 11 * rated}, "rated joint velocity", DomainError),
        ("qd (3,)", {"qd": np.zeros(3)}, "qd", ShapeError),
        ("qd complex", {"qd": np.zeros(7, complex)}, "qd", ShapeError),
        ("t nan", {"t": NAN}, "t", DomainError),
        ("t inf", {"t": INF}, "t", DomainError),
        ("t str", {"t": "now"}, "t", ShapeError),
        ("t (3,)", {"t": np.zeros(3)}, "t", ShapeError),
        ("t None", {"t": None}, "t", ShapeError),
        ("state None", {"st": None}, "MugState", DomainError),
        ("state array", {"st": np.zeros(7)}, "MugState", DomainError),
        ("state nan", {"st": _state(np.full(7, NAN))}, "state.data", NonFiniteError),
        ("state (5,)", {"st": _state(np.zeros(5))}, "state.data", ShapeError),
        ("state mode 2", {"st": _state([2, 1, 0, 0.5, 0.5, 0, 0])}, "mode", DomainError),
    ]:
        out.append(Bad(f"scene.acceleration {tag}", lambda kw=kw: acc(**kw), needle, expect))
    Q = lambda: np.stack([q0(), q0()])  # noqa: E731
    bat = lambda **kw: S().batched_acceleration(  # noqa: E731
        **{"q": Q(), "qd": np.zeros((2, 7)), "t": 0.0, "state": st0(), **kw}
    )
    for tag, kw, needle in [
        ("q empty", {"q": np.zeros((0, 7)), "qd": np.zeros((0, 7))}, "B >= 1"),
        ("q (7,)", {"q": np.zeros(7), "qd": np.zeros(7)}, "shape"),
        ("qd mismatched", {"qd": np.zeros((3, 7))}, "qd"),
        ("qd nan", {"qd": np.full((2, 7), NAN)}, "qd"),
        ("t (3,)", {"t": np.zeros(3)}, "t"),
        ("t nan", {"t": NAN}, "t"),
        ("state None", {"state": None}, "MugState"),
        ("state (3, 7)", {"state": _state(np.zeros((3, 7)))}, "state.data"),
        ("chunk 0", {"chunk": 0}, "chunk"),
        ("chunk str", {"chunk": "x"}, "chunk"),
        ("workers 0", {"workers": 0}, "workers"),
        ("workers 1.5", {"workers": 1.5}, "workers"),
    ]:
        out.append(Bad(f"scene.batched_acceleration {tag}", lambda kw=kw: bat(**kw), needle))
    for tag, kw, needle, expect in [
        ("qd0 (3,)", {"qd0": np.zeros(3)}, "qd0", ShapeError),
        ("qd0 nan", {"qd0": np.full(7, NAN)}, "qd0", NonFiniteError),
        ("q0 nan", {"q0": np.full(7, NAN)}, "q0", NonFiniteError),
        ("q0 beyond limits", {"q0": np.full(7, 3.5)}, "joint limits", DomainError),
        ("q0 in collision", {"q0": folded}, "collision", ConstraintViolationError),
        ("q0 (2, 7)", {"q0": np.zeros((2, 7))}, "shape (7,)", ShapeError),
        ("duration -1", {"duration": -1.0}, "duration", DomainError),
        ("duration 0", {"duration": 0.0}, "duration", DomainError),
        ("duration str", {"duration": "x"}, "duration", ShapeError),
        ("duration nan", {"duration": NAN}, "duration", DomainError),
        ("duration 1e9", {"duration": 1e9}, "exceeds the limit", DomainError),
        ("duration 1e7 (output size)", {"duration": 1e7}, "GiB", DomainError),
        ("on_error typo", {"on_error": "rasie"}, "on_error", DomainError),
        ("on_error None", {"on_error": None}, "on_error", DomainError),
    ]:
        out.append(Bad(f"scene.rollout {tag}", lambda kw=kw: S().rollout(**kw), needle, expect))
    out += [
        Bad("scene.rollout_batch empty", lambda: S().rollout_batch(np.zeros((0, 7))), "B >= 1"),
        Bad("scene.rollout_batch (7,)", lambda: S().rollout_batch(np.zeros(7)), "shape"),
        Bad(
            "scene.rollout_batch in collision",
            lambda: S().rollout_batch(np.stack([q0(), folded])),
            "start 1 of the batch",
            ConstraintViolationError,
        ),
        Bad(
            "scene.rollout_batch qd0s shape",
            lambda: S().rollout_batch(Q(), np.zeros((3, 7))),
            "qd0s",
        ),
        Bad("scene.evaluate_states q str", lambda: S().evaluate_states("q", [0.0]), "q"),
        Bad(
            "scene.evaluate_states mismatched",
            lambda: S().evaluate_states(np.zeros((2, 7)), [0.0]),
            "disagree",
        ),
        Bad(
            "scene.evaluate_states t nan",
            lambda: S().evaluate_states(np.zeros((1, 7)), [NAN]),
            "t",
        ),
        Bad("scene.evaluate None", lambda: S().evaluate(None), "trajectory"),
        Bad("scene.series dict", lambda: S().series({"x": 1}), "trajectory"),
        Bad("scene.mug_position str", lambda: S().mug_position("now"), "t"),
        Bad("scene.mug_velocity nan", lambda: S().mug_velocity(NAN), "t"),
    ]
    return out


@functools.cache
def paper_mug_scene() -> Any:
    """Scenario 1 without the hardware limits: its commands are not clipped to the box."""
    from pbds.scenes import MugDesign, mug_grasp

    return mug_grasp(1, design=MugDesign(hardware_limits=False))


def _slow_scene_cases() -> list[Bad]:
    """Cases that run the scene's compiled call (10+ s to compile): ``pytest -m slow``. The
    command bound guards the paper's policy (with the hardware limits on, the acceleration
    stage keeps every command inside the Panda's box)."""
    S = paper_mug_scene
    rated = np.array([2.175] * 4 + [2.61] * 3)
    hand = lambda: np.asarray(S().robot.hand_pose(S().q0))[:3, 3]  # noqa: E731

    def jump(t: float) -> np.ndarray:  # a plain function: jumps onto the hand at t = 0.5
        return np.array([0.5, 0.5, 0.0]) if t < 0.5 else hand() + np.array([0.0, 0.0, 0.05])

    def jumped() -> Any:
        from pbds.scenes import MugDesign

        sj = _mug(mug_position=jump, design=MugDesign(hardware_limits=False))
        for t in np.arange(0.49, 0.51, 0.001):
            sj.acceleration(sj.q0, np.zeros(7), float(t), sj.initial_state)

    return [
        Bad(
            "scene.acceleration qd 8x rated (absurd command)",
            lambda: S().acceleration(S().q0, 8 * rated, 0.0, S().initial_state),
            "beyond 20x the Panda's rated limit",
            CommandBoundError,
        ),
        Bad(
            "scene.acceleration mug jumping onto the hand",
            jumped,
            "mug speed",
            (CommandBoundError, ConstraintViolationError),
        ),
        Bad(
            "scene.batched_acceleration qd 8x rated",
            lambda: S().batched_acceleration(
                np.stack([S().q0] * 2), np.stack([np.zeros(7), 8 * rated]), 0.0, S().initial_state
            ),
            "state 1 of the batch",
            CommandBoundError,
        ),
    ]


# -- the command line: flags and file-system cases, in process ---------------------------------
def _cli(*argv: str) -> None:
    """Run ``pbds.cli.main(argv)``: a clean error (exit 1 or 2 with one line ``pbds...:
    error: ...``) is raised as a PBDSError carrying that line; success returns (silent);
    anything else (a traceback, an exception type in the message) is raised as RuntimeError."""
    from pbds.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(list(argv))
        except SystemExit as e:
            code = e.code
    lines = err.getvalue().strip().splitlines()
    if code == 0:
        return
    one = len(lines) == 1 and lines[0].startswith("pbds") and ": error: " in lines[0]
    kind = lines[0].split(": error: ", 1)[1].split(":")[0] if one else ""
    if one and code in (1, 2) and not (kind.endswith("Error") or kind.endswith("Exception")):
        raise PBDSError(lines[0])
    raise RuntimeError(f"exit {code}: {err.getvalue()}")


def _cli_cases() -> list[Bad]:
    root = pathlib.Path(tempfile.mkdtemp(prefix="pbds_bad_cli_"))
    afile = root / "afile"
    afile.write_text("mine")
    (root / "notes.md").write_text("no markers here\n")
    (root / "link.png").symlink_to(afile)
    out = [
        ("unknown command", ["fly"], "invalid choice"),
        ("unknown demo", ["demo", "nope"], "unknown demo"),
        ("unknown bench", ["bench", "nope"], "unknown benchmark"),
        ("demo without name", ["demo"], "required"),
        ("scenario 0", ["demo", "mug", "--scenario", "0"], "--scenario must be 1..5"),
        ("scenario 6", ["demo", "mug", "--scenario", "6"], "--scenario must be 1..5"),
        ("scenario str", ["demo", "mug", "--scenario", "x"], "--scenario"),
        ("scenario on so3", ["demo", "so3", "--scenario", "2"], "does not apply"),
        ("sim on so3", ["demo", "so3", "--sim", "mujoco"], "does not apply"),
        ("sim bullet", ["demo", "mug", "--sim", "bullet"], "unknown simulator"),
        ("rate without sim", ["demo", "mug", "--rate", "500"], "--rate does not apply"),
        ("rate 0", ["demo", "mug", "--sim", "mujoco", "--rate", "0"], "--rate must be"),
        ("rate nan", ["demo", "mug", "--sim", "mujoco", "--rate", "nan"], "--rate must be"),
        ("rate inf", ["demo", "mug", "--sim", "mujoco", "--rate", "inf"], "--rate must be"),
        ("rate -5", ["demo", "mug", "--sim", "mujoco", "--rate", "-5"], "--rate must be"),
        ("rate str", ["demo", "mug", "--sim", "mujoco", "--rate", "fast"], "--rate"),
        ("video without sim", ["demo", "mug", "--video", "v.mp4"], "--video does not apply"),
        ("video .avi", ["demo", "mug", "--sim", "mujoco", "--video", "v.avi"], ".mp4"),
        ("out empty", ["demo", "planar", "--out", ""], "--out must not be empty"),
        ("out a file", ["demo", "so3", "--out", str(afile)], "not a folder"),
        ("out under a file", ["demo", "so3", "--out", str(afile / "sub")], "not a folder"),
        ("out a link to a file", ["demo", "so3", "--out", str(root / "link.png")], "--out"),
        ("bench scenes on perf", ["bench", "perf", "--scenes", "3"], "does not apply"),
        ("bench json on minima", ["bench", "minima", "--json", "x.json"], "does not apply"),
        ("bench json .txt", ["bench", "perf", "--json", str(root / "x.txt")], ".json"),
        ("bench json a folder", ["bench", "perf", "--json", str(root)], "--json"),
        ("bench json empty", ["bench", "perf", "--json", ""], "must not be empty"),
        ("bench scenes 0", ["bench", "minima", "--scenes", "0"], "--scenes must be"),
        ("bench scenes str", ["bench", "minima", "--scenes", "many"], "--scenes"),
        ("bench per-class 0", ["bench", "robustness", "--per-class", "0"], "--per-class"),
        ("bench panda -1", ["bench", "robustness", "--panda", "-1"], "--panda"),
        ("bench markdown empty", ["bench", "robustness", "--markdown", ""], "must not be empty"),
        (
            "bench markdown missing",
            ["bench", "robustness", "--markdown", str(root / "none.md")],
            "no such file",
        ),
        (
            "bench markdown no markers",
            ["bench", "robustness", "--markdown", str(root / "notes.md")],
            "markers",
        ),
        ("bench markdown on perf", ["bench", "perf", "--markdown", "B.md"], "does not apply"),
        ("bench seed str", ["bench", "minima", "--seed", "x"], "--seed"),
    ]
    cases = [Bad(f"cli {tag}", lambda a=argv: _cli(*a), needle) for tag, argv, needle in out]
    if os.geteuid() != 0:  # root may write anywhere: the command would then just run
        ro = root / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        cases.append(
            Bad("cli out read-only", lambda: _cli("demo", "so3", "--out", str(ro / "s")), "read")
        )
    return cases


# -- worlds and reaching scenes ---------------------------------------------------------------
@functools.cache
def two_link() -> Any:
    """A two-joint arm with three spheres (cheap to compile)."""
    from pbds.robots import JointSpec, SerialRobot

    def up(z: float) -> np.ndarray:
        T = np.eye(4)
        T[2, 3] = z
        return T

    return SerialRobot.build(
        [
            JointSpec("j1", "revolute", up(0.1), "l1", (0, 0, 1), -2.9, 2.9),
            JointSpec("j2", "revolute", up(0.3), "l2", (0, 1, 0), -1.8, 1.8),
        ],
        base="l0",
        frames=[("tip", "l2", up(0.3))],
        spheres=[("l1", (0, 0, 0.15), 0.05), ("l2", (0, 0, 0.15), 0.05), ("l2", (0, 0, 0.3), 0.03)],
        name="two",
    )


def _world(objects: list, **capacity: int) -> Any:
    from pbds.world import Capacity, World

    return World.from_primitives(objects, Capacity(**capacity) if capacity else None)


@functools.cache
def reach_policy() -> Any:
    from pbds.scenes import reach
    from pbds.world import Box

    return reach(two_link(), _world([Box((0.1,) * 3, (0.5, 0, 0.3))], box=2, sphere=1), z2())


def z2() -> np.ndarray:
    return np.zeros(2)


def _world_cases() -> list[Bad]:
    from pbds.scenes import JointGoal, PoseGoal, ReachDesign, reach
    from pbds.world import Box, Capacity, Capsule, Cylinder, HalfSpace, Sphere, World, primitive

    box = (0.1, 0.1, 0.1)
    W = lambda: _world([Box(box, (0.5, 0, 0.3))], box=2, sphere=1)  # noqa: E731
    arm = two_link
    out = [
        Bad("Box NaN pose", lambda: _world([Box(box, (NAN, 0, 0))]), "p_world_obj", NonFiniteError),
        Bad("Box negative size", lambda: _world([Box((-0.1, 0.1, 0.1))]), "half_extents"),
        Bad("Box size (2,)", lambda: _world([Box((0.1, 0.1))]), "half_extents", ShapeError),
        Bad("Box R not a rotation", lambda: _world([Box(box, (0, 0, 0), np.ones((3, 3)))]), "R"),
        Bad("Box R str", lambda: _world([Box(box, (0, 0, 0), "x")]), "R_world_obj"),
        Bad("Box v inf", lambda: _world([Box(box, (0, 0, 0), None, (INF, 0, 0))]), "v_world_obj"),
        Bad("Sphere radius str", lambda: _world([Sphere("a")]), "radius"),
        Bad("Cylinder half_length nan", lambda: _world([Cylinder(0.1, NAN)]), "half_length"),
        Bad("Capsule radius -1", lambda: _world([Capsule(-1.0, 0.1)]), "radius"),
        Bad("HalfSpace zero normal", lambda: _world([HalfSpace((0, 0, 0))]), "n_world"),
        Bad("World object dict", lambda: _world([{"type": "box"}]), "primitive"),
        Bad("World objects int", lambda: World.from_primitives(5), "list of primitives"),
        Bad("World over capacity", lambda: _world([Box(box), Box(box)], box=1), "capacity"),
        Bad("Capacity -1", lambda: Capacity(box=-1), "Capacity.box"),
        Bad("Capacity 1.5", lambda: Capacity(box=1.5), "Capacity.box"),
        Bad("World capacity str", lambda: World.empty("x"), "capacity"),
        Bad("with_box slot -1", lambda: W().with_box(-1, box, (0, 0, 0)), "slot"),
        Bad("with_box slot 5", lambda: W().with_box(5, box, (0, 0, 0)), "capacity"),
        Bad("without kind cone", lambda: W().without("cone", 0), "cone"),
        Bad("allowed contact group 99", lambda: W().with_allowed_contact("box", 0, 99), "group"),
        Bad("allowed contact group -1", lambda: W().with_allowed_contact("box", 0, -1), "group"),
        Bad("primitive cone", lambda: primitive("cone", (1, 2)), "cone"),
        Bad("primitive dims nan", lambda: primitive("box", (1, NAN, 1)), "dimensions"),
        Bad("primitive dims (2,)", lambda: primitive("box", (1, 1)), "dimensions", ShapeError),
        Bad("primitive quaternion 0", lambda: primitive("box", box, (0, 0, 0), (0,) * 4), "quat"),
        Bad("reach robot None", lambda: reach(None, W(), z2()), "robot"),
        Bad("reach world None", lambda: reach(arm(), None, z2()), "world"),
        Bad("reach world list", lambda: reach(arm(), [Box(box)], z2()), "world"),
        Bad("reach goal (3,)", lambda: reach(arm(), W(), np.zeros(3)), "goal", ShapeError),
        Bad("reach goal nan", lambda: reach(arm(), W(), np.array([NAN, 0])), "goal"),
        Bad("reach goal beyond a limit", lambda: reach(arm(), W(), np.array([0, 2.5])), "j2"),
        Bad("reach goal str", lambda: reach(arm(), W(), "home"), "goal"),
        Bad("reach JointGoal (5,)", lambda: reach(arm(), W(), JointGoal(np.zeros(5))), "goal"),
        Bad(
            "reach PoseGoal R not a rotation",
            lambda: reach(arm(), W(), PoseGoal(np.zeros(3), np.ones((3, 3)))),
            "rotation",
        ),
        Bad("reach design dict", lambda: reach(arm(), W(), z2(), {"joint_gain": 1}), "design"),
        Bad(
            "reach design gain -1",
            lambda: reach(arm(), W(), z2(), ReachDesign(joint_gain=-1.0)),
            "joint_gain",
        ),
        Bad(
            "reach frame unknown",
            lambda: reach(arm(), W(), PoseGoal(np.zeros(3), np.eye(3)), frame="hand"),
            "hand",
        ),
        Bad(
            "reach contact group unknown",
            lambda: reach(arm(), W(), z2(), contact_groups=[("finger",)]),
            "finger",
        ),
        Bad("reach contact group 3", lambda: reach(arm(), W(), z2(), contact_groups=[3]), "group"),
        Bad(
            "reach self_collision 'no'",
            lambda: reach(arm(), W(), z2(), self_collision="no"),
            "self_collision",
        ),
    ]
    P = reach_policy
    inside = lambda: _world([Box(box, (0, 0, 0.35))], box=2, sphere=1)  # noqa: E731
    out += [
        Bad(
            "reach acceleration q nan",
            lambda: P().acceleration(np.array([NAN, 0]), z2()),
            "q",
            NonFiniteError,
        ),
        Bad("reach acceleration q (3,)", lambda: P().acceleration(np.zeros(3), z2()), "shape"),
        Bad(
            "reach acceleration beyond a joint limit",
            lambda: P().acceleration(np.array([0, 2.5]), z2()),
            "joint j2 beyond its upper limit",
            ConstraintViolationError,
        ),
        Bad(
            "reach acceleration inside a box",
            lambda: P().acceleration(z2(), z2(), world=inside()),
            "box slot 0",
            ConstraintViolationError,
        ),
        Bad(
            "reach rollout start inside a box",
            lambda: P().with_inputs(world=inside()).rollout(z2(), duration=0.1, dt=0.01),
            "the start",
            ConstraintViolationError,
        ),
        Bad("reach rollout duration -1", lambda: P().rollout(z2(), duration=-1.0), "duration"),
        Bad("reach rollout dt 0", lambda: P().rollout(z2(), duration=1.0, dt=0.0), "dt"),
        Bad(
            "reach world of another capacity",
            lambda: P().with_inputs(world=_world([Box(box)] * 3)),
            "capacity",
        ),
        Bad("reach new goal nan", lambda: P().with_inputs(goal=np.array([NAN, 0.0])), "goal"),
        Bad("reach clearances q nan", lambda: P().clearances(np.array([NAN, 0])), "q"),
    ]
    return out


GROUPS: dict[str, Callable[[], list[Bad]]] = {
    "maps": lambda: _bad(_map_cases()) + _map_arg_cases(),
    "manifolds": lambda: _bad(_manifold_cases()),
    "tasks": lambda: _bad(_task_cases()),
    "robots": lambda: _bad(_robot_cases()),
    "policy calls": _policy_call_cases,
    "rollouts": _rollout_cases,
    "mug scene": _scene_cases,
    "worlds and reaching": _world_cases,
    "command line": _cli_cases,
}
SLOW_GROUPS: dict[str, Callable[[], list[Bad]]] = {"mug scene (compiled)": _slow_scene_cases}


def classify(case: Bad) -> tuple[str, str]:
    """(outcome, detail): error / misleading / raw / silent (see the module docstring)."""
    try:
        out = case.thunk()
    except PBDSError as exc:
        msg = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, case.expect):
            return "misleading", f"{msg} (expected {case.expect})"
        if case.needle.lower() not in str(exc).lower():
            return "misleading", f"{msg} (does not name {case.needle!r})"
        if any(f.lower() in str(exc).lower() for f in case.forbidden):
            return "misleading", f"{msg} (blames {case.forbidden})"
        return "error", msg
    except Exception as exc:
        return "raw", f"{type(exc).__name__}: {exc}"
    return "silent", f"accepted: {type(out).__name__}"


WALK = [(group, case) for group, make in GROUPS.items() for case in make()]
RESULTS: dict[str, tuple[str, str]] = {}
"""Outcomes of the parametrized cases, reused by the summary (each case runs once)."""


def _outcome(case: Bad) -> tuple[str, str]:
    if case.name not in RESULTS:
        RESULTS[case.name] = classify(case)
    return RESULTS[case.name]


def test_case_ids_are_unique():
    ids = [c.name for _, c in WALK] + [c.name for m in SLOW_GROUPS.values() for c in m()]
    assert len(ids) == len(set(ids)), sorted({i for i in ids if ids.count(i) > 1})


@pytest.mark.parametrize("case", [c for _, c in WALK], ids=[c.name for _, c in WALK])
def test_bad_input_is_a_clear_error(case):
    outcome, detail = _outcome(case)
    assert outcome == "error", f"{case.name}: {outcome}: {detail}"


def _summarize(walk: list[tuple[str, Bad]], title: str, at_least: int) -> None:
    kinds = ("error", "raw", "silent", "misleading")
    rows, bad = [], []
    for group in dict.fromkeys(g for g, _ in walk):
        res = [(c.name, *_outcome(c)) for g, c in walk if g == group]
        rows.append((group, len(res), *(sum(r[1] == k for r in res) for k in kinds)))
        bad += [r for r in res if r[1] != "error"]
    total = (len(walk), *(sum(r[i] for r in rows) for i in range(2, 6)))
    lines = [f"\n{title}", f"{'group':24s} {'cases':>6s} " + " ".join(f"{k:>10s}" for k in kinds)]
    for r in [*rows, ("all", *total)]:
        lines.append(f"{r[0]:24s} {r[1]:6d} " + " ".join(f"{n:10d}" for n in r[2:]))
    print("\n".join(lines))
    for name, outcome, detail in bad:
        print(f"  {outcome}: {name}: {detail[:300]}")
    assert not bad, [b[:2] for b in bad]
    assert total[0] >= at_least


def test_summary_of_the_walk():
    """The whole default walk: per group, the counts of clear errors, raw exceptions, silent
    results and misleading messages (target 0 / 0 / 0)."""
    _summarize(WALK, "bad-input walk (issue 19)", 750)


@pytest.mark.slow  # compiles the mug scene's single-state and batched calls (~20 s)
def test_summary_of_the_slow_walk():
    walk = [(g, c) for g, make in SLOW_GROUPS.items() for c in make()]
    _summarize(walk, "bad-input walk, compiled mug-scene calls", 3)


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


# -- policies and the mug scene: valid inputs still work, bad ones at random are refused --------
@settings(max_examples=30, deadline=None)
@given(
    x=st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=2),
    index=st.integers(0, 3),
    bad=st.sampled_from([NAN, INF, -INF, 1e200, -1e151]),
)
def test_random_bad_policy_states(x, index, bad):
    """A state clear of the balls is accepted (finite result); the same state with one entry
    NaN/inf (NonFiniteError) or beyond 1e150 (DomainError) is refused, in x or in v."""
    P = plane_policy()
    x = np.array(x)
    clear = np.min(np.asarray(pbds.barrier_distances(P, x))) > 1e-3
    v = np.array([0.3, -0.2])
    if clear:
        assert np.all(np.isfinite(P.acceleration(x, v)))
    state = np.concatenate([x, v])
    state[index] = bad
    expect = NonFiniteError if not np.isfinite(bad) else DomainError
    with pytest.raises(expect):
        P.acceleration(state[:2], state[2:])


def test_valid_policy_variants():
    """Lists, ints, float32, JAX, read-only and strided states give the same acceleration;
    a state 1e-9 outside a ball is still served (only contact is refused)."""
    P = plane_policy()
    x, v = np.array([1.0, 2.0]), np.array([2.0, -1.0])
    ref = P.acceleration(x, v)
    for (tx, xv), (_, vv) in zip(_variants(x), _variants(v), strict=True):
        np.testing.assert_allclose(P.acceleration(xv, vv), ref, rtol=1e-6, err_msg=tx)
        np.testing.assert_allclose(P.lyapunov(xv, vv), P.lyapunov(x, v), rtol=1e-6)
    np.testing.assert_allclose(P.batched_acceleration([x, x], [v, v]), [ref, ref], rtol=1e-12)
    near = np.array([0.5, 0.7 + 1e-9])
    assert np.all(np.isfinite(P.acceleration(near, np.array([0.0, 0.1]))))
    np.testing.assert_allclose(P.acceleration(x, v, task_charts="identity"), ref, rtol=1e-12)


@pytest.mark.slow  # compiles the mug scene's call (~10-15 s)
def test_scene_call_checks_cost():
    """The validated ``scene.acceleration`` returns the unvalidated call's command for valid
    inputs in every form (lists, float32, JAX arrays, NumPy and Python times, the state of the
    last call); prints the median cost of both calls, interleaved (issue 19 asks for <= 1.5x;
    measured, not asserted: timings here are shared with other processes)."""
    import time

    S = mug_scene()
    raw = S.acceleration_fn()
    q, qd, st0 = S.q0, 0.1 * np.ones(7), S.initial_state
    want, st1 = raw(S.mug_motion, q, qd, 0.3, st0)
    for tag, qv in _variants(q):
        for t in (0.3, np.float64(0.3), jnp.asarray(0.3)):
            got, _ = S.acceleration(qv, list(qd), t, st0)
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, err_msg=tag)
    S.acceleration(q, qd, 0.31, st1)  # the state a call returned (JAX data)
    times: dict[str, list[float]] = {"raw": [], "validated": []}
    calls = {
        "raw": lambda: jax.block_until_ready(raw(S.mug_motion, q, qd, 0.3, st0)),
        "validated": lambda: jax.block_until_ready(S.acceleration(q, qd, 0.3, st0)),
    }
    for _ in range(5):
        for name, fn in calls.items():
            for _ in range(300):
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
    med = {k: 1e6 * float(np.median(v)) for k, v in times.items()}
    print(
        f"\nscene.acceleration: raw {med['raw']:.1f} us, validated {med['validated']:.1f} us, "
        f"ratio {med['validated'] / med['raw']:.2f}"
    )
