"""The paper's figures regenerated: ``consistency`` (Fig. 5a/5b), ``sphere`` (Fig. 5c),
``planar`` (the 2-D examples from a grid of starts) and ``so3`` (attitude attractor).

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
from pbds import manifolds, maps, progress, tasks
from pbds.files import atomic_path
from pbds.manifolds import so3_exp

__all__ = ["format_table", "run_consistency", "run_planar", "run_so3", "run_sphere"]

GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
START = -GOAL
OBSTACLES_5C = [
    ((1, 1.2, 0.8), 0.4),
    ((-0.2, 0.2, 1), 0.3),
    ((0.2, -0.2, -1), 0.3),
    ((-1.2, 1, -0.8), 0.4),
    ((-1.2, -0.9, -0.1), 0.3),
]


def _square(y):
    return y[0] ** 2


def format_table(result: dict[str, Any]) -> str:
    rows = result.get("rows", [])
    width = max((len(k) for k, _ in rows), default=0)
    lines = [f"{k.ljust(width)}  {v}" for k, v in rows]
    return "\n".join(lines)


def run_consistency(out_dir: str | Path) -> dict[str, Any]:
    """Fig. 5a (PBDS) and 5b (RMPflow): the three chart schemes on S^2."""
    from pbds.baselines import consistency
    from pbds.baselines.figures import consistency_figures

    out = Path(out_dir)
    res = {k: consistency(k) for k in ("pbds", "rmpflow")}
    paths = consistency_figures(out, res)
    rows = []
    for k in ("pbds", "rmpflow"):
        err = res[k]["final_error"]
        worst = max(err.values()) if isinstance(err, dict) else float(np.max(err))
        rows.append((f"{k}: summed chart-to-chart distance", f"{res[k]['summed_distance']:.3g}"))
        rows.append((f"{k}: worst distance to goal", f"{worst:.2e}"))
    return {"files": [str(p) for p in paths.values()], "rows": rows}


def sphere_policy() -> pbds.Policy:
    S2 = manifolds.Sphere(2)
    centres, radii = obstacles_5c()
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL), potential=_square),
            tasks.Damping(maps.Identity(S2), gain=4.0),
            tasks.Obstacle(maps.DistanceToSphere(centres, radii), barrier=(2.0, 2.0)),
        ],
    )


def obstacles_5c() -> tuple[np.ndarray, np.ndarray]:
    c = np.array([(1 - r / 2) * np.asarray(c) / np.linalg.norm(c) for c, r in OBSTACLES_5C])
    return c, np.array([r for _, r in OBSTACLES_5C])


def run_sphere(out_dir: str | Path, n: int = 50) -> dict[str, Any]:
    """Fig. 5c: n start velocities (v0 rotated about x0 by k 2 pi / n) among five obstacles."""
    from pbds.viz.sphere import plot_sphere_fan

    out = Path(out_dir)
    v0 = np.array([2.0, 1.0, 1.0])
    v0 -= (v0 @ START) * START
    axis = START / np.linalg.norm(START)
    angles = 2 * np.pi * np.arange(n) / n
    V0 = np.array([v0 * np.cos(a) + np.cross(axis, v0) * np.sin(a) for a in angles])
    bar = progress.bar(3, "sphere demo")
    bar.stage(f"{n} rollouts")
    traj = pbds.rollout_batch(sphere_policy(), np.tile(START, (n, 1)), V0, 18.0, 0.05)
    bar.stage("PNG and GIF")
    centres, radii = obstacles_5c()
    png, gif = plot_sphere_fan(
        traj.x,
        START,
        GOAL,
        list(zip(centres, radii, strict=True)),
        out / "sphere_fan.png",
        out / "sphere_fan.gif",
        title="PBDS on S$^2$: 50 start velocities, five obstacles",
    )
    clearance = np.linalg.norm(traj.x[:, :, None] - centres, axis=-1) - radii
    final = np.linalg.norm(traj.x[:, -1] - GOAL, axis=1)
    with atomic_path(out / "sphere_fan.npz") as tmp:
        np.savez(tmp, t=traj.t[0], x=traj.x, v=traj.v)
    bar.stage("3D page")
    page = _sphere_page(out / "sphere_fan.html", traj.t[0], traj.x, centres, radii)
    bar.close()
    rows = [
        ("trajectories", str(n)),
        ("worst distance to goal at T = 18 s", f"{final.max():.2e}"),
        ("smallest obstacle clearance", f"{clearance.min():.3f}"),
    ]
    files = [str(png), str(gif), str(out / "sphere_fan.npz"), str(page)]
    return {"files": files, "rows": rows}


def _sphere_page(path: Path, t: np.ndarray, X: np.ndarray, centres, radii) -> Path:
    """The 3D page of Fig. 5c: sphere, obstacle caps, the trajectories growing with time."""
    from pbds.viz import sphere_scene, web

    obstacles = list(zip(centres, radii, strict=True))
    bodies = sphere_scene.sphere_scene_bodies(X, START, GOAL, obstacles)
    camera = sphere_scene.sphere_scene_camera(START, GOAL)
    title = "pbds: Fig. 5c, 50 trajectories on S^2"
    return web.scene_page(path, t, bodies, title=title, camera=camera)


def planar_policy(kind: str) -> pbds.Policy:
    R2 = manifolds.Euclidean(2)
    ts = [
        tasks.Attractor(maps.DistanceToPoint(np.zeros(2)), potential=_square),
        tasks.Damping(maps.Identity(R2), gain=2.0),
    ]
    if kind == "circles":
        c, r = PLANAR_CIRCLES
        ts.append(tasks.Obstacle(maps.DistanceToSphere(c, r), barrier=(1.0, 2.0), beta=2.0))
    else:
        c, h, ang = PLANAR_BOXES
        R = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in ang])
        ts.append(tasks.Obstacle(maps.DistanceToBox(c, h, R, rounding=0.05), (1.0, 2.0), beta=2.0))
    return pbds.Policy(R2, ts)


PLANAR_CIRCLES = (np.array([[-1.5, -1.0], [0.8, -1.6], [-0.4, 1.2]]), np.array([0.5, 0.6, 0.4]))
PLANAR_BOXES = (
    np.array([[-1.5, -1.2], [1.0, -1.5], [-0.3, 1.4]]),
    np.array([[0.5, 0.3], [0.3, 0.6], [0.6, 0.2]]),
    np.array([0.4, 0.0, -0.3]),
)


def run_planar(out_dir: str | Path, grid: int = 6) -> dict[str, Any]:
    """The 2-D distance attractor among circles and among boxes from a grid of starts."""
    from pbds.viz.planar import plot_planar

    out = Path(out_dir)
    s = np.linspace(-3.5, 3.5, grid)
    starts = np.array([[a, b] for a in s for b in s])
    files, rows = [], []
    bar = progress.bar(2, "planar demo")
    for kind in ("circles", "boxes"):
        bar.stage(kind)
        policy = planar_policy(kind)
        obstacle_map = policy.tasks[-1].map
        dist = jax.jit(jax.vmap(lambda x, f=obstacle_map: jnp.min(f(x))))
        ok = np.asarray(dist(starts)) > 0.05
        X0 = starts[ok]
        traj = pbds.rollout_batch(policy, X0, np.zeros_like(X0), 20.0, 0.02)
        if kind == "circles":
            obstacles = {"circles": PLANAR_CIRCLES}
        else:
            c, h, ang = PLANAR_BOXES
            obstacles = {"boxes": [(c[i], h[i], ang[i]) for i in range(len(c))]}
        path = plot_planar(
            traj.x,
            obstacles,
            np.zeros(2),
            out / f"planar_{kind}.png",
            starts=X0,
            title=f"PBDS distance attractor among {kind}",
        )
        files.append(str(path))
        final = np.linalg.norm(traj.x[:, -1], axis=1)
        clear = float(np.min(dist(traj.x.reshape(-1, 2))))
        rows.append(
            (f"{kind}: starts / reached goal (5 cm)", f"{len(X0)} / {(final < 0.05).sum()}")
        )
        rows.append((f"{kind}: smallest clearance", f"{clear:.3f}"))
    bar.close()
    return {"files": files, "rows": rows}


def run_so3(out_dir: str | Path) -> dict[str, Any]:
    """SO(3) attitude attractor with damping: angle to goal and body-axis traces."""
    from pbds.viz.so3 import plot_attitude

    out = Path(out_dir)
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
    R = traj.x.reshape(-1, 3, 3)
    path = plot_attitude(traj.t, R, Rg, out / "so3_attitude.png", title="SO(3) attractor")
    ang = np.degrees(np.arccos(np.clip((np.einsum("ij,nij->n", Rg, R) - 1) / 2, -1, 1)))
    rows = [
        ("initial angle to goal [deg]", f"{ang[0]:.1f}"),
        ("final angle to goal [deg]", f"{ang[-1]:.3f}"),
        ("charts used", ", ".join(sorted(set(traj.charts)))),
        ("V non-increasing", str(bool(np.all(np.diff(traj.V) <= 1e-9)))),
    ]
    return {"files": [str(path)], "rows": rows}
