"""R^3 distance attractor + S^2 damping of the direction around a point, among box or sphere
obstacles (the PBDS.jl spatial examples)."""

import sys

import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL = np.array([0.0, 0.0, 0.0])
START = np.array([-2.0, 1.5, 1.0])
SPHERES = (np.array([[-1.0, 0.8, 0.5], [0.3, -0.5, 0.9]]), np.array([0.4, 0.3]))
BOXES = (np.array([[-1.0, 0.7, 0.5]]), np.array([[0.3, 0.4, 0.2]]), np.eye(3)[None])


def build(obstacles: str = "spheres") -> pbds.Policy:
    R3 = manifolds.Euclidean(3)
    if obstacles == "spheres":
        obstacle_map = maps.DistanceToSphere(*SPHERES)
    else:
        c, h, R = BOXES
        obstacle_map = maps.DistanceToBox(c, h, R, rounding=0.05)
    return pbds.Policy(
        R3,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL), potential=lambda y: y[0] ** 2),
            # damping of the direction seen from a point inside the first obstacle (an S^2 task)
            tasks.Damping(maps.AngularPositionAroundPoint(SPHERES[0][0]), 0.5),
            tasks.Damping(maps.Identity(R3), gain=2.0),
            tasks.Obstacle(obstacle_map, barrier=(1.0, 2.0), beta=2.0),
        ],
    )


def run(obstacles: str = "spheres", duration: float = 20.0, dt: float = 0.01) -> dict:
    policy = build(obstacles)
    traj = pbds.rollout(policy, START, np.array([0.0, 0.3, -0.2]), duration, dt)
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
