"""Task maps between embedding coordinates (single maps and batched families)."""

from pbds.maps import jacobian, primitives, robot
from pbds.maps.base import Compose, FunctionMap, Map, ProductMap, compose, push_jet
from pbds.maps.jacobian import Jacobian
from pbds.maps.library import (
    DEFAULT_POINT_SMOOTHING,
    AngularPositionAroundPoint,
    Coordinate,
    DistanceToBox,
    DistanceToCylinder,
    DistanceToPoint,
    DistanceToSegment,
    DistanceToSphere,
    Identity,
    JointLimitDistances,
    SphereDistances,
)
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
    "DEFAULT_POINT_SMOOTHING",
    "AngularPositionAroundPoint",
    "ArmKinematics",
    "Compose",
    "Coordinate",
    "DistanceToBox",
    "DistanceToCylinder",
    "DistanceToPoint",
    "DistanceToSegment",
    "DistanceToSphere",
    "FunctionMap",
    "Identity",
    "Jacobian",
    "JointLimitDistances",
    "KinematicsLayout",
    "Map",
    "ProductMap",
    "SphereBoxDistances",
    "SphereBoxSlots",
    "SphereCapsuleSlots",
    "SphereCupDistances",
    "SphereCylinderSlots",
    "SphereDistances",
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
