"""Shared helpers of the plotting modules: figures without pyplot, saving, colours.

Figures are built with :class:`matplotlib.figure.Figure` and an Agg canvas, so the global
matplotlib backend of the caller (a notebook, a GUI) is never touched and no display is needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pbds.files import atomic_path
from pbds.viz._style import (  # noqa: F401  (re-exported)
    GOAL_COLOR,
    OBSTACLE_COLOR,
    SCHEME_COLORS,
    START_COLOR,
    color_for,
)

DPI = 150

# Deterministic PNG files: no timestamp, no version string.
PNG_METADATA = {"Software": None}


def new_figure(width: float, height: float, *, layout: str | None = "constrained") -> Figure:
    """A pyplot-free figure of ``width`` x ``height`` inches with an Agg canvas."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Save ``fig`` as a PNG at ``path`` (parent folders created); returns the path.

    The image is exactly ``figsize * dpi`` pixels (no tight bounding box), so file sizes
    and pixel sizes are predictable.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", metadata=PNG_METADATA)
    return path


def as_array(x: Any, shape_tail: Sequence[int], name: str) -> np.ndarray:
    """``np.asarray(x, float)`` checked to end in ``shape_tail`` (a clear ValueError if not)."""
    a = np.asarray(x, dtype=float)
    tail = tuple(shape_tail)
    if a.ndim < len(tail) or tuple(a.shape[a.ndim - len(tail) :]) != tail:
        want = ", ".join(str(n) for n in tail)
        raise ValueError(f"{name}: expected an array of shape (..., {want}), got {a.shape}")
    return a
