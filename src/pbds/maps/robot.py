"""Robot-kinematics task maps: one kinematics pass feeding batched sphere-distance families.

``ArmKinematics`` is the edge map of the kinematics node of an arm policy: q (n,) -> the
stacked world coordinates ``(c_0, ..., c_{S-1}, p, z, y)`` of S selected collision-sphere
centres and of one tool frame (origin p, unit z and y axes), flat of length 3 S + 9. Its
children read that vector:

- ``SphereBoxDistances``: a family of sphere-vs-oriented-box signed distances
  ``box_distance(c_i, box) - r_i`` (exact, C^{1,1} outside the box);
- ``SphereCupDistances``: a family of sphere-vs-open-cup distances ``cup_distance(c_i) - r_i``
  (zero-thickness wall and bottom, open top), all pairs sharing one cup pose (a leaf, so a
  moving cup is one replaced array);
- ``SpherePairDistances``: a family of sphere-sphere distances ``|c_a - c_b| - r_a - r_b``
  (self-collision);
- ``KinematicsLayout`` names the slices.

Derivatives: ``ArmKinematics.jet`` is the closed-form screw jet of
:mod:`pbds.maps.arm_jacobian`; its ``__call__`` carries the same first-order rule as a
``jax.custom_jvp`` (checked against plain autodiff of the FK in ``tests/test_mug_scene.py``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds import geometry
from pbds._pytree import FrozenIndex, pytree, static
from pbds.errors import DomainError, ShapeError
from pbds.manifolds import Euclidean, Manifold
from pbds.maps import lanes
from pbds.maps.arm_jacobian import ArmJacobian, screw_jet
from pbds.maps.base import Map, MemberJet, as_array
from pbds.maps.jacobian import Dense, is_zero

__all__ = [
    "ArmKinematics",
    "KinematicsLayout",
    "SphereBoxDistances",
    "SphereCupDistances",
    "SpherePairDistances",
    "cup_distance_normal",
]

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class KinematicsLayout:
    """Slices of the flat output of :class:`ArmKinematics` (S spheres, then one frame)."""

    num_spheres: int

    @property
    def dim(self) -> int:
        return 3 * self.num_spheres + 9

    @property
    def spheres(self) -> slice:
        return slice(0, 3 * self.num_spheres)

    @property
    def position(self) -> slice:
        o = 3 * self.num_spheres
        return slice(o, o + 3)

    @property
    def z_axis(self) -> slice:
        o = 3 * self.num_spheres + 3
        return slice(o, o + 3)

    @property
    def y_axis(self) -> slice:
        o = 3 * self.num_spheres + 6
        return slice(o, o + 3)

    def centres(self, x: Array) -> Array:
        """(S, 3) sphere centres from the flat vector."""
        return x[self.spheres].reshape(self.num_spheres, 3)


def _revolute_chain(robot: Any) -> Any:
    """``robot`` with its fixed joints folded away (DomainError for prismatic joints)."""
    chain = robot.without_fixed_joints()
    if any(t != "revolute" for t in chain.joint_types):
        raise DomainError("ArmKinematics supports chains of revolute (and fixed) joints only")
    return chain


@pytree
class ArmKinematics(Map):
    """q -> (selected sphere centres, tool-frame origin, tool z axis, tool y axis), flat.

    ``robot`` is a :class:`pbds.robots.SerialRobot` of revolute joints (held as static data,
    so its numpy constants fold at trace time), ``spheres`` the indices of the collision
    spheres to output (default: all), ``frame`` the tool frame (a link or extra frame name).
    ``analytic=True`` (default) uses the closed-form forward-mode rule of the module
    docstring; ``False`` differentiates the FK by plain autodiff (reference).
    """

    robot: Any = static()
    spheres: tuple[int, ...] = static()
    frame: str = static(default="hand_centre")
    analytic: bool = static(default=True)

    def __init__(
        self,
        robot: Any,
        spheres: Any = None,
        frame: str = "hand_centre",
        analytic: bool = True,
    ) -> None:
        robot = _revolute_chain(robot)
        idx = np.arange(robot.num_spheres) if spheres is None else np.asarray(spheres)
        idx = idx.astype(np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= robot.num_spheres):
            raise DomainError(f"sphere indices must be in [0, {robot.num_spheres})")
        robot.frame_index(frame)  # raises DomainError for unknown names
        object.__setattr__(self, "robot", robot)
        object.__setattr__(self, "spheres", tuple(int(i) for i in idx))
        object.__setattr__(self, "frame", str(frame))
        object.__setattr__(self, "analytic", bool(analytic))

    @property
    def layout(self) -> KinematicsLayout:
        return KinematicsLayout(len(self.spheres))

    @property
    def codomain(self) -> Manifold:
        return Euclidean(self.layout.dim)

    @property
    def domain_dim(self) -> int:
        return int(self.robot.dof)

    # -- constants (numpy, folded at trace time) -------------------------------------------
    def _constants(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        r = self.robot
        idx = np.asarray(self.spheres, dtype=np.int64)
        link = np.asarray(r.sphere_link, dtype=np.int64)[idx]
        c_local = np.asarray(r.sphere_centres_link, dtype=np.float64)[idx]
        kind, i = r.frame_index(self.frame)
        if kind == "link":
            f_link, T_lf = i, np.eye(4)
        else:
            f_link = int(r.frame_links[i])
            T_lf = np.asarray(r.T_link_frame, dtype=np.float64)[i]
        return link, c_local, T_lf, f_link

    def _links(self, q: Array) -> Array:
        return self.robot.link_poses(q)

    def _points(self, T: Array) -> tuple[Array, Array, Array, Array]:
        link, c_local, T_lf, f_link = self._constants()
        Ts = T[link]
        centres = lanes.matvec(Ts[:, :3, :3], jnp.asarray(c_local)) + Ts[:, :3, 3]
        Tf = T[f_link]
        R = Tf[:3, :3]
        p = lanes.matvec(R, jnp.asarray(T_lf[:3, 3])) + Tf[:3, 3]
        # the frame's z and y axes: R times the columns 2 and 1 of T_lf
        z, y = (lanes.matvec(R, jnp.asarray(T_lf[:3, i])) for i in (2, 1))
        return centres, p, z, y

    def _fk(self, q: Array) -> Array:
        centres, p, z, y = self._points(self._links(q))
        return jnp.concatenate([centres.reshape(-1), p, z, y])

    def __call__(self, x: Array) -> Array:
        if x.shape != (self.domain_dim,):
            raise ShapeError(f"ArmKinematics expects q of shape ({self.domain_dim},)")
        if not self.analytic:
            return self._fk(x)
        return _arm_fk(self, x)

    def jet(self, jet: tuple) -> tuple:
        """Closed-form push of (q, qd, k, J): (y, J_f qd, J_f k + D^2 f(qd, qd), J_f J) by the
        screw form of :mod:`pbds.maps.arm_jacobian` (J_f k skipped for a NumPy zero k). The
        Jacobian is ``J.chain(J_f)``: the ``ArmJacobian`` itself at a Euclidean root."""
        q, qd, k_in, J_in = jet
        out, J, origins = self._screw_form(q)
        u, kk = screw_jet(J, origins, qd)
        return out, u, kk if is_zero(k_in) else kk + J.apply(k_in), J_in.chain(J)

    def _screw_form(self, q: Array) -> tuple[Array, ArmJacobian, Array]:
        """(FK(q) flat, its Jacobian in screw form, the world joint origins (J, 3))."""
        link, _, _, f_link = self._constants()
        T = self._links(q)  # (L, 4, 4): link k is moved by joints 0..k-1
        centres, p, z, y = self._points(T)
        axes_local = np.asarray(self.robot.joint_axis, dtype=np.float64)  # in joint frames
        # Joint j rotates link j + 1 about its axis; the joint frame of a revolute joint is the
        # child link frame up to the rotation about the axis itself (which leaves it fixed).
        Tc = T[1:]
        zj = lanes.matvec(Tc[:, :3, :3], jnp.asarray(axes_local))  # (J, 3) world axes
        oj = Tc[:, :3, 3]  # (J, 3) world origins
        J = ArmJacobian(
            zj,
            jnp.cross(oj, zj),
            jnp.concatenate([centres, p[None]]),
            jnp.stack([z, y]),
            FrozenIndex(np.concatenate([link, [f_link]])),
        )
        return jnp.concatenate([centres.reshape(-1), p, z, y]), J, oj


@jax.custom_jvp
def _arm_fk(m: ArmKinematics, q: Array) -> Array:
    return m._fk(q)


@_arm_fk.defjvp
def _arm_fk_jvp(primals: tuple[Any, Array], tangents: tuple[Any, Array]):
    """(FK(q), D FK(q) qd) in closed form (the screw form's J qd)."""
    (m, q), (_, qd) = primals, tangents
    out, J, _ = m._screw_form(q)
    return out, J.apply(qd)


# -- distance families ---------------------------------------------------------------------
def _indices(values: Any, name: str, num_spheres: int) -> np.ndarray:
    idx = np.asarray(values, dtype=np.int64).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= num_spheres):
        raise DomainError(f"{name} must index the {num_spheres} spheres of the layout")
    return idx


def _radii(values: Any, k: int, name: str) -> np.ndarray:
    r = np.broadcast_to(as_array(values, name), (k,)).copy()
    if np.any(r <= 0):
        raise DomainError(f"{name} must be positive, got {r}")
    return r


class LayoutFamily(Map):
    """Base of the sphere-distance families (these and :mod:`pbds.maps.primitives`): members
    read the flat output of :class:`ArmKinematics` (``layout``, a static field of each), one
    distance each."""

    @property
    def codomain(self) -> Manifold:
        return Euclidean(1)

    @property
    def domain_dim(self) -> int:
        return self.layout.dim


class MemberwiseFamily(LayoutFamily):
    """A layout family that writes its closed-form jet for any subset of its members
    (``members_jet``): its ``jet`` is that of all members, and its rows are formed per member
    (:class:`LayoutMembers`), for the members the engine selects."""

    def members_jet(self, jet: tuple, members: Array | None) -> tuple:
        """(y, ydot, k (S,), J (S, m)) of the members ``members`` (S,) (None: all) at the
        parent's jet: one distance each."""
        raise NotImplementedError

    def jet(self, jet: tuple) -> tuple:
        y, yd, kk, J = self.members_jet(jet, None)
        return y[:, None], yd[:, None], kk[:, None], Dense(J[:, None, :])

    def members_values(self, jet: tuple) -> tuple[Array, Array]:
        """(y, ydot) (K,) of every member (what the engine reads of all members); by default
        :meth:`members_jet`'s (the rest is dead code for XLA)."""
        y, yd, _, _ = self.members_jet(jet, None)
        return y, yd

    def member_jet(self, jet: tuple) -> MemberJet:
        """Values and velocities of every member now (:meth:`members_values`); k and the
        Jacobian rows per member on demand."""
        y, yd = self.members_values(jet)
        return LayoutMembers(self, jet, y[:, None], yd[:, None])


@pytree
class LayoutMembers(MemberJet):
    """The member jet of a :class:`MemberwiseFamily` at its parent's jet ``parent``: k and J of
    selected members by the family's ``members_jet`` on those members only."""

    family: MemberwiseFamily
    parent: tuple
    y: Array
    ydot: Array

    @property
    def on_demand(self) -> bool:
        return True

    def full(self) -> tuple[Array, Array]:
        return self._kj(None)

    def take(self, members: Array) -> tuple[Array, Array]:
        return self._kj(members)

    def _kj(self, members: Array | None) -> tuple[Array, Array]:
        _, _, kk, J = self.family.members_jet(self.parent, members)
        return kk[:, None], J[:, None, :]


@pytree
class SphereBoxDistances(MemberwiseFamily):
    """Family of K signed distances ``box_distance(c_{i_k}, box_k) - r_k`` (> 0 outside).

    The parent point is the flat output of :class:`ArmKinematics` (``layout``); ``sphere``
    (K,) indexes its spheres, ``radius`` (K,) their radii, and every pair has its own box
    (``centre`` (K, 3), ``rotation`` (K, 3, 3) box-to-world, ``half_extents`` (K, 3)).
    """

    sphere: np.ndarray = static()
    radius: Array
    centre: Array
    rotation: Array
    half_extents: Array
    layout: KinematicsLayout = static()

    def __init__(self, layout, sphere, radius, centre, rotation, half_extents) -> None:
        idx = _indices(sphere, "sphere", layout.num_spheres)
        k = idx.size
        c = as_array(centre, "centre").reshape(k, 3)
        R = as_array(rotation, "rotation").reshape(k, 3, 3)
        h = as_array(half_extents, "half_extents").reshape(k, 3)
        if np.any(h <= 0):
            raise DomainError("box half extents must be positive")
        if not np.allclose(np.einsum("kji,kjl->kil", R, R), np.eye(3), atol=1e-8):
            raise DomainError("box rotations must be orthonormal")
        object.__setattr__(self, "sphere", FrozenIndex(idx))
        object.__setattr__(self, "radius", jnp.asarray(_radii(radius, k, "radius")))
        object.__setattr__(self, "centre", jnp.asarray(c))
        object.__setattr__(self, "rotation", jnp.asarray(R))
        object.__setattr__(self, "half_extents", jnp.asarray(h))
        object.__setattr__(self, "layout", layout)

    @property
    def batch(self) -> int:
        return len(self.sphere)

    def __call__(self, x: Array) -> Array:
        c = self.layout.centres(x)[self.sphere.array]
        # Box coordinates p = R^T (c - centre), signed distance of |p| - h (exact).
        p = jnp.einsum("kji,kj->ki", self.rotation, c - self.centre)
        q = jnp.abs(p) - self.half_extents
        qmax = jnp.max(q, axis=-1)
        outside = geometry.safe_norm(jnp.maximum(q, 0.0))
        d = jnp.where(qmax > 0.0, outside, qmax)
        return (d - self.radius)[:, None]

    def members_jet(self, jet: tuple, members: Array | None) -> tuple:
        """Closed-form push of the parent's jet: outside, the gradient in box coordinates is
        sign(p) m / |m| (m the positive excesses) and the Hessian (diag(active) - g g^T)/|m|;
        inside, the nearest face's normal and no curvature."""
        idx, (radius, centre, R, h) = _members_of(
            self.sphere.array, (self.radius, self.centre, self.rotation, self.half_extents), members
        )
        c, u, k = _centre_jets(self.layout, jet, idx)
        # R box-to-world; R^T maps world to box
        p, pu, pk = (lanes.rmatvec(R, v) for v in (c - centre, u, k))
        q = jnp.abs(p) - h
        qmax = lanes.max_last(q)
        sgn = jnp.where(p >= 0.0, 1.0, -1.0)
        m = jnp.maximum(q, 0.0)
        outside = qmax > 0.0  # then max m = qmax > 0, so |m| > 0
        mmax = jnp.where(outside, qmax, 1.0)
        s = m / mmax[:, None]
        ds = jnp.where(outside, mmax * jnp.sqrt(lanes.dot(s, s)), 1.0)  # |m| (safe_norm)
        # the nearest face inside: the first largest q (argmax)
        f0 = (q[:, 0] >= q[:, 1]) & (q[:, 0] >= q[:, 2])
        f1 = ~f0 & (q[:, 1] >= q[:, 2])
        face = jnp.stack([f0, f1, ~(f0 | f1)], -1)
        g = sgn * jnp.where(outside[:, None], m / ds[:, None], jnp.where(face, 1.0, 0.0))
        d = jnp.where(outside, ds, qmax)
        yd = lanes.dot(g, pu)
        active = jnp.where(q > 0.0, 1.0, 0.0)
        curv = jnp.where(outside, (lanes.dot(active * pu, pu) - yd**2) / ds, 0.0)
        kk = lanes.dot(g, pk) + curv
        y, yd, kk, gw = lanes.materialise((d - radius, yd, kk, lanes.matvec(R, g)))
        return y, yd, kk, jet[3].block_rows(idx, gw, c)

    def members_values(self, jet: tuple) -> tuple[Array, Array]:
        """(y, ydot) of every member by :func:`pbds.maps.lanes.box_distance_rates` (centres
        and velocities gathered component-major (3, K))."""
        idx = self.sphere.array
        c, u = (t[self.layout.spheres].reshape(-1, 3).T[:, idx] for t in jet[:2])
        d, dd = lanes.box_distance_rates(c, u, self.centre, self.rotation, self.half_extents)
        return d - self.radius, dd


def cup_distance_normal(x: Array, base: Array, axis: Array, radius: Array, height: Array):
    """(distance, unit gradient) of :func:`pbds.geometry.cup_distance` at x (same formula).

    The gradient is the unit vector from the nearest surface point to x (zero on the
    surface and on the axis where the wall is nearest, the safe substitutes of
    ``cup_distance``).
    """
    p = x - base
    z = p @ axis
    radial = p - z * axis
    rho = geometry.safe_norm(radial)
    e_rho = radial / jnp.where(rho > 0, rho, 1.0)
    dr = rho - radius
    dz_wall = z - jnp.clip(z, 0.0, height)
    d_wall = geometry.safe_norm(jnp.stack([dr, dz_wall]))
    dr_disc = jnp.maximum(dr, 0.0)
    d_disc = geometry.safe_norm(jnp.stack([dr_disc, z]))
    wall = d_wall <= d_disc
    d = jnp.where(wall, d_wall, d_disc)
    g_rho = jnp.where(wall, dr, dr_disc)
    g_z = jnp.where(wall, dz_wall, z)
    dsafe = jnp.where(d > 0, d, 1.0)
    n = jnp.where(d > 0, (g_rho * e_rho + g_z * axis) / dsafe, 0.0)
    return d, n


@pytree
class SphereCupDistances(LayoutFamily):
    """Family of K distances ``cup_distance(c_{i_k}) - r_k`` to one open, thin-walled cup.

    The cup (``base`` (3,) bottom centre, unit ``axis``, ``cup_radius``, ``cup_height``) is
    shared by the whole family: replacing the ``base`` leaf moves it (a moving mug). With
    ``moving=True`` each member maps to R^2: (distance, s) with ``s = -n . velocity`` the rate
    of change of the distance due to the cup's own motion (n the distance gradient,
    ``velocity`` a leaf), for the moving-obstacle barrier of ``pbds.scenes.mug_tasks``.
    """

    sphere: np.ndarray = static()
    radius: Array
    base: Array
    velocity: Array
    axis: Array
    cup_radius: Array
    cup_height: Array
    layout: KinematicsLayout = static()
    moving: bool = static(default=False)

    def __init__(
        self, layout, sphere, radius, base, cup_radius, cup_height, axis=(0, 0, 1), moving=False
    ):
        idx = _indices(sphere, "sphere", layout.num_spheres)
        a = as_array(axis, "axis", (1,))
        if a.shape != (3,) or not np.linalg.norm(a) > 0:
            raise DomainError("cup axis must be a non-zero (3,) vector")
        if not (float(cup_radius) > 0 and float(cup_height) > 0):
            raise DomainError(f"cup radius and height must be positive: {cup_radius}, {cup_height}")
        object.__setattr__(self, "sphere", FrozenIndex(idx))
        object.__setattr__(self, "radius", jnp.asarray(_radii(radius, idx.size, "radius")))
        object.__setattr__(self, "base", jnp.asarray(as_array(base, "base").reshape(3)))
        object.__setattr__(self, "velocity", jnp.zeros(3))
        object.__setattr__(self, "axis", jnp.asarray(a / np.linalg.norm(a)))
        object.__setattr__(self, "cup_radius", jnp.asarray(float(cup_radius)))
        object.__setattr__(self, "cup_height", jnp.asarray(float(cup_height)))
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "moving", bool(moving))

    @property
    def codomain(self) -> Manifold:
        return Euclidean(2 if self.moving else 1)

    @property
    def batch(self) -> int:
        return len(self.sphere)

    def __call__(self, x: Array) -> Array:
        c = self.layout.centres(x)[self.sphere.array]
        if not self.moving:
            d = jax.vmap(
                lambda p: geometry.cup_distance(
                    p, self.base, self.axis, self.cup_radius, self.cup_height
                )
            )(c)
            return (d - self.radius)[:, None]
        d, n = jax.vmap(
            lambda p: cup_distance_normal(p, self.base, self.axis, self.cup_radius, self.cup_height)
        )(c)
        return jnp.stack([d - self.radius, -(n @ self.velocity)], axis=-1)

    def jet(self, jet: tuple) -> tuple:
        """Closed-form push of the parent's jet.

        In the meridian half-plane (rho, z) the cup is the polyline (0, 0)-(R, 0)-(R, H); the
        nearest feature is a segment interior (no curvature in the plane) or one of the two
        corners (Hessian (I - e e^T) / d in the plane), and the revolution adds
        (dd/drho) |v_azimuthal|^2 / rho. With ``moving=True`` the second coordinate s is
        returned with zero derivatives: it enters the moving barrier's metric and weight by
        value only and carries no weight itself (``MovingToggleWeight``), so P and r are
        exact.
        """
        idx = self.sphere.array
        c, u, k = _centre_jets(self.layout, jet, idx)
        a, R, H = self.axis, self.cup_radius, self.cup_height
        p = c - self.base
        z = p @ a
        radial = p - z[:, None] * a
        rho = geometry.safe_norm(radial)
        on_axis = rho <= 0
        rs = jnp.where(on_axis, 1.0, rho)
        e_rho = jnp.where(on_axis[:, None], 0.0, radial / rs[:, None])
        # nearest points on the wall {rho = R, 0 <= z <= H} and the disc {z = 0, rho <= R}
        zw = jnp.clip(z, 0.0, H)
        vw = jnp.stack([rho - R, z - zw], -1)
        rd = jnp.minimum(rho, R)
        vd = jnp.stack([rho - rd, z], -1)
        dw = geometry.safe_norm(vw)
        dd = geometry.safe_norm(vd)
        wall = dw <= dd
        v2 = jnp.where(wall[:, None], vw, vd)
        corner = jnp.where(wall, (z < 0.0) | (z > H), rho > R)
        d = jnp.where(wall, dw, dd)
        pos = d > 0
        ds = jnp.where(pos, d, 1.0)
        e2 = jnp.where(pos[:, None], v2 / ds[:, None], 0.0)  # unit (d/drho, d/dz)
        g = e2[:, :1] * e_rho + e2[:, 1:] * a  # (K, 3) gradient
        u_rho = jnp.sum(u * e_rho, -1)
        u_z = u @ a
        u_perp2 = jnp.sum(u * u, -1) - u_rho**2 - u_z**2
        um = jnp.stack([u_rho, u_z], -1)
        um_e = jnp.sum(um * e2, -1)
        plane = jnp.where(corner & pos, (jnp.sum(um * um, -1) - um_e**2) / ds, 0.0)
        revol = jnp.where(on_axis, 0.0, e2[:, 0] * u_perp2 / rs)
        yd = jnp.sum(g * u, -1)
        kk = jnp.sum(g * k, -1) + plane + revol
        JJ = jet[3].block_rows(idx, g, c)
        y0 = d - self.radius
        if not self.moving:
            return y0[:, None], yd[:, None], kk[:, None], Dense(JJ[:, None, :])
        zero = jnp.zeros_like(y0)
        y = jnp.stack([y0, -(g @ self.velocity)], -1)
        return (
            y,
            jnp.stack([yd, zero], -1),
            jnp.stack([kk, zero], -1),
            Dense(jnp.stack([JJ, jnp.zeros_like(JJ)], 1)),
        )


@pytree
class SpherePairDistances(MemberwiseFamily):
    """Family of K distances ``|c_a - c_b| - r_a - r_b`` between spheres of the layout."""

    a: np.ndarray = static()
    b: np.ndarray = static()
    radius_sum: Array
    layout: KinematicsLayout = static()

    def __init__(self, layout, a, b, radius_sum) -> None:
        ia = _indices(a, "a", layout.num_spheres)
        ib = _indices(b, "b", layout.num_spheres)
        if ia.shape != ib.shape or np.any(ia == ib):
            raise DomainError("pairs need two different spheres each")
        object.__setattr__(self, "a", FrozenIndex(ia))
        object.__setattr__(self, "b", FrozenIndex(ib))
        object.__setattr__(self, "radius_sum", jnp.asarray(_radii(radius_sum, ia.size, "r")))
        object.__setattr__(self, "layout", layout)

    @property
    def batch(self) -> int:
        return len(self.a)

    def __call__(self, x: Array) -> Array:
        c = self.layout.centres(x)
        d = geometry.safe_norm(c[self.a.array] - c[self.b.array])
        return (d - self.radius_sum)[:, None]

    def members_jet(self, jet: tuple, members: Array | None) -> tuple:
        """Closed-form push of the parent's jet (the second-order term of |v| is
        |vdot_perp|^2 / |v|; zero substitutes where the centres coincide)."""
        ia, (radius_sum,) = _members_of(self.a.array, (self.radius_sum,), members)
        ib, _ = _members_of(self.b.array, (), members)
        cs = _centre_jets(self.layout, jet, None)
        (ca, ua, ka), (cb, ub, kb) = tuple(t[ia] for t in cs), tuple(t[ib] for t in cs)
        dv, du, dk = ca - cb, ua - ub, ka - kb
        n = geometry.safe_norm(dv)
        pos = n > 0
        ns = jnp.where(pos, n, 1.0)
        e = jnp.where(pos[:, None], dv / ns[:, None], 0.0)
        yd = jnp.sum(e * du, -1)
        kk = jnp.sum(e * dk, -1) + jnp.where(pos, (jnp.sum(du * du, -1) - yd**2) / ns, 0.0)
        return n - radius_sum, yd, kk, jet[3].block_pair_rows(ia, ib, e, ca, cb)


def _members_of(index: np.ndarray, params: tuple, members: Array | None) -> tuple:
    """(sphere index, params) of a family's members ``members`` (None: all; the static
    index then stays a NumPy constant)."""
    if members is None:
        return index, params
    return jnp.asarray(index)[members], tuple(p[members] for p in params)


def _centre_jets(layout: KinematicsLayout, jet: tuple, idx: Any) -> tuple:
    """(c, u, k), each (K, 3): the sphere-centre parts of a jet on the layout (spheres idx,
    or all for None)."""
    x, u, k, _ = jet
    S = layout.num_spheres
    out = tuple(t[layout.spheres].reshape(S, 3) for t in (x, u, k))
    return out if idx is None else tuple(t[idx] for t in out)
