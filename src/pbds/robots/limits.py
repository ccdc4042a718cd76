"""Hardware limits of a robot's joints: position, velocity, acceleration, jerk, torque.

``JointLimits`` is an immutable pytree of (n,) arrays (SI units: rad or m, /s, /s^2, /s^3,
Nm or N). A value of +inf means "no limit"; every finite limit must be > 0 (velocity,
acceleration, jerk, torque) and lower < upper. Bad values raise ``pbds`` errors: NaN ->
``NonFiniteError``, a limit <= 0 or lower >= upper -> ``DomainError``, a wrong length ->
``ShapeError``.

Sources of data:

- ``PANDA_LIMITS``: the Franka Emika Panda (FR3's predecessor), from the Franka Control
  Interface documentation, "Robot and interface specifications", joint-space limits table
  (q_min/q_max, qdot_max, qddot_max, qdddot_max, tau_max; tau_dot_max = 1000 Nm/s, not a
  field here: ``PANDA_TORQUE_RATE``). These are the numbers a torque controller on the real
  arm is checked against (a violation stops the robot with a reflex error).
- ``limits_from_urdf(path)``: the ``<limit lower= upper= velocity= effort=>`` of a URDF's
  movable joints (acceleration and jerk are not URDF fields: +inf unless given).
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

from pbds._pytree import pytree
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.robots._xml import read_xml

__all__ = [
    "PANDA_LIMITS",
    "PANDA_TORQUE_RATE",
    "JointLimits",
    "UrdfLimit",
    "limits_from_urdf",
    "limits_from_urdf_joints",
]

Array = jax.Array

_RATES = ("velocity", "acceleration", "jerk", "torque")


def _vector(value: Any, name: str, n: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"JointLimits.{name} must be numbers, got {value!r}") from exc
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(f"JointLimits.{name} must be a (n,) vector, got shape {arr.shape}")
    if n is not None and arr.shape != (n,):
        raise ShapeError(f"JointLimits.{name} has {arr.size} entries for {n} joints")
    if np.any(np.isnan(arr)):
        raise NonFiniteError(f"JointLimits.{name} has NaN entries: {arr}")
    arr = arr.copy()  # the limits own their (read-only) arrays
    arr.setflags(write=False)
    return arr


@pytree
class JointLimits:
    """Per-joint hardware limits (n,) each: ``lower``, ``upper`` (position), ``velocity``,
    ``acceleration``, ``jerk``, ``torque`` (magnitudes, symmetric about 0); +inf: unlimited.

    ``JointLimits(lower, upper, velocity=inf, acceleration=inf, jerk=inf, torque=inf)``;
    scalars broadcast to every joint. ``scaled(f)`` returns the limits with the rate limits
    (not the positions) multiplied by ``f`` (e.g. 0.9 for a margin); ``ratios(name, X)`` the
    per-sample ratio |X| / limit (X (N, n)); ``with_positions(lower, upper)`` the rates with
    other position limits.
    """

    lower: Array
    upper: Array
    velocity: Array
    acceleration: Array
    jerk: Array
    torque: Array

    def __init__(
        self,
        lower: Any,
        upper: Any,
        velocity: Any = np.inf,
        acceleration: Any = np.inf,
        jerk: Any = np.inf,
        torque: Any = np.inf,
    ) -> None:
        lo = _vector(lower, "lower", None)
        n = lo.size
        hi = _vector(upper, "upper", n)
        if np.any(hi <= lo):
            bad = np.flatnonzero(hi <= lo).tolist()
            raise DomainError(f"JointLimits: lower < upper fails at joints {bad}")
        # NumPy leaves: building limits (PANDA_LIMITS at import) must not start JAX's runtime
        # (pbds.realtime.pin_cpu has to run before it)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        for name, value in zip(_RATES, (velocity, acceleration, jerk, torque), strict=True):
            v = _vector(value, name, n)
            if np.any(v <= 0):
                bad = np.flatnonzero(v <= 0).tolist()
                raise DomainError(f"JointLimits.{name} must be > 0 (inf: none), fails at {bad}")
            object.__setattr__(self, name, v)

    @property
    def dof(self) -> int:
        return int(self.lower.shape[0])

    def numpy(self, name: str) -> np.ndarray:
        """One field as a NumPy array (``name`` in lower, upper, velocity, ...)."""
        if name not in ("lower", "upper", *_RATES):
            raise DomainError(f"JointLimits has no field {name!r}")
        return np.asarray(getattr(self, name))

    def scaled(self, factor: float) -> JointLimits:
        """The same limits with velocity, acceleration, jerk and torque times ``factor`` > 0."""
        f = float(factor)
        if not (np.isfinite(f) and f > 0):
            raise DomainError(f"JointLimits.scaled needs a finite factor > 0, got {factor}")
        return JointLimits(
            self.numpy("lower"),
            self.numpy("upper"),
            *(f * self.numpy(k) for k in _RATES),
        )

    @classmethod
    def from_rates(cls, lower: Any, upper: Any, rates: Any) -> JointLimits | None:
        """The limits of joints with position limits (n,) each and ``rates`` (n, 4):
        velocity, acceleration, jerk, effort (as ``torque``) per joint (``JointSpec.rates``);
        None when no rate is finite (nothing to limit) or ``rates`` is not one per joint."""
        r = np.asarray(rates, dtype=np.float64).reshape(-1, 4)
        if r.shape[0] != np.size(lower) or not np.isfinite(r).any():
            return None
        return cls(lower, upper, *r.T)

    def with_positions(self, lower: Any, upper: Any) -> JointLimits:
        """The same rate limits with other (validated) position limits (n,) each."""
        return JointLimits(lower, upper, *(self.numpy(k) for k in _RATES))

    def ratios(self, name: str, X: Any) -> np.ndarray:
        """|X| / limit per sample and joint (X (..., n)); 0 where the limit is +inf."""
        lim = self.numpy(name) if name in _RATES else None
        if lim is None:
            raise DomainError(f"ratios: {name!r} is not one of {_RATES}")
        X = np.asarray(X, dtype=np.float64)
        if X.shape[-1:] != (self.dof,):
            raise ShapeError(f"ratios: samples of shape {X.shape} for {self.dof} joints")
        return np.abs(X) / lim

    def __repr__(self) -> str:
        return f"JointLimits(dof={self.dof})"


#: Franka Control Interface documentation, "Robot and interface specifications" (Panda).
PANDA_LIMITS = JointLimits(
    lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
    upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
    velocity=[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],  # rad/s
    acceleration=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],  # rad/s^2
    jerk=[7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],  # rad/s^3
    torque=[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],  # Nm
)

#: the Panda's joint torque-rate limit (same source), Nm/s for every joint
PANDA_TORQUE_RATE = np.full(7, 1000.0)


@dataclasses.dataclass(frozen=True)
class UrdfLimit:
    """The attributes of one URDF ``<limit>`` (None: absent), as yourdfpy's ``Limit`` has."""

    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None

    @classmethod
    def from_xml(cls, element: ET.Element | None) -> UrdfLimit:
        if element is None:
            return cls()
        return cls(*(element.get(k) for k in ("lower", "upper", "velocity", "effort")))


def _attr(limit: Any, key: str) -> float | None:
    v = getattr(limit, key)
    return None if v is None else float(v)


def limits_from_urdf_joints(
    limits: Sequence[Any],
    types: Sequence[str] | None = None,
    acceleration: Any = np.inf,
    jerk: Any = np.inf,
) -> JointLimits:
    """``JointLimits`` from the ``<limit>`` of each movable joint, in chain order.

    ``limits``: per joint an object with ``lower``, ``upper``, ``velocity``, ``effort``
    attributes (yourdfpy's ``Limit``, which the URDF loader has for its chain, or
    ``UrdfLimit``), None for a joint without ``<limit>``; ``types``: the joint types
    ("continuous": no position limit).
    Missing ``velocity``/``effort`` (or 0, URDF's "unspecified" in some exporters): +inf.
    """
    if types is not None and len(types) != len(limits):
        raise ShapeError(f"{len(types)} joint types for {len(limits)} limits")
    lo, hi, vel, eff = [], [], [], []
    for i, lim in enumerate(limits):
        kind = "revolute" if types is None else types[i]
        if kind == "continuous" or lim is None:
            lo.append(-np.inf)
            hi.append(np.inf)
        else:
            lo.append(_attr(lim, "lower") or 0.0)
            hi.append(_attr(lim, "upper") or 0.0)
        v = None if lim is None else _attr(lim, "velocity")
        e = None if lim is None else _attr(lim, "effort")
        vel.append(np.inf if not v else v)
        eff.append(np.inf if not e else e)
    return JointLimits(lo, hi, vel, acceleration, jerk, eff)


def limits_from_urdf(
    path: str | os.PathLike[str],
    joints: Sequence[str] | None = None,
    acceleration: Any = np.inf,
    jerk: Any = np.inf,
) -> JointLimits:
    """``JointLimits`` read from a URDF file's ``<limit>`` elements (stdlib XML parser).

    ``joints``: the movable joints in chain order (default: every revolute, continuous and
    prismatic joint in file order). Raises DomainError for a missing file, an unknown joint
    or a joint that is not movable.
    """
    fspath, root = read_xml(path, "URDF", "limits_from_urdf")
    movable = ("revolute", "continuous", "prismatic")
    by_name = {j.get("name"): j for j in root.iter("joint") if j.get("type") is not None}
    if joints is None:
        joints = [n for n, j in by_name.items() if j.get("type") in movable]
    chosen = []
    for n in joints:
        if n not in by_name:
            raise DomainError(f"limits_from_urdf: no joint {n!r} in {fspath!r}")
        if by_name[n].get("type") not in movable:
            raise DomainError(f"limits_from_urdf: joint {n!r} is not movable")
        chosen.append(by_name[n])
    if not chosen:
        raise DomainError(f"limits_from_urdf: {fspath!r} has no movable joints")
    return limits_from_urdf_joints(
        [UrdfLimit.from_xml(j.find("limit")) for j in chosen],
        [j.get("type") for j in chosen],
        acceleration,
        jerk,
    )
