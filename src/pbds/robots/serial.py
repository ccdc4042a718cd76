"""Serial kinematic chains with forward kinematics vectorised over joints.

A :class:`SerialRobot` is a chain ``link_0 -(joint_0)- link_1 -(joint_1)- ... - link_J``.
Joint ``i`` has a fixed origin ``T_parent_joint[i]`` (its frame in the parent link's frame at
zero displacement), a unit axis in that frame and a type (revolute, prismatic or fixed); the
child link's frame is ``T_parent_joint[i] @ motion(axis_i, q_i)``. Extra fixed frames (tool
flange, hand, fingers, ...) hang off links with constant offsets, and collision spheres are
given in link frames.

Forward kinematics builds all joint transforms with one batched expression (each motion is
``I + sin(t) A + (1 - cos(t)) B + d C`` with constant matrices ``A, B, C`` from the axis, so
``T_parent_child = O + sin(t) OA + (1 - cos(t)) OB + d OC``) and then chains them with an
unrolled product of 4x4 matrices written as multiply-and-sum, which XLA fuses. Measured for
the Panda's sphere centres after ``jit`` (2-core CPU, best-round medians): unrolled ``dot``
chain 15.5 us (``jacfwd`` 81 us), ``lax.associative_scan`` 17.7 us (29 us), fused unrolled
chain 13.6 us (21 us), so the last is used. One pass gives every link pose, extra frame and
sphere centre; everything is ``jit``/``vmap``/``jacfwd``-able. Constants derived from the
robot (``O A``, ...) are computed with numpy at trace time when the robot holds numpy arrays.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pbds._pytree import pytree, static
from pbds._validate import float_array
from pbds.errors import DomainError, NonFiniteError, ShapeError
from pbds.robots.joints import JointSpec
from pbds.robots.limits import JointLimits

__all__ = ["JOINT_TYPES", "ForwardKinematics", "JointSpec", "SerialRobot"]

JOINT_TYPES = ("revolute", "prismatic", "fixed")


@pytree
class ForwardKinematics:
    """Result of one forward-kinematics pass (world frame).

    ``T_world_link`` (L, 4, 4), ``T_world_frame`` (F, 4, 4) for the extra frames,
    ``sphere_centres`` (S, 3).
    """

    T_world_link: jax.Array
    T_world_frame: jax.Array
    sphere_centres: jax.Array


def _as_transform(T: Any, what: str) -> np.ndarray:
    T = float_array(T, f"{what}: transform", nonfinite=NonFiniteError, allow_empty=True)
    if T.shape != (4, 4):
        raise ShapeError(f"{what}: expected a (4, 4) transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise DomainError(f"{what}: rotation block is not a proper rotation")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise DomainError(f"{what}: last row must be (0, 0, 0, 1)")
    return T


def _jitted(*, static: tuple[str, ...] = ()) -> Callable[[Callable[..., Any]], Any]:
    """Method decorator: eager calls run under ``jax.jit`` (robot as a pytree argument), so
    they cost one compiled dispatch instead of dozens of op-by-op dispatches. Calls made while
    tracing (inside a caller's ``jit``/``vmap``/``jacfwd``) run the plain function, so that
    the robot's numpy constants stay constants and fold at trace time.

    Validation: every decorated method takes the configuration ``q`` first. Eager calls (the
    branch that already runs the compiled function on concrete values) validate ``q`` on the
    host first (:meth:`SerialRobot._host_q`: ShapeError for a wrong type or shape,
    NonFiniteError for NaN/inf, DomainError beyond ``Q_MAX``) and the result after it
    (NonFiniteError), so these public methods never return NaN silently. Traced calls only get
    the static checks of ``_check_q`` (type and shape); values are not inspected there.
    """

    def wrap(fn: Callable[..., Any]) -> Any:
        jitted = jax.jit(fn, static_argnames=static)

        @functools.wraps(fn)
        def method(self: Any, *args: Any, **kwargs: Any) -> Any:
            leaves = jax.tree_util.tree_leaves((self, args, kwargs))
            if any(isinstance(x, jax.core.Tracer) for x in leaves):
                return fn(self, *args, **kwargs)
            args, kwargs = _validated_q_args(self, fn.__name__, args, kwargs)
            return _finite_result(self, fn.__name__, jitted(self, *args, **kwargs))

        return method

    return wrap


Q_MAX = 1e6
"""Largest joint value accepted by the validated (eager) kinematics calls: an angle beyond
1e6 rad has lost 10 of its 16 significant digits modulo 2 pi, and a displacement of 1e6 (m)
is no configuration; larger values are reported as errors rather than turned into poses."""


def _validated_q_args(
    robot: Any, method: str, args: tuple[Any, ...], kwargs: dict[str, Any]
) -> tuple[tuple[Any, ...], dict[str, Any]]:
    """``(args, kwargs)`` with the configuration (first argument or ``q=``) validated."""
    if args:
        return (robot._host_q(args[0], method), *args[1:]), kwargs
    if "q" in kwargs:
        return args, {**kwargs, "q": robot._host_q(kwargs["q"], method)}
    return args, kwargs


def _finite_result(robot: Any, method: str, out: Any) -> Any:
    """``out`` unchanged, after checking that all its arrays are finite (NonFiniteError)."""
    for leaf in jax.tree_util.tree_leaves(out):
        if not np.all(np.isfinite(np.asarray(leaf))):
            raise NonFiniteError(
                f"{robot.name}.{method}: the result is not finite (configuration too large?)"
            )
    return out


def _np_or_jnp(*arrays: Any) -> Any:
    """``numpy`` if every array is a concrete numpy array (fold at trace time), else ``jnp``."""
    return np if all(isinstance(a, np.ndarray) for a in arrays) else jnp


def _matmul4(A: jax.Array, B: jax.Array) -> jax.Array:
    """``A @ B`` for small matrices as multiply-and-sum: XLA fuses the whole unrolled chain
    into a few loops instead of one ``dot`` call per link (~2x faster on CPU, also under
    ``jacfwd``)."""
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


@pytree
class SerialRobot:
    """A serial chain of revolute/prismatic/fixed joints with extra frames and spheres.

    Build it with :meth:`SerialRobot.build` (or :func:`pbds.robots.from_urdf`); the fields are
    the stored representation. Array fields (pytree leaves): ``T_parent_joint`` (J, 4, 4),
    ``joint_axis`` (J, 3), ``T_world_base`` (4, 4), ``T_link_frame`` (F, 4, 4),
    ``sphere_centres_link`` (S, 3) and ``sphere_radii`` (S,). Static fields: names, joint
    types, limits, the link each frame/sphere is attached to and the self-collision pairs.

    Robots compare and hash **by value** (class, every static field and the bytes of every
    array), so two robots built alike are equal: a map holding the robot as static data (e.g.
    :class:`pbds.maps.robot.ArmKinematics`) and so a policy built with a fresh ``Panda()``
    reuses the program compiled for an earlier one. A robot whose arrays are being traced
    (inside ``jit``) compares by identity.
    """

    T_parent_joint: jax.Array
    joint_axis: jax.Array
    T_world_base: jax.Array
    T_link_frame: jax.Array
    sphere_centres_link: jax.Array
    sphere_radii: jax.Array
    joint_types: tuple[str, ...] = static()
    joint_names: tuple[str, ...] = static()
    link_names: tuple[str, ...] = static()
    limits: tuple[tuple[float, float], ...] = static()
    frame_names: tuple[str, ...] = static()
    frame_links: tuple[int, ...] = static()
    sphere_links: tuple[int, ...] = static()
    sphere_names: tuple[str, ...] = static()
    pairs: tuple[tuple[int, int], ...] = static()
    name: str = static("robot")
    rates: tuple[tuple[float, float, float, float], ...] = static(())

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(
        cls,
        joints: Sequence[JointSpec],
        *,
        base: str = "base",
        T_world_base: Any = None,
        frames: Sequence[tuple[str, str, Any]] = (),
        spheres: Sequence[tuple[str, Any, float]] = (),
        sphere_names: Sequence[str] | None = None,
        self_collision_pairs: Any = (),
        name: str = "robot",
    ) -> SerialRobot:
        """Build and validate a chain.

        ``frames``: ``(name, link_name, T_link_frame (4, 4))``; ``spheres``:
        ``(link_name, centre_link (3,), radius)``; ``self_collision_pairs`` (P, 2) sphere
        indices. Raises ShapeError/DomainError/NonFiniteError on bad input.
        """
        if not joints:
            raise DomainError("a serial robot needs at least one joint")
        link_names = [base]
        origins, axes, types, limits, rates = [], [], [], [], []
        for j in joints:
            if j.type not in JOINT_TYPES:
                raise DomainError(f"joint {j.name!r}: type {j.type!r} not in {JOINT_TYPES}")
            origins.append(_as_transform(j.T_parent_joint, f"joint {j.name!r}"))
            axis = float_array(
                j.axis, f"joint {j.name!r}: axis", nonfinite=NonFiniteError, allow_empty=True
            ).reshape(-1)
            if axis.shape != (3,):
                raise ShapeError(f"joint {j.name!r}: axis must have shape (3,), got {axis.shape}")
            norm = float(np.linalg.norm(axis))
            if j.type != "fixed" and not (np.isfinite(norm) and norm > 1e-12):
                raise DomainError(f"joint {j.name!r}: axis must be a finite non-zero vector")
            axes.append(axis / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0]))
            types.append(j.type)
            if j.type != "fixed":
                try:
                    lo, hi = float(j.lower), float(j.upper)
                except (TypeError, ValueError) as exc:
                    raise DomainError(
                        f"joint {j.name!r}: limits must be numbers, got ({j.lower!r}, {j.upper!r})"
                    ) from exc
                if np.isnan(lo) or np.isnan(hi) or not lo <= hi:
                    raise DomainError(f"joint {j.name!r}: bad limits ({lo}, {hi})")
                limits.append((lo, hi))
                rates.append(j.rates())
            link_names.append(j.child)
        if len(set(link_names)) != len(link_names):
            raise DomainError(f"link names must be unique, got {link_names}")
        index = {n: i for i, n in enumerate(link_names)}

        def link_of(link: str, what: str) -> int:
            if link not in index:
                raise DomainError(f"{what}: unknown link {link!r} (links: {link_names})")
            return index[link]

        frame_names = [f[0] for f in frames]
        if len(set(frame_names) | set(link_names)) != len(frame_names) + len(link_names):
            raise DomainError("frame names must be unique and differ from link names")
        frame_links = [link_of(f[1], f"frame {f[0]!r}") for f in frames]
        T_link_frame = [_as_transform(f[2], f"frame {f[0]!r}") for f in frames]

        sphere_links = [link_of(s[0], f"sphere {k}") for k, s in enumerate(spheres)]
        centres = np.asarray([s[1] for s in spheres], dtype=np.float64).reshape(-1, 3)
        radii = np.asarray([s[2] for s in spheres], dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii))):
            raise NonFiniteError("sphere centres and radii must be finite")
        if np.any(radii <= 0):
            raise DomainError("sphere radii must be positive")
        if sphere_names is None:
            sphere_names = [f"{link_names[l]}/{k}" for k, l in enumerate(sphere_links)]
        if len(sphere_names) != len(spheres):
            raise ShapeError("sphere_names must have one name per sphere")
        pairs = np.asarray(self_collision_pairs, dtype=np.int64).reshape(-1, 2)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= len(spheres)):
            raise DomainError("self-collision pairs must index spheres")
        if np.any(pairs[:, 0] == pairs[:, 1]):
            raise DomainError("a self-collision pair needs two different spheres")

        base_T = np.eye(4) if T_world_base is None else _as_transform(T_world_base, "base")
        return cls(
            T_parent_joint=np.stack(origins),
            joint_axis=np.stack(axes),
            T_world_base=base_T,
            T_link_frame=np.asarray(T_link_frame, dtype=np.float64).reshape(-1, 4, 4),
            sphere_centres_link=centres,
            sphere_radii=radii,
            joint_types=tuple(types),
            joint_names=tuple(j.name for j in joints),
            link_names=tuple(link_names),
            limits=tuple(limits),
            frame_names=tuple(frame_names),
            frame_links=tuple(frame_links),
            sphere_links=tuple(sphere_links),
            sphere_names=tuple(sphere_names),
            pairs=tuple((int(a), int(b)) for a, b in pairs),
            name=name,
            rates=tuple(rates),
        )

    def _value_key(self) -> tuple[Any, ...]:
        """Everything that defines the robot, hashable (cached per instance)."""
        key = self.__dict__.get("_key")
        if key is None:
            parts: list[Any] = [type(self)]
            for f in dataclasses.fields(self):
                v = getattr(self, f.name)
                if f.metadata.get("static", False):
                    parts.append(v)
                elif isinstance(v, jax.core.Tracer):
                    return ("traced", id(self))
                else:
                    a = np.asarray(v)
                    parts.append((a.dtype.str, a.shape, a.tobytes()))
            key = tuple(parts)
            self.__dict__["_key"] = key
        return key

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if not isinstance(other, SerialRobot):
            return NotImplemented
        return self._value_key() == other._value_key()

    def __hash__(self) -> int:
        h = self.__dict__.get("_hash")
        if h is None:
            h = self.__dict__["_hash"] = hash(self._value_key())
        return h

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.name!r}, dof={self.dof}, "
            f"links={len(self.link_names)}, frames={len(self.frame_names)}, "
            f"spheres={self.num_spheres}, self_collision_pairs={len(self.pairs)})"
        )

    # ------------------------------------------------------------------ static data
    @property
    def dof(self) -> int:
        """Number of movable (revolute or prismatic) joints."""
        return len(self.limits)

    @property
    def num_links(self) -> int:
        """Number L of link frames (the base included)."""
        return len(self.link_names)

    @property
    def num_spheres(self) -> int:
        """Number S of collision spheres."""
        return len(self.sphere_links)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower (n,), upper (n,))`` limits of the movable joints (numpy)."""
        lim = np.asarray(self.limits, dtype=np.float64).reshape(-1, 2)
        return lim[:, 0].copy(), lim[:, 1].copy()

    @property
    def hardware_limits(self) -> JointLimits | None:
        """The joints' rated limits (:meth:`JointLimits.from_rates` of the position limits and
        each :class:`JointSpec`'s rates), None when no joint gives a rate; the Panda's are
        the published ones."""
        return JointLimits.from_rates(*self.joint_limits, self.rates)

    @property
    def sphere_link(self) -> np.ndarray:
        """(S,) index into ``link_names`` of the link carrying each sphere."""
        return np.asarray(self.sphere_links, dtype=np.int64)

    @property
    def sphere_bodies(self) -> tuple[str, ...]:
        """(S,) the body each sphere was given on: the part of its name before the first
        ``/`` (the URDF link for :func:`~pbds.robots.from_urdf`, e.g. a finger attached to the
        hand, where ``sphere_link`` names the chain link it moves with)."""
        return tuple(n.split("/")[0] for n in self.sphere_names)

    @property
    def moving_spheres(self) -> np.ndarray:
        """Indices of the spheres that move with q: not on the base or on a link fixed to it
        (the ones to keep away from obstacles; fixed spheres matter for self-collision only)."""
        types = list(self.joint_types)
        first = next((i for i, t in enumerate(types) if t != "fixed"), len(types))
        return np.flatnonzero(self.sphere_link > first)

    @property
    def self_collision_pairs(self) -> np.ndarray:
        """(P, 2) sphere index pairs checked for self-collision."""
        return np.asarray(self.pairs, dtype=np.int64).reshape(-1, 2)

    @property
    def movable_joint_names(self) -> tuple[str, ...]:
        """Names of the n movable joints, in the order of ``q``."""
        return tuple(
            n for n, t in zip(self.joint_names, self.joint_types, strict=True) if t != "fixed"
        )

    def replace(self, **changes: Any) -> SerialRobot:
        """A copy (same class) with some fields replaced; no validation, see ``with_base``."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = set(changes) - set(names)
        if unknown:
            raise DomainError(f"unknown fields {sorted(unknown)}; fields: {names}")
        new = object.__new__(type(self))
        for n in names:
            object.__setattr__(new, n, changes.get(n, getattr(self, n)))
        return new

    def without_fixed_joints(self) -> SerialRobot:
        """The same robot with every fixed joint folded into the link before it: the same
        q, poses, spheres (order, names, pairs) and frames, and the links behind fixed joints
        (a URDF's flange, hand or tool point) become frames of the same name on their movable
        ancestor. T_anchor_link = prod of the fixed joints' origins between them. Maps that
        need a chain of movable joints (:class:`pbds.maps.robot.ArmKinematics`) use this."""
        if "fixed" not in self.joint_types:
            return self
        T_pj = np.asarray(self.T_parent_joint, dtype=np.float64)
        anchor, T_al = [0], [np.eye(4)]  # per original link: new link index, T_anchor_link
        keep = []
        for i, t in enumerate(self.joint_types):  # joint i: link i -> link i + 1
            if t == "fixed":
                anchor.append(anchor[i])
                T_al.append(T_al[i] @ T_pj[i])
            else:
                keep.append((i, T_al[i] @ T_pj[i]))
                anchor.append(len(keep))
                T_al.append(np.eye(4))
        fixed_links = [i + 1 for i, t in enumerate(self.joint_types) if t == "fixed"]
        T_lf = np.asarray(self.T_link_frame, dtype=np.float64).reshape(-1, 4, 4)
        frames = [(anchor[l], T_al[l] @ T) for l, T in zip(self.frame_links, T_lf, strict=True)]
        frames += [(anchor[l], T_al[l]) for l in fixed_links]
        c = np.asarray(self.sphere_centres_link, dtype=np.float64).reshape(-1, 3)
        links = self.sphere_links
        centres = [T_al[l][:3, :3] @ p + T_al[l][:3, 3] for l, p in zip(links, c, strict=True)]
        return self.replace(
            T_parent_joint=np.stack([T for _, T in keep]),
            joint_axis=np.asarray(self.joint_axis)[[i for i, _ in keep]],
            joint_types=tuple(self.joint_types[i] for i, _ in keep),
            joint_names=tuple(self.joint_names[i] for i, _ in keep),
            link_names=(self.link_names[0], *(self.link_names[i + 1] for i, _ in keep)),
            T_link_frame=np.asarray([T for _, T in frames], dtype=np.float64).reshape(-1, 4, 4),
            frame_names=(*self.frame_names, *(self.link_names[l] for l in fixed_links)),
            frame_links=tuple(a for a, _ in frames),
            sphere_centres_link=np.asarray(centres, dtype=np.float64).reshape(-1, 3),
            sphere_links=tuple(anchor[l] for l in links),
        )

    def with_base(self, T_world_base: Any) -> SerialRobot:
        """A copy standing at the validated base pose ``T_world_base`` (4, 4)."""
        return self.replace(T_world_base=_as_transform(T_world_base, "base"))

    def validate_configuration(self, q: Any) -> np.ndarray:
        """Check ``q`` (n,) on the host; returns it as float64 numpy.

        Raises ShapeError (wrong shape), NonFiniteError (NaN/inf) or DomainError (outside
        the joint limits).
        """
        where = f"{self.name}.validate_configuration: q"
        q = float_array(q, where, nonfinite=NonFiniteError, allow_empty=True)
        if q.shape != (self.dof,):
            raise ShapeError(
                f"{where} (configuration) must have shape ({self.dof},), got {q.shape}"
            )
        lo, hi = self.joint_limits
        bad = np.flatnonzero((q < lo) | (q > hi))
        if bad.size:
            names = self.movable_joint_names
            msg = ", ".join(f"{names[i]}={q[i]:.6g} not in [{lo[i]:.6g}, {hi[i]:.6g}]" for i in bad)
            raise DomainError(f"{where}: configuration outside the joint limits: {msg}")
        return q

    def _host_q(self, q: Any, method: str = "configuration") -> np.ndarray:
        """Validate a concrete configuration ``q`` (n,) on the host: float64 numpy.

        ShapeError (not an array of real numbers, wrong shape), NonFiniteError (NaN/inf),
        DomainError (a joint value beyond ``Q_MAX``). Joint limits are not checked here (see
        :meth:`validate_configuration`).
        """
        where = f"{self.name}.{method}: q"
        q = float_array(q, where, nonfinite=NonFiniteError, allow_empty=True)
        if q.shape != (self.dof,):
            raise ShapeError(
                f"{where} must have shape ({self.dof},), got {q.shape} (use jax.vmap for batches)"
            )
        if np.any(np.abs(q) > Q_MAX):
            raise DomainError(f"{where} has a joint value beyond {Q_MAX:g}: {q.tolist()}")
        return q

    def _check_q(self, q: Any) -> jax.Array:
        if isinstance(q, (str, bytes)) or q is None:
            raise ShapeError(f"{self.name}: configuration must be an array, got {q!r}")
        q = jnp.asarray(q, dtype=jnp.float64)
        if q.shape != (self.dof,):
            raise ShapeError(
                f"{self.name}: configuration must have shape ({self.dof},), "
                f"got {q.shape} (use jax.vmap for batches)"
            )
        return q

    # ------------------------------------------------------------------ kinematics
    @_jitted()
    def joint_transforms(self, q: Any) -> jax.Array:
        """(J, 4, 4) ``T_parent_child`` of every joint at configuration ``q`` (n,)."""
        q = self._check_q(q)
        types = np.asarray(self.joint_types)
        movable = np.flatnonzero(types != "fixed")
        # Selection matrices from q (n,) to per-joint angle / displacement (J,), constants.
        E_rev = np.zeros((len(types), self.dof))
        E_pri = np.zeros((len(types), self.dof))
        for k, j in enumerate(movable):
            (E_rev if types[j] == "revolute" else E_pri)[j, k] = 1.0
        O, u = self.T_parent_joint, self.joint_axis
        xp = _np_or_jnp(O, u)
        zero = xp.zeros(u.shape[:1])
        K = xp.stack(
            [
                xp.stack([zero, -u[:, 2], u[:, 1]], -1),
                xp.stack([u[:, 2], zero, -u[:, 0]], -1),
                xp.stack([-u[:, 1], u[:, 0], zero], -1),
            ],
            -2,
        )  # (J, 3, 3) cross-product matrices
        pad = ((0, 0), (0, 1), (0, 1))
        A = xp.pad(K, pad)  # (J, 4, 4)
        B = xp.pad(K @ K, pad)
        C = xp.pad(u[:, :, None], ((0, 0), (0, 1), (3, 0)))
        OA, OB, OC = O @ A, O @ B, O @ C  # constants when the robot holds numpy arrays
        parts = [O]
        if E_rev.any():
            theta = q if np.array_equal(E_rev, np.eye(len(types))) else E_rev @ q
            parts += [
                jnp.sin(theta)[:, None, None] * OA,
                (1.0 - jnp.cos(theta))[:, None, None] * OB,
            ]
        if E_pri.any():
            parts.append((E_pri @ q)[:, None, None] * OC)
        return sum(parts[1:], parts[0])

    @_jitted()
    def link_poses(self, q: Any) -> jax.Array:
        """(L, 4, 4) world poses ``T_world_link`` of every link frame (base first)."""
        T_parent_child = self.joint_transforms(q)
        T = jnp.asarray(self.T_world_base)
        out = [T]
        for i in range(T_parent_child.shape[0]):
            T = _matmul4(T, T_parent_child[i])
            out.append(T)
        return jnp.stack(out)

    def _frames_from_links(self, T_world_link: jax.Array) -> jax.Array:
        if not self.frame_links:
            return jnp.zeros((0, 4, 4))
        return T_world_link[np.asarray(self.frame_links)] @ jnp.asarray(self.T_link_frame)

    def _spheres_from_links(self, T_world_link: jax.Array) -> jax.Array:
        if not self.sphere_links:
            return jnp.zeros((0, 3))
        T = T_world_link[self.sphere_link]  # (S, 4, 4)
        c = jnp.asarray(self.sphere_centres_link)
        return jnp.einsum("sij,sj->si", T[:, :3, :3], c) + T[:, :3, 3]

    @_jitted()
    def forward(self, q: Any) -> ForwardKinematics:
        """One FK pass: all link poses, extra frames and sphere centres (world frame)."""
        T_world_link = self.link_poses(q)
        return ForwardKinematics(
            T_world_link=T_world_link,
            T_world_frame=self._frames_from_links(T_world_link),
            sphere_centres=self._spheres_from_links(T_world_link),
        )

    @_jitted()
    def frame_poses(self, q: Any) -> jax.Array:
        """(F, 4, 4) world poses of the extra frames, in ``frame_names`` order."""
        return self._frames_from_links(self.link_poses(q))

    def frame_index(self, name: str) -> tuple[str, int]:
        """``("link", i)`` or ``("frame", k)`` for a link or extra-frame name."""
        if name in self.link_names:
            return "link", self.link_names.index(name)
        if name in self.frame_names:
            return "frame", self.frame_names.index(name)
        raise DomainError(
            f"{self.name}: unknown frame {name!r}; links: {self.link_names}, "
            f"frames: {self.frame_names}"
        )

    @_jitted(static=("name",))
    def frame_pose(self, q: Any, name: str) -> jax.Array:
        """(4, 4) world pose of the link or extra frame called ``name``."""
        kind, i = self.frame_index(name)
        T_world_link = self.link_poses(q)
        if kind == "link":
            return T_world_link[i]
        return T_world_link[self.frame_links[i]] @ jnp.asarray(self.T_link_frame)[i]

    @_jitted()
    def collision_spheres(self, q: Any) -> tuple[jax.Array, jax.Array]:
        """``(centres (S, 3) world, radii (S,))`` of the collision spheres at ``q``."""
        centres = self._spheres_from_links(self.link_poses(q))
        return centres, jnp.asarray(self.sphere_radii)

    @_jitted()
    def self_collision_distances(self, q: Any) -> jax.Array:
        """(P,) signed distances ``|c_a - c_b| - r_a - r_b`` of the self-collision pairs."""
        centres, radii = self.collision_spheres(q)
        P = self.self_collision_pairs
        d = jnp.linalg.norm(centres[P[:, 0]] - centres[P[:, 1]], axis=-1)
        return d - radii[P[:, 0]] - radii[P[:, 1]]
