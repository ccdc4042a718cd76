"""The Panda reaches a pose among a wall, a bottle and the table (pbds.scenes.reach).

Any revolute arm works the same: ``pbds.robots.from_urdf(path)`` instead of ``Panda()``.
"""

import numpy as np

import pbds
from pbds.scenes import PoseGoal, reach
from pbds.world import Box, Capacity, Cylinder, HalfSpace, World

robot = pbds.robots.Panda()
world = World.from_primitives(
    [
        Box(half_extents=(0.1, 0.02, 0.15), p_world_obj=(0.5, 0.12, 0.15), name="wall"),
        Cylinder(radius=0.04, half_length=0.12, p_world_obj=(0.35, 0.35, 0.12), name="bottle"),
        HalfSpace(n_world=(0, 0, 1), p_world_obj=(0, 0, 0), name="table"),
    ],
    capacity=Capacity(box=4, cylinder=2, halfspace=1),  # room for more: no recompile
)
goal = PoseGoal(p_world_goal=np.array([0.5, 0.3, 0.15]), R_world_goal=np.diag([1.0, -1.0, -1.0]))
policy = reach(robot, world, goal)  # hand centre, fingers pointing down


def run(duration: float = 4.0, dt: float = 0.01) -> dict:
    traj = policy.rollout(robot.q0, duration=duration, dt=dt)
    T = np.asarray(robot.hand_pose(traj.x[-1]))
    cos = (np.trace(goal.R_world_goal.T @ T[:3, :3]) - 1.0) / 2.0
    clear = [min(d.min() for d in policy.clearances(q).values()) for q in traj.x[::10]]
    return {
        "position_error": float(np.linalg.norm(T[:3, 3] - goal.p_world_goal)),
        "angle_error_deg": float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))),
        "min_clearance": float(min(clear)),
        "traj": traj,
    }


if __name__ == "__main__":
    out = run()
    print(
        f"hand {1e3 * out['position_error']:.1f} mm and {out['angle_error_deg']:.2f} deg from "
        f"the goal; smallest clearance {1e3 * out['min_clearance']:.1f} mm"
    )
