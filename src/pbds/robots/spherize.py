"""Conservative sphere covers of collision geometry (numpy, host side, construction time).

A *cover* of a shape is a set of spheres ``(cx, cy, cz, r)`` (an (K, 4) array) whose union
contains it. The functions here build covers with a stated guarantee:

- :func:`box_spheres`, :func:`cylinder_spheres`, :func:`segment_spheres`: the whole solid is
  inside the union (closed form: the solid is cut into cells and each cell gets the sphere
  through its corners, radius = half the cell diagonal);
- :func:`cover_points`: every given point is inside the union at depth >= ``depth``
  (``min_k (|p - c_k| - r_k) <= -depth``); given groups of points, every group inside one
  sphere;
- :func:`mesh_triangles` + :func:`cover_points`: every point of a triangle mesh's *surface*
  is inside the union. Each triangle's three vertices are put in one sphere, which then
  contains the triangle (a ball is convex). Long triangles are first cut into similar ones
  with edges <= ``max_edge``, only so that one sphere need not hold a long face.

:func:`grow_to_cover` is the repair step shared with the Panda's offline fit: it grows spheres
until every point is covered, each new sphere containing the old one, optionally keeping every
sphere inside a half-space (so the cover never crosses a plane, e.g. into a gripper's gap).
:func:`coverage_gaps` measures a cover: ``gap <= 0`` is inside.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pbds.errors import DomainError, PBDSError

__all__ = [
    "box_spheres",
    "cover_points",
    "coverage_gaps",
    "cylinder_spheres",
    "group_gaps",
    "grow_to_cover",
    "load_mesh",
    "mesh_triangles",
    "segment_spheres",
    "transform_spheres",
]

Halfspace = tuple[int, float, float]
"""``(axis, sign, offset)``: every sphere must satisfy ``sign * c[axis] - r >= offset``."""


def coverage_gaps(points: np.ndarray, spheres: np.ndarray) -> np.ndarray:
    """(N,) signed gap ``min_k (|p - c_k| - r_k)`` of each point (<= 0: inside the union)."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
    if not np.size(spheres):
        return np.full(len(P), np.inf)
    return group_gaps(P, spheres).min(axis=1)


def transform_spheres(T: np.ndarray, spheres: np.ndarray) -> np.ndarray:
    """Spheres (K, 4) moved by the rigid transform ``T`` (4, 4) (radii unchanged)."""
    S = np.asarray(spheres, dtype=np.float64).reshape(-1, 4)
    return np.c_[S[:, :3] @ T[:3, :3].T + T[:3, 3], S[:, 3]]


# --------------------------------------------------------------------------- primitives
def _cells(extents: np.ndarray, count: int) -> np.ndarray:
    """Cells per axis (3,) for a box of ``extents`` (3,) with at most ``count`` cells: the
    largest axis-wise split (near-cubic cells) whose product stays within ``count``."""
    e = np.maximum(np.asarray(extents, dtype=np.float64), 0.0)
    best = np.ones(3, dtype=np.int64)
    for n_long in range(1, count + 1):
        s = e.max() / n_long  # cell edge
        n = np.maximum(1, np.ceil(e / s - 1e-9)).astype(np.int64)
        if n.prod() > count:
            break
        best = n
    return best


def box_spheres(half_extents: Any, count: int = 8) -> np.ndarray:
    """(K, 4) spheres, K <= count, covering the solid box ``|x_i| <= half_extents[i]``.

    The box is cut into a grid of near-cubic cells; each cell's sphere is centred in the cell
    with radius half its diagonal, so each cell (and so the box) is inside the union.
    """
    h = np.asarray(half_extents, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise DomainError(f"box half extents must be finite and positive, got {h.tolist()}")
    n = _cells(2 * h, max(int(count), 1))
    step = 2 * h / n
    axes = [-h[i] + step[i] * (np.arange(n[i]) + 0.5) for i in range(3)]
    C = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    r = 0.5 * float(np.linalg.norm(step))
    return np.c_[C, np.full(len(C), r)]


def segment_spheres(p0: Any, p1: Any, radius: float, count: int = 4) -> np.ndarray:
    """(count, 4) spheres covering the solid cylinder of ``radius`` around the segment p0-p1.

    The cylinder is cut into ``count`` slices of length ``s = |p1 - p0| / count``; each
    slice's sphere sits at its centre with radius ``sqrt(radius^2 + (s/2)^2)``.
    """
    p0 = np.asarray(p0, dtype=np.float64).reshape(3)
    p1 = np.asarray(p1, dtype=np.float64).reshape(3)
    if not (np.isfinite(radius) and radius > 0):
        raise DomainError(f"cylinder radius must be finite and positive, got {radius!r}")
    n = max(int(count), 1)
    t = (np.arange(n) + 0.5) / n
    C = p0 + t[:, None] * (p1 - p0)
    s = float(np.linalg.norm(p1 - p0)) / n
    return np.c_[C, np.full(n, math.hypot(radius, s / 2))]


def cylinder_spheres(radius: float, length: float, count: int = 8) -> np.ndarray:
    """(K, 4) spheres, K <= count, covering the solid cylinder of ``radius`` and ``length``
    centred at the origin with its axis along z (the URDF convention).

    Long cylinders (length >= 2 radius): slices along the axis (:func:`segment_spheres`,
    the number of slices minimising the largest sphere within ``count``). Flat ones: the
    grid cover of the bounding box, keeping only cells that meet the cylinder.
    """
    if not (np.isfinite(length) and length > 0):
        raise DomainError(f"cylinder length must be finite and positive, got {length!r}")
    if length >= 2 * radius:
        z = 0.5 * length
        return segment_spheres((0, 0, -z), (0, 0, z), radius, count)
    S = box_spheres((radius, radius, 0.5 * length), count)
    # keep a cell iff its nearest point to the axis is within the radius (it meets the disc)
    n = _cells(np.array([2 * radius, 2 * radius, length]), max(int(count), 1))
    half_cell = radius / n[:2]
    near = np.maximum(np.abs(S[:, :2]) - half_cell, 0.0)
    return S[np.hypot(near[:, 0], near[:, 1]) <= radius]


# --------------------------------------------------------------------------- point sets
def _groups(points: Any) -> np.ndarray:
    """(N, g, 3) groups of points from (N, 3) points (g = 1) or (N, g, 3) groups."""
    G = np.asarray(points, dtype=np.float64)
    return G.reshape(len(G), -1, 3) if G.ndim == 3 else G.reshape(-1, 1, 3)


def group_gaps(groups: np.ndarray, spheres: np.ndarray) -> np.ndarray:
    """(N, K) gap of each group to each sphere: ``max over members of |p - c| - r``
    (<= 0: the whole group is inside that sphere, and so its convex hull)."""
    G, S = _groups(groups), np.asarray(spheres, dtype=np.float64).reshape(-1, 4)
    out = np.empty((len(G), len(S)))
    for a in range(0, len(G), 2048):  # bounded memory for large point sets
        d = np.linalg.norm(G[a : a + 2048, :, None, :] - S[None, None, :, :3], axis=-1)
        out[a : a + 2048] = (d - S[:, 3]).max(axis=1)
    return out


def kmeans_centres(P: np.ndarray, k: int, rng: np.random.Generator, iters: int = 30) -> np.ndarray:
    """(k, 3) centres: k-means++ seeding and Lloyd iterations (deterministic given rng)."""
    C = [P[rng.integers(len(P))]]
    d2 = ((P - C[0]) ** 2).sum(-1)
    for _ in range(k - 1):
        C.append(P[rng.choice(len(P), p=d2 / d2.sum())] if d2.sum() > 0 else P[0])
        d2 = np.minimum(d2, ((P - C[-1]) ** 2).sum(-1))
    C = np.asarray(C)
    for _ in range(iters):
        lab = np.argmin(((P[:, None] - C[None]) ** 2).sum(-1), axis=1)
        C = np.asarray([P[lab == j].mean(0) if np.any(lab == j) else C[j] for j in range(k)])
    return C


def _hull_points(P: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of P (N, 3) (all of P when it is flat or tiny): the
    smallest ball containing them contains P."""
    if len(P) <= 32:
        return P
    from scipy.spatial import ConvexHull, QhullError

    try:
        return P[ConvexHull(P).vertices]
    except (QhullError, ValueError):
        return P


def _enclosing_ball(P: np.ndarray, iters: int = 300) -> tuple[np.ndarray, float]:
    """Near-minimal ball containing the points P (N, 3): Badoiu-Clarkson iterations on the
    convex hull (the centre steps towards the farthest point by 1/(t+2)), then the exact
    covering radius."""
    H = _hull_points(P)
    c = H.mean(0)
    for t in range(iters):
        far = H[np.argmax(((H - c) ** 2).sum(-1))]
        c = c + (far - c) / (t + 2)
    return c, float(np.sqrt(((H - c) ** 2).sum(-1).max()))


def prune_redundant(points: Any, S: np.ndarray, limit: float) -> np.ndarray:
    """Drop spheres (smallest first) that the others make redundant: every group (point)
    still within ``limit`` of one remaining sphere."""
    G = _groups(points)
    pruned = True
    while pruned and len(S) > 1:
        pruned = False
        for j in np.argsort(S[:, 3]):
            T = np.delete(S, j, axis=0)
            if group_gaps(G, T).min(axis=1).max() <= limit:
                S, pruned = T, True
                break
    return S


def _ball(G: np.ndarray, halfspace: Halfspace | None) -> np.ndarray:
    """(4,) a small ball containing the groups G (N, g, 3), inside ``halfspace`` if given:
    the near-minimal enclosing ball when it satisfies the constraint, else a point sphere at
    the point farthest inside the half-space grown to cover G (:func:`grow_to_cover`)."""
    P = G.reshape(-1, 3)
    c, r = _enclosing_ball(P)
    ball = np.array([*c, max(r, 1e-6)])
    if halfspace is None:
        return ball
    axis, sign, offset = halfspace
    if sign * ball[axis] - ball[3] >= offset:
        return ball
    start = P[np.argmax(sign * P[:, axis])]
    H = _hull_points(P)
    return grow_to_cover(H, np.array([[*start, 1e-9]]), halfspace=halfspace)[0]


def cover_points(
    points: Any,
    count: int = 8,
    *,
    depth: float = 0.0,
    halfspace: Halfspace | None = None,
    seed: int = 0,
    rounds: int = 8,
) -> np.ndarray:
    """(K, 4) spheres, K <= count, with every point inside the union at depth >= ``depth``.

    ``points`` (N, 3), or groups (N, g, 3) that must each lie inside *one* sphere (a
    triangle's vertices: the sphere then contains the triangle). Fit: k-means clusters of
    the group centroids; each cluster gets a near-minimal enclosing ball (inside
    ``halfspace``, see :func:`grow_to_cover`, when given); then ``rounds`` of re-assignment
    (each group to the sphere it is deepest in) and refits, keeping the cover of least total
    volume ``sum r^3``; redundant spheres are dropped and :func:`grow_to_cover` closes any
    gap; finally every radius grows by ``depth`` (the half-space offset is then met up to
    ``depth``). Deterministic for a given ``seed``.
    """
    G = _groups(points)
    if not len(G) or not np.all(np.isfinite(G)):
        raise DomainError("cover_points needs a non-empty set of finite points")
    if G.shape[1] == 1:
        G = np.unique(G.reshape(-1, 3), axis=0)[:, None, :]
    centroids = G.mean(axis=1)
    k = max(1, min(int(count), len(G)))
    rng = np.random.default_rng(seed)
    C = kmeans_centres(centroids, k, rng)
    lab = np.argmin(((centroids[:, None] - C[None]) ** 2).sum(-1), axis=1)
    best, best_vol = None, np.inf
    for _ in range(rounds + 1):
        S = np.asarray([_ball(G[lab == j], halfspace) for j in range(k) if np.any(lab == j)])
        vol = float((S[:, 3] ** 3).sum())
        if vol < best_vol:
            best, best_vol = S, vol
        lab, k = np.argmin(group_gaps(G, S), axis=1), len(S)
    S = grow_to_cover(G, prune_redundant(G, best, 0.0), halfspace=halfspace)
    return np.c_[S[:, :3], S[:, 3] + float(depth)]


def _grow(S: np.ndarray, v: np.ndarray, a: np.ndarray, b: float, lam: np.ndarray) -> np.ndarray:
    """Spheres S (K, 4) each grown (where v is outside it) into the least sphere, among
    those containing the old one and centred along the searched directions, that contains
    the point v and keeps ``a . c + r <= b`` (:func:`grow_to_cover`); inf radius if none."""
    w = v - S[:, :3]  # (K, 3)
    dist = np.linalg.norm(w, axis=1)
    r = S[:, 3]
    out = S.copy()
    need = dist > r
    if not need.any():
        return out
    slack = b - (S[:, :3] @ a + r)
    u = w / np.maximum(dist, 1e-300)[:, None]
    D = (1.0 - lam)[None, :, None] * u[:, None, :] - lam[None, :, None] * a  # (K, L, 3)
    D /= np.maximum(np.linalg.norm(D, axis=-1, keepdims=True), 1e-300)
    den = 2.0 * (r[:, None] + np.einsum("kj,klj->kl", w, D))
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(den > 0, (dist**2 - r**2)[:, None] / den, np.inf) * (1 + 1e-12)
        g = np.where(g * (1.0 + D @ a) <= slack[:, None] + 1e-15, g, np.inf) + 1e-15
    best = np.argmin(g, axis=1)
    gk = g[np.arange(len(S)), best]
    ok = need & np.isfinite(gk)
    out[ok, :3] += gk[ok, None] * D[ok, best[ok]]
    out[ok, 3] += gk[ok]
    out[need & ~np.isfinite(gk), 3] = np.inf
    return out


def grow_to_cover(
    points: Any,
    spheres: np.ndarray,
    *,
    halfspace: Halfspace | None = None,
    max_steps: int = 100000,
) -> np.ndarray:
    """Spheres grown until every point (or every group, (N, g, 3): all its members in one
    sphere) is inside the union (gap <= 0).

    Worst group first, one sphere per step grows, point by point, by g while its centre
    moves by g d (|d| = 1), so the new sphere contains the old one and coverage only
    increases. Without a half-space, d points at the uncovered point (the smallest ball
    containing the old sphere and the point, g = (|v - c| - r) / 2). With ``halfspace =
    (axis, sign, offset)`` (every sphere keeps ``sign c[axis] - r >= offset``), d is searched
    between that direction and the plane's normal (moving away from the plane as the sphere
    grows) for the least g that keeps the constraint; a point outside the half-space cannot
    be covered (DomainError). Each step grows the sphere whose volume grows least.
    """
    G = _groups(points)
    S = np.array(spheres, dtype=np.float64).reshape(-1, 4)
    a = np.zeros(3)
    b = np.inf
    lam = np.zeros(1)
    if halfspace is not None:
        axis, sign, offset = halfspace
        a[axis] = -float(sign)  # the constraint as a . c + r <= b
        b = -float(offset)
        lam = np.linspace(0.0, 1.0, 33)
        if np.any(G.reshape(-1, 3) @ a >= b):
            raise DomainError("grow_to_cover: some points lie outside the allowed half-space")
    for _ in range(max_steps):
        gaps = group_gaps(G, S)
        worst = int(np.argmax(gaps.min(axis=1)))
        if gaps[worst].min() <= 0.0:
            return S
        T = S
        for v in G[worst]:  # each grown sphere contains the last: earlier members stay in
            T = _grow(T, v, a, b, lam)
        inside = group_gaps(G[worst : worst + 1], T)[0] <= 1e-12
        cost = np.where(inside, T[:, 3] ** 3 - S[:, 3] ** 3, np.inf)
        j = int(np.argmin(cost))
        if not np.isfinite(cost[j]):
            raise DomainError("grow_to_cover: a point cannot be covered within the half-space")
        S = S.copy()
        S[j] = T[j]
    raise DomainError(f"grow_to_cover: not covered after {max_steps} steps")


# --------------------------------------------------------------------------- meshes
def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError as exc:
        raise PBDSError(
            "fitting spheres to mesh collision geometry needs the optional dependency trimesh "
            "(pip install 'pbds[urdf]')"
        ) from exc
    return trimesh


def load_mesh(path: str, scale: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3), faces (F, 3))`` of the mesh file at ``path`` (any format trimesh
    reads: STL, OBJ, DAE, ...; a scene is merged into one mesh), scaled by ``scale``
    (scalar or (3,), the URDF ``<mesh scale>``). DomainError if it cannot be read or is empty.
    """
    trimesh = _trimesh()
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise DomainError(f"cannot read the mesh {path!r}: {exc}") from exc
    V = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    F = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if not len(V) or not np.all(np.isfinite(V)):
        raise DomainError(f"the mesh {path!r} has no (finite) vertices")
    if scale is not None:
        V = V * np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    return V, F.reshape(-1, 3)


def mesh_triangles(vertices: Any, faces: Any, max_edge: float) -> np.ndarray:
    """(M, 3, 3) the mesh's triangles, each cut into an m x m grid of similar triangles
    (m = ceil(longest edge / max_edge)), so no edge is longer than ``max_edge``. A mesh
    without faces gives its vertices as one-point groups (M, 1, 3)."""
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not (np.isfinite(max_edge) and max_edge > 0):
        raise DomainError(f"mesh spacing must be finite and positive, got {max_edge!r}")
    if not len(F):
        return V[:, None, :]
    if F.min() < 0 or F.max() >= len(V):
        raise DomainError("mesh faces index missing vertices")
    T = V[F]  # (F, 3, 3)
    longest = np.linalg.norm(T - np.roll(T, 1, axis=1), axis=-1).max(axis=1)
    m = np.maximum(1, np.ceil(longest / max_edge - 1e-9)).astype(np.int64)
    out = [T[m == 1]]
    for n in np.unique(m[m > 1]):
        A, B, C = (T[m == n][:, i] for i in range(3))
        i, j = np.triu_indices(n + 1)
        I, J = i, j - i  # the barycentric grid: every (I, J) with I + J <= n, once
        idx = {(x, y): k for k, (x, y) in enumerate(zip(I.tolist(), J.tolist(), strict=True))}
        up = [(idx[x, y], idx[x + 1, y], idx[x, y + 1]) for x, y in idx if x + y < n]
        down = [(idx[x + 1, y], idx[x + 1, y + 1], idx[x, y + 1]) for x, y in idx if x + y < n - 1]
        tri = np.asarray(up + down)  # (n^2, 3) sub-triangles of the grid
        # grid points of every triangle: A + (I/n)(B - A) + (J/n)(C - A), (T_n, P, 3)
        pts = A[:, None] + (I / n)[:, None] * (B - A)[:, None] + (J / n)[:, None] * (C - A)[:, None]
        out.append(pts[:, tri].reshape(-1, 3, 3))
    return np.concatenate(out)
