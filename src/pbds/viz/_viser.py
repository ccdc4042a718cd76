"""The recording behind :func:`pbds.viz.web.scene_page`, made with viser.

The scene is built in a short-lived viser server bound to the loopback interface (nothing
connects to it), every frame's poses are recorded with viser's scene serializer, and
``as_html()`` returns viser's client (three.js, WebGL, bundled in the ``viser`` package) with
the recording embedded: one file that opens offline and plays with viser's own controls.
pbds injects the title, the legend and the status attribute (see :mod:`pbds.viz.web`).
"""

from __future__ import annotations

import contextlib
import html
import io
import socket
from pathlib import Path
from typing import Any

import numpy as np

from pbds.files import atomic_path

# Installed first in <head>, so it also sees errors of the client's own scripts.
STATUS_JS = r"""
(function () {
  var root = document.documentElement, loaded = false;
  function fail(msg) { root.setAttribute("data-pbds-status", "error: " + msg); }
  function status() { return root.getAttribute("data-pbds-status"); }
  window.addEventListener("error", function (e) {
    fail((e && e.message) ? e.message : String(e));
  });
  window.addEventListener("unhandledrejection", function (e) {
    fail("unhandled rejection: " + (e && e.reason));
  });
  var err = console.error, log = console.log;
  console.error = function () {
    fail(Array.prototype.join.call(arguments, " "));
    return err.apply(console, arguments);
  };
  console.log = function () {  // viser's client logs this once the recording is decoded
    if (String(arguments[0]).indexOf("Embedded data loaded") >= 0) loaded = true;
    return log.apply(console, arguments);
  };
  root.setAttribute("data-pbds-status", "loading");
  var t0 = Date.now();
  (function poll() {
    if (status() !== "loading") return;
    var canvas = document.querySelector("canvas");
    if (loaded && canvas) {
      requestAnimationFrame(function () { requestAnimationFrame(function () {
        if (status() === "loading") root.setAttribute("data-pbds-status", "ok");
      }); });
      return;
    }
    if (Date.now() - t0 > 60000) {
      fail(canvas ? "recording never loaded" : "no WebGL canvas");
      return;
    }
    setTimeout(poll, 50);
  })();
})();
"""

OVERLAY_CSS = r"""
#pbds-overlay { position: fixed; right: 12px; top: 10px; z-index: 10; max-width: 45%;
  text-align: right;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2733;
  pointer-events: none; }
#pbds-overlay h1 { font-size: 15px; margin: 0 0 2px 0; font-weight: 600; }
#pbds-overlay .help { color: #5b6776; font-size: 11px; margin-bottom: 6px; }
#pbds-legend { display: inline-block; background: rgba(255,255,255,.88);
  border: 1px solid #cfd6de; border-radius: 6px; padding: 5px 9px; font-size: 12px;
  max-height: 55vh; overflow: auto; pointer-events: auto; }
#pbds-legend div { white-space: nowrap; text-align: left; }
#pbds-legend span.sw { display: inline-block; width: 14px; height: 12px; border-radius: 2px;
  margin-right: 6px; vertical-align: -2px; border: 1px solid rgba(0,0,0,.35); }
"""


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


def _swatch(colors: list[list[int]]) -> str:
    css = [f"rgb({r},{g},{b})" for r, g, b in colors[:: max(1, len(colors) // 12)]]
    if len(css) == 1:
        return f"background:{css[0]}"
    return f"background:linear-gradient(90deg,{','.join(css)})"


def overlay_html(title: str, legend: list[tuple[str, list[list[int]]]]) -> str:
    """The title, the controls' help and the legend, as HTML (escaped)."""
    rows = "".join(
        f'<div><span class="sw" style="{_swatch(c)}"></span>{html.escape(label)}</div>'
        for label, c in legend
    )
    box = f'<div id="pbds-legend">{rows}</div>' if rows else ""
    return (
        f'<style>{OVERLAY_CSS}</style><div id="pbds-overlay"><h1>{html.escape(title)}</h1>'
        '<div class="help">drag: rotate &middot; right-drag: pan &middot; wheel: zoom '
        "&middot; space: play/pause</div>"
        f"{box}</div>"
    )


def _mesh(scene: Any, name: str, b: dict[str, Any]) -> None:
    v = np.asarray(b["verts"], dtype=np.float32)
    f = np.asarray(b["faces"], dtype=np.uint32)
    opacity = None if b["opacity"] >= 1.0 else b["opacity"]
    if b.get("fcol") is None:
        scene.add_mesh_simple(
            name,
            v,
            f,
            color=tuple(b["color"]),
            opacity=opacity,
            flat_shading=bool(b.get("flat", False)),
            side="double",
        )
        return
    import trimesh

    colors = np.c_[np.asarray(b["fcol"], np.uint8), np.full(len(f), 255, np.uint8)]
    mesh = trimesh.Trimesh(v, f, face_colors=colors, process=False)
    scene.add_mesh_trimesh(name, mesh)


def _segments(points: np.ndarray) -> np.ndarray:
    return np.stack([points[:-1], points[1:]], axis=1)


def write_page(
    path: str | Path,
    times: np.ndarray,
    bodies: list[dict[str, Any]],
    title: str,
    camera: dict[str, Any],
    grid: dict[str, Any] | None,
    legend: list[tuple[str, list[list[int]]]],
    reveal_steps: int,
) -> Path:
    """Record ``bodies`` (as prepared by ``scene_page``) over ``times`` and write the page."""
    try:
        import viser
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "pbds's 3D pages need the 'viser' package (pip install 'pbds[web]')"
        ) from e

    quiet = io.StringIO()  # viser prints its address and "Server stopped" on stdout
    with contextlib.redirect_stdout(quiet):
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
        moving, trails = [], []
        for i, b in enumerate(bodies):
            P = b["poses"]
            T0 = np.eye(4) if P is None else (P[0] if P.ndim == 3 else P)
            frame = scene.add_frame(
                f"/b{i}", show_axes=False, wxyz=mat_to_wxyz(T0[:3, :3]), position=T0[:3, 3]
            )
            if P is not None and P.ndim == 3:
                moving.append((frame, P))
            if b["kind"] != "line":
                _mesh(scene, f"/b{i}/mesh", b)
            elif "counts" in b:
                trails.append((i, b))
            elif len(b["verts"]) > 1:
                scene.add_line_segments(
                    f"/b{i}/line",
                    _segments(np.asarray(b["verts"], np.float32)),
                    tuple(b["color"]),
                    thickness=b["width"],
                    thickness_units="screen",
                )
        n = len(times)
        steps = set(np.unique(np.linspace(0, n - 1, max(2, reveal_steps)).round().astype(int)))
        shown = {i: 1 for i, _ in trails}
        for k in range(n):
            for frame, P in moving:
                frame.wxyz = mat_to_wxyz(P[k, :3, :3])
                frame.position = P[k, :3, 3]
            if k in steps:  # every trail's new piece since the last step, one node per width
                pieces: dict[float, list[tuple[np.ndarray, list[int]]]] = {}
                for i, b in trails:
                    upto = int(b["counts"][k])
                    if upto > shown[i]:
                        seg = _segments(np.asarray(b["verts"][shown[i] - 1 : upto], np.float32))
                        pieces.setdefault(b["width"], []).append((seg, b["color"]))
                        shown[i] = upto
                for j, (width, parts) in enumerate(pieces.items()):
                    seg = np.concatenate([p for p, _ in parts])
                    col = np.concatenate(
                        [np.tile(np.asarray(c, np.uint8), (len(p), 2, 1)) for p, c in parts]
                    )
                    scene.add_line_segments(
                        f"/trails/{k}_{j}", seg, col, thickness=width, thickness_units="screen"
                    )
            dt = float(times[k + 1] - times[k]) if k + 1 < n else 0.5
            ser.insert_sleep(max(dt, 1e-3))
        text = ser.as_html()
    finally:
        with contextlib.redirect_stdout(quiet):
            server.stop()
    head = text.index("<head>") + len("<head>")
    text = text[:head] + f"<script>{STATUS_JS}</script>" + text[head:]
    text = text.replace("<title>Viser</title>", f"<title>{html.escape(title)}</title>", 1)
    end = text.rindex("</body>")
    text = text[:end] + overlay_html(title, legend) + text[end:]
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
