"""Fig. 5a: the same S^2 attractor rolled out in the north, south and switching charts."""

import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
START = -GOAL


def build() -> pbds.Policy:
    S2 = manifolds.Sphere(2)
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL), potential=lambda y: y[0] ** 2),
            tasks.Damping(maps.Identity(S2), gain=4.0),
        ],
    )


def run(duration: float = 15.0, dt: float = 0.01) -> dict:
    policy = build()
    v0 = np.array([2.0, 1.0, 1.0])
    v0 -= (v0 @ START) * START
    trajs = {
        c: pbds.rollout(policy, START, v0, duration, dt, charts=c)
        for c in ("north", "south", "switch")
    }
    xn, xs, xw = (trajs[c].x for c in ("north", "south", "switch"))
    total = np.sum(
        np.linalg.norm(xn - xs, axis=1)
        + np.linalg.norm(xs - xw, axis=1)
        + np.linalg.norm(xw - xn, axis=1)
    )
    return {
        "summed_distance": float(total),
        "final_error": float(np.linalg.norm(xw[-1] - GOAL)),
        "trajs": trajs,
    }


if __name__ == "__main__":
    out = run()
    print(
        f"summed chart-to-chart distance {out['summed_distance']:.2e}, "
        f"distance to goal {out['final_error']:.2e}"
    )
