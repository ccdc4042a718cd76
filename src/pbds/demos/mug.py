"""``pbds demo mug --scenario N``: the Panda mug-grasping scene rolled out, evaluated, drawn.

``run(scenario, out_dir)`` writes

- ``mug_scenarioN.npz``: the trajectory (``t``, ``q``, ``qd``, ``qdd``, ``mode``,
  ``azimuth``, ``mug``) and the success figures over time (``rim_distance``,
  ``approach_angle``, ``closing_angle``, ``obstacle_clearance``, ``self_clearance``,
  ``joint_margin``, ``hand``);
- ``mug_scenarioN.png``: those figures over time against the scene file's thresholds, with
  the switch of the state machine marked;
- ``mug_scenarioN.html``: the 3D page (the arm's meshes from MuJoCo's model where installed,
  else its collision spheres; table, boxes, the moving mug, the hand's path);

and returns ``{"scenario", "figures", "rows", "files", "timing"}``; ``format_table`` prints
the success table.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from pbds import progress
from pbds.files import atomic_path

__all__ = ["THRESHOLDS", "format_table", "run"]

_SAVED = dict(t="t", q="x", qd="v", qdd="a", mode="mode", azimuth="azimuth", mug="mug")
"""The trajectory's arrays in the .npz file: file key -> ``MugTrajectory`` field."""

THRESHOLDS = {
    "rim_distance": (0.005, "<= 5 mm"),
    "approach_angle_deg": (10.0, "<= 10 deg"),
    "closing_angle_deg": (10.0, "<= 10 deg"),
    "min_obstacle_clearance": (0.0, "> 0"),
    "min_self_clearance": (0.0, "> 0"),
    "min_joint_margin": (0.0, "> 0"),
}
_CLEARANCES = ["arm vs obstacles", "arm vs mug", "self-collision"]
_HARDWARE = ["joint speed", "joint acceleration", "jerk"]
_PANELS = (  # the figure's panels: (name, series, y label, threshold line (value, label))
    ("rim", ["rim distance"], "distance [m]", (0.005, "5 mm")),
    ("angles", ["approach angle", "closing angle"], "angle [deg]", (10.0, "10 deg")),
    ("clearance", _CLEARANCES, "clearance [m]", (0.0, "contact")),
    ("limits", ["joint-limit margin"], "margin [rad]", (0.0, "limit")),
    ("hardware", _HARDWARE, "use of Panda limit", (1.0, "limit")),
)
_UNITS = {
    "rim_distance": "m",
    "approach_angle_deg": "deg",
    "closing_angle_deg": "deg",
    "min_obstacle_clearance": "m",
    "min_box_clearance": "m",
    "min_mug_clearance": "m",
    "min_self_clearance": "m",
    "min_joint_margin": "rad",
    "grasp_time": "s",
}


def run(scenario: int, out_dir: str | Path, *, page: bool = True) -> dict[str, Any]:
    """Roll out scenario 1-5, evaluate it and write the files (see the module docstring)."""
    from pbds import scenes

    out = Path(out_dir)
    t0 = time.perf_counter()
    bar = progress.bar(4 if page else 3, f"mug scenario {scenario}")
    bar.stage("build, compile, roll out")
    scene = scenes.mug_grasp(scenario)
    traj = scene.rollout()
    t1 = time.perf_counter()
    bar.stage("evaluate")
    series = scene.series(traj)
    series.update(limit_use(scene, traj))
    figures = scene.evaluate(traj)
    stem = f"mug_scenario{scenario}"
    npz = out / f"{stem}.npz"
    with atomic_path(npz) as tmp:
        saved = {k: getattr(traj, a) for k, a in _SAVED.items()}
        np.savez(tmp, **saved, **{k: v for k, v in series.items() if k not in saved})
    bar.stage("plot")
    files = [str(npz), str(_plot(series, out / f"{stem}.png", scenario, figures))]
    if page:
        bar.stage("3D page")
        files.append(str(_page(scene, traj, series, out / f"{stem}.html", scenario)))
    bar.close()
    rows = [(k, _fmt(k, v)) for k, v in figures.items()]
    return {
        "scenario": scenario,
        "figures": figures,
        "rows": rows,
        "files": files,
        "timing": {"rollout_s": t1 - t0, "total_s": time.perf_counter() - t0},
    }


def limit_use(scene: Any, traj: Any) -> dict[str, np.ndarray]:
    """Per sample, the largest fraction of the robot's published joint velocity, acceleration
    and jerk limits in use (jerk: the commanded acceleration's difference between samples)."""
    lim = scene.robot.hardware_limits
    jerk = np.diff(traj.a, axis=0, prepend=traj.a[:1]) / scene.dt
    return {
        "velocity_use": np.max(lim.ratios("velocity", traj.v), axis=1),
        "acceleration_use": np.max(lim.ratios("acceleration", traj.a), axis=1),
        "jerk_use": np.max(lim.ratios("jerk", jerk), axis=1),
    }


def _fmt(key: str, value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "NO"
    if isinstance(value, (int, float, np.floating)):
        text = f"{float(value):.4g}"
        unit = _UNITS.get(key)
        if unit:
            text = f"{text} {unit}"
        limit = THRESHOLDS.get(key)
        return f"{text:14s} (target {limit[1]})" if limit else text
    return str(value)


def format_table(result: dict[str, Any]) -> str:
    """The success table of a ``run`` result."""
    rows = result["rows"]
    width = max(len(k) for k, _ in rows)
    head = f"Panda mug grasp, scenario {result['scenario']}"
    lines = [head, "-" * len(head), *(f"{k.ljust(width)}  {v}" for k, v in rows)]
    return "\n".join(lines)


def _plot(series: dict[str, np.ndarray], path: Path, scenario: int, figures: dict) -> Path:
    from pbds.viz.timeseries import plot_series

    t = series["t"]
    data = {
        "rim distance": series["rim_distance"],
        "approach angle": series["approach_angle"],
        "closing angle": series["closing_angle"],
        "arm vs obstacles": series["obstacle_clearance"],
        "arm vs mug": series["mug_clearance"],
        "self-collision": series["self_clearance"],
        "joint-limit margin": series["joint_margin"],
        "joint speed": series["velocity_use"],
        "joint acceleration": series["acceleration_use"],
        "jerk": series["jerk_use"],
    }
    events = {}
    if np.isfinite(figures.get("grasp_time", np.nan)):
        events["grasp mode"] = float(figures["grasp_time"])
    return plot_series(
        t,
        data,
        path,
        groups={k: series for k, series, _, _ in _PANELS},
        ylabels={k: label for k, _, label, _ in _PANELS},
        thresholds={k: line for k, _, _, line in _PANELS},
        events=events,
        logy=("rim",),
        title=f"Panda mug grasp, scenario {scenario}: success figures over time",
    )


def _page(scene: Any, traj: Any, series: dict, path: Path, scenario: int) -> Path:
    """The 3D page (``pbds.viz.robot_page``): the arm (the MuJoCo model's meshes where
    installed, else its collision spheres), table, boxes, the moving mug, the hand's path."""
    from pbds.errors import PBDSError
    from pbds.viz import robot as rv

    try:
        geometry: rv.RobotGeometry = rv.LinkMeshes.panda()
    except PBDSError:
        geometry = rv.CollisionSpheres(label="Panda (collision spheres)")
    world = [
        rv.box_body(name, c, h, R, color="#8c6d46", frame=False)
        if name == "table"
        else rv.box_body(name, c, h, R, color="#4c78a8", label="boxes")
        for name, c, R, h in scene.obstacle_boxes
    ]
    Tm = np.tile(np.eye(4), (len(traj.t), 1, 1))
    Tm[:, :3, 3] = traj.mug + np.array([0.0, 0.0, scene.mug_height / 2])
    world.append(rv.cylinder_body("mug", Tm, scene.mug_radius, scene.mug_height / 2, opacity=0.75))
    title = f"pbds: Panda mug grasp, scenario {scenario}"
    return rv.robot_page(
        path,
        scene.robot,
        traj.x,
        traj.t,
        world,
        geometry=geometry,
        trail="hand_centre",
        title=title,
    )
