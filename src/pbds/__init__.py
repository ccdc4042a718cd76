"""pbds: composable geometric motion policies with Pullback Bundle Dynamical Systems."""

from __future__ import annotations

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from pbds.errors import (  # noqa: E402
    ConstraintViolationError,
    DomainError,
    IllPosedPolicyError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)

__version__ = "0.1.0"

__all__ = [
    "ConstraintViolationError",
    "DomainError",
    "IllPosedPolicyError",
    "NonFiniteError",
    "OffManifoldError",
    "PBDSError",
    "ShapeError",
    "__version__",
]
