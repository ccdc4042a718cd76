"""Scene data of ``scenes/mug_grasp.md``: the table and boxes, the five mug motions."""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.errors import DomainError
from pbds.scenes.mug_motion import SplineMug

__all__ = ["DT", "FOOT", "INCH", "MUG_HEIGHT", "MUG_RADIUS", "SCENARIOS", "scene_boxes"]

INCH, FOOT = 0.0254, 0.3048
MUG_RADIUS = 0.04
MUG_HEIGHT = 0.105
DT = 0.01
"""Control period of the scene [s]: the state machine and the mug input update at 100 Hz."""


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def scene_boxes() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Table and boxes 1-6 of the scene file: (name, centre (3,), R_world_box, half extents)."""
    table_size = np.array([9.0, 12.0, 1.0]) * FOOT
    table_corner = np.array([0.0, 0.0, -1.0]) * FOOT
    small = np.array([5.25, 10.5, 5.0]) * INCH
    large = np.array([10.75, 10.5, 5.0]) * INCH
    h, w = 5.0 * INCH, 10.5 * INCH
    boxes = [
        ("table", table_corner + table_size / 2, np.eye(3), table_size),
        ("box1", (0.2, 0.5, h / 2), _rz(np.pi / 4), small),
        ("box2", (0.2, 0.5, 3 * h / 2), _rz(-np.pi / 8), small),
        ("box3", (0.5, 0.2, w / 2), _rz(-np.pi / 10) @ _rx(np.pi / 2), small),
        ("box4", (0.6, 0.7, w / 2), _rz(-np.pi / 3) @ _rx(np.pi / 2), small),
        ("box5", (0.8, 0.4, h / 2), _rz(2 * np.pi / 10), large),
        ("box6", (0.8, 0.4, 3 * h / 2), _rz(np.pi / 10), large),
    ]
    return [
        (n, np.asarray(c, float), np.asarray(R, float), np.asarray(s) / 2) for n, c, R, s in boxes
    ]


# Scenarios 3-5: the mug moves along ``SplineMug.warped`` paths (p1, p1dot / 0.1, p2) with
# the timing (s12, t_range, s_range) and the duration of the run.
_PATHS = {
    3: ((0.1, 0.2, 0.0), (1.0, -0.5, 0.0), (0.5, 0.55, 0.0)),
    4: ((0.9, 0.35, 10 * INCH), (-1.3, 0.5, 0.7), (0.45, 0.5, 0.0)),
    5: ((0.9, 0.9, 0.0), (-1.0, -1.0, 3.0), (0.1, 0.2, 0.0)),
}
_TIMING = {
    3: ((0.5, 5.0), (0.5, 5.0), (0.5, 5.0), 10.0),
    4: ((0.05, 5.0), (0.5, 5.0), (0.05, 5.0), 10.0),
    5: ((0.1, 5.0), (0.3, 7.0), (0.1, 5.0), 15.0),
}


def _scenario_motion(k: int) -> tuple[Any, float]:
    if k == 1:
        return SplineMug.fixed((0.5, 0.5, 0.0)), 4.0
    if k == 2:
        return SplineMug.fixed((0.1, 0.2, 0.0)), 7.0
    if k in _PATHS:
        (p1, p1dot, p2), (s12, t_range, s_range, duration) = _PATHS[k], _TIMING[k]
        return SplineMug.warped(s12, p1, 0.1 * np.array(p1dot), p2, t_range, s_range), duration
    raise DomainError(f"mug_grasp scenario must be 1..5, got {k!r}")


SCENARIOS = (1, 2, 3, 4, 5)
