r"""A piecewise-linear joint-space path parametrised by arc length, as fixed-size arrays.

:class:`JointPath` holds P waypoints ``q_i`` (P, n) (a shorter path padded with its last
waypoint: zero-length segments) and their cumulative arc lengths ``s_i`` (P,) (Euclidean in
joint space, rad), so a path of any vertex count up to P is new data for the same compiled
program. Trace-safe evaluations:

- :meth:`JointPath.point`: ``q(s) = q_i + (s - s_i) / (s_{i+1} - s_i) (q_{i+1} - q_i)`` for
  ``s in [s_i, s_{i+1}]``, clipped to ``[0, L]``;
- :meth:`JointPath.project`: the arc length of the point of the path nearest to q among the
  points with arc length in a window ``[s_lo, s_hi]`` (the progress of a tracker: a window
  ahead of the current progress, so a path passing near itself does not jump ahead);
- :meth:`JointPath.lead_at`: a per-waypoint quantity ``lead`` (P,) interpolated the same way
  (a tracker's extra lookahead where the path has room; zeros unless set by
  :meth:`JointPath.with_lead`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree
from pbds._validate import float_array
from pbds.errors import DomainError, NonFiniteError, ShapeError

__all__ = ["JointPath"]

Array = jax.Array


@pytree
class JointPath:
    """Waypoints ``q`` (P, n), arc lengths ``s`` (P,) and ``lead`` (P,) (module docstring)."""

    q: Array
    s: Array
    lead: Array

    @classmethod
    def of(cls, waypoints: Any, capacity: int) -> JointPath:
        """The path through ``waypoints`` (m, n), m >= 1, padded to ``capacity`` points; a
        longer one is resampled at ``capacity`` points equally spaced in arc length (its
        corners then cut by at most half a spacing). NonFiniteError / ShapeError."""
        W = float_array(waypoints, "waypoints", nonfinite=NonFiniteError)
        if W.ndim != 2 or len(W) < 1:
            raise ShapeError(f"waypoints must have shape (m >= 1, n), got {W.shape}")
        if capacity < 2:
            raise DomainError(f"a path needs a capacity >= 2, got {capacity}")
        s = _arc_lengths(W)
        if len(W) > capacity:
            u = np.linspace(0.0, s[-1], capacity)
            W = np.stack([np.interp(u, s, W[:, j]) for j in range(W.shape[1])], axis=1)
            s = _arc_lengths(W)
        pad = capacity - len(W)
        W = np.concatenate([W, np.repeat(W[-1:], pad, 0)])
        s = np.concatenate([s, np.full(pad, s[-1])])
        return cls(jnp.asarray(W), jnp.asarray(s), jnp.zeros(len(s)))

    def with_lead(self, lead: Any) -> JointPath:
        """This path with ``lead`` (P,) at its waypoints (finite; negative shortens a
        tracker's lookahead, which keeps the carrot at or ahead of the progress)."""
        x = float_array(lead, "lead", nonfinite=NonFiniteError)
        if x.shape != self.s.shape:
            raise ShapeError(f"lead must have shape {self.s.shape}, got {x.shape}")
        return JointPath(self.q, self.s, jnp.asarray(x))

    @property
    def length(self) -> Array:
        """L, the total arc length (rad)."""
        return self.s[-1]

    @property
    def end(self) -> Array:
        """The last waypoint (n,)."""
        return self.q[-1]

    def _interp(self, values: Array, s: Array) -> Array:
        s = jnp.clip(s, 0.0, self.length)
        i = jnp.clip(jnp.searchsorted(self.s, s, side="right") - 1, 0, self.s.shape[0] - 2)
        ds = self.s[i + 1] - self.s[i]
        u = jnp.where(ds > 0, (s - self.s[i]) / jnp.where(ds > 0, ds, 1.0), 0.0)
        return values[i] + u * (values[i + 1] - values[i])

    def point(self, s: Array) -> Array:
        """q(s) (n,) (module docstring; trace-safe)."""
        return self._interp(self.q, s)

    def lead_at(self, s: Array) -> Array:
        """lead(s) () (module docstring; trace-safe)."""
        return self._interp(self.lead, s)

    def project(self, q: Array, s_lo: Array, s_hi: Array) -> tuple[Array, Array]:
        """(s*, |q - q(s*)|): the arc length in [s_lo, s_hi] of the nearest path point to q
        and its distance (trace-safe; every segment clipped to the window)."""
        a, b = self.q[:-1], self.q[1:]
        sa, sb = self.s[:-1], self.s[1:]
        ds = sb - sa
        ok = ds > 0
        u = jnp.sum((q - a) * (b - a), axis=1) / jnp.where(ok, ds**2, 1.0)
        s = jnp.clip(sa + jnp.clip(u, 0.0, 1.0) * ds, jnp.maximum(sa, s_lo), jnp.minimum(sb, s_hi))
        inside = ok & (sb >= s_lo) & (sa <= s_hi)
        t = jnp.where(ok, (s - sa) / jnp.where(ok, ds, 1.0), 0.0)
        p = a + t[:, None] * (b - a)
        d = jnp.where(inside, jnp.sqrt(jnp.sum((q - p) ** 2, axis=1)), jnp.inf)
        k = jnp.argmin(d)
        none = ~jnp.any(inside)
        return jnp.where(none, jnp.clip(s_lo, 0.0, self.length), s[k]), jnp.where(
            none, jnp.sqrt(jnp.sum((q - self.point(s_lo)) ** 2)), d[k]
        )

    def waypoints(self) -> np.ndarray:
        """The waypoints without the padding (m, n) (host side)."""
        s = np.asarray(self.s)
        keep = np.r_[True, np.diff(s) > 0]
        return np.asarray(self.q)[keep]


def _arc_lengths(W: np.ndarray) -> np.ndarray:
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))]
