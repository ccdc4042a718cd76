r"""The planner's clearance on the host: NumPy forward kinematics and sphere distances with a
two-level broad phase, for batches of configurations.

:class:`HostClearance` evaluates, for configurations Q (B, n) of a revolute arm, the same
constraint values as the reaching policy's barrier tasks (:mod:`pbds.plan.validity`; the
compiled tree program is the reference, ``tests/test_plan.py`` checks they agree)::

    c(q) = min( min_{s,k} d_kind(R_k^T (c_s(q) - o_k), size_k) - r_s - m(q),
                min_{(a,b)} |c_a(q) - c_b(q)| - (r_a + r_b) - m_self,
                min_j min(q_j - lo_j, hi_j - q_j) )

with the closed forms of :mod:`pbds.maps.primitives` (box and cylinder: the rectangle's
signed distance ``|max(e, 0)| + min(max_i e_i, 0)``; sphere ``|p| - rho``; capsule
``|p - clip(p_z, -h, h) e_z| - rho``; half-space ``p_z``), masked slots and allowed contacts
inactive, and the revolute joint transforms ``T_j(theta) = O_j + sin(theta) O_j K_j +
(1 - cos(theta)) O_j K_j^2`` (``pbds.robots.serial``).

Broad phase: the spheres are grouped in *clusters* (one per link and body), each bounded by
a ball (centre b_c in its link frame, radius rho_c). A (cluster, slot) or (cluster, cluster)
pair is evaluated sphere by sphere only where the bounds' gap ``|b_c - o_k| - rho_c -
rho_k`` (``rho_k`` the slot's bounding radius; a half-space is never culled) is below
``cap`` plus the margin; values at or above ``cap`` (m) are reported as ``cap``: the result
is exact wherever c < cap, and >= cap elsewhere, which is all a validity test needs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pbds.errors import DomainError
from pbds.maps.primitives import INACTIVE_DISTANCE
from pbds.world import World

__all__ = ["HostClearance"]


def _rect(e: np.ndarray) -> np.ndarray:
    """The signed distance of a rectangle/box from its excesses e (..., m): |max(e, 0)| +
    min(max_i e_i, 0)."""
    return np.sqrt(np.sum(np.maximum(e, 0.0) ** 2, -1)) + np.minimum(np.max(e, -1), 0.0)


def _local_distance(kind: str, p: np.ndarray, size: np.ndarray) -> np.ndarray:
    """d_kind (...) at object-frame points p (..., 3) for sizes (..., 3)."""
    if kind == "sphere":
        return np.sqrt(np.sum(p * p, -1)) - size[..., 0]
    if kind == "box":
        return _rect(np.abs(p) - size)
    if kind == "cylinder":
        rho = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
        return _rect(np.stack([rho - size[..., 0], np.abs(p[..., 2]) - size[..., 1]], -1))
    if kind == "capsule":
        z = np.clip(p[..., 2], -size[..., 1], size[..., 1])
        v = p - np.stack([np.zeros_like(z), np.zeros_like(z), z], -1)
        return np.sqrt(np.sum(v * v, -1)) - size[..., 0]
    return p[..., 2]  # halfspace


def _bounding_radius(kind: str, size: np.ndarray) -> np.ndarray:
    """(K,) the radius of a ball about each slot's origin containing the primitive."""
    if kind == "sphere":
        return size[:, 0]
    if kind == "box":
        return np.linalg.norm(size, axis=1)
    if kind == "cylinder":
        return np.hypot(size[:, 0], size[:, 1])
    if kind == "capsule":
        return size[:, 0] + size[:, 1]
    return np.full(len(size), np.inf)  # halfspace: never culled


def _padded(groups: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Index lists of unequal lengths as (G, m) indices (padded with the first) and a mask."""
    m = max((len(g) for g in groups), default=1)
    idx = np.zeros((len(groups), m), np.int64)
    ok = np.zeros((len(groups), m), bool)
    for i, g in enumerate(groups):
        idx[i, : len(g)], ok[i, : len(g)] = g, True
        idx[i, len(g) :] = g[0] if len(g) else 0
    return idx, ok


@dataclasses.dataclass(frozen=True)
class _Kind:
    """One world kind's family: active slots' origins (K, 3), rotations (K, 3, 3), sizes
    (K, 3), allow bits (K,), bounding radii (K,); the clusters facing them (Co,) with their
    spheres (Co, m) padded (``ok``), each sphere's radius and contact-group bits (S,)."""

    kind: str
    p: np.ndarray
    R: np.ndarray
    size: np.ndarray
    allow: np.ndarray
    bound: np.ndarray
    clusters: np.ndarray
    idx: np.ndarray
    ok: np.ndarray
    radius: np.ndarray
    groups: np.ndarray


class HostClearance:
    """c(q) of the module docstring for ``robot`` in ``world`` (frozen at its current poses).

    Build it with :meth:`of` from a reaching policy's tree: ``lo``, ``hi`` (n,) the bounds of
    its joint-limit task; ``families`` per world kind ``(sphere, groups, radius)`` (S_k,) of
    its ``arm_vs_<kind>`` task; ``pairs`` ``(a, b, radius_sum)`` of its self-collision task;
    ``cap`` (m) the broad phase's cap. :meth:`clearance` takes the obstacle margin per
    configuration and the self-collision margin.
    """

    def __init__(
        self,
        robot: Any,
        world: World,
        lo: np.ndarray,
        hi: np.ndarray,
        families: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
        pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
        cap: float = 0.05,
    ) -> None:
        r = robot
        O = np.asarray(r.T_parent_joint, np.float64)
        u = np.asarray(r.joint_axis, np.float64)
        K = np.zeros((len(u), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
        A = np.zeros((len(u), 4, 4))
        B = np.zeros((len(u), 4, 4))
        A[:, :3, :3], B[:, :3, :3] = K, K @ K
        self._O, self._OA, self._OB = O, O @ A, O @ B
        self._base = np.asarray(r.T_world_base, np.float64)
        self._link = np.asarray(r.sphere_link, np.int64)
        self._c_local = np.asarray(r.sphere_centres_link, np.float64)
        radius = np.asarray(r.sphere_radii, np.float64)
        self.lo, self.hi, self.cap = np.asarray(lo), np.asarray(hi), float(cap)
        # clusters: the spheres of one link and body (the body prefix of a sphere's name)
        bodies = [name.split("/")[0] for name in r.sphere_names]
        keys = sorted({(int(k), b) for k, b in zip(self._link, bodies, strict=True)})
        cluster_of = np.array(
            [keys.index((int(k), b)) for k, b in zip(self._link, bodies, strict=True)]
        )
        members = [np.flatnonzero(cluster_of == i) for i in range(len(keys))]
        self._cl_link = np.array([k for k, _ in keys])
        self._cl_centre = np.stack([self._c_local[m].mean(0) for m in members])
        self._cl_radius = np.array(
            [
                np.max(np.linalg.norm(self._c_local[m] - c, axis=1) + radius[m])
                for m, c in zip(members, self._cl_centre, strict=True)
            ]
        )
        self._kinds = []
        for kind, (sphere, groups, rad) in families.items():
            sl = world.slots(kind)
            on = np.flatnonzero(np.asarray(sl.mask) > 0)
            sphere = np.asarray(sphere, np.int64)
            if not (on.size and sphere.size):
                continue
            size = np.asarray(sl.size, np.float64)[on]
            g_all = np.zeros(len(bodies), np.int64)
            r_all = np.zeros(len(bodies))
            g_all[sphere], r_all[sphere] = np.asarray(groups, np.int64), np.asarray(rad)
            facing = [np.intersect1d(m, sphere) for m in members]
            cl = np.flatnonzero([len(f) > 0 for f in facing])
            idx, ok = _padded([facing[c] for c in cl])
            self._kinds.append(
                _Kind(
                    kind,
                    np.asarray(sl.p_world_obj, np.float64)[on],
                    np.asarray(sl.R_world_obj, np.float64)[on],
                    size,
                    np.asarray(sl.allow, np.int64)[on],
                    _bounding_radius(kind, size),
                    cl,
                    idx,
                    ok,
                    r_all,
                    g_all,
                )
            )
        # self pairs grouped by their clusters
        a, b, rsum = (np.asarray(x).reshape(-1) for x in pairs)
        self._pairs = np.stack([a, b], 1).astype(np.int64)
        self._rsum = np.asarray(rsum, np.float64)
        ca, cb = cluster_of[self._pairs[:, 0]], cluster_of[self._pairs[:, 1]]
        pair_keys = sorted(set(zip(ca.tolist(), cb.tolist(), strict=True)))
        grouped = [np.flatnonzero((ca == x) & (cb == y)) for x, y in pair_keys]
        self._pc = np.array(pair_keys, np.int64).reshape(-1, 2)
        self._pidx, self._pok = _padded(grouped)

    @classmethod
    def of(
        cls, policy: Any, world: World, cap: float = 0.05, radius_sum: Any = None
    ) -> HostClearance:
        """The host model of a :func:`pbds.scenes.reach` policy's barrier tasks in ``world``
        (DomainError for a barrier task it does not know: use the compiled reference);
        ``radius_sum`` (P,) replaces the self-collision pairs' radius sums (None: the
        policy's)."""
        lo = hi = None
        families, pairs = {}, (np.zeros(0), np.zeros(0), np.zeros(0))
        for t in policy.template.tasks:
            if not t.metric.is_barrier:
                continue
            m = t.map
            if t.name == "joint_limits":
                lo, hi = np.asarray(m.lower), np.asarray(m.upper)
            elif t.name.startswith("arm_vs_"):
                families[m.kind] = (m.sphere.array, m.groups.array, np.asarray(m.radius))
            elif t.name == "self_collision":
                rsum = m.radius_sum if radius_sum is None else radius_sum
                pairs = (m.a.array, m.b.array, np.asarray(rsum, np.float64))
            else:
                raise DomainError(
                    f"the host clearance does not know the barrier task {t.name!r}: "
                    "use Validity(host=False)"
                )
        if lo is None:
            n = policy.manifold.dim
            lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
        return cls(policy.robot, world, lo, hi, families, pairs, cap)

    # -- kinematics --------------------------------------------------------------------------
    def link_poses(self, Q: np.ndarray) -> np.ndarray:
        """(B, L, 4, 4) world poses of every link (base first) for Q (B, n)."""
        s, c = np.sin(Q)[..., None, None], (1.0 - np.cos(Q))[..., None, None]
        T_pc = self._O[None] + s * self._OA[None] + c * self._OB[None]  # (B, J, 4, 4)
        T = np.broadcast_to(self._base, (len(Q), 4, 4))
        out = [T]
        for j in range(T_pc.shape[1]):
            T = T @ T_pc[:, j]
            out.append(T)
        return np.stack(out, 1)

    def centres(self, T: np.ndarray) -> np.ndarray:
        """(B, S, 3) sphere centres from link poses (B, L, 4, 4)."""
        Ts = T[:, self._link]
        return np.matmul(Ts[..., :3, :3], self._c_local[:, :, None])[..., 0] + Ts[..., :3, 3]

    # -- the clearance -----------------------------------------------------------------------
    def clearance(self, Q: Any, margin: np.ndarray, self_margin: float) -> np.ndarray:
        """min(c(q), cap) (B,) for Q (B, n), the obstacle margin ``margin`` (B,) (m(q) of
        :mod:`pbds.plan.validity`) and ``self_margin`` (module docstring)."""
        return self._clearance(Q, margin, self_margin, True)

    def obstacle_clearance(self, Q: Any) -> np.ndarray:
        """min(smallest robot-sphere-to-world distance, cap) (B,) for Q (B, n): the obstacle
        rows alone (no margin, no joint limits, no self-collision)."""
        Q = np.atleast_2d(np.asarray(Q, np.float64))
        return self._clearance(Q, np.zeros(len(Q)), 0.0, False)

    def sphere_clearance(self, Q: Any) -> np.ndarray:
        """min(each robot sphere's distance to the world, cap) (B, S) for Q (B, n): the
        obstacle rows alone, per sphere (a sphere in no family: cap)."""
        Q = np.atleast_2d(np.asarray(Q, np.float64))
        out = np.full((len(Q), len(self._link)), self.cap)
        self._clearance(Q, np.zeros(len(Q)), 0.0, False, out)
        return out

    def _clearance(
        self,
        Q: Any,
        margin: np.ndarray,
        self_margin: float,
        everything: bool,
        per_sphere: np.ndarray | None = None,
    ) -> np.ndarray:
        Q = np.atleast_2d(np.asarray(Q, np.float64))
        nb = len(Q)
        out = np.full(nb, self.cap)
        if everything:
            out = np.minimum(out, np.minimum(np.min(Q - self.lo, 1), np.min(self.hi - Q, 1)))
        T = self.link_poses(Q)
        C = self.centres(T)  # (B, S, 3)
        Tl = T[:, self._cl_link]
        Rl, pl = Tl[..., :3, :3], Tl[..., :3, 3]
        B_cl = np.matmul(Rl, self._cl_centre[:, :, None])[..., 0] + pl  # (B, Cl, 3) cluster balls
        mmax = float(np.max(margin)) if nb else 0.0
        for k in self._kinds:
            bc = B_cl[:, k.clusters]  # (B, Co, 3)
            gap = np.linalg.norm(bc[:, :, None] - k.p[None, None], axis=-1)
            gap -= self._cl_radius[k.clusters][None, :, None] + k.bound[None, None]
            b, c, s = np.nonzero(gap < self.cap + mmax)
            if not b.size:
                continue
            idx, ok = k.idx[c], k.ok[c]  # (H, m)
            ok = ok & ((k.groups[idx] & k.allow[s][:, None]) == 0)
            x = C[b[:, None], idx] - k.p[s][:, None]  # (H, m, 3)
            p = np.matmul(x, k.R[s])  # R^T x per row
            d = _local_distance(k.kind, p, k.size[s][:, None]) - k.radius[idx]
            d = np.where(ok, d - margin[b][:, None], INACTIVE_DISTANCE)
            if per_sphere is not None:
                np.minimum.at(per_sphere, (b[:, None], idx), d)
            np.minimum.at(out, b, d.min(1))
        if everything and len(self._pc):
            ga = B_cl[:, self._pc[:, 0]] - B_cl[:, self._pc[:, 1]]
            gap = np.linalg.norm(ga, axis=-1) - self._cl_radius[self._pc].sum(1)
            b, g = np.nonzero(gap < self.cap + self_margin)
            if b.size:
                pi, ok = self._pidx[g], self._pok[g]
                a, c = self._pairs[pi, 0], self._pairs[pi, 1]
                d = np.linalg.norm(C[b[:, None], a] - C[b[:, None], c], axis=-1)
                d = np.where(ok, d - self._rsum[pi] - self_margin, INACTIVE_DISTANCE).min(1)
                np.minimum.at(out, b, d)
        return out
