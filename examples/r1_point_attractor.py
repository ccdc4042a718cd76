"""R^1 point attractor: Phi = (x - 1)^2 with damping, from x = -2 at rest."""

import numpy as np

import pbds
from pbds import manifolds, maps, tasks


def build() -> pbds.Policy:
    R1 = manifolds.Euclidean(1)
    return pbds.Policy(
        R1,
        [
            tasks.Attractor(maps.Identity(R1), potential=lambda y: (y[0] - 1.0) ** 2),
            tasks.Damping(maps.Identity(R1), gain=2.0),
        ],
    )


def run(duration: float = 10.0, dt: float = 0.01) -> dict:
    traj = pbds.rollout(build(), np.array([-2.0]), np.array([0.0]), duration, dt)
    return {"final": float(traj.x[-1, 0]), "traj": traj}


if __name__ == "__main__":
    print(f"final position {run()['final']:.6f} (goal 1.0)")
