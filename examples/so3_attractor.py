"""SO(3) attractor + SO(3) damping: Phi = |R - R_goal|_F^2, charts re-centred automatically."""

import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds.manifolds import so3_exp

R_GOAL = np.asarray(so3_exp(jnp.array([0.5, -1.0, 2.0])))
R_START = np.asarray(so3_exp(jnp.array([-1.0, 0.3, 0.2])))


def build() -> pbds.Policy:
    M = manifolds.SO3()
    g = jnp.asarray(R_GOAL.reshape(9))
    return pbds.Policy(
        M,
        [
            tasks.Attractor(maps.Identity(M), potential=lambda x: jnp.sum((x - g) ** 2)),
            tasks.Damping(maps.Identity(M), gain=3.0),
        ],
    )


def angle_to_goal(R: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) of R_goal^T R for each R (..., 3, 3)."""
    c = (np.einsum("ij,...ij->...", R_GOAL, R) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def run(duration: float = 10.0, dt: float = 0.01) -> dict:
    w = np.array([0.5, -2.0, 1.0])
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    traj = pbds.rollout(build(), R_START.reshape(9), (R_START @ W).reshape(9), duration, dt)
    R = traj.x.reshape(-1, 3, 3)
    return {
        "final_angle": float(angle_to_goal(R[-1])),
        "charts": sorted(set(traj.charts)),
        "traj": traj,
    }


if __name__ == "__main__":
    out = run()
    print(
        f"angle to goal at the end {np.degrees(out['final_angle']):.3f} deg; "
        f"charts used {out['charts']}"
    )
