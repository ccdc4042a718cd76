"""MotionBenchMaker problems: MoveIt planning-scene and motion-plan-request YAML as arrays.

The layout (as redistributed by KavrakiLab/vamp, see ``tests/data/mbm/NOTICE``) is
``<scenario>_panda/sceneNNNN.yaml`` and ``requestNNNN.yaml`` per problem, in a folder or a
``.tar.bz2`` archive of one (:class:`ProblemSet` reads either, without extracting to disk).

- scene: ``world.collision_objects[]``, each with ``id``, ``primitives[]`` (``type: box`` with
  ``dimensions: [x, y, z]`` full side lengths, ``type: cylinder`` with ``dimensions: [height,
  radius]``, its axis the primitive's local z) and ``primitive_poses[]`` (``position``,
  ``orientation`` a quaternion ``[x, y, z, w]``), in the robot's base frame.
- request: ``start_state.joint_state`` (``name``, ``position``: the 7 arm joints and the
  fingers) and ``goal_constraints[0].joint_constraints[]`` (``joint_name``, ``position``).

Anything else (an unknown primitive type, a NaN, a size <= 0, a zero quaternion, a wrong
joint count, a missing key) is a :class:`pbds.PBDSError` naming the file and the object.
"""

from __future__ import annotations

import dataclasses
import re
import tarfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pbds.errors import DomainError, NonFiniteError, ShapeError

__all__ = [
    "ARM_JOINTS",
    "SCENARIOS",
    "Problem",
    "ProblemSet",
    "World",
    "parse_request",
    "parse_scene",
    "quaternion_matrix",
]

SCENARIOS = (
    "bookshelf_small",
    "bookshelf_tall",
    "bookshelf_thin",
    "box",
    "cage",
    "table_pick",
    "table_under_pick",
)
"""The seven MotionBenchMaker Panda scenarios, in the order of the tables."""

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
_FILE = re.compile(r"(?:^|/)([a-z_]+)_panda/(scene|request)(\d+)\.yaml$")


@dataclasses.dataclass(frozen=True, eq=False)
class World:
    """The obstacle primitives of one planning scene, in the robot's base frame.

    Boxes: ``box_centre`` (B, 3), ``box_rotation`` (B, 3, 3) box-to-world, ``box_size``
    (B, 3) full side lengths. Cylinders (axis = local z, centred on the pose):
    ``cylinder_centre`` (C, 3), ``cylinder_rotation`` (C, 3, 3), ``cylinder_height`` (C,),
    ``cylinder_radius`` (C,). ``box_object`` / ``cylinder_object`` name the collision object
    of every primitive.
    """

    box_object: tuple[str, ...]
    box_centre: np.ndarray
    box_rotation: np.ndarray
    box_size: np.ndarray
    cylinder_object: tuple[str, ...]
    cylinder_centre: np.ndarray
    cylinder_rotation: np.ndarray
    cylinder_height: np.ndarray
    cylinder_radius: np.ndarray

    @property
    def num_primitives(self) -> int:
        return len(self.box_object) + len(self.cylinder_object)

    @property
    def objects(self) -> tuple[str, ...]:
        """The object ids, boxes first, each once."""
        return tuple(dict.fromkeys((*self.box_object, *self.cylinder_object)))

    def bounding_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """Every primitive as an oriented box: (centre (P, 3), rotation (P, 3, 3), full size
        (P, 3), object (P,)); a cylinder becomes its bounding box (2 r, 2 r, h)."""
        r, h = self.cylinder_radius, self.cylinder_height
        cyl = np.stack([2 * r, 2 * r, h], axis=-1).reshape(-1, 3)
        return (
            np.concatenate([self.box_centre, self.cylinder_centre]).reshape(-1, 3),
            np.concatenate([self.box_rotation, self.cylinder_rotation]).reshape(-1, 3, 3),
            np.concatenate([self.box_size, cyl]).reshape(-1, 3),
            (*self.box_object, *self.cylinder_object),
        )


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """One problem: ``scenario``, ``index`` (1-based, the NNNN of the files), the
    ``world``, the arm's ``q_start`` and joint-space ``q_goal`` (7,) and the ``source``
    file names."""

    scenario: str
    index: int
    world: World
    q_start: np.ndarray
    q_goal: np.ndarray
    source: str

    @property
    def name(self) -> str:
        """``<scenario>_<NNNN>``, the stem of the runner's output file."""
        return f"{self.scenario}_{self.index:04d}"


def quaternion_matrix(q: Any, what: str) -> np.ndarray:
    """(3, 3) rotation of a quaternion ``[x, y, z, w]`` (normalised; DomainError if zero)."""
    x, y, z, w = _floats(q, 4, what)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not n > 1e-9:
        raise DomainError(f"{what}: the quaternion {[x, y, z, w]} has zero length")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _floats(value: Any, n: int, what: str) -> np.ndarray:
    """``value`` as n finite floats (ShapeError / NonFiniteError / DomainError naming what)."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise DomainError(f"{what}: expected {n} numbers, got {value!r}") from e
    if a.shape != (n,):
        raise ShapeError(f"{what}: expected {n} numbers, got {value!r}")
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{what}: non-finite value in {value!r}")
    return a


def _get(d: Any, key: str, what: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise DomainError(f"{what}: missing key {key!r}")
    return d[key]


def _list(value: Any, what: str) -> list:
    if not isinstance(value, list):
        raise DomainError(f"{what}: expected a list, got {type(value).__name__}")
    return value


def parse_scene(doc: Any, source: str = "scene") -> World:
    """The :class:`World` of a parsed planning-scene document (``source`` names it in
    errors)."""
    world = _get(doc, "world", source)
    objects = _list(world.get("collision_objects") or [], f"{source}: collision_objects")
    prims: dict[str, list] = {"box": [], "cylinder": []}
    for k, obj in enumerate(objects):
        oid = str(obj.get("id", f"#{k}")) if isinstance(obj, dict) else f"#{k}"
        what = f"{source}: object {oid!r}"
        shapes = _list(_get(obj, "primitives", what), f"{what} primitives")
        poses = _list(_get(obj, "primitive_poses", what), f"{what} primitive_poses")
        if len(shapes) != len(poses):
            raise DomainError(f"{what}: {len(shapes)} primitives but {len(poses)} poses")
        for j, (shape, pose) in enumerate(zip(shapes, poses, strict=True)):
            pw = f"{what} primitive {j}"
            kind = _get(shape, "type", pw)
            if kind not in prims:
                raise DomainError(f"{pw}: unknown primitive type {kind!r} (box or cylinder)")
            dims = _floats(_get(shape, "dimensions", pw), 3 if kind == "box" else 2, f"{pw} size")
            if np.any(dims <= 0):
                raise DomainError(f"{pw}: {kind} dimensions must be > 0, got {dims.tolist()}")
            centre = _floats(_get(pose, "position", pw), 3, f"{pw} position")
            R = quaternion_matrix(_get(pose, "orientation", pw), f"{pw} orientation")
            prims[kind].append((oid, centre, R, dims))

    def stack(items: list, i: int, shape: tuple[int, ...]) -> np.ndarray:
        return np.asarray([it[i] for it in items], dtype=np.float64).reshape(-1, *shape)

    b, c = prims["box"], prims["cylinder"]
    cyl_dims = stack(c, 3, (2,))
    return World(
        box_object=tuple(it[0] for it in b),
        box_centre=stack(b, 1, (3,)),
        box_rotation=stack(b, 2, (3, 3)),
        box_size=stack(b, 3, (3,)),
        cylinder_object=tuple(it[0] for it in c),
        cylinder_centre=stack(c, 1, (3,)),
        cylinder_rotation=stack(c, 2, (3, 3)),
        cylinder_height=cyl_dims[:, 0].copy(),
        cylinder_radius=cyl_dims[:, 1].copy(),
    )


def _arm_positions(names: Any, positions: Any, what: str) -> np.ndarray:
    """The 7 arm joints of a joint state, by name when names are given (else the first 7)."""
    pos = _list(positions, f"{what} position")
    if names is None:
        if len(pos) < 7:
            raise ShapeError(f"{what}: expected the 7 arm joints, got {len(pos)} positions")
        return _floats(pos[:7], 7, what)
    names = _list(names, f"{what} name")
    if len(names) != len(pos):
        raise ShapeError(f"{what}: {len(names)} joint names but {len(pos)} positions")
    by_name = dict(zip(names, pos, strict=True))
    missing = [j for j in ARM_JOINTS if j not in by_name]
    if missing:
        raise ShapeError(f"{what}: missing arm joints {missing} (got {len(pos)} joints)")
    return _floats([by_name[j] for j in ARM_JOINTS], 7, what)


def parse_request(doc: Any, source: str = "request") -> tuple[np.ndarray, np.ndarray]:
    """(q_start (7,), q_goal (7,)) of a parsed motion-plan request (a joint-space goal)."""
    js = _get(_get(doc, "start_state", source), "joint_state", f"{source}: start_state")
    q_start = _arm_positions(js.get("name"), _get(js, "position", source), f"{source}: start")
    goals = _list(_get(doc, "goal_constraints", source), f"{source}: goal_constraints")
    if not goals:
        raise DomainError(f"{source}: goal_constraints is empty")
    jc = _list(_get(goals[0], "joint_constraints", f"{source}: goal"), f"{source}: goal")
    if len(jc) != 7:
        raise ShapeError(f"{source}: the goal needs 7 arm joint constraints, got {len(jc)}")
    names = [c.get("joint_name") if isinstance(c, dict) else None for c in jc]
    pos = [_get(c, "position", f"{source}: goal") for c in jc]
    q_goal = _arm_positions(None if None in names else names, pos, f"{source}: goal")
    return q_start, q_goal


def _yaml(text: bytes, source: str) -> Any:
    import yaml  # optional dependency: pip install pbds[mbm]

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise DomainError(f"{source}: not valid YAML ({str(e).splitlines()[0]})") from e


class ProblemSet:
    """The MotionBenchMaker problems in a folder or a ``.tar.bz2`` archive (read in memory).

    ``available`` maps each scenario found to its sorted problem indices (a problem needs
    both its scene and its request); :meth:`load` parses one. DomainError if ``path`` does
    not exist or holds no problem.
    """

    def __init__(self, path: str | Path) -> None:
        p = Path(path)
        self.path = p
        self._files: dict[tuple[str, str, int], tuple[str, Any]] = {}
        if p.is_dir():
            for f in sorted(p.rglob("*.yaml")):
                self._add(f.relative_to(p).as_posix(), f)
        elif p.is_file() and p.name.endswith((".tar.bz2", ".tbz2", ".tar")):
            try:
                with tarfile.open(p) as tar:
                    for m in tar.getmembers():
                        if m.isfile() and _FILE.search(m.name):
                            fh = tar.extractfile(m)
                            self._add(m.name, fh.read() if fh is not None else b"")
            except (tarfile.TarError, OSError, EOFError) as e:
                raise DomainError(f"{str(p)!r} is not a readable tar archive: {e}") from e
        elif p.exists():
            raise DomainError(f"{str(p)!r} is neither a folder nor a .tar.bz2 archive")
        else:
            raise DomainError(f"no such problem folder or archive: {str(p)!r}")
        found: dict[str, set[int]] = {}
        for s, kind, i in self._files:
            if kind == "scene" and (s, "request", i) in self._files:
                found.setdefault(s, set()).add(i)
        if not found:
            raise DomainError(
                f"{str(p)!r} holds no MotionBenchMaker problem "
                "(<scenario>_panda/sceneNNNN.yaml with requestNNNN.yaml)"
            )
        self.available = {s: tuple(sorted(found[s])) for s in sorted(found)}

    def _add(self, name: str, content: Any) -> None:
        m = _FILE.search(name)
        if m:
            self._files[(m.group(1), m.group(2), int(m.group(3)))] = (name, content)

    def _read(self, key: tuple[str, str, int]) -> tuple[str, Any]:
        if key not in self._files:
            raise DomainError(f"{str(self.path)!r} has no {key[1]} {key[2]:04d} of {key[0]!r}")
        name, content = self._files[key]
        if isinstance(content, Path):
            try:
                content = content.read_bytes()
            except OSError as e:
                raise DomainError(f"cannot read {str(content)!r}: {e.strerror or e}") from e
        return name, _yaml(content, name)

    def select(self, scenarios: Iterable[str], first: int, last: int) -> list[tuple[str, int]]:
        """(scenario, index) of every available problem of ``scenarios`` with ``first <=
        index <= last``, in the given scenario order."""
        return [(s, i) for s in scenarios for i in self.available.get(s, ()) if first <= i <= last]

    def load(self, scenario: str, index: int) -> Problem:
        """The parsed problem ``index`` of ``scenario`` (PBDSError naming the file)."""
        scene_name, scene = self._read((scenario, "scene", index))
        request_name, request = self._read((scenario, "request", index))
        world = parse_scene(scene, scene_name)
        q_start, q_goal = parse_request(request, request_name)
        source = f"{scene_name}, {request_name}"
        return Problem(scenario, int(index), world, q_start, q_goal, source)
