"""A Panda policy of MotionBenchMaker size built only from the public API, and its timings.

The policy the engine's speed is judged on (issue 14): joint damping, a joint-space goal
attractor, joint limits and one kinematics node, ``ArmKinematics(Panda(), None,
"hand_centre")``, feeding a ``SphereBoxDistances`` family of the 40 moving collision spheres
against 20 oriented boxes (800 rows) and a ``SpherePairDistances`` family of the 360
self-collision pairs. Nothing here is specific to the engine: a user writes the same code.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks
from pbds.maps.robot import ArmKinematics, SphereBoxDistances, SpherePairDistances

__all__ = ["public_panda_policy", "public_panda_states", "run"]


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


def _median_us(fn: Any, n: int) -> float:
    fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e6)


def run(quick: bool = False) -> dict[str, float]:
    """Median per-call times of the public Panda policy: the compiled ``policy.jit()`` call,
    the validated ``policy.acceleration`` and the batched evaluation of 1024 states
    (``policy.batched_acceleration``, states per second)."""
    n = 200 if quick else 2000
    policy = public_panda_policy()
    Q, QD = public_panda_states(1024)
    f = policy.jit()
    q, qd = jnp.asarray(Q[0]), jnp.asarray(QD[0])
    jit_us = _median_us(lambda: f(q, qd).block_until_ready(), n)
    acc_us = _median_us(lambda: policy.acceleration(Q[0], QD[0]), n)
    policy.batched_acceleration(Q, QD)
    reps = 3 if quick else 15
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(policy.batched_acceleration(Q, QD))
        ts.append(time.perf_counter() - t0)
    return {
        "jit_us": jit_us,
        "acceleration_us": acc_us,
        "acceleration_over_jit": acc_us / jit_us,
        "batched_evals_per_s": 1024 / float(np.median(ts)),
    }
