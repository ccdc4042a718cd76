"""The checks of the validated policy calls and what they report: states (shape, range,
manifold membership), the bounds (``MAX_VALUE``, ``CONTACT_DISTANCE``) and the host-side
diagnosis that names the task responsible (run only on the error path: one compiled fold of
the task values, :func:`task_values`)."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._validate import MAX_LENGTH
from pbds.errors import (
    CommandBoundError,
    ConstraintViolationError,
    DomainError,
    NonFiniteError,
    OffManifoldError,
    PBDSError,
    ShapeError,
)
from pbds.fold import values
from pbds.manifolds import Manifold

__all__ = [
    "CONTACT_DISTANCE",
    "MANIFOLD_TOL",
    "MAX_VALUE",
    "as_arrays",
    "bad_result",
    "bad_state",
    "check_constraints",
    "check_on_manifold",
    "constraint_margin",
    "float_pair",
    "nonfinite_task",
    "project_state",
    "task_values",
    "validate_state",
    "violated_constraint",
]

Array = jax.Array

MANIFOLD_TOL = 1e-6
"""Largest accepted distance of an input point from the manifold (and relative tangent error)."""

MAX_VALUE = MAX_LENGTH
"""Largest magnitude of a state entry (x, v) or an acceleration entry the validated calls
accept or return (``pbds._validate.MAX_LENGTH``, 1e150: beyond it squares overflow float64)."""

CONTACT_DISTANCE = 1e-12
"""A constraint task's distance at or below this is contact: the validated calls raise
ConstraintViolationError there (the barrier metric is clamped at ``BarrierMetric.x_min`` =
1e-12, so the policy would answer with the clamp's ~1e35, not with eq. 7)."""


def constraint_margin(shares: Sequence[Any]) -> Any:
    """The smallest ``distance`` of the constraint tasks' shares (:class:`pbds.policy.Share`;
    +inf without one): <= ``CONTACT_DISTANCE`` means the state is on or inside a constraint
    (jit-able)."""
    ds = [s.distance for s in shares if s.distance is not None]
    return jnp.min(jnp.stack(ds)) if ds else jnp.asarray(jnp.inf)


@jax.jit
def task_values(policy: Any, x: Any) -> list[Any]:
    """Every leaf task's map value at the point x (embedding coordinates), depth first."""
    return values(policy.children, x)


def bad_state(x: np.ndarray, v: np.ndarray) -> PBDSError:
    """The error of a state that failed the bound check: NonFiniteError for NaN/inf, else
    DomainError for an entry beyond ``MAX_VALUE``."""
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        return NonFiniteError(f"non-finite state: x={x}, v={v}")
    big = float(max(np.max(np.abs(x)), np.max(np.abs(v))))
    return DomainError(
        f"state entries must lie within +-{MAX_VALUE:g}, got magnitude {big:.3g} "
        f"(x={x}, v={v}): beyond it squared distances and speeds overflow float64"
    )


def bad_result(policy: Any, x: np.ndarray, a: np.ndarray, cond: float) -> PBDSError:
    """The error of a result that failed its check: NonFiniteError for NaN/inf (naming the
    task, through ``policy.nonfinite_cause``), CommandBoundError for a finite acceleration
    beyond ``MAX_VALUE``."""
    if np.all(np.isfinite(a)) and np.isfinite(cond):
        return CommandBoundError(
            f"the acceleration at x={x} has an entry of magnitude {np.max(np.abs(a)):.3g}, "
            f"beyond {MAX_VALUE:g} (outside float64's safe range: not a command)"
        )
    return NonFiniteError(f"non-finite acceleration at x={x}{policy.nonfinite_cause(x)}")


def nonfinite_task(policy: Any, x: np.ndarray, probes: Any = ()) -> str:
    """A clause naming the first leaf task of ``policy`` whose map value at x (else at the
    first of ``probes``, states near x such as a step's stage points, where one is) is
    non-finite."""
    for k, y in enumerate([x, *probes]):
        vals = task_values(policy, np.asarray(y))
        for task, val in zip(policy.tasks, vals, strict=True):
            if not np.all(np.isfinite(np.asarray(val))):
                at = "" if k == 0 else f" at x={np.asarray(y)} (within the next step)"
                return f": task {task.name!r} ({type(task.map).__name__}) maps it{at} to {val}"
    return ": every task's value is finite there (a metric, force or weight is not)"


def violated_constraint(policy: Any, x: Any) -> str | None:
    """The message naming the first constraint (barrier-metric) task of ``policy``, and its
    member, at distance <= ``CONTACT_DISTANCE`` from x; None if there is none."""
    x = np.asarray(x, dtype=np.float64)
    for task, val in zip(policy.tasks, task_values(policy, x), strict=True):
        d = np.asarray(val, dtype=np.float64).reshape(-1)
        if task.metric.is_barrier and np.any(d <= CONTACT_DISTANCE):
            j = int(np.argmax(d <= CONTACT_DISTANCE))
            member = "" if task.batch is None else f" (member {j} of {d.size})"
            where = "inside" if d[j] < 0 else "on"
            return (
                f"the state x={x} is {where} the constraint of task {task.name!r}{member} "
                f"({type(task.map).__name__} distance {d[j]:.3g}): a state on or inside an "
                "obstacle or limit has no PBDS acceleration"
            )
    return None


def check_constraints(policy: Any, x: Any) -> None:
    """ConstraintViolationError when x is on or inside a constraint task of ``policy``."""
    msg = violated_constraint(policy, x)
    if msg is not None:
        raise ConstraintViolationError(msg)


# -- states: shape, range and manifold membership ----------------------------------------
def project_state(M: Manifold, x: Array, v: Array) -> tuple[Array, Array, Array, Array]:
    """(x projected onto M, v projected onto its tangent space there, the distance of x
    from M, the relative tangent error of v) (jit-able): ``M.project_state``."""
    return M.project_state(x, v)


@functools.partial(jax.jit, static_argnums=0)
def _jit_project_state(M: Manifold, x: Array, v: Array):
    return project_state(M, x, v)


def float_pair(x: Any, v: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(x, v) as float64 NumPy arrays; ShapeError(what) for anything that is not real
    numbers (strings, None, complex or boolean arrays, ragged lists)."""
    try:
        a, b = np.asarray(x), np.asarray(v)
    except (TypeError, ValueError) as e:
        raise ShapeError(f"{what}: {e}") from None
    for name, arr in (("x", a), ("v", b)):
        if arr.dtype.kind not in "iuf":
            raise ShapeError(f"{what}: {name} has dtype {arr.dtype}")
    return a.astype(np.float64, copy=False), b.astype(np.float64, copy=False)


def as_arrays(M: Manifold, x: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """(x, v) as float64 arrays of shape (M.embed_dim,) (ShapeError otherwise)."""
    d = M.embed_dim
    # the message is formatted only when a conversion is needed (float64 arrays pass)
    if not (type(x) is np.ndarray and type(v) is np.ndarray) or (
        x.dtype != np.float64 or v.dtype != np.float64
    ):
        x, v = float_pair(x, v, f"{M!r} expects x and v as arrays of {d} numbers")
    if x.shape != (d,) or v.shape != (d,):
        raise ShapeError(f"{M!r} expects x and v of shape ({d},), got {x.shape} and {v.shape}")
    return x, v


def _as_state(M: Manifold, x: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """(x, v) as float64 arrays of shape (M.embed_dim,), finite and within ``MAX_VALUE``
    (NumPy checks only)."""
    x, v = as_arrays(M, x, v)
    if not (np.all(np.abs(x) <= MAX_VALUE) and np.all(np.abs(v) <= MAX_VALUE)):
        raise bad_state(x, v)
    return x, v


def check_on_manifold(M: Manifold, x: Any, v: Any, dist: float, res: float) -> None:
    """OffManifoldError when x is farther than ``MANIFOLD_TOL`` from M or v not tangent."""
    if not dist <= MANIFOLD_TOL:
        raise OffManifoldError(f"x={x} is {dist:.2e} from {M!r} (tolerance {MANIFOLD_TOL:g})")
    if not res <= MANIFOLD_TOL:
        raise OffManifoldError(f"v={v} is not tangent to {M!r} at x (relative error {res:.2e})")


def validate_state(M: Manifold, x: Any, v: Any) -> tuple[Array, Array]:
    """Check shape, finiteness and manifold membership; return projected (x, v) arrays (one
    compiled call for the manifold checks)."""
    x, v = _as_state(M, x, v)
    xp, vp, dist, res = _jit_project_state(M, x, v)
    check_on_manifold(M, x, v, float(dist), float(res))
    return xp, vp
