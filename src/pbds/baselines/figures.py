"""Figures of the baseline comparisons (matplotlib, Agg backend, PNG).

- ``consistency_figure(result, path)``: one panel of Fig. 5a/b (sphere, start, goal, the
  three chart schemes: red south, blue north, purple switching).
- ``consistency_figures(out_dir)``: runs PBDS and RMPflow and writes both panels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pbds.files import atomic_path

__all__ = ["SCHEME_COLOURS", "consistency_figure", "consistency_figures"]

SCHEME_COLOURS = {"south": "tab:red", "north": "tab:blue", "switch": "tab:purple"}
SCHEME_LABELS = {
    "south": "south-pole chart",
    "north": "north-pole chart",
    "switch": "switching by hemisphere",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def consistency_figure(
    result: dict[str, Any], path: str | Path, elev: float = 20.0, azim: float = -35.0
) -> Path:
    """Plot one ``pbds.baselines.consistency`` result to ``path`` (PNG)."""
    plt = _pyplot()
    path = Path(path)
    fig = plt.figure(figsize=(6.4, 6.4), dpi=120)
    ax = fig.add_subplot(projection="3d")
    u, v = np.mgrid[0 : 2 * np.pi : 60j, 0 : np.pi : 30j]
    ax.plot_surface(
        np.cos(u) * np.sin(v),
        np.sin(u) * np.sin(v),
        np.cos(v),
        color="0.85",
        alpha=0.25,
        linewidth=0,
        shade=False,
    )
    ax.plot_wireframe(
        np.cos(u) * np.sin(v),
        np.sin(u) * np.sin(v),
        np.cos(v),
        color="0.6",
        linewidth=0.2,
        rstride=5,
        cstride=5,
    )
    # Widths decrease and the last curve is dashed, so coinciding curves stay visible.
    styles = [(4.5, "-", 0.55), (2.6, "-", 0.85), (1.2, "--", 1.0)]
    for i, (scheme, traj) in enumerate(result["trajectories"].items()):
        x = np.asarray(traj.x)
        lw, ls, alpha = styles[min(i, len(styles) - 1)]
        ax.plot(
            x[:, 0],
            x[:, 1],
            x[:, 2],
            color=SCHEME_COLOURS.get(scheme, "k"),
            lw=lw,
            ls=ls,
            alpha=alpha,
            label=SCHEME_LABELS.get(scheme, scheme),
        )
    s, g = np.asarray(result["start"]), np.asarray(result["goal"])
    ax.scatter(*s, color="tab:blue", s=50, depthshade=False, label="start", edgecolor="k")
    ax.scatter(*g, color="tab:green", s=50, depthshade=False, label="goal", edgecolor="k")
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(-1, 1)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.view_init(elev=elev, azim=azim)
    ax.set_title(
        f"{result['framework']}: geometric consistency on $S^2$\n"
        f"summed pairwise distance {result['summed_distance']:.3g} "
        f"({len(next(iter(result['trajectories'].values())))} samples)",
        fontsize=10,
    )
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def consistency_figures(
    out_dir: str | Path = ".", results: dict[str, Any] | None = None
) -> dict[str, Path]:
    """Write ``consistency_pbds.png`` and ``consistency_rmpflow.png`` (Fig. 5a and 5b).

    ``results`` maps "pbds"/"rmpflow" to precomputed ``consistency`` results (else run here).
    """
    from pbds.baselines.geometric import consistency

    out = Path(out_dir)
    results = dict(results or {})
    paths = {}
    for key in ("pbds", "rmpflow"):
        res = results.get(key) or consistency(key)
        paths[key] = consistency_figure(res, out / f"consistency_{key}.png")
    return paths
