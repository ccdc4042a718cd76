"""R^2 distance attractor + S^1 damping of the angular position around a point, among box
obstacles or among sphere (circle) obstacles (the PBDS.jl planar examples)."""

import sys

import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL = np.array([0.0, 0.0])
START = np.array([-3.0, -2.5])
CIRCLES = (np.array([[-1.5, -1.0], [0.8, -1.6], [-0.4, 1.2]]), np.array([0.5, 0.6, 0.4]))
BOXES = (
    np.array([[-1.5, -1.2], [1.0, -1.5]]),
    np.array([[0.5, 0.3], [0.3, 0.6]]),
    np.array([[[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]], np.eye(2)]),
)


def build(obstacles: str = "spheres") -> pbds.Policy:
    R2 = manifolds.Euclidean(2)
    if obstacles == "spheres":
        obstacle_map = maps.DistanceToSphere(*CIRCLES)
    else:
        c, h, R = BOXES
        obstacle_map = maps.DistanceToBox(c, h, R, rounding=0.05)
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL), potential=lambda y: y[0] ** 2),
            # damping of the angular position around a point inside the first obstacle (an S^1
            # task; the map is singular only at that point, which the robot cannot reach)
            tasks.Damping(maps.AngularPositionAroundPoint(CIRCLES[0][0]), 0.5),
            tasks.Damping(maps.Identity(R2), gain=2.0),
            tasks.Obstacle(obstacle_map, barrier=(1.0, 2.0), beta=2.0),
        ],
    )


def run(obstacles: str = "spheres", duration: float = 20.0, dt: float = 0.01) -> dict:
    policy = build(obstacles)
    traj = pbds.rollout(policy, START, np.array([0.5, 0.0]), duration, dt)
    d = np.array([pbds.barrier_distances(policy, x).min() for x in traj.x[::10]])
    return {
        "final_error": float(np.linalg.norm(traj.x[-1] - GOAL)),
        "min_clearance": float(d.min()),
        "traj": traj,
    }


if __name__ == "__main__":
    kind = sys.argv[1] if len(sys.argv) > 1 else "spheres"
    out = run(kind)
    print(
        f"{kind}: distance to goal {out['final_error']:.2e}, "
        f"min clearance {out['min_clearance']:.3f}"
    )
