"""Stacked time series with success thresholds (clearance, margins, distances, angles)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pbds.viz._common import color_for, new_figure, save_png

__all__ = ["plot_series"]

Threshold = float | tuple[float, str]


def _thresholds(spec: Any) -> list[tuple[float, str | None]]:
    if spec is None:
        return []
    if np.isscalar(spec):
        return [(float(spec), None)]
    if isinstance(spec, tuple) and len(spec) == 2 and isinstance(spec[1], str):
        return [(float(spec[0]), spec[1])]
    out: list[tuple[float, str | None]] = []
    for s in spec:
        out += _thresholds(s)
    return out


def plot_series(
    t: Any,
    series: Mapping[str, Any],
    path: str | Path = "series.png",
    *,
    groups: Mapping[str, Sequence[str]] | Sequence[Sequence[str]] | None = None,
    ylabels: Mapping[str, str] | None = None,
    thresholds: Mapping[str, Threshold | Sequence[Threshold]] | None = None,
    events: Mapping[str, float] | None = None,
    logy: Sequence[str] = (),
    title: str | None = None,
    colors: Mapping[str, Any] | None = None,
    width: float = 8.0,
    panel_height: float = 2.0,
) -> Path:
    """Time series in stacked panels sharing the time axis, written as a PNG.

    Args:
        t: (N,) time [s].
        series: label -> (N,) values (NaN gaps are fine, e.g. a distance undefined before
            the grasp).
        groups: which series share a panel: panel name -> labels, or a list of label lists
            (panels named after their first label). Default: one panel per series.
        ylabels: panel name -> y-axis label with units, e.g. ``"clearance [m]"``.
        thresholds: panel name (or series label) -> value, ``(value, text)`` or a list of
            them; drawn as dashed horizontal lines labelled in the legend.
        events: name -> time [s] of vertical dotted markers (e.g. mode switches).
        logy: panel names with a logarithmic y axis.
        title: figure title.

    Returns:
        The path of the PNG (``width`` x ``panel_height * panels`` inches at 150 dpi).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    data = {str(k): np.asarray(v, dtype=float).reshape(-1) for k, v in series.items()}
    for k, v in data.items():
        if len(v) != len(t):
            raise ValueError(f"series {k!r} has {len(v)} samples, t has {len(t)}")
    if groups is None:
        panels = {k: [k] for k in data}
    elif isinstance(groups, Mapping):
        panels = {str(k): list(v) for k, v in groups.items()}
    else:
        panels = {str(g[0]): list(g) for g in groups}
    for name, labels in panels.items():
        for lab in labels:
            if lab not in data:
                raise KeyError(f"panel {name!r} names unknown series {lab!r}")

    n = max(len(panels), 1)
    fig = new_figure(width, panel_height * n + (0.4 if title else 0.0))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    ci = 0
    for ax, (name, labels) in zip(axes, panels.items(), strict=True):
        for lab in labels:
            ax.plot(t, data[lab], lw=1.5, color=color_for(lab, ci, dict(colors or {})), label=lab)
            ci += 1
        specs = _thresholds((thresholds or {}).get(name))
        for lab in labels:
            if lab != name:
                specs += _thresholds((thresholds or {}).get(lab))
        for q, (value, text) in enumerate(specs):
            ax.axhline(
                value,
                color=("black", "#555555", "#999999")[q % 3],
                ls=("--", "-.", ":")[q % 3],
                lw=1.1,
                label=text if text else f"threshold {value:g}",
            )
        for ev_name, ev_t in (events or {}).items():
            ax.axvline(ev_t, color="#7f7f7f", ls=":", lw=1.0)
            if ax is axes[0]:
                ax.annotate(
                    ev_name,
                    (ev_t, 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(2, -2),
                    textcoords="offset points",
                    va="top",
                    fontsize=7,
                    color="#555555",
                )
        if name in logy:
            ax.set_yscale("log")
        ax.set_ylabel((ylabels or {}).get(name, name))
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.legend(loc="best", fontsize=7, framealpha=0.9)
    axes[-1].set_xlabel("time [s]")
    if len(t) > 1:
        axes[-1].set_xlim(t[0], t[-1])
    if title:
        fig.suptitle(title)
    return save_png(fig, path)
