"""Task maps f: M -> N between embedding coordinates.

A map takes a point of the parent manifold in embedding coordinates (``x``, shape
``(domain_dim,)``) and returns the image in the embedding coordinates of its codomain N:
shape ``(N.embed_dim,)``, or ``(batch, N.embed_dim)`` for a *family* of ``batch`` homogeneous
maps (one per obstacle, sphere pair, joint, ...). Families are single objects whose parameters
carry a leading axis, so the policy vectorises over them instead of unrolling Python loops.

Jacobians and J-dot q-dot are never written per map: :meth:`Map.jet` pushes the policy's
second-order jet through any map by nested ``jax.jvp`` (:func:`push_jet`). A map with a
cheaper closed form overrides ``jet`` (the arm's kinematics and the sphere-distance families
of :mod:`pbds.maps.robot`); Jacobians travel as :class:`pbds.maps.jacobian.Jacobian` objects,
so a structured one (the arm's screw form) reaches the children that can read it. Charts of
M and N are composed automatically.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import describe as _describe
from pbds._validate import int_at_least
from pbds.errors import DomainError, ShapeError
from pbds.manifolds import Euclidean, Manifold, Product
from pbds.maps.jacobian import Dense, Jacobian

__all__ = [
    "Compose",
    "FormedMembers",
    "FunctionMap",
    "Jet",
    "Map",
    "MemberJet",
    "ProductMap",
    "compose",
    "push_jet",
]

Array = jax.Array
Jet = tuple[Array, Array, Array, Jacobian]
"""(y, ydot, Jdot qd, J): position, velocity, second-order term and Jacobian dy/dq."""


def push_jet(f: Callable[[Array], Array], jet: tuple[Array, Array, Array, Array]) -> tuple:
    """Push an array jet (y, ydot, k, J) (J an (n, m) array) through the function f by nested
    forward-mode differentiation (the reference form of every closed-form ``jet``):

        y' = f(y),  y'dot = Df ydot,  k' = Df k + D^2 f(ydot, ydot),  J' = Df J.
    """
    y, u, k, J = jet

    def f_dot(y_, u_):
        return jax.jvp(f, (y_,), (u_,))

    (y1, u1), (_, k1) = jax.jvp(f_dot, (y, u), (u, k))
    J1 = jax.vmap(lambda t: jax.jvp(f, (y,), (t,))[1], in_axes=-1, out_axes=-1)(J)
    return y1, u1, k1, J1


class MemberJet:
    """The jet of a family's K members (a single map: K = 1) with the second-order terms and
    the Jacobian rows formed on demand.

    ``y``, ``ydot`` (K, n): every member's value and velocity (what weights, energies and
    distances read). :meth:`full` gives every member's ``(k (K, n), J (K, n, m))`` (k = Jdot
    qd); :meth:`take` only those of some members, which is how the engine skips the rows of
    zero weight (``pbds.shares``). The default ``take`` gathers from ``full``; a family whose
    members' k and J are cheaper formed one by one (the sphere families of
    :mod:`pbds.maps.robot`: a screw product per member) overrides it.
    """

    y: Array
    ydot: Array

    @property
    def on_demand(self) -> bool:
        """True when :meth:`take` forms k and J for the members asked for only (cheaper than
        :meth:`full`); the engine selects rows only in such families. The default's rows are
        formed in full already: False."""
        return False

    def full(self) -> tuple[Array, Array]:
        """(k (K, n), J (K, n, m)) of every member."""
        raise NotImplementedError

    def take(self, members: Array) -> tuple[Array, Array]:
        """(k (S, n), J (S, n, m)) of the members ``members`` (S,) (an int array, traced)."""
        k, J = self.full()
        return k[members], J[members]


@pytree
class FormedMembers(MemberJet):
    """A member jet formed in full (the default of :meth:`Map.member_jet`): ``k`` (K, n)
    and ``J`` (K, n, m) arrays."""

    y: Array
    ydot: Array
    k: Array
    J: Array

    def full(self) -> tuple[Array, Array]:
        return self.k, self.J


class Map:
    """Abstract task map. Subclasses define ``codomain``, ``domain_dim`` and ``__call__``;
    they may override :meth:`jet` with a closed form, and a family :meth:`member_jet`
    with rows formed per member."""

    @property
    def codomain(self) -> Manifold:
        raise NotImplementedError

    @property
    def domain_dim(self) -> int | None:
        """Embedding dimension of the parent this map accepts (None: any)."""
        raise NotImplementedError

    @property
    def batch(self) -> int | None:
        """Number of maps in a family (None for a single map)."""
        return None

    def __call__(self, x: Array) -> Array:
        raise NotImplementedError

    def jet(self, jet: Jet) -> Jet:
        """Push the jet (y, ydot, Jdot qd, J) of the parent's coordinates through this map:
        (f(y), Df ydot, Df k + D^2 f(ydot, ydot), Df J), leading axis K for a family. The
        default is :func:`push_jet` on the dense Jacobian."""
        y, u, k, J = jet
        y1, u1, k1, J1 = push_jet(self, (y, u, k, J.dense()))
        return y1, u1, k1, Dense(J1)

    def member_jet(self, jet: Jet) -> MemberJet:
        """The jet of this map's members (:class:`MemberJet`; a single map is one member):
        by default :meth:`jet`, formed in full. Override it in a family whose members' k and
        J rows can be formed for a few members only (the engine forms them for the members
        of non-zero weight)."""
        y, u, k, J = self.jet(jet)
        D = J.dense()
        if self.batch is None:
            y, u, k, D = y[None], u[None], k[None], D[None]
        return FormedMembers(y, u, k, D)

    def out_shape(self) -> tuple[int, ...]:
        d = self.codomain.embed_dim
        return (d,) if self.batch is None else (self.batch, d)

    def check_domain(self, embed_dim: int, where: str = "") -> None:
        """Raise DomainError unless the map accepts points of R^embed_dim."""
        if self.domain_dim is not None and self.domain_dim != embed_dim:
            raise DomainError(
                f"{type(self).__name__} expects points of R^{self.domain_dim} but "
                f"{where or 'its parent'} has embedding dimension {embed_dim}"
            )


def as_array(value: Any, name: str, ndim: tuple[int, ...] | None = None) -> np.ndarray:
    """float64 numpy array with a finiteness and ndim check (construction-time validation)."""
    arr = np.asarray(value, dtype=np.float64)
    if ndim is not None and arr.ndim not in ndim:
        raise ShapeError(f"{name} must have ndim in {ndim}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DomainError(f"{name} must be finite, got {arr}")
    return arr


def family_call(one: Callable[..., Array], batch: int | None, x: Array, *params: Array) -> Array:
    """Evaluate ``one(x, *params)`` once, or vmapped over the leading axis of ``params``."""
    if batch is None:
        return one(x, *params)
    return jax.vmap(one, in_axes=(None,) + (0,) * len(params))(x, *params)


@pytree
class FunctionMap(Map):
    """A user map from any jax-traceable function ``fn(x) -> y``.

    ``fn`` maps (domain_dim,) embedding coordinates to (codomain.embed_dim,) (or
    (batch, codomain.embed_dim) when ``batch`` is set).
    """

    fn: Callable[[Array], Array] = static()
    codomain_: Manifold = static()
    domain_dim_: int | None = static(default=None)
    batch_: int | None = static(default=None)

    def __init__(
        self,
        fn: Callable[[Array], Array],
        codomain: Manifold | int,
        domain_dim: int | None = None,
        batch: int | None = None,
    ) -> None:
        if not callable(fn):
            raise DomainError(f"FunctionMap needs a function fn(x) -> y, got {_describe(fn)}")
        if not isinstance(codomain, Manifold):
            codomain = Euclidean(int_at_least(codomain, "FunctionMap codomain (a dimension)", 1))
        if domain_dim is not None:
            domain_dim = int_at_least(domain_dim, "FunctionMap domain_dim", 1)
        if batch is not None:
            batch = int_at_least(batch, "FunctionMap batch", 1)
        object.__setattr__(self, "fn", fn)
        object.__setattr__(self, "codomain_", codomain)
        object.__setattr__(self, "domain_dim_", domain_dim)
        object.__setattr__(self, "batch_", batch)

    @property
    def codomain(self) -> Manifold:
        return self.codomain_

    @property
    def domain_dim(self) -> int | None:
        return self.domain_dim_

    @property
    def batch(self) -> int | None:
        return self.batch_

    def __call__(self, x: Array) -> Array:
        y = self.fn(x)
        if y.shape != self.out_shape():
            raise ShapeError(f"FunctionMap returned shape {y.shape}, expected {self.out_shape()}")
        return y


@pytree
class Compose(Map):
    """outer o inner (inner is applied first)."""

    outer: Map
    inner: Map

    def __post_init__(self) -> None:
        for what, m in (("outer", self.outer), ("inner", self.inner)):
            if not isinstance(m, Map):
                raise DomainError(f"Compose: the {what} map must be a pbds map, got {_describe(m)}")
        if self.inner.batch is not None:
            raise DomainError("Compose: the inner map must not be a family")
        self.outer.check_domain(self.inner.codomain.embed_dim, "the inner map's codomain")

    @property
    def codomain(self) -> Manifold:
        return self.outer.codomain

    @property
    def domain_dim(self) -> int | None:
        return self.inner.domain_dim

    @property
    def batch(self) -> int | None:
        return self.outer.batch

    def __call__(self, x: Array) -> Array:
        return self.outer(self.inner(x))


def compose(*maps: Map) -> Map:
    """compose(f, g, h) = f o g o h."""
    if not maps:
        raise DomainError("compose needs at least one map")
    for i, m in enumerate(maps):
        if not isinstance(m, Map):
            raise DomainError(f"compose: argument {i} must be a pbds map, got {_describe(m)}")
    out = maps[-1]
    for m in reversed(maps[:-1]):
        out = Compose(m, out)
    return out


@pytree
class ProductMap(Map):
    """x -> (f1(x), f2(x), ...) onto the product of the codomains (Appx. A-III toggles).

    Families are allowed when all factors have the same batch size.
    """

    factors: tuple[Map, ...]

    def __init__(self, *factors: Map) -> None:
        if not factors:
            raise DomainError("ProductMap needs at least one map")
        for i, f in enumerate(factors):
            if not isinstance(f, Map):
                raise DomainError(f"ProductMap: factor {i} must be a pbds map, got {_describe(f)}")
        batches = {f.batch for f in factors}
        if len(batches) != 1:
            raise DomainError(f"ProductMap factors must share a batch size, got {batches}")
        dims = {f.domain_dim for f in factors} - {None}
        if len(dims) > 1:
            raise DomainError(f"ProductMap factors disagree on the domain: {dims}")
        object.__setattr__(self, "factors", tuple(factors))

    @property
    def codomain(self) -> Manifold:
        return Product(*(f.codomain for f in self.factors))

    @property
    def domain_dim(self) -> int | None:
        dims = [f.domain_dim for f in self.factors if f.domain_dim is not None]
        return dims[0] if dims else None

    @property
    def batch(self) -> int | None:
        return self.factors[0].batch

    def __call__(self, x: Array) -> Array:
        return jnp.concatenate([f(x) for f in self.factors], axis=-1)
