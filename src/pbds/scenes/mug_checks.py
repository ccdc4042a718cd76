"""Input and output checks of the mug scene (issue 19): obstacle boxes, mug placements along
the run, start states, the arguments of ``scene.acceleration`` and its result.

Everything here is host-side NumPy on a handful of numbers (the control-loop call stays
within 1.5x of the unvalidated compiled call; ``tests/test_bad_input.py`` measures it).

- **Placements**: the mug (a solid cylinder of the scene's radius and height, sampled at
  ``_mug_points``) must not reach more than ``PLACEMENT_TOLERANCE`` into the table, a box or
  the robot's fixed base spheres at any time of the run (checked every ``PLACEMENT_STEP``);
  a mug that never moves must stand on the top face of the table or of a box (within the
  tolerance, its bottom centre over the face). A moving mug is being carried: it may leave
  the surfaces.
- **Commands**: a finite acceleration beyond ``ACCELERATION_FACTOR`` times the Panda's rated
  joint acceleration limits is not a command (CommandBoundError; ConstraintViolationError
  when the arm is in collision there); velocities beyond ``VELOCITY_FACTOR`` times the rated
  joint velocities are not a state of the arm (DomainError). The limits are the robot's
  (``scene.robot.hardware_limits``, the Panda's published ones). With the scene's hardware
  limits on (``MugDesign.hardware_limits``, the default) the acceleration stage keeps every
  command inside the box itself (``pbds.limit_stage``), so the command bound guards the
  paper's policy (``hardware_limits=False``) and a stage that failed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pbds._validate import describe, float_array, int_at_least, real_scalar
from pbds.errors import (
    CommandBoundError,
    ConstraintViolationError,
    DomainError,
    NonFiniteError,
    ShapeError,
)
from pbds.robots.limits import PANDA_LIMITS

__all__ = [
    "ACCELERATION_BOUND",
    "ACCELERATION_FACTOR",
    "PLACEMENT_SAMPLES",
    "PLACEMENT_STEP",
    "PLACEMENT_TOLERANCE",
    "VELOCITY_BOUND",
    "VELOCITY_FACTOR",
    "box_signed_distances",
    "check_command",
    "check_placements",
    "fast_vector",
    "joint_velocities",
    "start_clearances",
    "time_value",
    "validate_boxes",
    "validate_state_data",
]

PLACEMENT_TOLERANCE = 0.005
"""How far [m] the mug may reach into a surface or float above the one it stands on."""

PLACEMENT_STEP = 0.05
"""Time step [s] of the grid on which a moving mug's path is checked against the boxes."""

PLACEMENT_SAMPLES = 2000
"""At most this many grid times (longer runs are checked on a coarser grid)."""

VELOCITY_FACTOR = 10.0
"""Joint velocities beyond this times the Panda's rated limits (2.175 / 2.61 rad/s) are not
a state of the arm (the scenes reach 1.42x, the perturbation suite 1.73x)."""

ACCELERATION_FACTOR = 20.0
"""A commanded joint acceleration beyond this times the Panda's rated limits (7.5 to 20
rad/s^2) is refused. Measured max |qdd_i| / limit_i of legitimate runs (no limit tasks):
kinematic rollouts of scenarios 1-5: 5.3, 8.4, 6.7, 5.4, 8.6; MuJoCo at 1 kHz (scenarios 2,
3, 5): 8.4, 6.5, 8.5; the 32 perturbed runs of ``pbds.bench.panda_robustness``: up to 9.2. A
factor of 10 would leave 8 % of margin; 20 leaves 2x, and catches what a jumping input or a
state inside an obstacle gives (1e3 to 1e10 times the limits)."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


VELOCITY_BOUND = _frozen(VELOCITY_FACTOR * PANDA_LIMITS.numpy("velocity"))
"""(7,) joint velocities accepted [rad/s] (read-only)."""
ACCELERATION_BOUND = _frozen(ACCELERATION_FACTOR * PANDA_LIMITS.numpy("acceleration"))
"""(7,) joint accelerations commanded [rad/s^2] (read-only)."""


def fast_vector(x: Any, bound: np.ndarray, low: np.ndarray | None = None) -> bool:
    """Whether x is already a float64 NumPy array of the bound's shape with every entry in
    [low, bound] (low = -bound by default): the control loop's common case, checked in a
    few microseconds (NaN and inf fail the comparisons). Anything else takes the detailed
    (slower) check that names what is wrong."""
    if type(x) is not np.ndarray or x.dtype != np.float64 or x.shape != bound.shape:
        return False
    if low is None:
        return bool((np.abs(x) <= bound).all())
    return bool(((x >= low) & (x <= bound)).all())


# -- obstacle boxes ------------------------------------------------------------------------------
def validate_boxes(obstacles: Any) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """``(name, centre (3,), R_world_box (3, 3), half_extents (3,))`` per box, from tuples or
    dicts (keys ``centre``, ``half_extents``, optional ``R``, ``name``); at least one."""
    if obstacles is None or isinstance(obstacles, (str, bytes, dict)):
        raise DomainError(f"obstacles must be a list of boxes, got {describe(obstacles)}")
    try:
        items = list(obstacles)
    except TypeError:
        raise DomainError(f"obstacles must be a list of boxes, got {describe(obstacles)}") from None
    out = []
    for i, ob in enumerate(items):
        if isinstance(ob, dict):
            if "centre" not in ob or "half_extents" not in ob:
                raise DomainError(f"obstacle {i}: a dict needs 'centre' and 'half_extents'")
            ob = (
                ob.get("name", f"box{i}"),
                ob["centre"],
                ob.get("R", np.eye(3)),
                ob["half_extents"],
            )
        if not isinstance(ob, (tuple, list)) or len(ob) != 4:
            raise DomainError(
                f"obstacle {i}: expected (name, centre, R_world_box, half_extents), got "
                f"{describe(ob)}"
            )
        name, c, R, h = ob
        where = f"obstacle {name!r}"
        c = float_array(c, f"{where} centre", nonfinite=NonFiniteError, max_abs=1e3)
        R = float_array(R, f"{where} R_world_box", nonfinite=NonFiniteError)
        h = float_array(h, f"{where} half_extents", nonfinite=NonFiniteError, max_abs=1e3)
        if c.shape != (3,) or R.shape != (3, 3) or h.shape != (3,):
            raise ShapeError(
                f"{where}: centre (3,), R (3, 3), half_extents (3,) expected, "
                f"got {c.shape}, {R.shape}, {h.shape}"
            )
        if np.any(h <= 0):
            raise DomainError(f"{where}: box sizes must be positive, got half extents {h}")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-8) or np.linalg.det(R) < 0:
            raise DomainError(f"{where}: R_world_box is not a rotation")
        out.append((str(name), c, R, h))
    if not out:
        raise DomainError("the scene needs at least one obstacle box (the table)")
    return out


def box_signed_distances(points: np.ndarray, c: np.ndarray, R: np.ndarray, h: np.ndarray):
    """Signed distances (...,) of points (..., 3) to the box {c + R p : |p_i| <= h_i}
    (negative inside: minus the distance to the nearest face)."""
    q = np.abs((points - c) @ R) - h
    qmax = np.maximum(np.maximum(q[..., 0], q[..., 1]), q[..., 2])
    return np.where(qmax > 0, np.linalg.norm(np.maximum(q, 0.0), axis=-1), qmax)


# -- mug placements ------------------------------------------------------------------------------
def _mug_points(radius: float, height: float) -> np.ndarray:
    """Sample points (P, 3) of the solid mug relative to its bottom centre: 5 levels, the axis
    and 12 points on each of two rings (half and full radius)."""
    a = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    disc = np.concatenate([np.zeros((1, 3)), 0.5 * radius * ring, radius * ring])
    z = np.linspace(0.0, height, 5)
    return (disc[None, :, :] + z[:, None, None] * np.array([0.0, 0.0, 1.0])).reshape(-1, 3)


def _cylinder_distance(points: np.ndarray, p: np.ndarray, radius: float, height: float):
    """Distance (...,) of points (..., 3) to the solid vertical cylinder(s) with bottom
    centre p (broadcast against the points); 0 inside."""
    w = points - p
    dr = np.maximum(np.hypot(w[..., 0], w[..., 1]) - radius, 0.0)
    dz = np.maximum(np.maximum(-w[..., 2], w[..., 2] - height), 0.0)
    return np.hypot(dr, dz)


def _supported(p: np.ndarray, boxes: Sequence[Any]) -> bool:
    """Whether the bottom centre p lies on the top face of a box with a vertical axis."""
    for _, c, R, h in boxes:
        k = int(np.argmax(np.abs(R[2])))
        if abs(abs(R[2, k]) - 1.0) > 1e-6:
            continue  # no horizontal face
        local = R.T @ (p - c)
        side = [j for j in range(3) if j != k]
        on_face = all(abs(local[j]) <= h[j] for j in side)
        if on_face and abs(p[2] - (c[2] + h[k])) <= PLACEMENT_TOLERANCE:
            return True
    return False


def check_placements(
    times: np.ndarray,
    positions: np.ndarray,
    boxes: Sequence[Any],
    radius: float,
    height: float,
    base_spheres: tuple[np.ndarray, np.ndarray],
) -> None:
    """DomainError when the mug at ``positions`` (T, 3) (its bottom centre at ``times``)
    reaches into a box, the table or the robot's base, or, never moving, stands on nothing."""
    pts = _mug_points(radius, height)
    reach = np.hypot(radius, height / 2)  # the mug's bounding sphere about its mid-height
    mid = positions + np.array([0.0, 0.0, height / 2])
    for name, c, R, h in boxes:
        # only the times when the bounding spheres meet need the point test
        near = np.flatnonzero(np.linalg.norm(mid - c, axis=1) < reach + np.linalg.norm(h))
        if near.size == 0:
            continue
        cloud = positions[near, None, :] + pts[None]  # (T', P, 3)
        d = box_signed_distances(cloud, c, R, h).min(axis=1)
        d = np.where(_cylinder_distance(c, positions[near], radius, height) == 0.0, -np.inf, d)
        k = int(np.argmin(d))
        if d[k] < -PLACEMENT_TOLERANCE:
            j = near[k]
            depth = "" if np.isinf(d[k]) else f" {-d[k]:.3g} m"
            raise DomainError(
                f"the mug at {np.round(positions[j], 4).tolist()} (t = {times[j]:g} s) reaches"
                f"{depth} into {name!r}: place it on the table or a box, clear of the boxes"
            )
    bc, br = base_spheres
    gap = _cylinder_distance(bc[None], positions[:, None], radius, height) - br  # (T, S)
    j = int(np.argmin(gap.min(axis=1)))
    if gap[j].min() < -PLACEMENT_TOLERANCE:
        raise DomainError(
            f"the mug at {np.round(positions[j], 4).tolist()} (t = {times[j]:g} s) overlaps the "
            f"robot's base by {-gap[j].min():.3g} m"
        )
    if np.all(np.linalg.norm(positions - positions[0], axis=1) <= 1e-3):
        if not _supported(positions[0], boxes):
            raise DomainError(
                f"the mug at {np.round(positions[0], 4).tolist()} stands on nothing: a mug at "
                "rest must stand on the table or on top of a box (its bottom centre on a top "
                f"face, within {PLACEMENT_TOLERANCE:g} m)"
            )


# -- the arm's state and the start ------------------------------------------------------------
def start_clearances(
    robot: Any,
    q: np.ndarray,
    boxes: Sequence[Any],
    mug_p: np.ndarray,
    radius: float,
    height: float,
) -> dict[str, float]:
    """The clearances at configuration q that are <= 0: ``obstacle_clearance`` (moving
    spheres against the boxes and the open mug at ``mug_p``), ``self_clearance``; {} when the
    arm is clear (exact geometry of our spheres, NumPy)."""
    c, r = (np.asarray(a) for a in robot.collision_spheres(q))
    mov = np.asarray(robot.moving_spheres)
    cm, rm = c[mov], r[mov]
    worst = min(float(np.min(box_signed_distances(cm, bc, bR, bh) - rm)) for _, bc, bR, bh in boxes)
    p = cm - mug_p
    rho = np.linalg.norm(p[:, :2], axis=1)
    z = p[:, 2]
    d_wall = np.hypot(rho - radius, z - np.clip(z, 0.0, height))
    d_disc = np.hypot(np.maximum(rho - radius, 0.0), z)
    worst = min(worst, float(np.min(np.minimum(d_wall, d_disc) - rm)))
    P = robot.self_collision_pairs
    ds = np.linalg.norm(c[P[:, 0]] - c[P[:, 1]], axis=1) - r[P[:, 0]] - r[P[:, 1]]
    bad = {}
    if not worst > 0:
        bad["obstacle_clearance"] = worst
    if not np.min(ds) > 0:
        bad["self_clearance"] = float(np.min(ds))
    return bad


def joint_velocities(qd: Any, name: str, shape: tuple[int, ...] = (7,)) -> np.ndarray:
    """``qd`` as float64 of ``shape``: finite (NonFiniteError), within ``VELOCITY_FACTOR``
    times the Panda's rated joint velocities (DomainError)."""
    if shape == (7,) and fast_vector(qd, VELOCITY_BOUND):
        return qd
    qd = float_array(qd, name, nonfinite=NonFiniteError, allow_empty=True)
    if qd.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {qd.shape}")
    bound = VELOCITY_BOUND
    if qd.size and not np.all(np.abs(qd) <= bound):
        i = tuple(int(k) for k in np.unravel_index(np.argmax(np.abs(qd) / bound), qd.shape))
        raise DomainError(
            f"{name}{list(i)} = {qd[i]:.3g} rad/s is beyond {VELOCITY_FACTOR:g}x the Panda's "
            f"rated joint velocity ({bound[i[-1]] / VELOCITY_FACTOR:g} rad/s): not a state of "
            "the arm"
        )
    return qd


def time_value(t: Any, name: str = "t") -> float:
    """A time [s]: a finite real number, as a Python float."""
    if type(t) is float and math.isfinite(t):
        return t
    return real_scalar(t, name, positive=False)


def validate_state_data(state: Any, state_type: type, batch: int | None = None) -> np.ndarray:
    """The data (7,) (or (B, 7) for a batch) of a ``MugState``: finite, mode 0 or 1."""
    if not isinstance(state, state_type):
        raise DomainError(
            f"state must be a MugState (scene.initial_state, or the one the last call "
            f"returned), got {describe(state)}"
        )
    data = np.asarray(state.data)
    if batch is None and data.shape == (7,) and data.dtype == np.float64:
        if np.isfinite(data).all() and data[0] in (0.0, 1.0):
            return data
    data = float_array(state.data, "state.data", nonfinite=NonFiniteError)
    ok = ((7,),) if batch is None else ((7,), (batch, 7))
    if data.shape not in ok:
        want = " or ".join(map(str, ok))
        raise ShapeError(f"state.data must have shape {want}, got {data.shape}")
    if not np.all((data[..., 0] == 0.0) | (data[..., 0] == 1.0)):
        raise DomainError(f"state.data[0] (the mode) must be 0 or 1, got {data[..., 0]}")
    return data


def chunking(chunk: Any, workers: Any) -> tuple[int, int | None]:
    """``chunk`` (an integer >= 1) and ``workers`` (None or an integer >= 1)."""
    c = int_at_least(chunk, "chunk", 1)
    return c, None if workers is None else int_at_least(workers, "workers", 1)


# -- the command ------------------------------------------------------------------------------
def check_command(scene: Any, qdd: Any, q: np.ndarray, t: Any) -> None:
    """NonFiniteError / ConstraintViolationError / CommandBoundError unless every commanded
    acceleration (qdd (7,) or (B, 7), at q of the same shape and time(s) t) is finite and
    within ``ACCELERATION_FACTOR`` times the Panda's rated limits."""
    a = np.asarray(qdd)
    bound = ACCELERATION_BOUND
    if (np.abs(a) <= bound).all():
        return
    rows = a.reshape(-1, 7)
    k = int(np.argmax(~np.all(np.abs(rows) <= bound, axis=1)))
    qk = np.asarray(q).reshape(-1, 7)[k]
    tk = float(np.broadcast_to(np.asarray(t, dtype=np.float64), (rows.shape[0],))[k])
    where = f"state {k} of the batch: " if a.ndim == 2 else ""
    if not np.all(np.isfinite(rows[k])):
        raise NonFiniteError(f"{where}the policy's acceleration at t = {tk:g} is not finite")
    p = scene.mug_position(tk)
    hits = start_clearances(
        scene.robot, qk, scene.obstacle_boxes, p, scene.mug_radius, scene.mug_height
    )
    if hits:
        raise ConstraintViolationError(
            f"{where}the arm is in collision at t = {tk:g} ({hits}): no command there"
        )
    j = int(np.argmax(np.abs(rows[k]) / bound))
    speed = float(np.linalg.norm(scene.mug_velocity(tk)))
    raise CommandBoundError(
        f"{where}the policy commands qdd_{j + 1} = {rows[k, j]:.3g} rad/s^2 at t = {tk:g}, "
        f"beyond {ACCELERATION_FACTOR:g}x the Panda's rated limit "
        f"({bound[j] / ACCELERATION_FACTOR:g} rad/s^2; mug speed {speed:.3g} m/s there): "
        "not a command to send (a jumping mug input or a state the scene cannot serve)"
    )
