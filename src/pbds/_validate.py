"""Construction-time input validation shared by constructors (host-side NumPy, never traced).

Every helper names the offending argument in its message and raises a ``PBDSError`` subclass:
``ShapeError`` for something that is not an array of real numbers or has the wrong shape,
``DomainError`` (or the class passed as ``nonfinite``) for NaN/inf and for values out of range.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.errors import DomainError, PBDSError, ShapeError

__all__ = ["MAX_LENGTH", "float_array", "int_at_least", "real_scalar"]

MAX_LENGTH = 1e150
"""Largest magnitude accepted for geometric parameters (centres, radii, extents, ...): their
squares (summed over a few coordinates, as every distance does) stay below float64's 1.8e308,
so a distance to a shape is never inf."""


def _describe(value: Any) -> str:
    r = repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def float_array(
    value: Any,
    name: str,
    *,
    ndim: tuple[int, ...] | None = None,
    nonfinite: type[PBDSError] = DomainError,
    allow_empty: bool = False,
    max_abs: float | None = None,
) -> np.ndarray:
    """``value`` as a float64 NumPy array of real numbers.

    ShapeError when it is None, a string, complex, boolean, ragged or not numeric, when its
    ndim is not in ``ndim`` or (unless ``allow_empty``) when it has no elements;
    ``nonfinite`` (DomainError by default) when it holds NaN or inf; DomainError when an
    entry exceeds ``max_abs`` in magnitude.
    """
    if value is None or isinstance(value, (str, bytes)):
        raise ShapeError(f"{name} must be an array of real numbers, got {_describe(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"{name} must be an array of real numbers, got {_describe(value)}"
        ) from exc
    if raw.dtype.kind not in "iuf":
        raise ShapeError(
            f"{name} must be an array of real numbers, got dtype {raw.dtype} ({_describe(value)})"
        )
    arr = raw.astype(np.float64)
    if ndim is not None and arr.ndim not in ndim:
        raise ShapeError(f"{name} must have ndim in {ndim}, got shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise ShapeError(f"{name} must not be empty, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise nonfinite(f"{name} must be finite, got {_describe(value)}")
    if max_abs is not None and arr.size and np.max(np.abs(arr)) > max_abs:
        raise DomainError(
            f"{name} has an entry of magnitude {np.max(np.abs(arr)):.3g} > {max_abs:.3g} "
            "(beyond it squared distances overflow float64)"
        )
    return arr


def real_scalar(
    value: Any,
    name: str,
    *,
    positive: bool = True,
    allow_zero: bool = False,
    allow_inf: bool = False,
    low: float | None = None,
    high: float | None = None,
) -> float:
    """``value`` as a Python float: a real number (shape () or (1,)), not NaN.

    ``positive``: > 0 (>= 0 with ``allow_zero``); ``allow_inf``: +inf accepted; ``low`` /
    ``high``: inclusive bounds. ShapeError for non-numbers, DomainError for bad values.
    """
    if value is None or isinstance(value, (str, bytes)):
        raise ShapeError(f"{name} must be a real number, got {_describe(value)}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a real number, got {_describe(value)}") from exc
    if raw.dtype.kind not in "iuf" or raw.size != 1 or raw.ndim > 1:
        raise ShapeError(f"{name} must be a real number, got {_describe(value)}")
    v = float(raw.reshape(()))
    if np.isnan(v) or (np.isinf(v) and not (allow_inf and v > 0)):
        what = "a number or +inf" if allow_inf else "a finite number"
        raise DomainError(f"{name} must be {what}, got {v}")
    if positive and not (v > 0 or (allow_zero and v == 0)):
        raise DomainError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {v}")
    if low is not None and v < low:
        raise DomainError(f"{name} must be >= {low:g}, got {v:g}")
    if high is not None and v > high:
        raise DomainError(f"{name} must be <= {high:g}, got {v:g}")
    return v


def int_at_least(value: Any, name: str, low: int) -> int:
    """``value`` as a Python int >= ``low``: an integer (not a bool, not 2.5, not a string)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise DomainError(f"{name} must be an integer >= {low}, got {_describe(value)}")
    if int(value) < low:
        raise DomainError(f"{name} must be an integer >= {low}, got {value}")
    return int(value)
