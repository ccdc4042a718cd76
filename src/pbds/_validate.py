"""Construction-time input validation shared by constructors (host-side NumPy, never traced).

Every helper names the offending argument in its message and raises a ``PBDSError`` subclass:
``ShapeError`` for something that is not an array of real numbers or has the wrong shape,
``DomainError`` (or the class passed as ``nonfinite``) for NaN/inf and for values out of range.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.errors import DomainError, PBDSError, ShapeError

__all__ = [
    "ADAPTIVE_OPTIONS",
    "MAX_LENGTH",
    "chart_choice",
    "describe",
    "flag",
    "float_array",
    "int_at_least",
    "rcond_value",
    "real_scalar",
    "rollout_arguments",
    "task_chart_choice",
]

MAX_LENGTH = 1e150
"""Largest magnitude accepted for geometric parameters (centres, radii, extents, ...): their
squares (summed over a few coordinates, as every distance does) stay below float64's 1.8e308,
so a distance to a shape is never inf."""


def describe(value: Any) -> str:
    """A short repr of ``value`` for error messages (at most 80 characters)."""
    r = repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def _real_numbers(value: Any, must: str) -> np.ndarray:
    """``np.asarray(value)``; ShapeError "``must``, got ..." for None, a string or what NumPy
    cannot make an array of (the dtype is the caller's to check)."""
    if value is None or isinstance(value, (str, bytes)):
        raise ShapeError(f"{must}, got {describe(value)}")
    try:
        return np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{must}, got {describe(value)}") from exc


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
    raw = _real_numbers(value, f"{name} must be an array of real numbers")
    if raw.dtype.kind not in "iuf":
        raise ShapeError(
            f"{name} must be an array of real numbers, got dtype {raw.dtype} ({describe(value)})"
        )
    arr = raw.astype(np.float64)
    if ndim is not None and arr.ndim not in ndim:
        raise ShapeError(f"{name} must have ndim in {ndim}, got shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise ShapeError(f"{name} must not be empty, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise nonfinite(f"{name} must be finite, got {describe(value)}")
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
    raw = _real_numbers(value, f"{name} must be a real number")
    if raw.dtype.kind not in "iuf" or raw.size != 1 or raw.ndim > 1:
        raise ShapeError(f"{name} must be a real number, got {describe(value)}")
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
            raise DomainError(f"{name} must be an integer >= {low}, got {describe(value)}")
    if int(value) < low:
        raise DomainError(f"{name} must be an integer >= {low}, got {value}")
    return int(value)


def flag(value: Any, name: str) -> bool:
    """``value`` as a bool: only True or False (NumPy's too), not "no", 0 or None."""
    if not isinstance(value, (bool, np.bool_)):
        raise DomainError(f"{name} must be True or False, got {describe(value)}")
    return bool(value)


def chart_choice(value: Any, name: str = "chart", switch: bool = False) -> Any:
    """A chart argument: None, a chart name (str) or an index (an integer >= 0; the manifold
    checks its range); ``switch``: the string "switch" too (the rollouts' default)."""
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        what = "None, 'switch', " if switch else "None, "
        raise DomainError(
            f"{name} must be {what}a chart name or an integer index, got {describe(value)}"
        )
    return int_at_least(value, name, 0)


def task_chart_choice(value: Any) -> Any:
    """``task_charts``: None, one chart for every task, or a list of one per task."""
    if value is None or isinstance(value, (str, int, np.integer)):
        return chart_choice(value, "task_charts")
    if not isinstance(value, (list, tuple)):
        raise DomainError(
            "task_charts must be None, a chart name or index, or a list of them (one per "
            f"task), got {describe(value)}"
        )
    return tuple(chart_choice(c, f"task_charts[{i}]") for i, c in enumerate(value))


ADAPTIVE_OPTIONS = ("rtol", "atol", "guard", "max_substeps")
"""The options of the adaptive (``pbds.safe``) rollouts."""


def rollout_arguments(
    policy: Any,
    charts: Any,
    *,
    log_tasks: Any = False,
    return_stats: Any = False,
    adaptive: dict[str, Any] | None = None,
) -> None:
    """The arguments of a rollout that its own checks (state, duration, dt, on_error) do not
    cover: ``policy`` an object with a ``manifold`` (a Policy, a baseline, a
    TimeVaryingPolicy), ``charts``, the flags and, for ``pbds.safe``, the ``adaptive``
    options (names of ``ADAPTIVE_OPTIONS``): rtol, atol finite and > 0, guard in (0, 1),
    max_substeps an integer >= 1. DomainError otherwise, naming the argument."""
    from pbds.manifolds import Manifold

    if not isinstance(getattr(policy, "manifold", None), Manifold):
        raise DomainError(
            "a rollout needs a policy (pbds.Policy, a baseline or a TimeVaryingPolicy), got "
            f"{type(policy).__name__}"
        )
    chart_choice(charts, "charts", switch=True)
    flag(log_tasks, "log_tasks")
    flag(return_stats, "return_stats")
    if adaptive is None:
        return
    unknown = sorted(set(adaptive) - set(ADAPTIVE_OPTIONS))
    if unknown:
        raise DomainError(f"unknown rollout options {unknown}; known: {list(ADAPTIVE_OPTIONS)}")
    for key in ("rtol", "atol"):
        if key in adaptive:
            real_scalar(adaptive[key], key)
    if "guard" in adaptive:
        g = real_scalar(adaptive["guard"], "guard")
        if not g < 1:
            raise DomainError(f"guard must lie in (0, 1), got {g}")
    if "max_substeps" in adaptive:
        int_at_least(adaptive["max_substeps"], "max_substeps", 1)


def rcond_value(value: Any, name: str = "rcond") -> float:
    """A relative cut-off (``rcond`` of a policy or a pseudo-inverse): a number in [0, 1)
    (NaN would switch a check off, a negative one every pseudo-inverse cut)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise DomainError(f"{name} must be a number in [0, 1), got {describe(value)}")
    v = float(value)
    if not 0.0 <= v < 1.0:
        raise DomainError(f"{name} must be a number in [0, 1), got {value!r}")
    return v
