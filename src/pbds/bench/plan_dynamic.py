"""The dynamic check of the plan-guided policy: a ball crosses the planned path while the arm
follows it.

Scene: the open-hand Panda over a table (a box whose top is 2 cm below the base), a joint
goal that swings the arm across the front (joint 1 from -1.1 to 1.1 rad) and one sphere slot.
Per seeded motion: radius ``r ~ U(0.05, 0.1)`` m, speed ``v ~ U(0.2, 0.5)`` m/s, a horizontal
direction at a random angle to the hand's path; the ball is placed so that it reaches the
hand's position at the path's middle (progress L / 2 of a nominal run without it) at the time
the hand gets there, and moves on at constant velocity (``World.v_world_obj``). Its line must
pass the robot's base axis at least ``BASE_CLEARANCE`` + r away (headings drawn again until
it does): a ball aimed at the base column hits the shoulder, whose spheres no joint can move
away from it (a sphere on joint 1's axis has no lever arm; near it the speed needed to
escape grows as 1 / lever: 8 rad/s measured before the run went non-finite, in 3 of the 20
motions of seed 0 drawn without this rule). That is a collision no controller can avoid,
not a crossing of the path. The plan is
made before the ball appears (the nominal plan), so only the policy's barriers (and a replan
when the ball invalidates the path) can avoid it.

A run passes when it reaches the goal (``|q - q_goal|_inf < 0.05`` rad at the end) with no
collision: the smallest distance between the ball and the robot's *meshes* (MuJoCo's Panda,
:class:`pbds.bench.mbm.judge.MeshJudge`'s vertices, every sample) stays > 0, and every
constraint of the policy's own sphere model stays > 0. The policy integrates 4 RK4 steps per
period (``TrackSettings.substeps``: the ball's barrier is stiff). Needs the ``mbm`` and ``plan``
extras.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.world import Capacity, World

__all__ = ["BASE_CLEARANCE", "Q_GOAL", "Q_START", "figure", "motions", "page", "run"]

BASE_CLEARANCE = 0.25
"""The smallest distance (m, plus the ball's radius) between a ball's line and the base's
vertical axis."""

Q_START = np.array([-1.1, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785])
Q_GOAL = np.array([1.1, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785])


def motions(n: int, seed: int = 0, admissible: Any = None) -> list[tuple[float, float, float]]:
    """n seeded (radius m, speed m/s, heading rad relative to the hand's path) triples; a
    heading for which ``admissible(radius, heading)`` is False is drawn again."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r, v = float(rng.uniform(0.05, 0.1)), float(rng.uniform(0.2, 0.5))
        heading = float(rng.uniform(0.4, 2.7))
        while admissible is not None and not admissible(r, heading):
            heading = float(rng.uniform(0.4, 2.7))
        out.append((r, v, heading))
    return out


def _direction(along: np.ndarray, heading: float) -> np.ndarray:
    """The horizontal unit direction at ``heading`` (rad) from ``along``."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([c * along[0] - s * along[1], s * along[0] + c * along[1], 0.0])


def _world(ball: tuple[Any, Any, float] | None) -> World:
    w = World.empty(Capacity(sphere=1, box=1))
    w = w.with_box(0, (0.5, 0.8, 0.02), (0.45, 0.0, -0.04), name="table")
    if ball is not None:
        p, v, r = ball
        w = w.with_sphere(0, r, p, v, name="ball")
    return w


def run(n: int = 20, seed: int = 0, duration: float = 8.0, dt: float = 0.01) -> dict:
    """The check for n seeded motions (module docstring): one record per motion and the
    nominal run; ``passed`` when every motion reaches the goal without collision."""
    from pbds.bench.mbm.controllers import open_hand_panda
    from pbds.bench.mbm.judge import MeshJudge
    from pbds.plan.track import PlanGuided, TrackSettings
    from pbds.scenes.reach import reach

    robot = open_hand_panda()
    policy = reach(robot, _world(None), Q_GOAL, contact_groups=())
    guided = PlanGuided(policy, settings=TrackSettings(substeps=4))
    judge = MeshJudge(0.04, 1e-3, 1)
    static = _world(None)
    nominal = guided.execute(Q_START, static, Q_GOAL, duration, dt)
    first = nominal.plans[0]
    L = first.length
    k_mid = int(np.argmax(nominal.progress >= 0.5 * L))
    t_mid = float(nominal.t[k_mid])
    p_mid = np.asarray(robot.frame_pose(nominal.q[k_mid], "hand_centre"))[:3, 3]
    p_next = np.asarray(robot.frame_pose(nominal.q[k_mid + 5], "hand_centre"))[:3, 3]
    along = p_next - p_mid
    along[2] = 0.0
    along /= np.linalg.norm(along)

    def admissible(r: float, heading: float) -> bool:  # the line's distance to the base axis
        d = _direction(along, heading)
        return abs(p_mid[0] * d[1] - p_mid[1] * d[0]) >= BASE_CLEARANCE + r

    records = []
    for r, speed, heading in motions(n, seed, admissible):
        d = _direction(along, heading)
        v = speed * d
        p0 = p_mid - v * t_mid
        world = _world((p0, v, r))
        ex = guided.execute(Q_START, world, Q_GOAL, duration, dt, first_plan=first)
        ball = p0[None] + ex.t[:, None] * v[None]
        mesh = np.array(
            [
                np.min(np.linalg.norm(judge.vertices(q)[0] - b, axis=1)) - r
                for q, b in zip(ex.q, ball, strict=True)
            ]
        )
        model = np.array(
            [
                min(float(x.min()) for x in policy.clearances(q, world.at(t)).values())
                for q, t in zip(ex.q[::5], ex.t[::5], strict=True)
            ]
        )
        err = float(np.max(np.abs(ex.q[-1] - Q_GOAL)))
        records.append(
            {
                "radius": r,
                "speed": speed,
                "heading": heading,
                "min_mesh_distance": float(mesh.min()),
                "min_model_clearance": float(model.min()),
                "final_error": err,
                "replans": ex.replans,
                "status": ex.status,
                "reached": err < 0.05,
                "collided": bool(mesh.min() <= 0 or model.min() <= 0),
                "t": ex.t,
                "q": ex.q,
                "ball": ball,
                "mesh_distance": mesh,
            }
        )
    ok = all(r["reached"] and not r["collided"] for r in records)
    return {
        "passed": ok,
        "t_mid": t_mid,
        "plan_length": L,
        "nominal_final_error": float(np.max(np.abs(nominal.q[-1] - Q_GOAL))),
        "records": records,
    }


def figure(result: dict, path: Any) -> None:
    """The ball-to-mesh distance over time of every motion (a line each; the nominal
    crossing time dashed), written to ``path`` (PNG, matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = result["records"]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for r in recs:
        ax.semilogy(r["t"], 100 * np.maximum(r["mesh_distance"], 1e-5), lw=0.8)
    ax.axvline(result["t_mid"], ls="--", c="k", lw=0.8)
    ax.set_ylim(0.3, 300)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("ball to robot mesh (cm)")
    closest = 100 * min(r["min_mesh_distance"] for r in recs)
    reached = sum(r["reached"] for r in recs)
    ax.set_title(
        f"{len(recs)} crossing balls: closest {closest:.2f} cm to the meshes, "
        f"{reached} / {len(recs)} at the goal"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def page(result: dict, path: Any, index: int | None = None) -> Any:
    """The 3D page (``pbds.viz.robot_page``) of motion ``index`` (default: the one that
    came closest to the meshes): the arm, the moving ball and the table."""
    from pbds.bench.mbm.controllers import open_hand_panda
    from pbds.viz.robot import ball_body, box_body, robot_page

    recs = result["records"]
    k = int(np.argmin([r["min_mesh_distance"] for r in recs])) if index is None else index
    r = recs[k]
    bodies = [
        box_body("table", (0.45, 0.0, -0.04), (0.5, 0.8, 0.02), frame=False),
        ball_body("ball", r["ball"], r["radius"], color="#e45756"),
    ]
    title = (
        f"crossing ball {k}: r {r['radius']:.3f} m, {r['speed']:.2f} m/s, "
        f"closest {100 * r['min_mesh_distance']:.1f} cm to the meshes"
    )
    return robot_page(
        path, open_hand_panda(), r["q"], r["t"], bodies, trail="hand_centre", title=title
    )
