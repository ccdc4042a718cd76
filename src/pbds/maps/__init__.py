"""Task maps between embedding coordinates (single maps and batched families)."""

from pbds.maps import jacobian, library, primitives, robot
from pbds.maps.base import Compose, FunctionMap, Map, ProductMap, compose, push_jet
from pbds.maps.jacobian import Jacobian
from pbds.maps.library import *  # noqa: F403
from pbds.maps.primitives import (
    SphereBoxSlots,
    SphereCapsuleSlots,
    SphereCylinderSlots,
    SphereHalfSpaceSlots,
    SphereSlotDistances,
    SphereSphereSlots,
)
from pbds.maps.robot import (
    ArmKinematics,
    KinematicsLayout,
    SphereBoxDistances,
    SphereCupDistances,
    SpherePairDistances,
)

__all__ = [
    *library.__all__,
    "ArmKinematics",
    "Compose",
    "FunctionMap",
    "Jacobian",
    "KinematicsLayout",
    "Map",
    "ProductMap",
    "SphereBoxDistances",
    "SphereBoxSlots",
    "SphereCapsuleSlots",
    "SphereCupDistances",
    "SphereCylinderSlots",
    "SphereHalfSpaceSlots",
    "SpherePairDistances",
    "SphereSlotDistances",
    "SphereSphereSlots",
    "compose",
    "jacobian",
    "primitives",
    "push_jet",
    "robot",
]
