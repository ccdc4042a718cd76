"""Shared scene builders for the tests (the paper's setups)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import pbds
from pbds import manifolds, maps, tasks

GOAL_5A = np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
START_5A = -GOAL_5A
OBSTACLES_5C = [
    ((1, 1.2, 0.8), 0.4),
    ((-0.2, 0.2, 1), 0.3),
    ((0.2, -0.2, -1), 0.3),
    ((-1.2, 1, -0.8), 0.4),
    ((-1.2, -0.9, -0.1), 0.3),
]


def tangent(x, v):
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    return v - (v @ x) * x


def v0_5a():
    return tangent(START_5A, [2.0, 1.0, 1.0])


def obstacles_5c():
    centres = np.array([(1 - r / 2) * np.array(c) / np.linalg.norm(c) for c, r in OBSTACLES_5C])
    radii = np.array([r for _, r in OBSTACLES_5C])
    return centres, radii


def policy_5a(smoothing=maps.DEFAULT_POINT_SMOOTHING):
    S2 = manifolds.Sphere(2)
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(
                maps.DistanceToPoint(GOAL_5A, smoothing=smoothing), potential=lambda y: y[0] ** 2
            ),
            tasks.Damping(maps.Identity(S2), gain=4.0),
        ],
    )


def policy_5c():
    S2 = manifolds.Sphere(2)
    c, r = obstacles_5c()
    return pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL_5A), potential=lambda y: y[0] ** 2),
            tasks.Damping(maps.Identity(S2), gain=4.0),
            tasks.Obstacle(maps.DistanceToSphere(c, r), barrier=(2.0, 2.0), beta=np.inf),
        ],
    )


def rotate(axis, angle, v):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (
        v * np.cos(angle)
        + np.cross(axis, v) * np.sin(angle)
        + axis * (axis @ v) * (1 - np.cos(angle))
    )


def hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def so3_policy(R_goal, gain=3.0):
    M = manifolds.SO3()
    g = jnp.asarray(np.asarray(R_goal).reshape(9))
    return pbds.Policy(
        M,
        [
            tasks.Attractor(maps.Identity(M), potential=lambda x: jnp.sum((x - g) ** 2)),
            tasks.Damping(maps.Identity(M), gain=gain),
        ],
    )
