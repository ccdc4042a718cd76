"""Concrete manifolds: Euclidean(n), Sphere(n) (angles for n = 1, stereographic for n >= 2),
SO3() (exponential coordinates about several centres) and Product(M1, M2, ...)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import int_at_least
from pbds.errors import DomainError
from pbds.manifolds.base import Manifold

__all__ = ["SO3", "Euclidean", "Product", "Sphere"]

Array = jax.Array


def _dimension(n: Any, what: str) -> int:
    """``n`` as a Python int >= 1 (DomainError for 0, negatives, 2.5, strings, bools, None)."""
    return int_at_least(n, f"{what}: n", 1)


@pytree
class _OfDimension(Manifold):
    """A manifold of dimension ``n`` (an int >= 1, checked), its one field."""

    n: int = static()

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _dimension(self.n, f"{type(self).__name__}(n)"))

    @property
    def dim(self) -> int:
        return self.n


@pytree
class Euclidean(_OfDimension):
    """R^n with its single global chart, the identity (name ``"identity"``)."""

    @property
    def embed_dim(self) -> int:
        return self.n

    @property
    def chart_names(self) -> tuple[str, ...]:
        return ("identity",)

    @property
    def is_euclidean(self) -> bool:
        return True

    def chart_to_embedding(self, chart: Any, p: Array) -> Array:
        return p

    def embedding_to_chart(self, chart: Any, x: Array) -> Array:
        return x

    def choose_chart(self, x: Array) -> Array:
        return jnp.zeros((), jnp.int32)

    def chart_margin(self, chart: Any, x: Array) -> Array:
        return jnp.asarray(jnp.inf)

    def project(self, x: Array) -> Array:
        return x

    def project_tangent(self, x: Array, v: Array) -> Array:
        return v

    def __repr__(self) -> str:
        return f"Euclidean({self.n})"


def _pole_sign(chart: Any) -> Any:
    """+1 for chart 0, -1 for chart 1: the two charts of a sphere are one formula with this
    sign (no branch: with a traced chart index, ``lax.switch`` would put both charts, and
    their derivatives in every jet, into the program; measured on a 4-task S^2 policy)."""
    if isinstance(chart, (int, np.integer)):
        return 1.0 - 2.0 * int(chart)
    return jnp.where(jnp.asarray(chart) == 0, 1.0, -1.0)


@pytree
class Sphere(_OfDimension):
    """The unit sphere S^n in R^(n+1).

    n = 1: angle charts ``"angle"`` on (-pi, pi) (singular at (-1, 0)) and ``"angle_shifted"``
    on (0, 2 pi) (singular at (1, 0)); x = (cos t, sin t). Chosen: ``"angle"`` when x_0 >= 0.

    n >= 2: stereographic charts (eq. 14). ``"north"`` projects from the north pole,
    p = x[:n] / (1 - x_n); ``"south"`` from the south pole, p = x[:n] / (1 + x_n); the
    transition is p -> p / |p|^2 both ways. Chosen: the chart whose pole lies in the other
    hemisphere from x (``"north"`` when x_n < 0, else ``"south"``).
    """

    @property
    def embed_dim(self) -> int:
        return self.n + 1

    @property
    def chart_names(self) -> tuple[str, ...]:
        return ("angle", "angle_shifted") if self.n == 1 else ("north", "south")

    # -- charts ---------------------------------------------------------------------------
    def chart_to_embedding(self, chart: Any, p: Array) -> Array:
        if self.n == 1:
            return jnp.stack([jnp.cos(p[0]), jnp.sin(p[0])])
        s = jnp.sum(p**2)
        last = _pole_sign(chart) * jnp.reshape(s - 1.0, (1,))
        return jnp.concatenate([2.0 * p, last]) / (1.0 + s)

    def embedding_to_chart(self, chart: Any, x: Array) -> Array:
        sign = _pole_sign(chart)
        if self.n == 1:
            # chart 1: atan2(-x1, -x0) + pi, the angle on (0, 2 pi)
            return jnp.arctan2(sign * x[1:2], sign * x[0:1]) + 0.5 * (1.0 - sign) * jnp.pi
        return x[:-1] / (1.0 - sign * x[-1])

    def choose_chart(self, x: Array) -> Array:
        if self.n == 1:
            return jnp.where(x[0] >= 0.0, 0, 1).astype(jnp.int32)
        return jnp.where(x[-1] < 0.0, 0, 1).astype(jnp.int32)

    def chart_margin(self, chart: Any, x: Array) -> Array:
        """Geodesic angle from x to the chart's singular point (n = 1: (-1, 0) for chart 0,
        (1, 0) for chart 1; n >= 2: the chart's pole, +e_n for "north", -e_n for "south")."""
        xs = x / jnp.linalg.norm(x)
        cos = -_pole_sign(chart) * xs[0] if self.n == 1 else _pole_sign(chart) * xs[-1]
        return jnp.arccos(jnp.clip(cos, -1.0, 1.0))

    # -- projections ----------------------------------------------------------------------
    def project(self, x: Array) -> Array:
        return x / jnp.linalg.norm(x)

    def project_tangent(self, x: Array, v: Array) -> Array:
        return v - (v @ x) * x / (x @ x)

    def distance_to_manifold(self, x: Array) -> Array:
        return jnp.abs(jnp.linalg.norm(x) - 1.0)

    def project_state(self, x: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """One norm and one dot product: xp = x / |x|, s = v . xp, vp = v - s xp, distance
        ||x| - 1|, residual |s| / (1 + |v|) (= the default's, as |xp| = 1)."""
        n = jnp.linalg.norm(x)
        xp = x / n
        s = v @ xp
        return xp, v - s * xp, jnp.abs(n - 1.0), jnp.abs(s) / (1.0 + jnp.linalg.norm(v))

    def __repr__(self) -> str:
        return f"Sphere({self.n})"


# -- SO(3) ---------------------------------------------------------------------------------
def _hat(w: Array) -> Array:
    z = jnp.zeros((), w.dtype)
    return jnp.array([[z, -w[2], w[1]], [w[2], z, -w[0]], [-w[1], w[0], z]])


def so3_exp(w: Array) -> Array:
    """Rodrigues' formula, exp(hat(w)) for w (3,), with series near w = 0."""
    t2 = w @ w
    small = t2 < 1e-8
    t2s = jnp.where(small, 1.0, t2)
    t = jnp.sqrt(t2s)
    a = jnp.where(small, 1.0 - t2 / 6.0, jnp.sin(t) / t)
    b = jnp.where(small, 0.5 - t2 / 24.0, (1.0 - jnp.cos(t)) / t2s)
    K = _hat(w)
    return jnp.eye(3) + a * K + b * (K @ K)


def so3_log(R: Array) -> Array:
    """The rotation vector of R (3, 3) for rotation angles below pi (not near pi).

    Smooth in a neighbourhood of SO(3) in R^(3x3) minus the angle-pi set.
    """
    c = jnp.clip((jnp.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    vee = 0.5 * jnp.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s2 = vee @ vee  # sin^2(theta)
    small = s2 < 1e-8
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    theta = jnp.arctan2(s, c)
    factor = jnp.where(small, 1.0 + s2 / 6.0, theta / s)
    return factor * vee


_SO3_CENTRES = np.stack(
    [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
)


_SO3_SIGNS = np.stack([np.diag(C) for C in _SO3_CENTRES])


def _centre_signs(chart: Any) -> Any:
    """The diagonal (3,) of the chart's centre C_k (no branch; see ``_pole_sign``)."""
    if isinstance(chart, (int, np.integer)):
        return jnp.asarray(_SO3_SIGNS[int(chart)])
    return jnp.asarray(_SO3_SIGNS)[jnp.asarray(chart, jnp.int32)]


@pytree
class SO3(Manifold):
    """Rotations, embedded as 3x3 matrices flattened row-major in R^9.

    Charts: exponential coordinates about centres C_k: R = C_k exp(hat(p)), |p| < pi. The
    default centres are the identity and the rotations by pi about x, y and z (names
    ``"identity"``, ``"x"``, ``"y"``, ``"z"``); every rotation lies within 2 pi / 3 of one of
    them, so the automatic choice (the nearest centre) stays at least pi / 3 from the chart's
    singular set |p| = pi.
    """

    @property
    def dim(self) -> int:
        return 3

    @property
    def embed_dim(self) -> int:
        return 9

    @property
    def chart_names(self) -> tuple[str, ...]:
        return ("identity", "x", "y", "z")

    def chart_to_embedding(self, chart: Any, p: Array) -> Array:
        # C_k is diagonal (+-1): C_k exp(hat(p)) scales the rows, one formula for every chart
        return (_centre_signs(chart)[:, None] * so3_exp(p)).reshape(9)

    def embedding_to_chart(self, chart: Any, x: Array) -> Array:
        return so3_log(_centre_signs(chart)[:, None] * x.reshape(3, 3))

    def choose_chart(self, x: Array) -> Array:
        R = x.reshape(3, 3)
        # trace(C^T R) is largest for the nearest centre.
        traces = jnp.einsum("kij,ij->k", jnp.asarray(_SO3_CENTRES), R)
        return jnp.argmax(traces).astype(jnp.int32)

    def chart_margin(self, chart: Any, x: Array) -> Array:
        """pi minus the rotation angle between x and the chart's centre."""
        R = self.project(x).reshape(3, 3)
        traces = jnp.einsum("kij,ij->k", jnp.asarray(_SO3_CENTRES), R)
        cos = jnp.clip((traces - 1.0) / 2.0, -1.0, 1.0)
        return jnp.pi - jnp.arccos(cos)[chart]

    def project(self, x: Array) -> Array:
        U, _, Vt = jnp.linalg.svd(x.reshape(3, 3))
        d = jnp.sign(jnp.linalg.det(U @ Vt))
        return (U @ jnp.diag(jnp.array([1.0, 1.0, d])) @ Vt).reshape(9)

    def project_tangent(self, x: Array, v: Array) -> Array:
        R, V = x.reshape(3, 3), v.reshape(3, 3)
        A = R.T @ V
        return (R @ (0.5 * (A - A.T))).reshape(9)

    def distance_to_manifold(self, x: Array) -> Array:
        R = x.reshape(3, 3)
        return jnp.linalg.norm(R.T @ R - jnp.eye(3)) + jnp.abs(jnp.linalg.det(R) - 1.0)

    def __repr__(self) -> str:
        return "SO3()"


@pytree
class Product(Manifold):
    """M1 x M2 x ...: embedding and chart coordinates are concatenated.

    Chart indices are mixed-radix numbers over the factors' charts (the first factor varies
    slowest); names join the factors' chart names with ``"*"``.
    """

    factors: tuple[Manifold, ...] = static()

    def __init__(self, *factors: Manifold) -> None:
        if len(factors) == 1 and isinstance(factors[0], (tuple, list)):
            factors = tuple(factors[0])
        if not factors or not all(isinstance(f, Manifold) for f in factors):
            raise DomainError("Product needs one or more Manifold factors")
        object.__setattr__(self, "factors", tuple(factors))

    @property
    def dim(self) -> int:
        return sum(f.dim for f in self.factors)

    @property
    def embed_dim(self) -> int:
        return sum(f.embed_dim for f in self.factors)

    @property
    def is_euclidean(self) -> bool:
        return all(f.is_euclidean for f in self.factors)

    @property
    def chart_names(self) -> tuple[str, ...]:
        names = [""]
        for f in self.factors:
            names = [f"{a}*{b}" if a else b for a in names for b in f.chart_names]
        return tuple(names)

    def _radix(self) -> list[int]:
        """Place values of each factor's chart digit."""
        out, acc = [], 1
        for f in reversed(self.factors):
            out.append(acc)
            acc *= f.num_charts
        return out[::-1]

    def split_chart(self, chart: Any) -> list[Any]:
        digits = []
        for f, place in zip(self.factors, self._radix(), strict=True):
            digits.append((chart // place) % f.num_charts)
        return digits

    def join_charts(self, charts: list[Any]) -> Any:
        total = 0
        for c, place in zip(charts, self._radix(), strict=True):
            total = total + c * place
        return total

    def _split(self, v: Array, sizes: list[int]) -> list[Array]:
        idx = np.cumsum(sizes)[:-1]
        return jnp.split(v, idx)

    def chart_to_embedding(self, chart: Any, p: Array) -> Array:
        parts = self._split(p, [f.dim for f in self.factors])
        cs = self.split_chart(chart)
        return jnp.concatenate(
            [f.chart_to_embedding(c, q) for f, c, q in zip(self.factors, cs, parts, strict=True)]
        )

    def embedding_to_chart(self, chart: Any, x: Array) -> Array:
        parts = self._split(x, [f.embed_dim for f in self.factors])
        cs = self.split_chart(chart)
        return jnp.concatenate(
            [f.embedding_to_chart(c, y) for f, c, y in zip(self.factors, cs, parts, strict=True)]
        )

    def choose_chart(self, x: Array) -> Array:
        parts = self._split(x, [f.embed_dim for f in self.factors])
        cs = [f.choose_chart(y) for f, y in zip(self.factors, parts, strict=True)]
        return jnp.asarray(self.join_charts(cs), jnp.int32)

    def chart_margin(self, chart: Any, x: Array) -> Array:
        parts = self._split(x, [f.embed_dim for f in self.factors])
        cs = self.split_chart(chart)
        return jnp.min(
            jnp.stack(
                [
                    jnp.asarray(f.chart_margin(c, y), float)
                    for f, c, y in zip(self.factors, cs, parts, strict=True)
                ]
            )
        )

    def project(self, x: Array) -> Array:
        parts = self._split(x, [f.embed_dim for f in self.factors])
        return jnp.concatenate([f.project(y) for f, y in zip(self.factors, parts, strict=True)])

    def project_tangent(self, x: Array, v: Array) -> Array:
        sizes = [f.embed_dim for f in self.factors]
        xs, vs = self._split(x, sizes), self._split(v, sizes)
        return jnp.concatenate(
            [f.project_tangent(a, b) for f, a, b in zip(self.factors, xs, vs, strict=True)]
        )

    def distance_to_manifold(self, x: Array) -> Array:
        parts = self._split(x, [f.embed_dim for f in self.factors])
        return sum(f.distance_to_manifold(y) for f, y in zip(self.factors, parts, strict=True))

    def __repr__(self) -> str:
        return "Product(" + ", ".join(repr(f) for f in self.factors) + ")"
