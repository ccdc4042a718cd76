"""Trajectories on the unit sphere S^2 (the paper's Fig. 5).

matplotlib has no depth buffer, so the scene is drawn in three layers seen from a fixed
camera: what lies behind the sphere (faint), a translucent sphere, and what lies in front.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pbds.files import atomic_path
from pbds.viz._common import (
    GOAL_COLOR,
    OBSTACLE_COLOR,
    START_COLOR,
    as_array,
    color_for,
    new_figure,
    save_png,
)
from pbds.viz._geom import cap as _cap
from pbds.viz._geom import cap_boundary, start_direction_angles
from pbds.viz._geom import cap_grid as _cap_grid
from pbds.viz._geom import unit as _unit
from pbds.viz._geom import view_angles as _auto_view

__all__ = [
    "cap_boundary",
    "plot_sphere_fan",
    "plot_sphere_trajectories",
    "start_direction_angles",
]

Obstacles = Sequence[tuple[Any, float]] | None

_BACK_ALPHA = 0.22
_Z_BACK, _Z_SPHERE, _Z_FRONT, _Z_MARK = 1, 2, 3, 4


# ---------------------------------------------------------------------------------------------
# drawing
# ---------------------------------------------------------------------------------------------
def _eye(elev: float, azim: float) -> np.ndarray:
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _split(p: np.ndarray, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the polyline with the hidden (resp. visible) samples replaced by NaN.

    Each part keeps one sample past its ends so the two parts join at the horizon.
    """
    front = p @ eye >= 0.0
    grow_f = front | np.r_[front[1:], False] | np.r_[False, front[:-1]]
    grow_b = ~front | np.r_[~front[1:], False] | np.r_[False, ~front[:-1]]
    f, b = p.copy(), p.copy()
    f[~grow_f] = np.nan
    b[~grow_b] = np.nan
    return f, b


def _polyline(ax, p, eye, **kw) -> tuple[Any, Any]:
    f, b = _split(np.asarray(p, float), eye)
    (lf,) = ax.plot(f[:, 0], f[:, 1], f[:, 2], zorder=_Z_FRONT, **kw)
    kb = dict(kw)
    kb.pop("label", None)
    kb["alpha"] = _BACK_ALPHA * kw.get("alpha", 1.0)
    (lb,) = ax.plot(b[:, 0], b[:, 1], b[:, 2], zorder=_Z_BACK, **kb)
    return lf, lb


def _point(ax, x, eye, **kw) -> None:
    x = _unit(np.asarray(x, float).reshape(3))
    front = x @ eye >= 0
    ax.scatter(
        [x[0]],
        [x[1]],
        [x[2]],
        zorder=_Z_MARK if front else _Z_BACK,
        alpha=1.0 if front else 0.5,
        depthshade=False,
        edgecolors="black",
        linewidths=0.8,
        **kw,
    )


def _draw_base(ax, start, goal, obstacles: Obstacles, eye: np.ndarray, elev: float, azim: float):
    """Sphere, grid, obstacle caps, start and goal on a 3D axes; returns legend handles."""
    ax.computed_zorder = False
    u = np.linspace(0, 2 * np.pi, 61)
    v = np.linspace(0, np.pi, 31)
    xs = np.outer(np.cos(u), np.sin(v))
    ys = np.outer(np.sin(u), np.sin(v))
    zs = np.outer(np.ones_like(u), np.cos(v))
    ax.plot_surface(
        xs, ys, zs, color="#dfe6ee", alpha=0.55, linewidth=0, shade=True, zorder=_Z_SPHERE
    )
    grid = dict(color="#9aa5b1", linewidth=0.4)
    t = np.linspace(0, 2 * np.pi, 121)
    for lat in np.radians([-60, -30, 0, 30, 60]):
        ring = np.stack(
            [np.cos(lat) * np.cos(t), np.cos(lat) * np.sin(t), np.full_like(t, np.sin(lat))], 1
        )
        _polyline(ax, ring, eye, **grid)
    for lon in np.radians(np.arange(0, 180, 30)):
        ring = np.stack([np.cos(lon) * np.cos(t), np.sin(lon) * np.cos(t), np.sin(t)], 1)
        _polyline(ax, ring, eye, **grid)

    handles: list[Any] = []
    if obstacles:
        for centre, radius in obstacles:
            cap = _cap(centre, radius)
            if cap is None:
                continue
            axis, alpha = cap
            facing = axis @ eye > 0
            p = 1.003 * _cap_grid(axis, min(alpha, np.pi), 12, 48)
            X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
            ax.plot_surface(
                X,
                Y,
                Z,
                color=OBSTACLE_COLOR,
                alpha=0.55 if facing else 0.25,
                linewidth=0,
                shade=False,
                zorder=_Z_FRONT if facing else _Z_BACK,
            )
            ring = cap_boundary(centre, radius)
            if ring is not None:
                _polyline(ax, 1.003 * ring, eye, color="black", linewidth=0.9)
        handles.append(Patch(facecolor=OBSTACLE_COLOR, alpha=0.55, label="obstacle (ball ∩ S²)"))

    _point(ax, start, eye, s=60, color=START_COLOR, marker="o")
    _point(ax, goal, eye, s=140, color=GOAL_COLOR, marker="*")
    handles += [
        Line2D([], [], marker="o", ls="", mfc=START_COLOR, mec="black", ms=7, label="start"),
        Line2D([], [], marker="*", ls="", mfc=GOAL_COLOR, mec="black", ms=11, label="goal"),
    ]
    ax.set_xlim(-1.0, 1.0)
    ax.set_ylim(-1.0, 1.0)
    ax.set_zlim(-1.0, 1.0)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [–]")
    ax.set_ylabel("y [–]")
    ax.set_zlabel("z [–]")
    ax.set_xticks([-1, 0, 1])
    ax.set_yticks([-1, 0, 1])
    ax.set_zticks([-1, 0, 1])
    ax.view_init(elev=elev, azim=azim)
    return handles


def _resolve_view(view, start, goal, extra: list[np.ndarray]):
    if view is not None:
        elev, azim = float(view[0]), float(view[1])
    else:
        elev, azim = _auto_view([np.asarray(start, float), np.asarray(goal, float), *extra])
    return elev, azim, _eye(elev, azim)


# ---------------------------------------------------------------------------------------------
# public figures
# ---------------------------------------------------------------------------------------------
def plot_sphere_trajectories(
    trajs: Mapping[str, Any],
    start: Any,
    goal: Any,
    obstacles: Obstacles = None,
    colors: Mapping[str, Any] | None = None,
    title: str | None = None,
    path: str | Path = "sphere_trajectories.png",
    *,
    view: tuple[float, float] | None = None,
    linestyles: Mapping[str, str] | None = None,
    size: tuple[float, float] = (6.0, 6.0),
) -> Path:
    """Named trajectories on S^2 (Fig. 5a/5b) written as a PNG; returns the path.

    Args:
        trajs: name -> (N, 3) points on the unit sphere. Names ``"south"``, ``"north"`` and
            ``"switch"`` get the paper's colours (red, blue, purple); others cycle.
        start, goal: (3,) points, drawn as a cyan dot and a green star.
        obstacles: list of ``(centre (3,), radius)`` balls of R^3, drawn as the caps they cut
            out of the sphere, with their boundary circles.
        colors: name -> matplotlib colour, overriding the defaults.
        title: axes title.
        path: output PNG (``size * 150`` pixels).
        view: ``(elevation, azimuth)`` in degrees; default looks at the start/goal midpoint.
        linestyles: name -> line style (e.g. ``"--"`` so coinciding curves stay visible).
    """
    curves = {str(k): as_array(v, (3,), f"trajs[{k!r}]").reshape(-1, 3) for k, v in trajs.items()}
    extra = [c.mean(axis=0) for c in curves.values() if len(c)]
    elev, azim, eye = _resolve_view(view, start, goal, extra)
    fig = new_figure(*size)
    ax = fig.add_subplot(projection="3d")
    handles = _draw_base(ax, start, goal, obstacles, eye, elev, azim)
    n = len(curves)
    for i, (name, c) in enumerate(curves.items()):
        color = color_for(name, i, dict(colors) if colors else None)
        ls = (linestyles or {}).get(name, "-")
        # Later curves slightly thinner so identical trajectories (PBDS: all charts agree)
        # still show every colour.
        lw = 2.6 - 1.2 * i / max(n - 1, 1)
        lf, _ = _polyline(ax, c, eye, color=color, linewidth=lw, linestyle=ls, label=name)
        handles.insert(i, lf)
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
    if title:
        ax.set_title(title)
    return save_png(fig, path)


def plot_sphere_fan(
    trajs: Any,
    start: Any,
    goal: Any,
    obstacles: Obstacles = None,
    path_png: str | Path = "sphere_fan.png",
    path_gif: str | Path | None = None,
    *,
    title: str | None = None,
    view: tuple[float, float] | None = None,
    cmap: str = "hsv",
    n_frames: int = 48,
    fps: int = 12,
) -> tuple[Path, Path | None]:
    """Many trajectories from one start (Fig. 5c), coloured by initial direction.

    Writes the PNG (900 x 900 px) and, if ``path_gif`` is given, an animated GIF of the
    trajectories growing in time (at most 60 frames, 450 x 450 px). Returns both paths.

    Args:
        trajs: (B, N, 3) trajectories on the unit sphere.
        start, goal, obstacles: as in :func:`plot_sphere_trajectories`.
        cmap: cyclic colormap for the initial direction angle.
    """
    x = as_array(trajs, (3,), "trajs")
    if x.ndim != 3:
        raise ValueError(f"trajs: expected shape (B, N, 3), got {x.shape}")
    B, N, _ = x.shape
    ang = start_direction_angles(x)
    cm = colormaps[cmap]
    norm = Normalize(0.0, 360.0)
    cols = cm(norm(ang))
    elev, azim, eye = _resolve_view(view, start, goal, [x[:, -1].mean(axis=0)])
    head = title or f"{B} trajectories, coloured by initial direction"

    def build(size: float):
        fig = new_figure(size, size)
        ax = fig.add_subplot(projection="3d")
        handles = _draw_base(ax, start, goal, obstacles, eye, elev, azim)
        ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
        sm = ScalarMappable(norm=norm, cmap=cm)
        cb = fig.colorbar(sm, ax=ax, shrink=0.6, pad=0.08)
        cb.set_label("initial direction [deg]")
        cb.set_ticks([0, 90, 180, 270, 360])
        ax.set_title(head, fontsize=10)
        return fig, ax

    fig, ax = build(6.0)
    for b in range(B):
        _polyline(ax, x[b], eye, color=cols[b], linewidth=1.0)
    png = save_png(fig, path_png)

    gif = None
    if path_gif is not None:
        from matplotlib.animation import PillowWriter

        n_frames = int(np.clip(n_frames, 2, 60))
        fig, ax = build(6.0)
        lines = [_polyline(ax, x[b, :1], eye, color=cols[b], linewidth=1.0) for b in range(B)]
        heads = ax.scatter(
            x[:, 0, 0], x[:, 0, 1], x[:, 0, 2], s=8, c=cols, depthshade=False, zorder=_Z_MARK
        )
        ends = np.unique(np.linspace(1, N, n_frames).round().astype(int))
        gif = Path(path_gif)
        writer = PillowWriter(fps=fps)
        with atomic_path(gif) as tmp, writer.saving(fig, str(tmp), dpi=75):
            for k in ends:
                for b in range(B):
                    f, bk = _split(x[b, :k], eye)
                    lines[b][0].set_data_3d(f[:, 0], f[:, 1], f[:, 2])
                    lines[b][1].set_data_3d(bk[:, 0], bk[:, 1], bk[:, 2])
                p = x[:, k - 1]
                heads.remove()
                heads = ax.scatter(
                    p[:, 0], p[:, 1], p[:, 2], s=8, c=cols, depthshade=False, zorder=_Z_MARK
                )
                writer.grab_frame()
    return png, gif
