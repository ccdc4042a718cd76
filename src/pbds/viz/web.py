"""Self-contained 3D pages: an animated scene in one HTML file that opens with no network.

The page carries its geometry as base64 typed arrays and a small plain-JavaScript renderer
(2-D canvas, painter's algorithm, Lambert shading): no WebGL, no CDN, no library. Controls:
play/pause, a time slider, playback speed, loop; drag to rotate, shift/right-drag to pan,
wheel to zoom, double-click to reset the view. ``page.html?t=2.5&play=0`` opens paused at
t = 2.5 s.

A body is a dict with ``name``, ``kind`` and the geometry of that kind, all in the body frame:

======================  =========================================================================
``kind``                geometry keys
======================  =========================================================================
``"mesh"``              ``vertices`` (V, 3), ``faces`` (F, 3) int, optional ``face_colors`` (F, 3)
``"sphere"``            ``radius``; optional ``resolution`` (icosphere subdivisions, default 2)
``"box"``               ``half_extents`` (3,) (MuJoCo's ``size``)
``"cylinder"``          ``radius``, ``half_length`` (along the body z axis, MuJoCo's convention);
                        optional ``segments`` (default 24)
``"line"``              ``points`` (M, 3); optional ``width`` (px, default 2) and ``counts`` (N,)
                        points shown per frame, or ``reveal=True`` when M == N (a trail growing
                        with time)
======================  =========================================================================

Common keys: ``color`` (``"#rrggbb"``, an RGB triple in [0, 1], or 0-255 ints),
``opacity`` (default 1), ``label`` (shown in the legend), ``cull`` (hide back faces; default
True for the closed primitives, False for meshes), ``depth_bias`` (metres the body is drawn
nearer than it is when sorting, so a curve lying on a surface stays on top), ``on_sphere``
(a centre (3,): the body lies on a sphere about it and its parts on the far side are hidden,
which makes a large ``depth_bias`` safe for such decals), and the pose:
``poses`` (N, 4, 4) per frame or a fixed (4, 4), or ``positions`` (N, 3) / ``position`` (3,)
for a pure translation. Colours per face (``face_colors``) are 0-255 or 0-1 RGB.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pbds.files import atomic_path
from pbds.viz import _webpage

# Re-exported: the primitives, the S^2 scene and the Panda used to live here.
from pbds.viz.meshes import _box, _cylinder, _unit_icosphere, decimate_mesh
from pbds.viz.panda_meshes import (
    PANDA_BODIES,
    arm_bodies_from_mujoco_meshes,
    mujoco_panda_link_poses,
    panda_assets_dir,
    panda_link_meshes,
)
from pbds.viz.sphere_scene import sphere_scene_bodies, sphere_scene_camera

__all__ = [
    "PANDA_BODIES",
    "arm_bodies_from_mujoco_meshes",
    "decimate_mesh",
    "mujoco_panda_link_poses",
    "panda_assets_dir",
    "panda_link_meshes",
    "scene_page",
    "sphere_scene_bodies",
    "sphere_scene_camera",
]

_KINDS = ("mesh", "sphere", "box", "cylinder", "line")

_NAMED = {
    "red": "#d62728",
    "blue": "#1f77b4",
    "green": "#2ca02c",
    "purple": "#8e44ad",
    "orange": "#ff7f0e",
    "grey": "#7f7f7f",
    "gray": "#7f7f7f",
    "black": "#222222",
    "white": "#f5f5f5",
}


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------
def _rgb255(color: Any, default: Any = "#4c78a8") -> list[int]:
    """Colour as three 0-255 ints from ``#rrggbb``, a few names, 0-1 floats or 0-255 ints."""
    c = default if color is None else color
    if isinstance(c, str):
        c = _NAMED.get(c.lower(), c)
        if not (c.startswith("#") and len(c) == 7):
            raise ValueError(f"colour {color!r}: use '#rrggbb' or an RGB triple")
        return [int(c[i : i + 2], 16) for i in (1, 3, 5)]
    a = np.asarray(c, dtype=float).reshape(-1)[:3]
    if a.size != 3:
        raise ValueError(f"colour {color!r}: expected three components")
    if a.max() <= 1.0:
        a = a * 255.0
    return [int(x) for x in np.round(np.clip(a, 0, 255))]


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _as_poses(body: Mapping[str, Any], n: int) -> np.ndarray | None:
    """(n, 4, 4) per-frame poses, (4, 4) fixed pose, or None (identity)."""
    name = body.get("name", "?")
    if "poses" in body and body["poses"] is not None:
        P = np.asarray(body["poses"], dtype=float)
        if P.shape == (4, 4):
            return P
        if P.ndim != 3 or P.shape[1:] != (4, 4) or P.shape[0] != n:
            raise ValueError(f"body {name!r}: poses must be (4, 4) or ({n}, 4, 4), got {P.shape}")
        return P
    for key in ("positions", "position"):
        if key in body and body[key] is not None:
            p = np.asarray(body[key], dtype=float)
            if p.shape == (3,):
                T = np.eye(4)
                T[:3, 3] = p
                return T
            if p.shape != (n, 3):
                raise ValueError(f"body {name!r}: {key} must be (3,) or ({n}, 3), got {p.shape}")
            T = np.tile(np.eye(4), (n, 1, 1))
            T[:, :3, 3] = p
            return T
    return None


def _geometry(body: Mapping[str, Any]) -> dict[str, Any]:
    """Triangles (or a polyline) of a body in its own frame."""
    kind = body.get("kind")
    name = body.get("name", "?")
    if kind not in _KINDS:
        raise ValueError(f"body {name!r}: kind must be one of {_KINDS}, got {kind!r}")
    fc = None
    cull = True
    if kind == "mesh":
        v = np.asarray(body["vertices"], dtype=float).reshape(-1, 3)
        f = np.asarray(body["faces"], dtype=np.int64).reshape(-1, 3)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"body {name!r}: face index out of range")
        if body.get("face_colors") is not None:
            fc = np.asarray(body["face_colors"], dtype=float).reshape(-1, 3)
            if len(fc) != len(f):
                raise ValueError(f"body {name!r}: {len(fc)} face colours for {len(f)} faces")
            if fc.max(initial=0.0) <= 1.0:
                fc = fc * 255.0
            fc = np.clip(np.round(fc), 0, 255).astype(np.uint8)
        cull = bool(body.get("cull", False))
    elif kind == "sphere":
        uv, f = _unit_icosphere(int(body.get("resolution", 2)))
        v = uv * float(body["radius"])
    elif kind == "box":
        v, f = _box(np.asarray(body["half_extents"], dtype=float).reshape(3))
    elif kind == "cylinder":
        v, f = _cylinder(
            float(body["radius"]), float(body["half_length"]), int(body.get("segments", 24))
        )
    else:
        v = np.asarray(body["points"], dtype=float).reshape(-1, 3)
        return {"kind": "line", "verts": v}
    cull = bool(body.get("cull", cull))
    return {"kind": "tris", "verts": v, "faces": f, "fcol": fc, "cull": cull}


def _world_points(verts: np.ndarray, P: np.ndarray | None) -> np.ndarray:
    if P is None:
        return verts
    Ps = P[None] if P.ndim == 2 else P[:: max(1, len(P) // 24)]
    return np.concatenate([verts @ T[:3, :3].T + T[:3, 3] for T in Ps])


def _auto_camera(pts: np.ndarray, camera: Mapping[str, Any] | None) -> dict[str, Any]:
    cam = {"azimuth": 45.0, "elevation": 25.0, "fov": 40.0}
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
    else:
        lo, hi = -np.ones(3), np.ones(3)
    target = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-3)
    cam["target"] = [float(x) for x in target]
    cam["distance"] = radius / np.sin(np.radians(cam["fov"]) / 2.0) * 0.9
    for k, val in (camera or {}).items():
        if k not in ("azimuth", "elevation", "fov", "target", "distance"):
            raise ValueError(f"camera: unknown key {k!r}")
        cam[k] = [float(x) for x in val] if k == "target" else float(val)
    return cam


def _frame_indices(n: int, max_frames: int) -> np.ndarray:
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(np.int64))


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
def scene_page(
    path: str | Path,
    times: Any,
    bodies: Sequence[Mapping[str, Any]],
    title: str = "pbds scene",
    *,
    camera: Mapping[str, Any] | None = None,
    grid: bool | None = None,
    background: tuple[str, str] = ("#f7f9fc", "#d9e0e8"),
    max_frames: int = 1000,
    max_line_points: int = 600,
    autoplay: bool = True,
    loop: bool = True,
    speed: float = 1.0,
    backend: str = "canvas",
) -> Path:
    """Write a self-contained HTML page animating ``bodies`` over ``times``; returns the path.

    Args:
        path: output ``.html`` file (parent folders are created).
        times: (N,) increasing times [s] of the frames.
        bodies: list of body dicts (see the module docstring).
        title: shown on the page and as the document title.
        camera: overrides of ``azimuth``/``elevation`` [deg], ``distance`` [m], ``target``
            (3,) [m] and ``fov`` [deg]; the default frames the whole animation.
        grid: draw a floor grid (1 m / 0.1 m lines) at z = 0; default: when nothing of the
            scene lies below z = 0.
        max_frames: longer animations are subsampled uniformly (first and last kept).
        max_line_points: polylines are thinned to about this many points.
        autoplay, loop, speed: initial playback state.
        backend: ``"canvas"`` (default: the built-in renderer, no dependency) or ``"viser"``
            (a recording played by viser's bundled three.js client, also one offline file;
            needs the ``viser`` package and WebGL; trails are drawn whole, not revealed).

    Raises:
        ValueError: on a malformed body (unknown kind, wrong pose shape, bad colour ...).
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    if t.size == 0:
        raise ValueError("times: need at least one frame")
    if np.any(np.diff(t) < 0):
        raise ValueError("times must be non-decreasing")
    N = len(t)
    keep = _frame_indices(N, int(max_frames))
    if backend not in ("canvas", "viser"):
        raise ValueError(f"backend must be 'canvas' or 'viser', got {backend!r}")
    out_bodies = []
    raw: list[dict[str, Any]] = []  # the same bodies as arrays, for the viser backend
    legend = []
    pts_all = []
    for i, body in enumerate(bodies):
        name = str(body.get("name", f"body{i}"))
        geo = _geometry(body)
        P = _as_poses(body, N)
        rgb = _rgb255(body.get("color"))
        opacity = float(np.clip(body.get("opacity", 1.0), 0.0, 1.0))
        entry: dict[str, Any] = {
            "name": name,
            "kind": geo["kind"],
            "color": rgb,
            "opacity": round(opacity, 3),
            "bias": float(body.get("depth_bias", 0.0)),
        }
        if body.get("on_sphere") is not None:
            entry["on_sphere"] = [float(x) for x in np.asarray(body["on_sphere"]).reshape(3)]
        verts = geo["verts"]
        if geo["kind"] == "line":
            M = len(verts)
            counts = body.get("counts")
            if counts is None and body.get("reveal", False):
                if M != N:
                    raise ValueError(f"body {name!r}: reveal needs {N} points, got {M}")
                counts = np.arange(1, N + 1)
            stride = max(1, int(np.ceil(M / max(int(max_line_points), 2))))
            sel = np.unique(np.r_[np.arange(0, M, stride), M - 1]) if M else np.arange(0)
            if counts is not None:
                c = np.asarray(counts, dtype=np.int64).reshape(-1)
                if len(c) != N:
                    raise ValueError(f"body {name!r}: counts must have {N} entries")
                # number of kept points with original index < count
                entry["counts"] = _b64(np.searchsorted(sel, c[keep], side="left"), "<i4")
            verts = verts[sel]
            entry["width"] = float(body.get("width", 2.0))
            raw.append(
                {
                    "name": name,
                    "kind": "line",
                    "color": rgb,
                    "verts": verts,
                    "width": entry["width"],
                }
            )
        else:
            entry["faces"] = _b64(geo["faces"], "<u4")
            entry["cull"] = geo["cull"]
            if geo["fcol"] is not None:
                entry["fcol"] = _b64(geo["fcol"], "u1")
            raw.append(
                {
                    "name": name,
                    "kind": "tris",
                    "color": rgb,
                    "verts": verts,
                    "faces": geo["faces"],
                    "fcol": geo["fcol"],
                    "opacity": opacity,
                }
            )
        raw[-1]["poses"] = None if P is None else (P[keep] if P.ndim == 3 else P)
        entry["verts"] = _b64(verts, "<f4")
        if P is not None and P.ndim == 3:
            entry["poses"] = _b64(P[keep][:, :3, :].reshape(len(keep), 12), "<f4")
        elif P is not None:
            entry["fixed"] = [round(float(x), 7) for x in P[:3, :].reshape(12)]
        if len(verts):
            pts_all.append(_world_points(verts, P))
        if body.get("label"):
            legend.append({"label": str(body["label"]), "color": rgb})
        out_bodies.append(entry)

    pts = np.concatenate(pts_all) if pts_all else np.zeros((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    cam = _auto_camera(pts, camera)
    if grid is None:
        grid = bool(len(pts)) and float(pts[:, 2].min()) >= -1e-3
    grid_spec = None
    if grid:
        lo = pts.min(axis=0) if len(pts) else -np.ones(3)
        hi = pts.max(axis=0) if len(pts) else np.ones(3)
        ext = float(max(hi[0] - lo[0], hi[1] - lo[1], 0.5)) * 0.75 + 0.25
        n = int(np.ceil(ext / 0.1 / 5.0) * 5)
        grid_spec = {
            "cx": round(float((lo[0] + hi[0]) / 2), 1),
            "cy": round(float((lo[1] + hi[1]) / 2), 1),
            "z": 0.0,
            "step": 0.1,
            "n": n,
        }
    data = {
        "title": str(title),
        "times": _b64(t[keep], "<f8"),
        "bodies": out_bodies,
        "camera": cam,
        "grid": grid_spec,
        "legend": legend,
        "background": list(background),
        "autoplay": bool(autoplay),
        "loop": bool(loop),
        "speed": float(speed),
    }
    if backend == "viser":
        from pbds.viz import _viser

        return _viser.write_page(path, t[keep], raw, str(title), cam, grid_spec)
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(_webpage.page(html.escape(str(title)), blob), encoding="utf-8")
    return path
