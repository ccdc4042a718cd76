"""A Panda policy of MotionBenchMaker size built only from the public API, and its timings.

The policy the engine's speed is judged on (issue 14; timed by
``pbds bench perf``, :func:`pbds.bench.perf.bench_panda_public`): joint damping, a joint-space goal
attractor, joint limits and one kinematics node, ``ArmKinematics(Panda(), None,
"hand_centre")``, feeding a ``SphereBoxDistances`` family of the Panda's moving collision
spheres against 20 oriented boxes and a ``SpherePairDistances`` family of its self-collision
pairs (issue 14 sized it at 40 spheres, 800 rows and 360 pairs; the conservative sphere model
has 44 moving spheres, so 880 rows, and 429 pairs). Nothing here is specific to the engine:
a user writes the same code.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds.maps.robot import ArmKinematics, SphereBoxDistances, SpherePairDistances

__all__ = ["public_panda_policy", "public_panda_states"]


def public_panda_policy(num_boxes: int = 20, seed: int = 0) -> pbds.Policy:
    """The policy described in the module docstring; boxes placed at random around the arm
    (0.35-0.9 m from the base, clear of the start configuration)."""
    panda = pbds.robots.Panda()
    rng = np.random.default_rng(seed)
    kin = ArmKinematics(panda, None, "hand_centre")
    moving = np.asarray(panda.moving_spheres)
    radii = np.asarray(panda.sphere_radii)
    angle = rng.uniform(-np.pi, np.pi, num_boxes)
    dist = rng.uniform(0.55, 0.9, num_boxes)
    centres = np.stack(
        [dist * np.cos(angle), dist * np.sin(angle), rng.uniform(0.0, 1.0, num_boxes)], 1
    )
    rotations = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(num_boxes)])
    rotations *= np.sign(np.linalg.det(rotations))[:, None, None]
    half = rng.uniform(0.02, 0.08, (num_boxes, 3))
    sphere = np.repeat(moving, num_boxes)
    box = np.tile(np.arange(num_boxes), moving.size)
    boxes = SphereBoxDistances(
        kin.layout, sphere, radii[sphere], centres[box], rotations[box], half[box]
    )
    pairs = np.asarray(panda.self_collision_pairs)
    selfc = SpherePairDistances(
        kin.layout, pairs[:, 0], pairs[:, 1], radii[pairs[:, 0]] + radii[pairs[:, 1]]
    )
    R7 = manifolds.Euclidean(7)
    lo, hi = panda.joint_limits
    goal = np.asarray(panda.q0) + 0.3
    return pbds.Policy(
        R7,
        [
            tasks.Damping(maps.Identity(R7), gain=4.0),
            tasks.Attractor(maps.Identity(R7), potential=lambda q: 5.0 * jnp.sum((q - goal) ** 2)),
            tasks.JointLimit(lo, hi),
            pbds.Node(
                kin,
                [
                    tasks.Obstacle(boxes, barrier=(2e-3, 2.0), beta=0.12, name="arm_vs_boxes"),
                    tasks.Obstacle(selfc, barrier=(2e-3, 2.0), beta=0.05, name="self"),
                ],
                name="kinematics",
            ),
        ],
    )


def public_panda_states(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """n (q, qd) states near the Panda's start configuration, (n, 7) each."""
    panda = pbds.robots.Panda()
    rng = np.random.default_rng(seed)
    q = np.asarray(panda.q0) + 0.1 * rng.normal(size=(n, 7))
    return q, 0.2 * rng.normal(size=(n, 7))
