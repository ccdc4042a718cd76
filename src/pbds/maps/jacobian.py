"""Jacobians as objects: the protocol through which maps share structured derivatives.

The engine pushes a second-order jet ``(y, ydot, Jdot qd, J)`` down the task tree; ``J`` =
dy/dq (n, m) is a :class:`Jacobian`, not a bare array, so that a map can hand its children a
*structured* Jacobian (the arm's screw form, :class:`pbds.maps.arm_jacobian.ArmJacobian`) and
a child that knows how to read it can form its rows without the dense matrix. Every method
has a generic default written on :meth:`Jacobian.dense`, so a new structured form only has to
provide ``dense`` and may override the products it makes cheaper:

- :meth:`Jacobian.dense` the (..., n, m) matrix;
- :meth:`Jacobian.apply` J @ v;
- :meth:`Jacobian.chain` the Jacobian of the composition ``outer o self``: ``outer @ self``
  (the identity returns ``outer`` unchanged, keeping its structure);
- :meth:`Jacobian.block_rows` rows ``g_k^T J[block_k]`` of the 3-vector blocks of y (a point
  distance's row along its gradient g), and :meth:`Jacobian.block_pair_rows` of differences
  of two blocks (a distance between two points).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static

__all__ = ["Dense", "Identity", "Jacobian", "is_zero", "static_take"]

Array = jax.Array


class Jacobian:
    """dy/dq of a jet: an (n, m) matrix (leading axes for families), maybe structured."""

    def dense(self) -> Array:
        """The (..., n, m) matrix."""
        raise NotImplementedError

    def apply(self, v: Array) -> Array:
        """J @ v for v (m,)."""
        return self.dense() @ v

    def chain(self, outer: Jacobian) -> Jacobian:
        """The Jacobian of ``f o (this map)`` when ``outer`` is f's Jacobian: outer @ self."""
        return Dense(outer.dense() @ self.dense())

    def block_rows(self, blocks: np.ndarray, g: Array, P: Array) -> Array:
        """(K, m) rows ``g_k^T J[3 b_k : 3 b_k + 3]`` for blocks b (K,) of y (static, or a
        traced int array), along directions g (K, 3); ``P`` (K, 3) the blocks' values (a
        point's position; used by structured forms, ignored here)."""
        D = self.dense()
        Jb = D[: 3 * (D.shape[0] // 3)].reshape(D.shape[0] // 3, 3, -1)[blocks]
        return jnp.einsum("ka,kam->km", g, Jb)

    def block_pair_rows(
        self, blocks_a: np.ndarray, blocks_b: np.ndarray, g: Array, P_a: Array, P_b: Array
    ) -> Array:
        """(K, m) rows ``g_k^T (J[block a_k] - J[block b_k])`` along g_k parallel to
        ``P_a - P_b``, the difference of the two blocks' values (a distance's gradient)."""
        return self.block_rows(blocks_a, g, P_a) - self.block_rows(blocks_b, g, P_b)


def static_take(table: np.ndarray, index: np.ndarray | Array) -> np.ndarray | Array:
    """``table[index]`` along the first axis: a NumPy constant for a static index (folded
    into the program), a gather for a traced one (members chosen at run time)."""
    if isinstance(index, np.ndarray):
        return table[index]
    return jnp.asarray(table)[index]


def is_zero(v: Any) -> bool:
    """Whether ``v`` is a NumPy constant of zeros (the second-order term of a Euclidean
    robot's root jet, ``PolicyBase.root_jet``): a map may then skip ``J @ v``, which XLA
    computes in full (x * 0 is not folded for floats: NaN * 0 is NaN). Measured on the
    public Panda policy: the kinematics' J @ k was 5 of its 32 kernels per call."""
    return isinstance(v, np.ndarray) and not v.any()


@pytree
class Dense(Jacobian):
    """An ordinary Jacobian matrix ``J`` (..., n, m)."""

    J: Array

    def dense(self) -> Array:
        return self.J


@pytree
class Identity(Jacobian):
    """The identity (n, n): the Jacobian of a Euclidean robot's root, never multiplied."""

    n: int = static()

    def dense(self) -> Array:
        return np.eye(self.n)  # a NumPy constant: folded (jnp.eye is an iota kernel)

    def apply(self, v: Array) -> Array:
        return v

    def chain(self, outer: Jacobian) -> Jacobian:
        return outer
