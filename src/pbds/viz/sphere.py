"""Trajectories on the unit sphere S^2 (the paper's Fig. 5).

matplotlib has no depth buffer, so the scene is drawn in three layers seen from a fixed
camera: what lies behind the sphere (faint), a translucent sphere, and what lies in front.
The camera sees the start and the goal (for antipodal ones, as in Fig. 5, from the side:
both on the silhouette, see ``pbds.viz._geom.view_direction``); the 3D axes are not drawn
(the unit sphere is its own scale), so nothing collides with the titles.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import BoundaryNorm
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pbds.files import atomic_path
from pbds.viz import _common
from pbds.viz._geom import cap as _cap
from pbds.viz._geom import cap_boundary, direction_angles, start_direction_angles, view_direction
from pbds.viz._geom import cap_grid as _cap_grid
from pbds.viz._geom import unit as _unit

__all__ = [
    "cap_boundary",
    "plot_sphere_fan",
    "plot_sphere_fans",
    "plot_sphere_panels",
    "plot_sphere_trajectories",
    "start_direction_angles",
]

Obstacles = Sequence[tuple[Any, float]] | None

_BACK_ALPHA = 0.22
_Z_BACK, _Z_SPHERE, _Z_FRONT, _Z_MARK = 1, 2, 3, 4
_SILHOUETTE = -0.05  # markers this far behind the silhouette (x . eye) are drawn in front
_ZOOM = 1.3  # the sphere fills the axes (no axis box around it)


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
    front = x @ eye >= _SILHOUETTE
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
                color=_common.OBSTACLE_COLOR,
                alpha=0.55 if facing else 0.25,
                linewidth=0,
                shade=False,
                zorder=_Z_FRONT if facing else _Z_BACK,
            )
            ring = cap_boundary(centre, radius)
            if ring is not None:
                _polyline(ax, 1.003 * ring, eye, color="black", linewidth=0.9)
        handles.append(
            Patch(facecolor=_common.OBSTACLE_COLOR, alpha=0.55, label="obstacle (ball ∩ S²)")
        )

    _point(ax, start, eye, s=60, color=_common.START_COLOR, marker="o")
    _point(ax, goal, eye, s=140, color=_common.GOAL_COLOR, marker="*")
    handles += [
        Line2D(
            [], [], marker="o", ls="", mfc=_common.START_COLOR, mec="black", ms=7, label="start"
        ),
        Line2D([], [], marker="*", ls="", mfc=_common.GOAL_COLOR, mec="black", ms=11, label="goal"),
    ]
    _frame(ax, elev, azim)
    return handles


def _frame(ax, elev: float, azim: float) -> None:
    """The unit cube filling the axes, no axis drawn, seen from (elev, azim)."""
    ax.set_xlim(-1.0, 1.0)
    ax.set_ylim(-1.0, 1.0)
    ax.set_zlim(-1.0, 1.0)
    ax.set_box_aspect((1, 1, 1), zoom=_ZOOM)
    ax.set_axis_off()
    ax.view_init(elev=elev, azim=azim)


def _resolve_view(view, start, goal, extra: list[np.ndarray]):
    if view is not None:
        elev, azim = float(view[0]), float(view[1])
    else:
        elev, azim = direction_angles(view_direction(start, goal, extra))
    return elev, azim, _eye(elev, azim)


def _note(fig, note: str | None) -> None:
    """A one-line note at the foot of the figure (e.g. the formulation used)."""
    if note:
        fig.supxlabel(note, fontsize=8, color="#333333")  # constrained layout makes room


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
    note: str | None = None,
) -> Path:
    """Named trajectories on S^2 (one panel of Fig. 5a/5b) written as a PNG; returns the path.

    Args:
        trajs: name -> (N, 3) points on the unit sphere. Names ``"south"``, ``"north"`` and
            ``"switch"`` get the paper's colours (red, blue, purple); others cycle.
        start, goal: (3,) points, drawn as a cyan dot and a green star.
        obstacles: list of ``(centre (3,), radius)`` balls of R^3, drawn as the caps they cut
            out of the sphere, with their boundary circles.
        colors: name -> matplotlib colour, overriding the defaults.
        title: axes title.
        path: output PNG (``size * 150`` pixels).
        view: ``(elevation, azimuth)`` in degrees; default: see ``view_direction``.
        linestyles: name -> line style (e.g. ``"--"`` so coinciding curves stay visible).
        note: a line of text at the foot of the figure.
    """
    return plot_sphere_panels(
        [(title or "", trajs)],
        start,
        goal,
        obstacles,
        path,
        colors=colors,
        view=view,
        linestyles=linestyles,
        size=size,
        note=note,
    )


def plot_sphere_panels(
    panels: Sequence[tuple[str, Mapping[str, Any]]],
    start: Any,
    goal: Any,
    obstacles: Obstacles = None,
    path: str | Path = "sphere_panels.png",
    *,
    title: str | None = None,
    note: str | None = None,
    colors: Mapping[str, Any] | None = None,
    view: tuple[float, float] | None = None,
    linestyles: Mapping[str, str] | None = None,
    size: tuple[float, float] | None = None,
) -> Path:
    """Side-by-side panels of named trajectories on S^2 (Fig. 5a and 5b as one figure).

    ``panels``: ``(panel title, {name: (N, 3)})`` per panel, drawn left to right from one
    camera, with one legend under them. ``size`` defaults to 5.5 x 6 inches per panel.
    Other arguments as in :func:`plot_sphere_trajectories`.
    """
    panels = list(panels)
    if not panels:
        raise ValueError("panels: need at least one panel")
    curves = [
        (
            str(t),
            {
                str(k): _common.as_array(v, (3,), f"trajs[{k!r}]").reshape(-1, 3)
                for k, v in c.items()
            },
        )
        for t, c in panels
    ]
    extra = [c.mean(axis=0) for _, cs in curves for c in cs.values() if len(c)]
    elev, azim, eye = _resolve_view(view, start, goal, extra)
    one = len(curves) == 1
    fig = _common.new_figure(*(size or (5.5 * len(curves), 6.0)))
    handles: list[Any] = []
    for j, (ptitle, cs) in enumerate(curves):
        ax = fig.add_subplot(1, len(curves), j + 1, projection="3d")
        base = _draw_base(ax, start, goal, obstacles, eye, elev, azim)
        lines = []
        n = len(cs)
        for i, (name, c) in enumerate(cs.items()):
            color = _common.color_for(name, i, dict(colors) if colors else None)
            ls = (linestyles or {}).get(name, "-")
            # Later curves thinner so identical trajectories (PBDS: all charts agree) still
            # show every colour.
            lw = 2.6 - 1.2 * i / max(n - 1, 1)
            lf, _ = _polyline(ax, c, eye, color=color, linewidth=lw, linestyle=ls, label=name)
            lines.append(lf)
        if ptitle:
            ax.set_title(ptitle, fontsize=10)
        if one:
            ax.legend(handles=lines + base, loc="upper left", fontsize=8, framealpha=0.9)
        elif j == 0:
            handles = lines + base
    if handles:  # one legend under the panels, the note as its title
        fig.legend(
            handles=handles,
            loc="outside lower center",
            ncol=len(handles),
            fontsize=8,
            title=note,
            title_fontsize=8,
        )
    else:
        _note(fig, note)
    if title:
        fig.suptitle(title, fontsize=11)
    return _common.save_png(fig, path)


def _fan_colors(x: np.ndarray, cmap: str) -> tuple[np.ndarray, ScalarMappable]:
    """Colours by initial direction, one flat band per trajectory in the colour bar (the
    bar shows exactly the colours drawn, and a GIF palette holds them without dithering)."""
    B = x.shape[0]
    cm = colormaps[cmap]
    norm = BoundaryNorm(np.linspace(0.0, 360.0, B + 1), cm.N)
    return cm(norm(start_direction_angles(x))), ScalarMappable(norm=norm, cmap=cm)


def _fan_axes(fig, spec, start, goal, obstacles, eye, elev, azim, sm, title, legend=True):
    ax = fig.add_subplot(*spec, projection="3d")
    handles = _draw_base(ax, start, goal, obstacles, eye, elev, azim)
    if legend:
        ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _colorbar(fig, axes, sm) -> None:
    cb = fig.colorbar(sm, ax=axes, shrink=0.6, pad=0.04)
    cb.set_label("initial direction [deg]")
    cb.set_ticks([0, 90, 180, 270, 360])


def plot_sphere_fan(
    trajs: Any,
    start: Any,
    goal: Any,
    obstacles: Obstacles = None,
    path_png: str | Path = "sphere_fan.png",
    path_gif: str | Path | None = None,
    *,
    title: str | None = None,
    note: str | None = None,
    view: tuple[float, float] | None = None,
    cmap: str = "hsv",
    n_frames: int = 48,
    fps: int = 12,
    times: Any = None,
    both_sides: bool | None = None,
) -> tuple[Path, Path | None]:
    """Many trajectories from one start (Fig. 5c), coloured by initial direction.

    Writes the PNG and, if ``path_gif`` is given, an animated GIF of the trajectories
    growing in time (at most 60 frames, stamped with the time). Returns both paths.

    Args:
        trajs: (B, N, 3) trajectories on the unit sphere.
        start, goal, obstacles: as in :func:`plot_sphere_trajectories`.
        note: a line of text at the foot of the figure (e.g. the formulation used).
        cmap: cyclic colormap for the initial direction angle.
        times: (N,) sample times [s] for the GIF's stamp (default: the sample index).
        both_sides: two views, from the start's side and from the goal's, since no single
            view shows both when they are (nearly) antipodal, as in Fig. 5 (default then).
            PNG 1650 x 825 px and GIF 825 x 412 px with both sides, else 900 x 900 and
            450 x 450.
    """
    x = _common.as_array(trajs, (3,), "trajs")
    if x.ndim != 3:
        raise ValueError(f"trajs: expected shape (B, N, 3), got {x.shape}")
    B, N, _ = x.shape
    t = None if times is None else np.asarray(times, dtype=float).reshape(-1)
    if t is not None and len(t) != N:
        raise ValueError(f"times: {len(t)} samples for trajectories of {N}")
    cols, sm = _fan_colors(x, cmap)
    samples = list(x.reshape(-1, 3)[:: max(1, N // 4)])
    if both_sides is None:
        both_sides = (
            view is None
            and float(_unit(np.asarray(start, float)) @ _unit(np.asarray(goal, float))) < -0.9
        )
    views = [_resolve_view(view, start, goal, samples)]
    if both_sides:
        views.append(_resolve_view(None, goal, start, samples))
    head = title or f"{B} trajectories, coloured by initial direction"
    titles = ["seen from the start's side", "seen from the goal's side"] if both_sides else [None]

    def build():
        fig = _common.new_figure(11.0, 5.5) if both_sides else _common.new_figure(6.0, 6.0)
        axes = [
            _fan_axes(
                fig,
                (1, len(views), j + 1),
                start,
                goal,
                obstacles,
                eye,
                elev,
                azim,
                sm,
                titles[j] if both_sides else head,
                j == 0,
            )
            for j, (elev, azim, eye) in enumerate(views)
        ]
        _colorbar(fig, axes, sm)
        if both_sides:
            fig.suptitle(head, fontsize=11)
        _note(fig, note)
        return fig, axes

    fig, axes = build()
    for ax, (_, _, eye) in zip(axes, views, strict=True):
        for b in range(B):
            _polyline(ax, x[b], eye, color=cols[b], linewidth=1.0)
    png = _common.save_png(fig, path_png)

    gif = None
    if path_gif is not None:
        still, still_axes = build()
        gif = _fan_gif(
            still, still_axes, views, x, cols, t, Path(path_gif), n_frames, fps, start, goal
        )
    return png, gif


def _fan_gif(
    still, still_axes, views, x, cols, t, path: Path, n_frames: int, fps: int, start, goal
) -> Path:
    """The growing trajectories drawn over a still of the static picture (sphere, caps,
    legend, colour bar, titles): a frame then redraws only lines and dots, several times
    cheaper than redrawing the sphere's surfaces. Lines behind the sphere are drawn faint
    over the still instead of under its translucent surface. One palette for all frames
    holds the trajectories' colours exactly (an adaptive palette per frame spends its 256
    entries on the sphere's shading and bands the colour bar)."""
    from PIL import Image

    B, N, _ = x.shape
    still.canvas.draw()
    image = np.asarray(still.canvas.buffer_rgba()).copy()
    rects = [ax.get_position().bounds for ax in still_axes]
    fig = _common.new_figure(*still.get_size_inches(), layout=None)
    fig.set_dpi(75)
    bg = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    bg.imshow(image, aspect="auto", interpolation="antialiased")
    bg.set_axis_off()
    axes = []
    for rect, (elev, azim, eye) in zip(rects, views, strict=True):
        ax = fig.add_axes(rect, projection="3d")
        ax.patch.set_visible(False)
        ax.computed_zorder = False
        _frame(ax, elev, azim)
        _point(ax, start, eye, s=60, color=_common.START_COLOR, marker="o")
        _point(ax, goal, eye, s=140, color=_common.GOAL_COLOR, marker="*")
        axes.append(ax)
    lines = [
        [_polyline(ax, x[b, :1], eye, color=cols[b], linewidth=1.0) for b in range(B)]
        for ax, (_, _, eye) in zip(axes, views, strict=True)
    ]
    heads: list[Any] = [None] * len(axes)
    stamp = fig.text(0.02, 0.95, "", fontsize=11, family="monospace")
    frames = []
    for k in np.unique(np.linspace(1, N, int(np.clip(n_frames, 2, 60))).round().astype(int)):
        p = x[:, k - 1]
        for j, (ax, (_, _, eye)) in enumerate(zip(axes, views, strict=True)):
            for b in range(B):
                f, bk = _split(x[b, :k], eye)
                lines[j][b][0].set_data_3d(f[:, 0], f[:, 1], f[:, 2])
                lines[j][b][1].set_data_3d(bk[:, 0], bk[:, 1], bk[:, 2])
            for h in heads[j] or ():
                h.remove()
            front = p @ eye >= 0.0
            heads[j] = [
                ax.scatter(*p[m].T, s=8, c=cols[m], alpha=a, depthshade=False, zorder=z)
                for m, a, z in ((front, 1.0, _Z_MARK), (~front, _BACK_ALPHA, _Z_BACK))
            ]
        stamp.set_text(f"t = {t[k - 1]:5.2f} s" if t is not None else f"sample {k}/{N}")
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    exact = np.unique(np.round(np.asarray(cols)[:, :3] * 255).astype(np.uint8), axis=0)
    rest = Image.fromarray(frames[-1]).quantize(colors=255 - len(exact))
    palette = np.concatenate(
        [exact, np.asarray(rest.getpalette()[: 3 * (255 - len(exact))], np.uint8).reshape(-1, 3)]
    )
    holder = Image.new("P", (1, 1))
    holder.putpalette(palette.reshape(-1).tolist())
    images = [Image.fromarray(f).quantize(palette=holder, dither=Image.Dither.NONE) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=round(1000 / fps),
            loop=0,
        )
    return path


def plot_sphere_fans(
    fans: Mapping[str, Any],
    start: Any,
    goal: Any,
    obstacles: Obstacles = None,
    path: str | Path = "sphere_fans.png",
    *,
    title: str | None = None,
    note: str | None = None,
    view: tuple[float, float] | None = None,
    cmap: str = "hsv",
) -> Path:
    """Fans of trajectories side by side from one camera (e.g. Fig. 5c under two
    formulations): ``fans`` maps a panel title to (B, N, 3); colours by initial direction
    as in :func:`plot_sphere_fan`. 5 x 5.5 inches per panel, one colour bar."""
    xs = {str(k): _common.as_array(v, (3,), f"fans[{k!r}]") for k, v in fans.items()}
    if not xs or any(v.ndim != 3 for v in xs.values()):
        raise ValueError("fans: need at least one (B, N, 3) array per panel")
    first = next(iter(xs.values()))
    N = first.shape[1]
    elev, azim, eye = _resolve_view(
        view, start, goal, list(first.reshape(-1, 3)[:: max(1, N // 4)])
    )
    fig = _common.new_figure(5.0 * len(xs) + 0.8, 5.5)
    axes = []
    sm = None
    for j, (ptitle, x) in enumerate(xs.items()):
        cols, sm = _fan_colors(x, cmap)
        ax = _fan_axes(
            fig, (1, len(xs), j + 1), start, goal, obstacles, eye, elev, azim, sm, ptitle, j == 0
        )
        for b in range(x.shape[0]):
            _polyline(ax, x[b], eye, color=cols[b], linewidth=1.0)
        axes.append(ax)
    _colorbar(fig, axes, sm)
    if title:
        fig.suptitle(title, fontsize=11)
    _note(fig, note)
    return _common.save_png(fig, path)
