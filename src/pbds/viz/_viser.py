"""The ``backend="viser"`` of :func:`pbds.viz.web.scene_page`.

Builds the scene in a short-lived viser server bound to the loopback interface, records
the animation with viser's scene serializer and saves ``as_html()``: viser's client
(three.js, WebGL) with the recording embedded, one file that opens offline and plays with
viser's own play/pause button and time slider.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any

import numpy as np

from pbds.files import atomic_path
from pbds.viz import _webpage


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def mat_to_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def write_page(
    path: str | Path,
    times: np.ndarray,
    bodies: list[dict[str, Any]],
    title: str,
    camera: dict[str, Any],
    grid: dict[str, Any] | None,
) -> Path:
    try:
        import viser
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "scene_page(backend='viser') needs the 'viser' package "
            "(pip install 'pbds[web]'); the default backend='canvas' needs nothing"
        ) from e

    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        ser = server.get_scene_serializer()
        scene = server.scene
        scene.set_up_direction("+z")
        az, el = np.radians(camera["azimuth"]), np.radians(camera["elevation"])
        back = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        target = np.asarray(camera["target"], dtype=float)
        server.initial_camera.position = tuple(target + camera["distance"] * back)
        server.initial_camera.look_at = tuple(target)
        server.initial_camera.fov = float(np.radians(camera["fov"]))
        if grid is not None:
            size = 2 * grid["n"] * grid["step"]
            scene.add_grid(
                "/grid",
                width=size,
                height=size,
                cell_size=grid["step"],
                section_size=5 * grid["step"],
                position=(grid["cx"], grid["cy"], grid["z"]),
            )
        moving = []
        for i, b in enumerate(bodies):
            P = b.get("poses")
            T0 = np.eye(4) if P is None else (P[0] if P.ndim == 3 else P)
            frame = scene.add_frame(
                f"/b{i}", show_axes=False, wxyz=mat_to_wxyz(T0[:3, :3]), position=T0[:3, 3]
            )
            if P is not None and P.ndim == 3:
                moving.append((frame, P))
            v = np.asarray(b["verts"], dtype=np.float32)
            if b["kind"] == "line":
                if len(v) > 1:
                    seg = np.stack([v[:-1], v[1:]], axis=1)
                    scene.add_line_segments(
                        f"/b{i}/line",
                        seg,
                        tuple(b["color"]),
                        thickness=float(b["width"]),
                        thickness_units="screen",
                    )
                continue
            faces = np.asarray(b["faces"], dtype=np.uint32)
            opacity = None if b["opacity"] >= 1.0 else float(b["opacity"])
            fcol = b.get("fcol")
            groups = [(tuple(b["color"]), np.arange(len(faces)))]
            if fcol is not None:
                # viser meshes have one colour: split the mesh by (quantised) face colour
                q = (np.asarray(fcol, dtype=np.int64) // 8) * 8
                keys, inv = np.unique(q, axis=0, return_inverse=True)
                groups = [
                    (tuple(int(x) for x in k), np.flatnonzero(inv.reshape(-1) == j))
                    for j, k in enumerate(keys)
                ]
            for j, (col, idx) in enumerate(groups):
                scene.add_mesh_simple(
                    f"/b{i}/m{j}", v, faces[idx], color=col, opacity=opacity, side="double"
                )
        for k in range(len(times)):
            for frame, P in moving:
                frame.wxyz = mat_to_wxyz(P[k, :3, :3])
                frame.position = P[k, :3, 3]
            dt = float(times[k + 1] - times[k]) if k + 1 < len(times) else 0.5
            ser.insert_sleep(max(dt, 1e-3))
        text = ser.as_html()
    finally:
        server.stop()
    # Own status reporting (see _webpage): "ok" after load unless something failed.
    status = (
        f"<script>{_webpage.STATUS_JS}</script><script>window.addEventListener('load', "
        "function () { var r = document.documentElement; "
        "if (r.getAttribute('data-pbds-status') === 'loading') "
        "r.setAttribute('data-pbds-status', 'ok'); });</script>"
    )
    head = text.index("<head>") + len("<head>")
    text = text[:head] + status + text[head:]
    text = text.replace("<title>Viser</title>", f"<title>{_escape(title)}</title>", 1)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _escape(s: str) -> str:
    import html

    return html.escape(s)
