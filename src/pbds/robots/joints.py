"""The joints of a serial chain as given to :meth:`pbds.robots.SerialRobot.build`: geometry,
position limits and rated limits (the rates of ``robot.hardware_limits``)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pbds.errors import DomainError, NonFiniteError

__all__ = ["RATES", "JointSpec"]

RATES = ("velocity", "acceleration", "jerk", "effort")
"""The rated-limit fields of a :class:`JointSpec`, in the order of :meth:`JointSpec.rates`."""


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """One joint of a chain, as given to :meth:`SerialRobot.build`.

    ``T_parent_joint`` (4, 4) is the joint frame in the parent link frame at zero displacement,
    ``axis`` (3,) the motion axis in the joint frame, ``child`` the name of the child link.
    ``lower``/``upper`` are ignored for fixed joints (use +-inf for continuous joints);
    ``velocity``, ``acceleration``, ``jerk`` and ``effort`` are the joint's rated magnitudes
    (a URDF gives ``<limit velocity= effort=>``; +inf: not given), the rates of
    :attr:`SerialRobot.hardware_limits`.
    """

    name: str
    type: str
    T_parent_joint: Any
    child: str
    axis: Any = (0.0, 0.0, 1.0)
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    effort: float = np.inf
    acceleration: float = np.inf
    jerk: float = np.inf

    def rates(self) -> tuple[float, float, float, float]:
        """(velocity, acceleration, jerk, effort), validated: numbers > 0 (+inf: none);
        DomainError otherwise (NonFiniteError for NaN)."""
        out = []
        for what in RATES:
            try:
                v = float(getattr(self, what))
            except (TypeError, ValueError) as exc:
                raise DomainError(f"joint {self.name!r}: {what} must be a number") from exc
            if np.isnan(v):
                raise NonFiniteError(f"joint {self.name!r}: {what} is NaN")
            if not v > 0:
                raise DomainError(f"joint {self.name!r}: {what} must be > 0 (inf: none), got {v}")
            out.append(v)
        return out[0], out[1], out[2], out[3]
