"""``pbds demo shelf``: one MotionBenchMaker bookshelf problem planned with OMPL and executed
by the plan-guided reach policy (:mod:`pbds.plan`), judged on the robot's meshes, and, where
MuJoCo and its Panda model are installed, run in closed loop on MuJoCo's Panda.

The problem ships with pbds (``pbds/data/mbm``: problem 1 of ``bookshelf_small``, with its
NOTICE and licence). :func:`run` writes

- ``shelf.npz``: the executed trajectory (``t``, ``q``, ``qd``, ``progress``), the first
  plan's waypoints and the goal;
- ``shelf_success.png``: joint error to the goal, the smallest clearance of the policy's
  sphere model and the progress along the plan over time;
- ``shelf.html``: the 3D page (the robot's collision spheres, the shelf, the hand's trail);
- ``shelf_mujoco.json`` (with MuJoCo): the closed loop at 1 kHz (computed torque, the
  model's dry friction, observer compensation: :class:`pbds.sim.Simulator`) tracking the
  same plan with the same carrot (the plan made once, no replanning in the loop; cylinders
  as their bounding boxes in MuJoCo's model, the grasped object left out: its bounding box
  would stop the fingers short of the grasp): final joint error, joint-speed use, contacts.

and returns the figures (:func:`format_table`). Needs the ``plan`` and ``mbm`` extras.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pbds.files import atomic_path, check_output_file

__all__ = ["PROBLEM", "data_dir", "format_table", "run"]

PROBLEM = ("bookshelf_small", 1)
"""The demo's MotionBenchMaker problem (scenario, index)."""


def data_dir() -> Path:
    """The MotionBenchMaker data shipped with pbds."""
    return Path(__file__).resolve().parent.parent / "data" / "mbm"


class _PlanTracking:
    """The Simulator's scene protocol for the plan-guided policy: ``acceleration(q, qd, t,
    sigma) -> (qdd, sigma)`` advances the progress and the carrot every control period."""

    def __init__(self, guided: Any, world: Any, path: Any, problem: Any, boxes: list, T: float):
        import jax

        from pbds.plan.track import advance, carrot_acceleration

        S, policy, fw = guided.settings, guided.policy, guided.framework
        self.robot = policy.robot
        self.q0, self.qd0 = problem.q_start, np.zeros(7)
        self.duration, self.initial_state = T, np.zeros(())
        self.obstacle_boxes = boxes

        def step(q, qd, sigma, world, path):
            sigma, q_c = advance(path, q, sigma, S.lookahead, S.window)
            return carrot_acceleration(policy, world, q, qd, q_c, fw), sigma

        fn = jax.jit(step)
        self.acceleration = lambda q, qd, t, s: fn(q, qd, s, world, path)

    def mug_position(self, t: float) -> np.ndarray:
        return np.array([0.0, 0.0, -100.0])  # the Simulator's mug body, out of reach


def _boxes(world: Any, grasped: str | None) -> list:
    """MuJoCo boxes ``(name, centre, R, half extents)`` of the scene but the grasped object;
    a cylinder as its bounding box."""
    out = [
        (f"{n}_{i}", c, R, s / 2)
        for i, (n, c, R, s) in enumerate(
            zip(world.box_object, world.box_centre, world.box_rotation, world.box_size, strict=True)
        )
        if n != grasped
    ]
    for i, n in enumerate(world.cylinder_object):
        if n == grasped:
            continue
        r, h = world.cylinder_radius[i], world.cylinder_height[i]
        half = np.array([r, r, h / 2])
        out.append((f"{n}_cyl{i}", world.cylinder_centre[i], world.cylinder_rotation[i], half))
    return out


def _closed_loop(guided: Any, world: Any, path: Any, problem: Any, allowed: Any, T: float):
    from pbds import sim
    from pbds.bench.mbm.run import RATED_SPEED

    scene = _PlanTracking(guided, world, path, problem, _boxes(problem.world, allowed), T)
    record = sim.Simulator(scene, rate=1000.0).run(show_progress=False)
    touched = sorted({e.obstacle for e in record.events})
    others = touched  # the grasped object is not in the model
    err = np.max(np.abs(record.q[-1] - problem.q_goal))
    return {
        "final_error": float(err),
        "success": bool(err < 0.05 and not others and record.aborted is None),
        "speed_use": float(np.max(np.abs(record.qd) / RATED_SPEED)),
        "contacts": touched,
        "contacts_not_grasped": others,
        "aborted": record.aborted,
        "policy_ms_median": 1e3 * float(np.median(record.policy_time)),
    }


def _figure(ex: Any, err: np.ndarray, clearance: np.ndarray, stride: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    ax[0].semilogy(ex.t, np.maximum(err, 1e-4))
    ax[0].axhline(0.05, ls="--", c="k", lw=0.8)
    ax[0].set_ylabel("|q - q_goal|_inf (rad)")
    ax[1].plot(ex.t[::stride], 100 * clearance)
    ax[1].axhline(0, c="r", lw=0.8)
    ax[1].set_ylabel("model clearance (cm)")
    ax[2].plot(ex.t, ex.progress)
    ax[2].set_ylabel("progress (rad)")
    ax[2].set_xlabel("t (s)")
    ax[0].set_title("pbds demo shelf: bookshelf_small problem 1, plan-guided PBDS")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _page(robot: Any, ex: Any, world: Any, path: Path) -> None:
    from pbds.viz.robot import box_body, cylinder_body, robot_page

    boxes = zip(world.box_centre, world.box_rotation, world.box_size, strict=True)
    bodies = [box_body(f"box{i}", c, s / 2, R, opacity=0.6) for i, (c, R, s) in enumerate(boxes)]
    for i in range(len(world.cylinder_object)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = world.cylinder_rotation[i], world.cylinder_centre[i]
        h = world.cylinder_height[i] / 2
        bodies.append(cylinder_body(f"cyl{i}", T, world.cylinder_radius[i], h))
    robot_page(path, robot, ex.q, ex.t, bodies, trail="hand_centre", title="pbds demo shelf")


def run(out: str | Path, duration: float = 10.0, dt: float = 0.01) -> dict[str, Any]:
    """Plan, execute, judge and write the files of the module docstring into ``out``."""
    from pbds.bench.mbm.controllers import Rollout, open_hand_panda
    from pbds.bench.mbm.judge import MeshJudge
    from pbds.bench.mbm.loader import ProblemSet
    from pbds.bench.mbm.plan_controller import PlanController
    from pbds.bench.mbm.reach_controller import to_world
    from pbds.bench.mbm.run import Settings, evaluate
    from pbds.plan.relief import relieved
    from pbds.sim import mujoco_available, panda_model_available

    out = Path(out)
    names = ("shelf.npz", "shelf_success.png", "shelf.html", "shelf_mujoco.json")
    for name in names:  # before any work: a file that cannot be written is an OutputError
        check_output_file(out / name)
    problem = ProblemSet(data_dir()).load(*PROBLEM)
    robot = open_hand_panda(0.04)
    judge = MeshJudge(0.04, 1e-3, 1)
    allowed = judge.grasped_object(problem.world, problem.q_goal)
    guided = PlanController(robot).guided
    lo, hi = robot.joint_limits
    goal = np.clip(problem.q_goal, lo, hi)
    world = to_world(problem.world, allowed)
    ex = guided.execute(problem.q_start, world, goal, duration, dt)
    rollout = Rollout(ex.t, ex.q, ex.qd, ex.status, ex.message, ex.seconds)
    verdict = judge.judge(problem.world, ex.q, ex.t, allowed)
    rec = evaluate(problem, rollout, verdict, Settings(duration=duration, dt=dt))
    stride = 5
    relief = world  # the world the policy ran in (relieved when the settings ask for it)
    if guided.settings.relief > 0:
        ends = np.stack([problem.q_start, goal])
        relief, _ = relieved(guided.policy, world, ends, guided.settings.relief)
    clearance = np.array(
        [
            min(float(v.min()) for v in guided.policy.clearances(q, relief).values())
            for q in ex.q[::stride]
        ]
    )
    first = ex.plans[0]
    files = {"npz": out / "shelf.npz", "png": out / "shelf_success.png", "html": out / "shelf.html"}
    with atomic_path(files["npz"]) as tmp:
        plan = first.path if first.ok else np.zeros((0, 7))
        arrays = {k: getattr(ex, k) for k in ("t", "q", "qd", "progress")}
        np.savez(tmp, **arrays, plan=plan, q_goal=problem.q_goal)
    err = np.max(np.abs(ex.q - problem.q_goal), axis=1)
    with atomic_path(files["png"]) as tmp:
        _figure(ex, err, clearance, stride, tmp)
    with atomic_path(files["html"]) as tmp:
        _page(robot, ex, problem.world, tmp)
    result: dict[str, Any] = {
        "problem": problem.name,
        "outcome": rec["outcome"],
        "collided_on_meshes": rec["collided"],
        "final_error": rec["final_error"],
        "time_to_goal": rec["time_to_goal"],
        "speed_use": rec["speed_use"],
        "planning_s": ex.planning_s,
        "plans": len(ex.plans),
        "replans": ex.replans,
        "plan_length": first.length,
        "min_model_clearance": float(clearance.min()),
        "mujoco": None,
    }
    if mujoco_available() and panda_model_available() and first.ok:
        plan_path = ex.plans[-1] if ex.plans[-1].ok else first
        path = guided.joint_path(plan_path.path, relief)
        result["mujoco"] = _closed_loop(guided, relief, path, problem, allowed, duration)
        files["json"] = out / "shelf_mujoco.json"
        with atomic_path(files["json"]) as tmp:
            tmp.write_text(json.dumps(result["mujoco"], indent=1))
    result["files"] = [str(f) for f in files.values()]
    return result


def format_table(result: dict[str, Any]) -> str:
    """The demo's figures as a Markdown table."""
    r = result
    rows = [
        ("problem", r["problem"]),
        ("outcome (mesh-judged)", r["outcome"]),
        ("final joint error (rad)", f"{r['final_error']:.4f}"),
        ("time to goal (s)", f"{r['time_to_goal']:.2f}"),
        ("joint-speed use (max / rated)", f"{r['speed_use']:.2f}"),
        ("planning (s)", f"{r['planning_s']:.2f}"),
        ("plans / replans", f"{r['plans']} / {r['replans']}"),
        ("smallest model clearance (cm)", f"{100 * r['min_model_clearance']:.2f}"),
    ]
    m = r["mujoco"]
    if m is None:
        rows.append(("MuJoCo closed loop", "not run (needs mujoco and dm-robotics-panda)"))
    else:
        rows += [
            ("MuJoCo: success", str(m["success"])),
            ("MuJoCo: final joint error (rad)", f"{m['final_error']:.4f}"),
            ("MuJoCo: joint-speed use", f"{m['speed_use']:.2f}"),
            ("MuJoCo: contacts (other than the grasped object)", str(m["contacts_not_grasped"])),
        ]
    return "\n".join(["| figure | value |", "|---|---|", *(f"| {a} | {b} |" for a, b in rows)])
