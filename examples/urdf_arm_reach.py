"""Your own arm from its URDF reaches a pose among obstacles (pbds.robots.from_urdf +
pbds.scenes.reach). The arm in examples/data/arm6.urdf is a made-up six-joint arm whose
links are cylinders: from_urdf covers each with spheres (every point inside) and pairs the
links that are not neighbours for self-collision."""

from pathlib import Path

import numpy as np

from pbds.robots import from_urdf
from pbds.scenes import PoseGoal, reach
from pbds.world import Box, Capacity, HalfSpace, World

URDF = Path(__file__).resolve().parent / "data" / "arm6.urdf"

robot = from_urdf(URDF, tip="tcp")  # the chain from the root link to the tool point
world = World.from_primitives(
    [
        Box(half_extents=(0.15, 0.02, 0.2), p_world_obj=(0.45, 0.0, 0.2), name="wall"),
        HalfSpace(n_world=(0, 0, 1), p_world_obj=(0, 0, 0), name="table"),
    ],
    capacity=Capacity(box=2, halfspace=1),
)
goal = PoseGoal(p_world_goal=np.array([0.35, 0.35, 0.3]), R_world_goal=np.diag([1.0, -1.0, -1.0]))
policy = reach(robot, world, goal, frame="tcp")
q0 = np.array([0.0, 0.6, 1.2, 0.0, 1.2, 0.0])


def run(duration: float = 6.0, dt: float = 0.01) -> dict:
    traj = policy.rollout(q0, duration=duration, dt=dt)
    T = np.asarray(robot.frame_pose(traj.x[-1], "tcp"))
    cos = (np.trace(goal.R_world_goal.T @ T[:3, :3]) - 1.0) / 2.0
    clear = [min(d.min() for d in policy.clearances(q).values()) for q in traj.x[::10]]
    return {
        "position_error": float(np.linalg.norm(T[:3, 3] - goal.p_world_goal)),
        "angle_error_deg": float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))),
        "min_clearance": float(min(clear)),
    }


if __name__ == "__main__":
    out = run()
    print(
        f"tool {1e3 * out['position_error']:.1f} mm and {out['angle_error_deg']:.2f} deg from "
        f"the goal; smallest clearance {1e3 * out['min_clearance']:.1f} mm"
    )
