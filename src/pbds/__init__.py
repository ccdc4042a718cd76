"""pbds: composable geometric motion policies with Pullback Bundle Dynamical Systems."""

from __future__ import annotations

import jax as _jax

_jax.config.update("jax_enable_x64", True)
# Synchronous CPU dispatch: a policy call is a few microseconds of work, and asynchronous
# dispatch roughly triples its latency on these machines (measured in docs/BENCHMARKS.md).
_jax.config.update("jax_cpu_enable_async_dispatch", False)

from pbds import baselines, manifolds, maps, robots, tasks  # noqa: E402
from pbds.errors import (  # noqa: E402
    ConfigurationError,
    ConstraintViolationError,
    DivergenceError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)
from pbds.policy import Node, Policy, TaskTree  # noqa: E402
from pbds.rollout import Trajectory, barrier_distances, rollout, rollout_batch, rollout_policies  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "ConstraintViolationError",
    "DivergenceError",
    "DomainError",
    "IllPosedPolicyError",
    "Node",
    "NonFiniteError",
    "OffManifoldError",
    "PBDSError",
    "Policy",
    "ShapeError",
    "TaskTree",
    "Trajectory",
    "__version__",
    "barrier_distances",
    "baselines",
    "manifolds",
    "maps",
    "robots",
    "rollout",
    "rollout_batch",
    "rollout_policies",
    "tasks",
]
