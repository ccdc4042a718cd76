"""The Jacobian of an arm's kinematics in screw form, and its closed-form jet.

For a chain of revolute joints with world axes z_j and origins o_j, joint j moves every link
k > j. Column j of the Jacobian of a point P fixed to link k is ``z_j x (P - o_j) = z_j x P +
m_j`` with the moment ``m_j = o_j x z_j`` (the joint's Plücker line (z_j, m_j)), and of a unit
axis a fixed to link k it is ``z_j x a`` (both zero for j >= k). Hence the Jacobian row of a
point's distance along a unit direction g is

    g^T J_P = mask_k * (Z (P x g) + M g),      Z = (z_j)_j, M = (m_j)_j  (J, 3),

one (3,) cross product and two (J, 3) products per row, without the (3, J) Jacobian of the
point. ``ArmJacobian`` holds (Z, M) and the link of every point; the sphere-distance families
of :mod:`pbds.maps.robot` form their rows from it, and :meth:`ArmJacobian.dense` gives the
ordinary matrix for every other map.

The second-order term uses the links' spatial velocities: with ``w_k = sum_{j<k} qd_j z_j``
and ``v_k = sum_{j<k} qd_j m_j``, a point P on link k moves at ``Pdot = w_k x P + v_k`` and,
at qdd = 0, accelerates at ``alpha_k x P + w_k x Pdot + a_k`` with ``alpha_k = sum_{j<k}
qd_j zdot_j``, ``a_k = sum_{j<k} qd_j mdot_j``, ``zdot_j = w_j x z_j`` and ``mdot_j = odot_j
x z_j + o_j x zdot_j`` (``odot_j = w_j x o_j + v_j``); a unit axis a on link k has ``adot =
w_k x a`` and ``addot = alpha_k x a + w_k x adot``. Per-link sums, then O(1) per point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import FrozenIndex, pytree, static
from pbds.maps.jacobian import Jacobian, static_take

__all__ = ["ArmJacobian", "screw_jet"]

Array = jax.Array


@pytree
class ArmJacobian(Jacobian):
    """dy/dq of ``ArmKinematics`` (y = (c_0, ..., c_{S-1}, p, z, y) flat) in screw form.

    ``Z``, ``M`` (J, 3): world joint axes and moments o_j x z_j; ``points`` (S + 1, 3): the
    sphere centres and the frame origin; ``axes`` (2, 3): the frame's z and y axes; ``link``
    (S + 1,) static: the link of each point (the frame's last), joint j moving link k iff
    j < k.
    """

    Z: Array
    M: Array
    points: Array
    axes: Array
    link: FrozenIndex = static()

    @property
    def num_joints(self) -> int:
        return int(self.Z.shape[-2])

    def masks(self, idx: np.ndarray | Array) -> np.ndarray | Array:
        """(K, J) 0/1: joint j moves point idx[k] (idx static: a NumPy constant; traced: a
        gather)."""
        link = np.asarray(self.link.array)
        table = (np.arange(self.num_joints)[None, :] < link[:, None]).astype(np.float64)
        return static_take(table, idx)

    def block_rows(self, blocks: np.ndarray, g: Array, P: Array) -> Array:
        """(K, J) rows g_k^T dP_k/dq of the points ``blocks`` (K,) (block i of y is point i:
        the sphere centres, then the frame origin) along directions g (K, 3) at their
        positions P (K, 3): ``mask_k * (Z (P x g) + M g)``."""
        return self._screw_rows(g, P) * self.masks(blocks)

    def block_pair_rows(
        self, blocks_a: np.ndarray, blocks_b: np.ndarray, g: Array, P_a: Array, P_b: Array
    ) -> Array:
        """(K, J) rows g_k^T (dP_a/dq - dP_b/dq) of point pairs along g_k parallel to
        P_a - P_b (a distance's gradient): with P_b = P_a - s g, P_b x g = P_a x g, so one
        screw product per pair and the static difference of the two masks."""
        return self._screw_rows(g, P_a) * (self.masks(blocks_a) - self.masks(blocks_b))

    def _screw_rows(self, g: Array, P: Array) -> Array:
        """(K, J) rows (P x g, g) . (z_j, m_j) without the mask. As a broadcast product and a
        sum over the six screw coordinates rather than a (K, 6) x (6, J) dot: one fused loop
        instead of an XLA dot call (same-run A/B, one CPU: mug call 128 -> 104 us, 1024-state
        batch 56 -> 52 ms)."""
        screw = jnp.concatenate([self.Z, self.M], axis=-1)  # (J, 6)
        wrench = jnp.concatenate([jnp.cross(P, g), g], axis=-1)  # (K, 6)
        return jnp.sum(wrench[:, None, :] * screw[None, :, :], axis=-1)

    def twists(self, rates: Array) -> tuple[Array, Array]:
        """(w, v), each (J + 1, 3): every link's angular velocity and the linear velocity of
        its point at the world origin, ``sum_{j<k} rates_j (z_j, m_j)``, at joint rates (J,)."""
        return _prefix_sums(self.Z * rates[:, None]), _prefix_sums(self.M * rates[:, None])

    def velocities(self, w: Array, v: Array) -> tuple[Array, Array]:
        """(Pdot (S + 1, 3), adot (2, 3)) of the points and the frame axes for link twists
        (w, v): ``w_k x P + v_k`` and ``w_k x a``."""
        pl = np.asarray(self.link.array)
        return jnp.cross(w[pl], self.points) + v[pl], jnp.cross(w[pl[-1]][None], self.axes)

    def apply(self, rates: Array) -> Array:
        """(3 S + 9,) J @ rates for joint rates (J,): the points' and axes' velocities."""
        p_dot, a_dot = self.velocities(*self.twists(rates))
        return jnp.concatenate([p_dot.reshape(-1), a_dot.reshape(-1)])

    def dense(self) -> Array:
        """(3 S + 9, J) the ordinary Jacobian."""
        n = self.points.shape[0]
        mask = self.masks(np.arange(n))  # (S + 1, J)
        Jp = jnp.cross(self.Z[None], self.points[:, None, :]) + self.M[None]  # (S+1, J, 3)
        Jp = Jp * mask[..., None]
        Ja = jnp.cross(self.Z[None], self.axes[:, None, :]) * mask[-1][None, :, None]
        return jnp.concatenate(
            [
                jnp.swapaxes(Jp, 1, 2).reshape(-1, self.num_joints),
                jnp.swapaxes(Ja, 1, 2).reshape(-1, self.num_joints),
            ]
        )


def _prefix_sums(a: Array) -> Array:
    """(J + 1, 3) ``sum_{j<k} a_j`` for k = 0..J from a (J, 3), as one elementwise loop
    (unrolled; a triangular-matrix product is a separate dot kernel per call)."""
    sums = [jnp.zeros_like(a[0])]
    for j in range(a.shape[0]):
        sums.append(sums[-1] + a[j])
    return jnp.stack(sums)


def screw_jet(J: ArmJacobian, O: Array, qd: Array) -> tuple[Array, Array]:
    """(ydot, Jdot qd) of the flat (points, axes) vector at joint rates qd (J,), for its
    Jacobian ``J`` in screw form and the world joint origins ``O`` (J, 3). Formulas in the
    module docstring. Written for few XLA kernels: the link twists (w, v) and their rates
    (alpha, a) as one (J + 1, 6) prefix sum each, gathered per point in one (S + 1, 12)
    gather, and the cross products over components (elementwise, fused into the loops that
    form ydot and k)."""
    pl = np.asarray(J.link.array)
    twist = _prefix_sums(jnp.concatenate([J.Z, J.M], -1) * qd[:, None])  # (J + 1, 6): w, v
    w, v = twist[:-1, :3], twist[:-1, 3:]
    z_dot = _cross(w, J.Z)
    o_dot = _cross(w, O) + v
    m_dot = _cross(o_dot, J.Z) + _cross(O, z_dot)
    rates = _prefix_sums(jnp.concatenate([z_dot, m_dot], -1) * qd[:, None])  # alpha, a
    links = jnp.concatenate([twist, rates], -1)  # (J + 1, 12)
    at = links[pl]  # (S + 1, 12): the twist and its rate of each point's link
    wp, vp, alp, acp = at[:, 0:3], at[:, 3:6], at[:, 6:9], at[:, 9:12]
    p_dot = _cross(wp, J.points) + vp
    p_acc = _cross(alp, J.points) + _cross(wp, p_dot) + acp
    wf, af = links[pl[-1], 0:3][None], links[pl[-1], 6:9][None]
    a_dot = _cross(wf, J.axes)
    a_acc = _cross(af, J.axes) + _cross(wf, a_dot)
    u = jnp.concatenate([p_dot.reshape(-1), a_dot.reshape(-1)])
    k = jnp.concatenate([p_acc.reshape(-1), a_acc.reshape(-1)])
    return u, k


def _cross(a: Array, b: Array) -> Array:
    """``a x b`` over the last axis (3,), written over components (``jnp.cross`` slices and
    concatenates in a nested jit)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)
