"""Colours shared by the figures and the 3D pages (no matplotlib needed)."""

from __future__ import annotations

import colorsys
from typing import Any

import numpy as np

#: The chart-scheme colours of the paper's Fig. 5 (red south, blue north, purple switching).
SCHEME_COLORS = {
    "south": "#d62728",
    "north": "#1f77b4",
    "switch": "#8e44ad",
    "switching": "#8e44ad",
}
START_COLOR = "#17becf"
GOAL_COLOR = "#2ca02c"
OBSTACLE_COLOR = "#555555"

CYCLE = (
    "#ff7f0e",
    "#2ca02c",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
    "#1f77b4",
    "#d62728",
    "#9467bd",
)


def color_for(name: str, index: int, colors: dict[str, Any] | None = None) -> Any:
    """Colour of a named series: the caller's, the Fig. 5 scheme colour, or a cycle."""
    if colors and name in colors:
        return colors[name]
    key = name.lower()
    for scheme, c in SCHEME_COLORS.items():
        if key == scheme or key.endswith(f"/{scheme}") or key.endswith(f" {scheme}"):
            return c
    return CYCLE[index % len(CYCLE)]


def hue_colors(angles_deg: Any) -> np.ndarray:
    """(B, 3) RGB in [0, 1] on a cyclic hue wheel (0 deg red, 120 green, 240 blue)."""
    a = np.asarray(angles_deg, dtype=float).reshape(-1) % 360.0
    return np.array([colorsys.hsv_to_rgb(x / 360.0, 0.9, 0.9) for x in a]).reshape(-1, 3)
