"""R^2 point attractor: Phi = |x - goal|^2 on the displacement map, with damping."""

import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL = np.array([1.0, 2.0])


def build() -> pbds.Policy:
    R2 = manifolds.Euclidean(2)
    g = jnp.asarray(GOAL)
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.Identity(R2), potential=lambda y: jnp.sum((y - g) ** 2)),
            tasks.Damping(maps.Identity(R2), gain=3.0),
        ],
    )


def run(duration: float = 10.0, dt: float = 0.01) -> dict:
    traj = pbds.rollout(build(), np.array([-2.0, -1.0]), np.array([1.0, 0.0]), duration, dt)
    return {"final_error": float(np.linalg.norm(traj.x[-1] - GOAL)), "traj": traj}


if __name__ == "__main__":
    print(f"distance to goal at the end: {run()['final_error']:.2e}")
