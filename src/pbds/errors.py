"""Exception hierarchy: every error raised on purpose by ``pbds`` derives from PBDSError;
every warning it issues derives from PBDSWarning (filter them with
``warnings.simplefilter("error", pbds.errors.PBDSWarning)`` to turn them into errors)."""

from __future__ import annotations

__all__ = [
    "CommandBoundError",
    "ConfigurationError",
    "ConstraintViolationError",
    "DivergenceError",
    "DomainError",
    "IllPosedPolicyError",
    "MissingDependencyError",
    "NonFiniteError",
    "OffManifoldError",
    "OutputError",
    "PBDSError",
    "PBDSWarning",
    "ShapeError",
]


class PBDSError(Exception):
    """Root of all errors raised by pbds."""


class PBDSWarning(UserWarning):
    """Root of all warnings issued by pbds (e.g.
    :class:`pbds.robots.NoCollisionGeometryWarning`)."""


class ShapeError(PBDSError, ValueError):
    """An array has the wrong shape for the manifold, map or task."""


class OffManifoldError(PBDSError, ValueError):
    """A point (or velocity) is farther from the manifold (tangent space) than the tolerance."""


class NonFiniteError(PBDSError, FloatingPointError):
    """An input or a computed result contains NaN or inf."""


class DivergenceError(NonFiniteError):
    """A fixed-step rollout blew up: its speed left the bound the policy's energy gives
    (the step did not resolve the dynamics), whether or not it has reached inf/NaN yet."""


class DomainError(PBDSError, ValueError):
    """A task map, task or tree does not fit the manifold it is attached to, or bad parameters."""


class IllPosedPolicyError(PBDSError, ArithmeticError):
    """(A2) fails: sum_i J_i^T W_i J_i is singular, so the least-squares policy is not unique."""


class ConstraintViolationError(PBDSError, ValueError):
    """A state lies inside an obstacle or beyond a constraint (distance <= 0)."""


class CommandBoundError(PBDSError, ArithmeticError):
    """A finite result that is no command: an acceleration beyond the bound a robot sets
    (e.g. the mug scene's 20x the Panda's rated limits) or beyond float64's safe range."""


class ConfigurationError(PBDSError, RuntimeError):
    """A setting that cannot take effect now (e.g. pinning after JAX's CPU runtime started)."""


class OutputError(PBDSError, OSError):
    """An output file or folder cannot be written safely (missing, read-only, a link, ...)."""


class MissingDependencyError(PBDSError, ImportError):
    """An optional extra a call needs is not installed (the message names the ``pip install``
    line, e.g. ``pip install 'pbds[plan]'`` for the motion planner)."""
