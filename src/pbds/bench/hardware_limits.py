"""Hardware limits (issue 17): worst limit ratios per run, limits on against off.

``python -m pbds.bench.hardware_limits mug [--mujoco] [--scenarios 1,2,3,4,5]``: the five mug
scenarios, kinematic rollout (and the MuJoCo loop at 1 kHz, the limits passed to it);
``python -m pbds.bench.hardware_limits cost [--reps N]``: the mug scene's compiled call with
the limits on against off in one process (run it pinned: ``taskset -c 1``), its HLO instruction
counts and per-call times (each call timed alone, the two interleaved, 60 states of scenario
5's limited rollout); ``python -m pbds.bench.hardware_limits perturbed [--mujoco]``: the 32
perturbed mug runs of
``pbds.bench.panda_robustness`` (seed 0, limits on; one vmapped kinematic rollout, then each
run in MuJoCo); ``python -m pbds.bench.hardware_limits reach [--mujoco] [--problems DIR]``: the
MotionBenchMaker problems (default ``tests/data/mbm``) with the reaching-scene builder
(``pbds.scenes.reach``, the ``pbds bench mbm`` controller), in the MuJoCo loop on a scene
whose boxes are the problem's boxes (cylinders are not in the MuJoCo model: their contacts
are not counted, the ratios are).

Ratios are the worst over the run and the joints of |x_i| / x_max,i of the Panda's published
limits: joint velocity, commanded acceleration, jerk (differences of the commanded
acceleration at the rate of the loop: each sample of the kinematic rollout, each 1 ms period
in MuJoCo), motor torque (MuJoCo). The kinematic rollout's acceleration is its velocities'
differences (what an independent check reads), its jerk their second differences; for the
mug also the commanded ones (``*_cmd``: the scene's ``traj.a`` and its differences).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from pbds.errors import PBDSError
from pbds.robots.limits import PANDA_LIMITS

__all__ = [
    "ReachSimScene",
    "cost_figures",
    "kinematic_ratios",
    "mug_rows",
    "perturbed_rows",
    "reach_rows",
]

LIM = PANDA_LIMITS


def kinematic_ratios(v: np.ndarray, dt: float) -> dict[str, float]:
    """Worst velocity, acceleration and jerk ratios of sampled velocities v (N, 7)."""
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return {
        "velocity": float(LIM.ratios("velocity", v).max()),
        "acceleration": float(LIM.ratios("acceleration", a).max()),
        "jerk": float(LIM.ratios("jerk", j).max()),
    }


def _mujoco_figures(result: dict) -> dict[str, float]:
    """A MuJoCo run's largest limit ratios and its robot-obstacle contacts."""
    hw = result["hardware"]
    ratios = {k: hw[k]["max_ratio"] for k in ("velocity", "acceleration", "jerk", "torque")}
    return ratios | {"contacts": result["contacts"]["robot_obstacle"]}


def mug_rows(scenarios: Any = (1, 2, 3, 4, 5), mujoco: bool = False) -> list[dict]:
    """One row per scenario, limits setting and run (kinematic, MuJoCo)."""
    from pbds.demos.sim import simulate_scene
    from pbds.scenes import mug_grasp
    from pbds.scenes.mug_tasks import MugDesign

    rows = []
    for s in scenarios:
        for on in (False, True):
            scene = mug_grasp(int(s), design=MugDesign(hardware_limits=on))
            traj = scene.rollout()
            ev = scene.evaluate(traj)
            base = {"scenario": int(s), "limits": on}
            r = kinematic_ratios(np.asarray(traj.v), float(scene.dt))
            a = np.asarray(traj.a)  # the commanded accelerations at the samples
            r["acceleration_cmd"] = float(LIM.ratios("acceleration", a).max())
            r["jerk_cmd"] = float(LIM.ratios("jerk", np.diff(a, axis=0) / scene.dt).max())
            rows.append(base | {"run": "kinematic", "grasp": ev["grasp_time"]} | r)
            rows[-1]["success"] = bool(ev["success"])
            print(rows[-1], flush=True)
            if mujoco:
                res = simulate_scene(
                    scene, kinematic=traj, reference=None, limits=scene.hardware_limits
                )
                grasp = res["scene_evaluate_sim"]["all"].get("grasp_time", np.nan)
                rows.append(
                    base
                    | {"run": "mujoco", "grasp": grasp, "success": res["success"]}
                    | _mujoco_figures(res)
                )
                print(rows[-1], flush=True)
    return rows


def perturbed_rows(mujoco: bool = False) -> list[dict]:
    """One row per perturbed run (and per MuJoCo run), the mug scene's default design."""
    from pbds.bench import panda_robustness as pr
    from pbds.demos.sim import simulate_scene

    cases = pr.generate(0)
    out, _ = pr.rollout_cases(cases)
    dt = float(cases[0].scene.dt)
    rows = []
    for j, c in enumerate(cases):
        rec = pr.evaluate_case(c, out, j)
        base = {"case": c.name, "cls": c.cls, "success": bool(rec["success"])}
        base |= {"goal_or_rest": bool(rec["goal_or_rest"]), "inside": bool(rec["inside"])}
        rows.append(base | {"run": "kinematic"} | kinematic_ratios(out["qd"][j], dt))
        print(rows[-1], flush=True)
    for c in cases if mujoco else ():
        res = simulate_scene(c.scene, reference=None, limits=c.scene.hardware_limits)
        rows.append(
            {"case": c.name, "cls": c.cls, "run": "mujoco", "success": res["success"]}
            | _mujoco_figures(res)
        )
        print(rows[-1], flush=True)
    return rows


@dataclasses.dataclass
class ReachSimScene:
    """A reaching problem in the scene interface of ``pbds.sim.Simulator``: the policy's
    compiled call bound to its world and goal, the problem's boxes, no mug (far away)."""

    policy: Any
    q0: np.ndarray
    duration: float
    obstacle_boxes: list
    dt: float = 0.01
    mug_radius: float = 0.04
    mug_height: float = 0.105

    def __post_init__(self) -> None:
        self.robot = self.policy.robot
        self.qd0 = np.zeros(7)
        self.initial_state = jnp.zeros((), jnp.int64)
        f, w, g = self.policy.jit(), self.policy.world, self.policy.goal
        self.acceleration = lambda q, qd, t, state: (f(q, qd, w, g), state)
        self.hardware_limits = self.policy.stage and self.robot.hardware_limits

    def mug_position(self, t: float) -> np.ndarray:
        return np.array([3.0, 3.0, 0.0])


def _boxes(world: Any) -> list:
    """The problem's boxes as ``(name, centre, R_world_box, half extents)`` (no floor: some
    starts are below the base's plane, under a table)."""
    out = []
    for k, (c, R, size) in enumerate(
        zip(world.box_centre, world.box_rotation, world.box_size, strict=True)
    ):
        out.append((f"box{k}", np.asarray(c), np.asarray(R), np.asarray(size) / 2))
    return out


def reach_rows(problems: str | Path = "tests/data/mbm", mujoco: bool = False) -> list[dict]:
    """One row per problem, limits setting and run; ``success``: the goal within 0.05 rad at
    the end (10 s) and no mesh collision (``pbds.bench.mbm.judge``)."""
    from pbds.bench.mbm.controllers import open_hand_panda
    from pbds.bench.mbm.judge import MeshJudge
    from pbds.bench.mbm.loader import SCENARIOS, ProblemSet
    from pbds.bench.mbm.reach_controller import CAPACITY, FINGERS, to_world
    from pbds.scenes import JointGoal, ReachDesign, reach
    from pbds.sim import Simulator, hardware_usage
    from pbds.world import World

    robot = open_hand_panda()
    ps = ProblemSet(problems)
    judge = MeshJudge()
    lo, hi = robot.joint_limits
    rows = []
    for on in (False, True):
        design = ReachDesign(hardware_limits=on)
        pol = reach(
            robot, World.empty(CAPACITY), JointGoal(robot.q0), design, contact_groups=(FINGERS,)
        )
        for s, i in ps.select(SCENARIOS, 1, 10**6):
            p = ps.load(s, i)
            allowed = judge.grasped_object(p.world, p.q_goal)
            bound = pol.with_inputs(
                to_world(p.world, allowed), JointGoal(np.clip(p.q_goal, lo, hi))
            )
            base = {"problem": p.name, "limits": on}
            try:
                traj = bound.rollout(p.q_start, duration=10.0, dt=0.01, on_error="return")
            except PBDSError as e:  # a refused start is a row too
                rows.append(base | {"run": "kinematic", "error": type(e).__name__})
                print(rows[-1], flush=True)
                continue
            q, v = np.asarray(traj.x), np.asarray(traj.v)
            err = float(np.abs(q[-1] - p.q_goal).max())
            collided = judge.judge(p.world, q, traj.t, allowed).collided
            row = base | {"run": "kinematic", "success": err < 0.05 and not collided}
            rows.append(row | {"collided": collided} | kinematic_ratios(v, 0.01))
            print(rows[-1], flush=True)
            if mujoco:
                scene = ReachSimScene(bound, np.asarray(p.q_start), 10.0, _boxes(p.world))
                rec = Simulator(scene, limits=scene.hardware_limits or None).run(
                    show_progress=False
                )
                hw = hardware_usage(rec)
                err = float(np.abs(rec.q[-1] - p.q_goal).max())
                rows.append(
                    base
                    | {"run": "mujoco", "success": err < 0.05 and rec.aborted is None}
                    | {k: hw[k]["max_ratio"] for k in ("velocity", "acceleration", "jerk")}
                    | {"torque": hw["torque"]["max_ratio"]}
                    | {"contacts": int(rec.contacts_obstacle.sum())}
                    | {"touched": sorted({e.obstacle for e in rec.events})}
                )
                print(rows[-1], flush=True)
    return rows


def cost_figures(reps: int = 16, states: int = 60) -> dict[str, Any]:
    """Same-run cost of scenario 5's compiled call, limits off and on: HLO instructions, the
    median per-call time [us] and three ratios (sum of each state's fastest call, median of
    the per-call ratios, ratio of the medians)."""
    import re
    import time

    import jax

    from pbds.scenes import mug_grasp
    from pbds.scenes.mug_tasks import MugDesign

    scenes = {k: mug_grasp(5, design=MugDesign(hardware_limits=k == "on")) for k in ("off", "on")}
    ref = scenes["on"]
    traj = ref.rollout()
    pick = set(np.linspace(0, len(traj) - 1, states).astype(int).tolist())
    args, st = [], ref.initial_state
    for k in range(len(traj)):
        q, v, t = traj.x[k], traj.v[k], float(traj.t[k])
        if k in pick:
            args.append((jnp.asarray(q), jnp.asarray(v), jnp.asarray(t), st))
        _, st = ref.acceleration(q, v, t, st)
    out: dict[str, Any] = {}
    for name, sc in scenes.items():
        f = sc._core.accel
        jax.block_until_ready(f(sc._mug, *args[0]))
        text = f.lower(sc._mug, *args[0]).compile().as_text()
        out[f"hlo_{name}"] = len(re.findall(r" [a-z][\w\-]*\(", text))
    T: dict[str, list[float]] = {"off": [], "on": []}
    for rep in range(reps):
        for a in args:
            for name in ("off", "on") if rep % 2 else ("on", "off"):
                sc = scenes[name]
                t0 = time.perf_counter()
                jax.block_until_ready(sc._core.accel(sc._mug, *a))
                T[name].append(time.perf_counter() - t0)
    off, on = (1e6 * np.asarray(T[k]).reshape(reps, -1) for k in ("off", "on"))
    out |= {"median_off_us": float(np.median(off)), "median_on_us": float(np.median(on))}
    out["ratio_minima"] = float(on.min(axis=0).sum() / off.min(axis=0).sum())
    out["ratio_per_call"] = float(np.median(on / off))
    out["ratio_medians"] = out["median_on_us"] / out["median_off_us"]
    return out


def main(argv: Any = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m pbds.bench.hardware_limits")
    ap.add_argument("what", choices=("mug", "perturbed", "reach", "cost"))
    ap.add_argument("--reps", type=int, default=16)
    ap.add_argument("--mujoco", action="store_true")
    ap.add_argument("--scenarios", default="1,2,3,4,5")
    ap.add_argument("--problems", default="tests/data/mbm")
    a = ap.parse_args(argv)
    if a.what == "mug":
        mug_rows([int(s) for s in a.scenarios.split(",")], a.mujoco)
    elif a.what == "perturbed":
        perturbed_rows(a.mujoco)
    elif a.what == "cost":
        print(cost_figures(a.reps))
    else:
        reach_rows(a.problems, a.mujoco)


if __name__ == "__main__":
    main()
