"""Self-contained 3D pages: an animated scene in one HTML file that opens with no network.

The page is viser's WebGL client (three.js, bundled into the ``viser`` package, embedded in
the file) playing a recording of the scene made with viser's scene serializer: depth-buffered
rendering, orbit controls (drag to rotate, right-drag to pan, wheel to zoom), and viser's
play/pause button, time field, slider and playback speed. pbds adds the title, a legend of
every body (a colour swatch per label) and a status attribute for automated checks
(``<html data-pbds-status="ok">`` once the scene is loaded and drawn, ``"error: ..."`` on
any uncaught error or ``console.error``). Needs the ``viser`` package (``pip install
'pbds[web]'``); the page itself needs a browser with WebGL and nothing else.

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

Common keys: ``color`` (``"#rrggbb"``, an RGB triple in [0, 1], or 0-255 ints), ``opacity``
(default 1), ``label`` (the legend entry; bodies sharing a label share an entry, its swatch
showing their colours; default: the name), ``legend`` (False: no entry), ``frame`` (False:
left out of the automatic camera framing, e.g. a large floor), and the pose: ``poses``
(N, 4, 4) per frame or a fixed (4, 4), or ``positions`` (N, 3) / ``position`` (3,) for a pure
translation. Colours per face (``face_colors``) are 0-255 or 0-1 RGB.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pbds.viz import _viser

# Re-exported: the primitives, the S^2 scene and the Panda used to live here.
from pbds.viz.meshes import _box, _cylinder, _unit_icosphere, decimate_mesh
from pbds.viz.panda_meshes import (
    PANDA_BODIES,
    mujoco_panda_link_poses,
    panda_assets_dir,
    panda_link_meshes,
)
from pbds.viz.sphere_scene import sphere_scene_bodies, sphere_scene_camera

__all__ = [
    "PANDA_BODIES",
    "decimate_mesh",
    "fit_camera",
    "mujoco_panda_link_poses",
    "panda_assets_dir",
    "panda_link_meshes",
    "scene_page",
    "sphere_scene_bodies",
    "sphere_scene_camera",
]

_KINDS = ("mesh", "sphere", "box", "cylinder", "line")
_CAMERA_KEYS = ("azimuth", "elevation", "fov", "target", "distance")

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
# bodies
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
    elif kind == "sphere":
        uv, f = _unit_icosphere(int(body.get("resolution", 2)))
        v = uv * float(body["radius"])
    elif kind == "box":
        v, f = _box(np.asarray(body["half_extents"], dtype=float).reshape(3), cell=np.inf)
    elif kind == "cylinder":
        v, f = _cylinder(
            float(body["radius"]),
            float(body["half_length"]),
            int(body.get("segments", 24)),
            cell=np.inf,
        )
    else:
        v = np.asarray(body["points"], dtype=float).reshape(-1, 3)
        return {"kind": "line", "verts": v}
    return {"kind": "tris", "verts": v, "faces": f, "fcol": fc, "flat": kind == "box"}


def _world_points(verts: np.ndarray, P: np.ndarray | None) -> np.ndarray:
    if P is None:
        return verts
    Ps = P[None] if P.ndim == 2 else P[:: max(1, len(P) // 24)]
    return np.concatenate([verts @ T[:3, :3].T + T[:3, 3] for T in Ps])


def _frame_indices(n: int, max_frames: int) -> np.ndarray:
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(np.int64))


# ---------------------------------------------------------------------------------------------
# the camera
# ---------------------------------------------------------------------------------------------
def _camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, back) of a camera looking at its target from (azimuth, elevation) [deg],
    z up; ``back`` points from the target to the camera."""
    az, el = np.radians(azimuth), np.radians(elevation)
    back = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(np.array([0.0, 0.0, 1.0]), back)
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.eye(3)[1]
    return right, np.cross(back, right), back


def fit_camera(
    points: Any,
    azimuth: float = 45.0,
    elevation: float = 25.0,
    fov: float = 40.0,
    aspect: float = 4.0 / 3.0,
    fill: float = 0.9,
) -> dict[str, Any]:
    """The camera from (``azimuth``, ``elevation``) [deg] whose view of ``points`` (P, 3)
    fills ``fill`` of a viewport of ``aspect`` = width / height with vertical field of view
    ``fov`` [deg], centred: for perspective projection, the distance D and target such that
    every point satisfies |x| <= fill tan(fov/2) aspect (D - z) and |y| <= fill tan(fov/2)
    (D - z) in camera coordinates (x right, y up, z towards the camera), with equality for
    the extreme points. Returns ``{"azimuth", "elevation", "fov", "target", "distance"}``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        pts = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    right, up, back = _camera_axes(azimuth, elevation)
    kv = fill * np.tan(np.radians(fov) / 2.0)
    kh = kv * aspect
    target = (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    scale = max(float(np.ptp(pts, axis=0).max()), 1e-3)
    for _ in range(3):
        d = pts - target
        x, y, z = d @ right, d @ up, d @ back
        D = float(np.max(np.maximum(z + np.abs(x) / kh, z + np.abs(y) / kv)))
        D = max(D, float(z.max()) + 0.05 * scale)
        sx, sy = x / (D - z), y / (D - z)
        cx, cy = (sx.max() + sx.min()) / 2.0, (sy.max() + sy.min()) / 2.0
        target = target + D * (cx * right + cy * up)
    d = pts - target
    x, y, z = d @ right, d @ up, d @ back
    D = float(np.max(np.maximum(z + np.abs(x) / kh, z + np.abs(y) / kv)))
    return {
        "azimuth": float(azimuth),
        "elevation": float(elevation),
        "fov": float(fov),
        "target": [float(v) for v in target],
        "distance": max(D, float(z.max()) + 0.05 * scale),
    }


def _camera(pts: np.ndarray, camera: Mapping[str, Any] | None) -> dict[str, Any]:
    given = dict(camera or {})
    for k in given:
        if k not in _CAMERA_KEYS:
            raise ValueError(f"camera: unknown key {k!r}")
    cam = fit_camera(
        pts,
        float(given.get("azimuth", 45.0)),
        float(given.get("elevation", 25.0)),
        float(given.get("fov", 40.0)),
    )
    if "target" in given:
        cam["target"] = [float(x) for x in np.asarray(given["target"], float).reshape(3)]
    if "distance" in given:
        cam["distance"] = float(given["distance"])
    return cam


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
    max_frames: int = 600,
    max_line_points: int = 600,
    reveal_steps: int = 120,
) -> Path:
    """Write a self-contained HTML page animating ``bodies`` over ``times``; returns the path.

    Args:
        path: output ``.html`` file (parent folders are created).
        times: (N,) non-decreasing times [s] of the frames.
        bodies: list of body dicts (see the module docstring).
        title: shown on the page and as the document title.
        camera: ``azimuth``/``elevation`` [deg] and ``fov`` [deg] of the view, and optionally
            ``target`` (3,) [m] and ``distance`` [m]; what is not given frames the animation
            (every body with ``frame`` not False) so it fills the view (:func:`fit_camera`).
        grid: draw a floor grid (0.1 m cells) at z = 0; default: when nothing of the scene
            lies below z = 0.
        max_frames: longer animations are subsampled uniformly (first and last kept).
        max_line_points: polylines are thinned to about this many points.
        reveal_steps: a growing trail (``reveal``/``counts``) grows in at most this many
            steps over the animation (the moving bodies follow every frame).

    Raises:
        ValueError: on a malformed body (unknown kind, wrong pose shape, bad colour ...).
        ImportError: when ``viser`` is not installed.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    if t.size == 0:
        raise ValueError("times: need at least one frame")
    if np.any(np.diff(t) < 0):
        raise ValueError("times must be non-decreasing")
    N = len(t)
    keep = _frame_indices(N, int(max_frames))
    prepared: list[dict[str, Any]] = []
    legend: dict[str, list[list[int]]] = {}
    frame_pts, all_pts = [], []
    for i, body in enumerate(bodies):
        name = str(body.get("name", f"body{i}"))
        geo = _geometry(body)
        P = _as_poses(body, N)
        rgb = _rgb255(body.get("color"))
        entry: dict[str, Any] = {
            "name": name,
            "kind": geo["kind"],
            "color": rgb,
            "opacity": float(np.clip(body.get("opacity", 1.0), 0.0, 1.0)),
        }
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
                # number of kept points with original index < count, per kept frame
                entry["counts"] = np.searchsorted(sel, c[keep], side="left")
            verts = verts[sel]
            entry["width"] = float(body.get("width", 2.0))
        else:
            entry["faces"] = geo["faces"]
            entry["fcol"] = geo["fcol"]
            entry["flat"] = geo["flat"]
        entry["verts"] = verts
        entry["poses"] = None if P is None else (P[keep] if P.ndim == 3 else P)
        if len(verts):
            pts = _world_points(verts, P)
            all_pts.append(pts)
            if body.get("frame", True):
                frame_pts.append(pts)
        if body.get("legend", True):
            label = str(body.get("label") or name)
            swatch = legend.setdefault(label, [])
            shown = rgb
            if geo["kind"] == "tris" and geo["fcol"] is not None and body.get("color") is None:
                shown = [int(c) for c in np.round(geo["fcol"].mean(axis=0))]
            if shown not in swatch:
                swatch.append(shown)
        prepared.append(entry)

    pts = np.concatenate(all_pts) if all_pts else np.zeros((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    cam = _camera(np.concatenate(frame_pts) if frame_pts else pts, camera)
    if grid is None:
        grid = bool(len(pts)) and float(pts[:, 2].min()) >= -1e-3
    grid_spec = None
    if grid:
        lo = pts.min(axis=0) if len(pts) else -np.ones(3)
        hi = pts.max(axis=0) if len(pts) else np.ones(3)
        ext = float(max(hi[0] - lo[0], hi[1] - lo[1], 0.5)) * 0.75 + 0.25
        grid_spec = {
            "cx": round(float((lo[0] + hi[0]) / 2), 1),
            "cy": round(float((lo[1] + hi[1]) / 2), 1),
            "z": 0.0,
            "step": 0.1,
            "n": int(np.ceil(ext / 0.1 / 5.0) * 5),
        }
    return _viser.write_page(
        path,
        t[keep],
        prepared,
        str(title),
        cam,
        grid_spec,
        [(k, v) for k, v in legend.items()],
        int(reveal_steps),
    )
