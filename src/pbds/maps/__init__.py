"""Task maps between embedding coordinates (single maps and batched families)."""

from pbds.maps.base import Compose, FunctionMap, Map, ProductMap, compose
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

__all__ = [
    "DEFAULT_POINT_SMOOTHING",
    "AngularPositionAroundPoint",
    "Compose",
    "Coordinate",
    "DistanceToBox",
    "DistanceToCylinder",
    "DistanceToPoint",
    "DistanceToSegment",
    "DistanceToSphere",
    "FunctionMap",
    "Identity",
    "JointLimitDistances",
    "Map",
    "ProductMap",
    "SphereDistances",
    "compose",
]
