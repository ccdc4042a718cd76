"""Manifolds with charts: Euclidean, Sphere, SO3, Product."""

from pbds.manifolds.base import Manifold, switch_chart
from pbds.manifolds.spaces import SO3, Euclidean, Product, Sphere, so3_exp, so3_log

__all__ = [
    "SO3",
    "Euclidean",
    "Manifold",
    "Product",
    "Sphere",
    "so3_exp",
    "so3_log",
    "switch_chart",
]
