"""Fig. 5c: an S^2 attractor among five obstacles, 50 start velocities in one batched rollout."""

import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
START = -GOAL
OBSTACLES = [
    ((1, 1.2, 0.8), 0.4),
    ((-0.2, 0.2, 1), 0.3),
    ((0.2, -0.2, -1), 0.3),
    ((-1.2, 1, -0.8), 0.4),
    ((-1.2, -0.9, -0.1), 0.3),
]
CENTRES = np.array([(1 - r / 2) * np.array(c) / np.linalg.norm(c) for c, r in OBSTACLES])
RADII = np.array([r for _, r in OBSTACLES])


def build() -> pbds.Policy:
    S2 = manifolds.Sphere(2)
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL), potential=lambda y: y[0] ** 2),
            tasks.Damping(maps.Identity(S2), gain=4.0),
            tasks.Obstacle(maps.DistanceToSphere(CENTRES, RADII), barrier=(2.0, 2.0)),
        ],
    )


def start_velocities(n: int = 50) -> np.ndarray:
    v0 = np.array([2.0, 1.0, 1.0])
    v0 -= (v0 @ START) * START
    axis = START / np.linalg.norm(START)
    out = []
    for k in range(n):
        a = 2 * np.pi * k / n
        out.append(v0 * np.cos(a) + np.cross(axis, v0) * np.sin(a))
    return np.array(out)


def run(n: int = 50, duration: float = 18.0, dt: float = 0.05) -> dict:
    V0 = start_velocities(n)
    traj = pbds.rollout_batch(build(), np.tile(START, (n, 1)), V0, duration, dt)
    clearance = np.linalg.norm(traj.x[:, :, None] - CENTRES, axis=-1) - RADII
    return {
        "max_final_error": float(np.linalg.norm(traj.x[:, -1] - GOAL, axis=1).max()),
        "min_clearance": float(clearance.min()),
        "traj": traj,
    }


if __name__ == "__main__":
    out = run()
    print(
        f"worst distance to goal {out['max_final_error']:.2e}, "
        f"min clearance {out['min_clearance']:.3f}"
    )
