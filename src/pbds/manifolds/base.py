"""The manifold interface: charts, embeddings and chart choice.

Every manifold here is embedded in a Euclidean space R^d. Points and velocities cross the
public API in embedding coordinates; charts are numbered ``0 .. num_charts - 1`` and named by
``chart_names``. A chart index may be a Python int (the chart is fixed at trace time) or a
traced integer (the chart is chosen at run time with ``lax.switch``).

Conventions (all chart maps are smooth on an open neighbourhood of their domain in R^d, so
``jax.jvp`` of ``embedding_to_chart`` along a tangent vector is the chart velocity):

- ``chart_to_embedding(chart, p)``: (dim,) chart coordinates -> (embed_dim,) point.
- ``embedding_to_chart(chart, x)``: (embed_dim,) point -> (dim,) chart coordinates.
- ``choose_chart(x)``: the chart this manifold prefers at x (far from that chart's singular
  set); a traced int32.
- ``project(x)`` / ``project_tangent(x, v)``: nearest point / orthogonal tangent projection.
- ``distance_to_manifold(x)``: how far an ambient point is from the manifold (for validation).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds.errors import DomainError

__all__ = ["Manifold", "check_manifold", "switch_chart"]

Array = jax.Array


def switch_chart(chart: Any, branches: list[Any], *args: Any) -> Any:
    """Call ``branches[chart](*args)``; static dispatch for Python ints, lax.switch otherwise."""
    if len(branches) == 1:
        return branches[0](*args)
    if isinstance(chart, (int, np.integer)):
        return branches[int(chart)](*args)
    return jax.lax.switch(jnp.asarray(chart, jnp.int32), branches, *args)


class Manifold:
    """Abstract embedded manifold with an atlas of numbered charts."""

    @property
    def dim(self) -> int:
        raise NotImplementedError

    @property
    def embed_dim(self) -> int:
        raise NotImplementedError

    @property
    def chart_names(self) -> tuple[str, ...]:
        raise NotImplementedError

    @property
    def num_charts(self) -> int:
        return len(self.chart_names)

    @property
    def is_euclidean(self) -> bool:
        """True when the only chart is the identity of R^dim (no chart work needed)."""
        return False

    def chart_index(self, chart: int | str) -> int:
        """The index of a chart given by name or index."""
        if isinstance(chart, str):
            if chart not in self.chart_names:
                raise DomainError(
                    f"{self!r} has no chart {chart!r}; its charts are {self.chart_names}"
                )
            return self.chart_names.index(chart)
        c = int(chart)
        if not 0 <= c < self.num_charts:
            raise DomainError(f"{self!r} has charts 0..{self.num_charts - 1}, got {c}")
        return c

    def chart_to_embedding(self, chart: Any, p: Array) -> Array:
        raise NotImplementedError

    def embedding_to_chart(self, chart: Any, x: Array) -> Array:
        raise NotImplementedError

    def choose_chart(self, x: Array) -> Array:
        raise NotImplementedError

    def chart_margin(self, chart: Any, x: Array) -> Array:
        """A positive number that shrinks to 0 at the singular set of ``chart`` (for tests)."""
        raise NotImplementedError

    def project(self, x: Array) -> Array:
        raise NotImplementedError

    def project_tangent(self, x: Array, v: Array) -> Array:
        raise NotImplementedError

    def distance_to_manifold(self, x: Array) -> Array:
        return jnp.linalg.norm(self.project(x) - x)

    def tangent_residual(self, x: Array, v: Array) -> Array:
        """|v - project_tangent(x, v)| / (1 + |v|): how far v is from the tangent space."""
        return jnp.linalg.norm(v - self.project_tangent(x, v)) / (1.0 + jnp.linalg.norm(v))

    def project_state(self, x: Array, v: Array) -> tuple[Array, Array, Array, Array]:
        """(xp, vp, distance of x from M, tangent residual of v at xp), xp = project(x),
        vp = project_tangent(xp, v): what a validated call checks and evaluates at (a fast
        path may share the pieces; the default composes the four methods above). On a
        Euclidean manifold (``is_euclidean``, products of them too) every x is on M and every
        v tangent: (x, v, 0, 0) with no op (|x - x| would cost 3 kernels)."""
        if self.is_euclidean:
            zero = jnp.zeros((), x.dtype)
            return x, v, zero, zero
        xp = self.project(x)
        return (
            xp,
            self.project_tangent(xp, v),
            self.distance_to_manifold(x),
            self.tangent_residual(xp, v),
        )

    # Derived, generic: velocities and accelerations through charts.
    def tangent_to_chart(self, chart: Any, x: Array, v: Array) -> tuple[Array, Array]:
        """(p, pdot) = (phi(x), Dphi(x) v) for the chart map phi = embedding_to_chart."""
        return jax.jvp(lambda y: self.embedding_to_chart(chart, y), (x,), (v,))

    def tangent_to_embedding(
        self, chart: Any, p: Array, pdot: Array, pddot: Array | None = None
    ) -> tuple[Array, Array, Array]:
        """(x, v, a) of the curve through chart coordinates (p, pdot, pddot)."""
        pddot = jnp.zeros_like(p) if pddot is None else pddot

        def emb_dot(p_, pd_):
            return jax.jvp(lambda y: self.chart_to_embedding(chart, y), (p_,), (pd_,))

        (x, v), (_, a) = jax.jvp(emb_dot, (p, pdot), (pdot, pddot))
        return x, v, a


def check_manifold(manifold: Any, who: str) -> Manifold:
    """``manifold``, when it is a :class:`Manifold`; DomainError "``who`` needs a Manifold"
    otherwise (the first check of every policy constructor)."""
    if not isinstance(manifold, Manifold):
        raise DomainError(f"{who} needs a Manifold, got {type(manifold).__name__}")
    return manifold
