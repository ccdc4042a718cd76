"""Figures of the baseline comparisons (matplotlib, Agg backend, PNG).

- ``consistency_figure(result, path)``: one panel of Fig. 5a/b (sphere, start, goal, the
  three chart schemes: red south, blue north, purple switching).
- ``consistency_figures(out_dir, results)``: Fig. 5a (PBDS) and 5b (RMPflow) side by side in
  one figure, as in the paper.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pbds.viz._style import SCHEME_COLORS

__all__ = ["SCHEME_COLOURS", "SCHEME_LABELS", "consistency_figure", "consistency_figures"]

SCHEME_COLOURS = {k: SCHEME_COLORS[k] for k in ("south", "north", "switch")}
SCHEME_LABELS = {
    "south": "south-pole chart",
    "north": "north-pole chart",
    "switch": "switching by hemisphere",
}
# Widths decrease and the last curve is dashed (plot_sphere_panels), so coinciding curves
# stay visible.
_LINESTYLES = {SCHEME_LABELS["switch"]: "--"}


def _curves(result: dict[str, Any]) -> dict[str, Any]:
    return {SCHEME_LABELS.get(s, s): traj.x for s, traj in result["trajectories"].items()}


def _colors() -> dict[str, str]:
    return {SCHEME_LABELS[s]: c for s, c in SCHEME_COLOURS.items()}


def _panel_title(result: dict[str, Any]) -> str:
    n = len(next(iter(result["trajectories"].values())).x)
    return (
        f"{result['framework']}: summed chart-to-chart distance "
        f"{result['summed_distance']:.3g}\n({n} samples, worst distance to goal "
        f"{max(result['final_error'].values()):.1e})"
    )


def _note(results: list[dict[str, Any]]) -> str | None:
    from pbds import paper

    names = {r.get("formulation", "default") for r in results}
    if len(names) != 1:
        return None
    return paper.resolve(names.pop()).label


def consistency_figure(result: dict[str, Any], path: str | Path) -> Path:
    """Plot one ``pbds.baselines.consistency`` result to ``path`` (PNG)."""
    from pbds.viz.sphere import plot_sphere_trajectories

    return plot_sphere_trajectories(
        _curves(result),
        result["start"],
        result["goal"],
        colors=_colors(),
        title=_panel_title(result),
        path=path,
        linestyles=_LINESTYLES,
        note=_note([result]),
    )


def consistency_figures(
    out_dir: str | Path = ".", results: dict[str, Any] | None = None
) -> dict[str, Path]:
    """Write ``fig5ab_consistency.png``: Fig. 5a (PBDS) and 5b (RMPflow) as one panel.

    ``results`` maps "pbds"/"rmpflow" to precomputed ``consistency`` results (else run here,
    in the library's default formulation). Returns ``{"fig5ab": path}``.
    """
    from pbds.baselines.geometric import consistency
    from pbds.viz.sphere import plot_sphere_panels

    results = dict(results or {})
    res = [results.get(k) or consistency(k) for k in ("pbds", "rmpflow")]
    labels = ("(a) ", "(b) ")
    path = plot_sphere_panels(
        [(lab + _panel_title(r), _curves(r)) for lab, r in zip(labels, res, strict=True)],
        res[0]["start"],
        res[0]["goal"],
        path=Path(out_dir) / "fig5ab_consistency.png",
        title="Geometric consistency on S$^2$: one policy, three chart schemes",
        note=_note(res),
        colors=_colors(),
        linestyles=_LINESTYLES,
    )
    return {"fig5ab": path}
