"""Attitude trajectories on SO(3): angle to the goal and body-axis traces."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D

from pbds.viz._common import as_array, new_figure, save_png

__all__ = ["angle_to_goal", "plot_attitude"]

_AXIS_COLORS = ("#d62728", "#2ca02c", "#1f77b4")  # body x, y, z: red, green, blue
_AXIS_NAMES = ("x", "y", "z")


def angle_to_goal(R: Any, R_goal: Any) -> np.ndarray:
    """(N,) geodesic angle in degrees between each R[k] and R_goal.

    Uses atan2(|vee(skew part)|, (tr - 1)/2), accurate near 0 and 180 degrees.
    """
    R = as_array(R, (3, 3), "R").reshape(-1, 3, 3)
    G = as_array(R_goal, (3, 3), "R_goal").reshape(3, 3)
    E = np.einsum("ji,njk->nik", G, R)  # G^T R
    c = (np.trace(E, axis1=1, axis2=2) - 1.0) / 2.0
    w = np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], 1)
    s = np.linalg.norm(w, axis=1) / 2.0
    return np.degrees(np.arctan2(s, c))


def plot_attitude(
    t: Any,
    R: Any,
    R_goal: Any,
    path: str | Path = "so3_attitude.png",
    *,
    title: str | None = None,
    threshold_deg: float | None = None,
    view: tuple[float, float] = (25.0, 35.0),
    size: tuple[float, float] = (11.0, 5.0),
) -> Path:
    """Attitude trajectory figure written as a PNG; returns the path.

    Left: angle to the goal attitude [deg] over time [s]. Right: the tips of the three body
    axes (columns of R) traced on the unit sphere, with their start (dot) and goal (star).

    Args:
        t: (N,) time [s].
        R: (N, 3, 3) rotation matrices (body to world).
        R_goal: (3, 3) goal rotation.
        threshold_deg: optional success threshold, drawn as a dashed line.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    R = as_array(R, (3, 3), "R").reshape(-1, 3, 3)
    G = as_array(R_goal, (3, 3), "R_goal").reshape(3, 3)
    if len(t) != len(R):
        raise ValueError(f"t has {len(t)} samples but R has {len(R)}")
    ang = angle_to_goal(R, G)

    fig = new_figure(*size)
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(t, ang, color="#8e44ad", lw=1.8, label="angle to goal")
    if threshold_deg is not None:
        ax.axhline(
            threshold_deg, color="black", ls="--", lw=1.0, label=f"threshold {threshold_deg:g}°"
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle to goal [deg]")
    ax.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"final angle {ang[-1]:.3g}°", fontsize=10)

    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.computed_zorder = False
    u = np.linspace(0, 2 * np.pi, 37)
    v = np.linspace(0, np.pi, 19)
    ax3.plot_wireframe(
        np.outer(np.cos(u), np.sin(v)),
        np.outer(np.sin(u), np.sin(v)),
        np.outer(np.ones_like(u), np.cos(v)),
        color="#b0b8c0",
        lw=0.3,
        zorder=0,
    )
    handles = []
    for i in range(3):
        tip = R[:, :, i]
        c = _AXIS_COLORS[i]
        ax3.plot(tip[:, 0], tip[:, 1], tip[:, 2], color=c, lw=1.8, zorder=2)
        ax3.scatter(*tip[0], color=c, s=30, edgecolors="black", depthshade=False, zorder=3)
        ax3.scatter(
            *G[:, i], color=c, s=120, marker="*", edgecolors="black", depthshade=False, zorder=3
        )
        handles.append(Line2D([], [], color=c, lw=1.8, label=f"body {_AXIS_NAMES[i]} axis"))
    handles += [
        Line2D([], [], marker="o", ls="", mfc="white", mec="black", label="start"),
        Line2D([], [], marker="*", ls="", mfc="white", mec="black", ms=11, label="goal"),
    ]
    ax3.set_xlim(-1, 1)
    ax3.set_ylim(-1, 1)
    ax3.set_zlim(-1, 1)
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x [–]")
    ax3.set_ylabel("y [–]")
    ax3.set_zlabel("z [–]")
    ax3.set_xticks([-1, 0, 1])
    ax3.set_yticks([-1, 0, 1])
    ax3.set_zticks([-1, 0, 1])
    ax3.view_init(*view)
    ax3.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    ax3.set_title("body-axis tips on the unit sphere", fontsize=10)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)
