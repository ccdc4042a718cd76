"""Trajectories of a planar point robot among circular and box obstacles."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

from pbds.viz import _common

__all__ = ["box_corners", "plot_planar"]

Box = tuple[Any, Any, float]


def box_corners(centre: Any, half_extents: Any, angle: float = 0.0) -> np.ndarray:
    """(4, 2) corners of the box with ``centre``, ``half_extents`` (hx, hy) rotated by
    ``angle`` (radians, counter-clockwise), in order around the box."""
    c = np.asarray(centre, dtype=float).reshape(2)
    h = np.asarray(half_extents, dtype=float).reshape(2)
    s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float) * h
    ca, sa = np.cos(angle), np.sin(angle)
    return s @ np.array([[ca, sa], [-sa, ca]]) + c


def _parse_obstacles(obstacles, circles, boxes):
    """Normalise the obstacle arguments into (centres (K, 2), radii (K,)), [boxes]."""
    if isinstance(obstacles, Mapping):
        circles = obstacles.get("circles", circles)
        boxes = obstacles.get("boxes", boxes)
    elif obstacles is not None:
        circles = obstacles
    cc, rr = np.zeros((0, 2)), np.zeros(0)
    if circles is not None:
        if isinstance(circles, tuple) and len(circles) == 2 and np.ndim(circles[1]) == 1:
            cc = _common.as_array(circles[0], (2,), "circle centres").reshape(-1, 2)
            rr = np.asarray(circles[1], dtype=float).reshape(-1)
        else:  # list of (centre, radius)
            items = list(circles)
            cc = np.array([np.asarray(c, float).reshape(2) for c, _ in items]).reshape(-1, 2)
            rr = np.array([float(r) for _, r in items])
        if len(cc) != len(rr):
            raise ValueError(f"circles: {len(cc)} centres but {len(rr)} radii")
    bx: list[Box] = []
    for b in boxes or []:
        centre, half = b[0], b[1]
        angle = float(b[2]) if len(b) > 2 else 0.0
        bx.append((centre, half, angle))
    return cc, rr, bx


def plot_planar(
    trajs: Any,
    obstacles: Any = None,
    goal: Any = None,
    path: str | Path = "planar.png",
    starts: Any = None,
    *,
    circles: Any = None,
    boxes: Sequence[Box] | None = None,
    title: str | None = None,
    colors: Mapping[str, Any] | None = None,
    cmap: str = "viridis",
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
    unit: str = "m",
    size: tuple[float, float] = (6.0, 6.0),
    highlight: tuple[Any, str] | None = None,
    note: str | None = None,
) -> Path:
    """Planar trajectories among obstacles, written as a PNG; returns the path.

    Args:
        trajs: (B, N, 2) or (N, 2) array (coloured along ``cmap`` by index), or a mapping
            name -> (B, N, 2) / (N, 2) (one colour and legend entry per name, e.g. to compare
            PBDS with a baseline).
        obstacles: ``{"circles": (centres (K, 2), radii (K,)), "boxes": [(centre (2,),
            half_extents (2,), angle_rad), ...]}``, or just the circles (the tuple, or a list of
            ``(centre, radius)``). ``circles=`` and ``boxes=`` may also be given directly.
        goal: (2,) goal, drawn as a green star.
        starts: (B, 2) starts to mark (default: the first sample of each trajectory).
        unit: length unit of the axis labels.
        highlight: ``(points (K, 2), label)``: starts to ring in red, with their own legend
            entry (e.g. starts on a saddle's stable manifold).
        note: a line of text at the foot of the figure (e.g. the formulation used).
    """
    cc, rr, bx = _parse_obstacles(obstacles, circles, boxes)
    if isinstance(trajs, Mapping):
        groups = {
            str(k): _common.as_array(v, (2,), f"trajs[{k!r}]").reshape(-1, *np.shape(v)[-2:])
            for k, v in trajs.items()
        }
    else:
        a = _common.as_array(trajs, (2,), "trajs")
        groups = {"": a.reshape(-1, *a.shape[-2:])}

    fig = _common.new_figure(*size)
    ax = fig.add_subplot()
    handles: list[Any] = []
    for c, r in zip(cc, rr, strict=True):
        ax.add_patch(
            Circle(c, r, facecolor=_common.OBSTACLE_COLOR, edgecolor="black", alpha=0.6, lw=0.8)
        )
    for centre, half, angle in bx:
        poly = box_corners(centre, half, angle)
        ax.add_patch(
            Polygon(
                poly,
                closed=True,
                facecolor=_common.OBSTACLE_COLOR,
                edgecolor="black",
                alpha=0.6,
                lw=0.8,
            )
        )
    if len(cc) or bx:
        handles.append(
            Patch(facecolor=_common.OBSTACLE_COLOR, edgecolor="black", alpha=0.6, label="obstacle")
        )

    all_pts = [np.zeros((0, 2))]
    for gi, (name, g) in enumerate(groups.items()):
        B = g.shape[0]
        if name:
            col = [_common.color_for(name, gi, dict(colors) if colors else None)] * B
            handles.insert(gi, Line2D([], [], color=col[0], lw=1.5, label=name))
        else:
            col = colormaps[cmap](np.linspace(0.0, 0.9, B)) if B > 1 else ["#1f77b4"]
        lw = 1.2 if B > 20 else 1.6
        for b in range(B):
            ax.plot(g[b, :, 0], g[b, :, 1], color=col[b], lw=lw, alpha=0.9)
            ax.plot(g[b, -1, 0], g[b, -1, 1], "o", color=col[b], ms=2.5)
        all_pts.append(g.reshape(-1, 2))
    s = (
        np.concatenate([g[:, 0] for g in groups.values()])
        if starts is None
        else _common.as_array(starts, (2,), "starts").reshape(-1, 2)
    )
    ax.plot(
        s[:, 0], s[:, 1], "o", ls="", mfc=_common.START_COLOR, mec="black", ms=5, mew=0.6, zorder=5
    )
    handles.append(
        Line2D([], [], marker="o", ls="", mfc=_common.START_COLOR, mec="black", ms=6, label="start")
    )
    if goal is not None:
        gx = np.asarray(goal, float).reshape(2)
        ax.plot(*gx, marker="*", ms=16, mfc=_common.GOAL_COLOR, mec="black", zorder=6)
        handles.append(
            Line2D(
                [], [], marker="*", ls="", mfc=_common.GOAL_COLOR, mec="black", ms=12, label="goal"
            )
        )
        all_pts.append(gx[None])

    if highlight is not None:
        hp = _common.as_array(highlight[0], (2,), "highlight points").reshape(-1, 2)
        if len(hp):
            ax.plot(hp[:, 0], hp[:, 1], "o", ls="", mfc="none", mec="#d62728", ms=11, mew=1.8)
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="o",
                    ls="",
                    mfc="none",
                    mec="#d62728",
                    ms=9,
                    mew=1.8,
                    label=str(highlight[1]),
                )
            )

    pts = np.concatenate(
        [*all_pts, s, cc - rr[:, None], cc + rr[:, None], *[box_corners(*b) for b in bx]]
    )
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        # A square data window, so equal aspect needs no limit of its own to be dropped
        # (matplotlib warns on stderr when "datalim" overrides fixed limits).
        half = 0.5 * float(np.max(hi - lo)) if np.max(hi - lo) > 0 else 0.5
        mid = (lo + hi) / 2.0
        pad = 0.12 * half
        ax.set_xlim(xlim or (mid[0] - half - pad, mid[0] + half + pad))
        ax.set_ylim(ylim or (mid[1] - half - pad, mid[1] + half + pad))
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"y [{unit}]")
    ax.grid(True, lw=0.4, alpha=0.5)
    # Under the axes, not over the starts (constrained layout makes room for it); the note
    # (e.g. the formulation used) as its title.
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=min(len(handles), 4),
        fontsize=8,
        title=note,
        title_fontsize=8,
    )
    if title:
        ax.set_title(title)
    return _common.save_png(fig, path)
