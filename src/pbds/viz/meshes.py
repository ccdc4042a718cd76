"""Triangle meshes of the primitives of :func:`pbds.viz.web.scene_page` (icospheres, boxes,
cylinders, all in the body frame) and mesh decimation by vertex clustering."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["decimate_mesh"]


def _icosphere(subdiv: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5**0.5) / 2.0
    v = [
        (-1, t, 0),
        (1, t, 0),
        (-1, -t, 0),
        (1, -t, 0),
        (0, -1, t),
        (0, 1, t),
        (0, -1, -t),
        (0, 1, -t),
        (t, 0, -1),
        (t, 0, 1),
        (-t, 0, -1),
        (-t, 0, 1),
    ]
    f = [
        (0, 11, 5),
        (0, 5, 1),
        (0, 1, 7),
        (0, 7, 10),
        (0, 10, 11),
        (1, 5, 9),
        (5, 11, 4),
        (11, 10, 2),
        (10, 7, 6),
        (7, 1, 8),
        (3, 9, 4),
        (3, 4, 2),
        (3, 2, 6),
        (3, 6, 8),
        (3, 8, 9),
        (4, 9, 5),
        (2, 4, 11),
        (6, 2, 10),
        (8, 6, 7),
        (9, 8, 1),
    ]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = list(f)
    for _ in range(int(subdiv)):
        cache: dict[tuple[int, int], int] = {}

        def mid(i: int, j: int) -> int:
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts), np.array(faces, dtype=np.int64)


@functools.lru_cache(maxsize=8)
def _unit_icosphere(subdiv: int) -> tuple[np.ndarray, np.ndarray]:
    return _icosphere(subdiv)


def _box(h: np.ndarray, cell: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Box of half extents ``h``, each face split into squares of about ``cell`` (at most
    24 per side) so that depth sorting stays local; faces wind counter-clockwise outside."""
    verts, faces = [], []
    for k, (a, b) in enumerate(((1, 2), (2, 0), (0, 1))):
        for sign in (1.0, -1.0):
            ua, ub = (a, b) if sign > 0 else (b, a)
            na = int(np.clip(np.ceil(2 * h[ua] / cell), 1, 24))
            nb = int(np.clip(np.ceil(2 * h[ub] / cell), 1, 24))
            ia, ib = np.meshgrid(
                np.linspace(-1, 1, na + 1), np.linspace(-1, 1, nb + 1), indexing="ij"
            )
            p = np.zeros((na + 1, nb + 1, 3))
            p[..., k] = sign * h[k]
            p[..., ua] = ia * h[ua]
            p[..., ub] = ib * h[ub]
            base = sum(len(x) for x in verts)
            idx = base + np.arange((na + 1) * (nb + 1)).reshape(na + 1, nb + 1)
            v00, v10 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
            v11, v01 = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
            faces += [np.c_[v00, v10, v11], np.c_[v00, v11, v01]]
            verts.append(p.reshape(-1, 3))
    return np.vstack(verts), np.vstack(faces)


def _cylinder(r: float, hl: float, n: int, cell: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder about z (radius ``r``, half length ``hl``) with ``n`` sides, split along z
    into bands of about ``cell``; faces wind counter-clockwise seen from outside."""
    m = int(np.clip(np.ceil(2 * hl / cell), 1, 24))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    zs = np.linspace(-hl, hl, m + 1)
    v = np.vstack([*[np.c_[ring, np.full(n, z)] for z in zs], [[0, 0, -hl], [0, 0, hl]]])
    i = np.arange(n)
    j = (i + 1) % n
    side = []
    for q in range(m):
        lo, hi = q * n, (q + 1) * n
        side += [np.c_[lo + i, lo + j, hi + j], np.c_[lo + i, hi + j, hi + i]]
    c0, c1, top = (m + 1) * n, (m + 1) * n + 1, m * n
    bottom = np.c_[np.full(n, c0), j, i]
    cap = np.c_[np.full(n, c1), top + i, top + j]
    return v, np.vstack([*side, bottom, cap])


def decimate_mesh(
    vertices: Any, faces: Any, max_faces: int, face_colors: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Reduce a triangle mesh to at most ``max_faces`` faces by vertex clustering.

    Vertices are merged on a uniform grid (each cluster replaced by its mean); faces that
    collapse or repeat are dropped, orientation is kept. The grid cell is found by bisection
    so the result has close to ``max_faces`` faces. Returns (vertices, faces, face_colors).
    """
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    fc = None if face_colors is None else np.asarray(face_colors).reshape(-1, 3)
    if len(f) <= max_faces:
        return v, f, fc
    lo = v.min(axis=0)
    diag = float(np.linalg.norm(v.max(axis=0) - lo)) or 1.0

    def cluster(cell: float):
        key = np.floor((v - lo) / cell).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        nf = inv[f]
        ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 2] != nf[:, 0])
        idx = np.flatnonzero(ok)
        # Drop duplicates (same vertex set, whatever the rotation of the indices).
        _, first = np.unique(np.sort(nf[idx], axis=1), axis=0, return_index=True)
        idx = idx[np.sort(first)]
        return inv, nf[idx], idx

    a, b = diag / 4000.0, diag / 3.0  # cell sizes: too fine ... surely coarse enough
    best = None
    for _ in range(24):
        mid = (a * b) ** 0.5
        res = cluster(mid)
        if len(res[1]) <= max_faces:
            best, b = res, mid
        else:
            a = mid
        if best is not None and b / a < 1.03:
            break
    if best is None:
        best = cluster(b)
    inv, nf, idx = best
    n = int(inv.max()) + 1
    cnt = np.bincount(inv, minlength=n).astype(float)
    nv = np.stack([np.bincount(inv, weights=v[:, k], minlength=n) for k in range(3)], 1)
    nv /= np.maximum(cnt, 1.0)[:, None]
    used = np.unique(nf)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return nv[used], remap[nf], (None if fc is None else fc[idx])
