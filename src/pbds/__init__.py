"""pbds: composable geometric motion policies with Pullback Bundle Dynamical Systems."""

from __future__ import annotations

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from pbds import manifolds, maps, tasks  # noqa: E402
from pbds.errors import (  # noqa: E402
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)
from pbds.policy import Node, Policy, TaskTree  # noqa: E402
from pbds.rollout import Trajectory, rollout, rollout_batch  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ConstraintViolationError",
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
    "manifolds",
    "maps",
    "rollout",
    "rollout_batch",
    "tasks",
]
