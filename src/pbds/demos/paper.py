"""The paper's figures regenerated: ``consistency`` (Fig. 5a/5b), ``sphere`` (Fig. 5c),
``planar`` (the 2-D examples from a grid of starts) and ``so3`` (attitude attractor).

The first three run in the paper's formulation by default (``pbds.paper.PAPER``: eq. 13's
weight, exact distances) and write that into each figure; ``formulation="default"`` gives
the library's engineering defaults instead. The sphere demo also draws Fig. 5c under both,
side by side (``sphere_paper_vs_default.png``).

Each ``run_*`` writes into ``out_dir`` and returns a summary dict with the paths written
(``files``) and the figures measured (``rows``: (name, value) pairs for a table).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, paper, progress, tasks
from pbds.files import atomic_path
from pbds.manifolds import so3_exp

__all__ = [
    "GOAL",
    "PLANAR_BOXES",
    "PLANAR_CIRCLES",
    "START",
    "format_table",
    "obstacles_5c",
    "planar_policy",
    "run_consistency",
    "run_planar",
    "run_so3",
    "run_sphere",
    "saddle_starts",
    "sphere_policy",
]

GOAL = paper.FIG5_GOAL
START = paper.FIG5_START
FIG5C_DURATION, FIG5C_DT = 18.0, 0.05
obstacles_5c = paper.fig5c_obstacles


def format_table(result: dict[str, Any]) -> str:
    rows = result.get("rows", [])
    width = max((len(k) for k, _ in rows), default=0)
    lines = [f"{k.ljust(width)}  {v}" for k, v in rows]
    return "\n".join(lines)


def run_consistency(out_dir: str | Path, formulation: str = "paper") -> dict[str, Any]:
    """Fig. 5a (PBDS) and 5b (RMPflow) as one panel: the three chart schemes on S^2."""
    from pbds.baselines import consistency
    from pbds.baselines.figures import consistency_figures

    f = paper.resolve(formulation)
    out = Path(out_dir)
    bar = progress.bar(3, "consistency demo")
    res = {}
    for k in ("pbds", "rmpflow"):
        bar.stage(f"{k}: three chart schemes")
        res[k] = consistency(k, formulation=f)
    bar.stage("figure")
    paths = consistency_figures(out, res)
    bar.close()
    rows = [("formulation", f.label)]
    for k in ("pbds", "rmpflow"):
        worst = max(res[k]["final_error"].values())
        rows.append((f"{k}: summed chart-to-chart distance", f"{res[k]['summed_distance']:.3g}"))
        rows.append((f"{k}: worst distance to goal", f"{worst:.2e}"))
    return {"files": [str(p) for p in paths.values()], "rows": rows}


def sphere_policy(formulation: str | paper.Formulation = "paper") -> pbds.Policy:
    """Fig. 5c's policy (``pbds.paper.fig5c_policy``)."""
    return paper.fig5c_policy(formulation)


def _fig5c(formulation: paper.Formulation, n: int) -> Any:
    V0 = paper.fig5_start_velocities(n)
    return pbds.rollout_batch(
        sphere_policy(formulation), np.tile(START, (n, 1)), V0, FIG5C_DURATION, FIG5C_DT
    )


def run_sphere(out_dir: str | Path, n: int = 50, formulation: str = "paper") -> dict[str, Any]:
    """Fig. 5c: n start velocities (v0 rotated about x0 by k 2 pi / n) among five obstacles;
    also under the other formulation, both in one figure."""
    from pbds.viz.sphere import plot_sphere_fan, plot_sphere_fans

    f = paper.resolve(formulation)
    other = paper.DEFAULT if f.name == "paper" else paper.PAPER
    out = Path(out_dir)
    bar = progress.bar(4, "sphere demo")
    bar.stage(f"{n} rollouts ({f.name})")
    traj = _fig5c(f, n)
    bar.stage(f"{n} rollouts ({other.name})")
    traj_other = _fig5c(other, n)
    bar.stage("PNG and GIF")
    centres, radii = paper.fig5c_obstacles()
    obstacles = list(zip(centres, radii, strict=True))
    png, gif = plot_sphere_fan(
        traj.x,
        START,
        GOAL,
        obstacles,
        out / "sphere_fan.png",
        out / "sphere_fan.gif",
        title=f"Fig. 5c: PBDS on S$^2$, {n} start velocities, five obstacles",
        note=f.label,
        times=traj.t[0],
    )

    def clearance(x: np.ndarray) -> float:
        return float((np.linalg.norm(x[:, :, None] - centres, axis=-1) - radii).min())

    fans = {f.name: traj.x, other.name: traj_other.x}
    diff = float(np.linalg.norm(traj.x - traj_other.x, axis=-1).max())
    compare = plot_sphere_fans(
        {
            f"paper (eq. 13, exact distances): clearance {clearance(fans['paper']):.3f}": fans[
                "paper"
            ],
            f"library default: clearance {clearance(fans['default']):.3f}": fans["default"],
        },
        START,
        GOAL,
        obstacles,
        out / "sphere_paper_vs_default.png",
        title="Fig. 5c in the paper's formulation and with the library's defaults",
        note=f"{paper.DEFAULT.label}; the trajectories differ by up to {diff:.2f}",
    )
    final = np.linalg.norm(traj.x[:, -1] - GOAL, axis=1)
    with atomic_path(out / "sphere_fan.npz") as tmp:
        np.savez(tmp, t=traj.t[0], x=traj.x, v=traj.v, x_other=traj_other.x)
    bar.stage("3D page")
    page = _sphere_page(out / "sphere_fan.html", traj.t[0], traj.x, centres, radii, f)
    bar.close()
    rows = [
        ("formulation", f.label),
        ("trajectories", str(n)),
        (f"worst distance to goal at T = {FIG5C_DURATION:g} s", f"{final.max():.2e}"),
        ("smallest obstacle clearance", f"{clearance(traj.x):.3f}"),
        (f"smallest obstacle clearance ({other.name})", f"{clearance(traj_other.x):.3f}"),
        (f"largest distance {f.name} - {other.name}", f"{diff:.2f}"),
    ]
    files = [str(png), str(gif), str(compare), str(out / "sphere_fan.npz"), str(page)]
    return {"files": files, "rows": rows}


def _sphere_page(
    path: Path, t: np.ndarray, X: np.ndarray, centres, radii, f: paper.Formulation
) -> Path:
    """The 3D page of Fig. 5c: sphere, obstacle caps, the trajectories growing with time."""
    from pbds.viz import sphere_scene, web

    obstacles = list(zip(centres, radii, strict=True))
    bodies = sphere_scene.sphere_scene_bodies(X, START, GOAL, obstacles)
    camera = sphere_scene.sphere_scene_camera(START, GOAL, *X[:, len(t) // 3])
    title = f"pbds: Fig. 5c, {len(X)} trajectories on S² ({f.name} formulation)"
    return web.scene_page(path, t, bodies, title=title, camera=camera)


PLANAR_CIRCLES = (np.array([[-1.5, -1.0], [0.8, -1.6], [-0.4, 1.2]]), np.array([0.5, 0.6, 0.4]))
PLANAR_BOXES = (
    np.array([[-1.5, -1.2], [1.0, -1.5], [-0.3, 1.4]]),
    np.array([[0.5, 0.3], [0.3, 0.6], [0.6, 0.2]]),
    np.array([0.4, 0.0, -0.3]),
)


def planar_policy(kind: str, formulation: str | paper.Formulation = "paper") -> pbds.Policy:
    """The 2-D distance attractor (goal at the origin) among ``"circles"`` or ``"boxes"``."""
    f = paper.resolve(formulation)
    R2 = manifolds.Euclidean(2)
    ts = [
        tasks.Attractor(f.distance_to_point(np.zeros(2)), potential=paper.square_potential),
        tasks.Damping(maps.Identity(R2), gain=2.0),
    ]
    if kind == "circles":
        c, r = PLANAR_CIRCLES
        ts.append(f.obstacle(maps.DistanceToSphere(c, r), barrier=(1.0, 2.0), beta=2.0))
    else:
        c, h, ang = PLANAR_BOXES
        R = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in ang])
        ts.append(f.obstacle(maps.DistanceToBox(c, h, R), barrier=(1.0, 2.0), beta=2.0))
    return pbds.Policy(R2, ts)


def saddle_starts(starts: np.ndarray, centres: np.ndarray, goal: Any = None) -> np.ndarray:
    """(B,) bool: the start lies on a ray from the goal through a circle's centre, beyond
    it. There the attractor pulls straight at the obstacle and its constraint pushes straight
    back, nothing turns the robot aside: it stops on the circle, an unstable equilibrium
    (a saddle of the flow, reached only from that measure-zero line, not a local minimum)."""
    g = np.zeros(2) if goal is None else np.asarray(goal, float)
    d = np.asarray(starts, float)[:, None, :] - g
    c = np.asarray(centres, float)[None, :, :] - g
    cross = d[..., 0] * c[..., 1] - d[..., 1] * c[..., 0]
    beyond = np.einsum("bki,bki->bk", d, c) > np.einsum("bki,bki->bk", c, c)
    return np.any((np.abs(cross) < 1e-9 * (1 + np.abs(d).sum(-1))) & beyond, axis=1)


def run_planar(out_dir: str | Path, grid: int = 6, formulation: str = "paper") -> dict[str, Any]:
    """The 2-D distance attractor among circles and among boxes from a grid of starts."""
    from pbds.viz.planar import plot_planar

    f = paper.resolve(formulation)
    out = Path(out_dir)
    s = np.linspace(-3.5, 3.5, grid)
    starts = np.array([[a, b] for a in s for b in s])
    files, rows = [], [("formulation", f.label)]
    bar = progress.bar(2, "planar demo")
    for kind in ("circles", "boxes"):
        bar.stage(kind)
        policy = planar_policy(kind, f)
        obstacle_map = policy.tasks[-1].map
        dist = jax.jit(jax.vmap(lambda x, m=obstacle_map: jnp.min(m(x))))
        ok = np.asarray(dist(starts)) > 0.05
        X0 = starts[ok]
        traj = pbds.rollout_batch(policy, X0, np.zeros_like(X0), 20.0, 0.02)
        final = np.linalg.norm(traj.x[:, -1], axis=1)
        saddle = (
            saddle_starts(X0, PLANAR_CIRCLES[0]) if kind == "circles" else np.zeros(len(X0), bool)
        )
        if kind == "circles":
            obstacles = {"circles": PLANAR_CIRCLES}
        else:
            c, h, ang = PLANAR_BOXES
            obstacles = {"boxes": [(c[i], h[i], ang[i]) for i in range(len(c))]}
        reached = int((final < 0.05).sum())
        title = f"PBDS distance attractor among {kind}: {reached} of {len(X0)} reach the goal"
        highlight = None
        if saddle.any():
            highlight = (X0[saddle], "start on a goal-obstacle centre line: a saddle")
            title += f"\n{int(saddle.sum())} start(s) on a saddle's line stop on the circle"
        path = plot_planar(
            traj.x,
            obstacles,
            np.zeros(2),
            out / f"planar_{kind}.png",
            starts=X0,
            title=title,
            highlight=highlight,
            note=f.label,
        )
        files.append(str(path))
        clear = float(np.min(dist(traj.x.reshape(-1, 2))))
        rows.append((f"{kind}: starts / reached goal (5 cm)", f"{len(X0)} / {reached}"))
        if kind == "circles":
            stopped = saddle & (final >= 0.05)
            rows.append(
                (
                    f"{kind}: starts on a goal-obstacle line (saddle) / stopped there",
                    f"{int(saddle.sum())} / {int(stopped.sum())}",
                )
            )
        rows.append((f"{kind}: smallest clearance", f"{clear:.3f}"))
    bar.close()
    return {"files": files, "rows": rows}


def run_so3(out_dir: str | Path) -> dict[str, Any]:
    """SO(3) attitude attractor with damping: angle to goal and body-axis traces."""
    from pbds.viz.so3 import plot_attitude

    out = Path(out_dir)
    bar = progress.bar(2, "so3 demo")
    bar.stage("rollout")
    M = manifolds.SO3()
    Rg = np.asarray(so3_exp(jnp.array([0.5, -1.0, 2.0])))
    g = jnp.asarray(Rg.reshape(9))
    policy = pbds.Policy(
        M,
        [
            tasks.Attractor(maps.Identity(M), potential=lambda x: jnp.sum((x - g) ** 2)),
            tasks.Damping(maps.Identity(M), gain=3.0),
        ],
    )
    R0 = np.asarray(so3_exp(jnp.array([-1.0, 0.3, 0.2])))
    w = np.array([0.5, -2.0, 1.0])
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    traj = pbds.rollout(policy, R0.reshape(9), (R0 @ W).reshape(9), 10.0, 0.01)
    bar.stage("figure")
    R = traj.x.reshape(-1, 3, 3)
    path = plot_attitude(traj.t, R, Rg, out / "so3_attitude.png", title="SO(3) attractor")
    bar.close()
    ang = np.degrees(np.arccos(np.clip((np.einsum("ij,nij->n", Rg, R) - 1) / 2, -1, 1)))
    rows = [
        ("initial angle to goal [deg]", f"{ang[0]:.1f}"),
        ("final angle to goal [deg]", f"{ang[-1]:.3f}"),
        ("charts used", ", ".join(sorted(set(traj.charts)))),
        ("V non-increasing", str(bool(np.all(np.diff(traj.V) <= 1e-9)))),
    ]
    return {"files": [str(path)], "rows": rows}
