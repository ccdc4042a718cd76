"""Offscreen rendering of a recorded run to MP4 (EGL or OSMesa; ffmpeg for encoding).

The GL backend is chosen here, not through ``mujoco.Renderer`` (which fixes it when
``mujoco`` is imported): ``MUJOCO_GL`` if it names ``egl`` or ``osmesa``, else EGL, then
OSMesa. Encoding pipes raw RGB frames to an ``ffmpeg`` executable: the one on ``PATH``
(Debian ``ffmpeg``) or the binary shipped by the PyPI package ``imageio-ffmpeg``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from typing import Any

import numpy as np

from pbds import progress
from pbds.files import atomic_path
from pbds.sim.model import SimModel
from pbds.sim.record import SimRecord

_BACKEND: tuple[str | None, str] | None = None


def _context_class(name: str) -> Any:
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        raise ValueError(name)
    return GLContext


def _candidates() -> list[str]:
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env in ("egl", "osmesa"):
        return [env]
    if os.environ.get("PYOPENGL_PLATFORM", "").strip().lower() in ("egl", "osmesa"):
        return [os.environ["PYOPENGL_PLATFORM"].strip().lower()]
    return ["egl", "osmesa"]


def gl_backend() -> str | None:
    """Name of a working offscreen GL backend (``"egl"`` or ``"osmesa"``), or None."""
    return _probe()[0]


def gl_backend_problem() -> str:
    """Why no backend works (empty when one does)."""
    return _probe()[1]


def _probe() -> tuple[str | None, str]:
    global _BACKEND
    if _BACKEND is not None:
        return _BACKEND
    import mujoco

    errors = []
    for name in _candidates():
        try:
            ctx = _context_class(name)(16, 16)
            ctx.make_current()
            m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
            con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
            con.free()
            ctx.free()
            _BACKEND = (name, "")
            return _BACKEND
        except Exception as e:  # any failure means: this backend does not work here
            errors.append(f"{name}: {type(e).__name__}: {e}")
    _BACKEND = (
        None,
        "no offscreen OpenGL backend works (" + "; ".join(errors) + "); install Debian "
        "libegl1 + libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa) and set MUJOCO_GL",
    )
    return _BACKEND


def ffmpeg_executable() -> str | None:
    """Path of an ffmpeg executable (PATH first, then imageio-ffmpeg's), or None."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None


def _require_ffmpeg() -> str:
    """:func:`ffmpeg_executable`, or RuntimeError naming what to install."""
    exe = ffmpeg_executable()
    if exe is None:
        raise RuntimeError(
            "no ffmpeg executable: install Debian's ffmpeg or pip install imageio-ffmpeg"
        )
    return exe


class OffscreenRenderer:
    """Minimal offscreen renderer on MuJoCo's C API (``mjv_updateScene``/``mjr_render``)."""

    def __init__(self, model: Any, width: int = 640, height: int = 480) -> None:
        import mujoco

        name = gl_backend()
        if name is None:
            raise RuntimeError(gl_backend_problem())
        self.model = model
        self.width, self.height = int(width), int(height)
        self._ctx = _context_class(name)(self.width, self.height)
        self._ctx.make_current()
        self.scene = mujoco.MjvScene(model, maxgeom=4000)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.zeros((self.height, self.width, 3), dtype=np.uint8)

    def use_camera(self, name: str | None) -> None:
        """A fixed camera of the model by name, ``"mug"`` (a free camera that follows the
        mug, see :meth:`look_at`) or None (MuJoCo's default free camera)."""
        import mujoco

        if name == "mug":
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self.camera.distance, self.camera.azimuth, self.camera.elevation = 0.9, 200.0, -50.0
            return
        if name is None:
            self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(self.model, self.camera)
            return
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.camera.fixedcamid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if self.camera.fixedcamid < 0:
            raise ValueError(f"no camera {name!r} in the model")

    def look_at(self, point: Any) -> None:
        """Centre a free camera on ``point`` (world)."""
        self.camera.lookat[:] = np.asarray(point, dtype=np.float64)

    def render(self, data: Any, text: str = "") -> np.ndarray:
        import mujoco

        self._ctx.make_current()
        mujoco.mjv_updateScene(
            self.model,
            data,
            self.option,
            None,
            self.camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            self.scene,
        )
        mujoco.mjr_render(self.viewport, self.scene, self.con)
        if text:
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL,
                mujoco.mjtGridPos.mjGRID_TOPLEFT,
                self.viewport,
                text,
                "",
                self.con,
            )
        mujoco.mjr_readPixels(self._rgb, None, self.viewport, self.con)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        if getattr(self, "con", None) is not None:
            self.con.free()
            self.con = None
        if getattr(self, "_ctx", None) is not None:
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def render_frames(
    sim: SimModel,
    record: SimRecord,
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera: str | None = "overview",
    overlay: bool = True,
    shadows: bool = False,
) -> Any:
    """Yield (height, width, 3) uint8 frames of the recorded run at ``fps`` (simulated
    time); the last state is always the last frame. ``camera``: see
    :meth:`OffscreenRenderer.use_camera`, or ``"both"`` (overview and mug close-up side by
    side, frames ``2 width`` wide). Shadows cost ~3x per frame in software GL."""

    m = sim.model
    cast = m.light_castshadow.copy()
    m.light_castshadow[:] = cast if shadows else 0
    try:
        yield from _frames(sim, record, fps, width, height, camera, overlay)
    finally:
        m.light_castshadow[:] = cast


def _frames(sim, record, fps, width, height, camera, overlay):
    import mujoco

    m = sim.model
    d = mujoco.MjData(m)
    n = record.n_steps
    T = n / record.rate
    times = np.arange(0.0, T, 1.0 / fps)
    idx = np.unique(np.concatenate([np.round(times * record.rate).astype(int), [n]]))
    cams = ["overview", "mug"] if camera == "both" else [camera]
    with OffscreenRenderer(m, width, height) as r:
        # Active contacts only (MuJoCo would also draw the reported near-contacts).
        r.option.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = 0
        seen = np.cumsum(record.contacts_obstacle)
        for k in idx:
            d.qpos[sim.qpos_adr] = record.q[k]
            d.qvel[sim.dof_adr] = record.qd[k]
            d.mocap_pos[sim.mug_mocap] = record.mug[k]
            mujoco.mj_forward(m, d)
            text = ""
            if overlay:
                text = f"t = {k / record.rate:5.2f} s   contacts so far: {int(seen[min(k, n)])}"
            panels = []
            for i, cam in enumerate(cams):
                r.use_camera(cam)
                if cam == "mug":
                    r.look_at(record.mug[k] + np.array([0.0, 0.0, 0.08]))
                panels.append(r.render(d, text if i == 0 else "close-up on the mug"))
            yield panels[0] if len(panels) == 1 else np.concatenate(panels, axis=1)


def write_mp4(frames: Any, path: str, fps: float = 30.0, crf: int = 23) -> str:
    """Encode an iterable of equally sized RGB uint8 frames to H.264 MP4 at ``path``."""
    exe = _require_ffmpeg()
    it = iter(frames)
    first = next(it)
    h, w = first.shape[:2]
    if h % 2 or w % 2:
        raise ValueError(f"frame size must be even for yuv420p, got {w}x{h}")
    with atomic_path(path) as tmp:
        cmd = [
            exe, "-y", "-loglevel", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-",
            "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", str(crf),
            "-movflags", "+faststart", str(tmp),
        ]  # fmt: skip
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        assert proc.stdin is not None
        try:
            proc.stdin.write(np.ascontiguousarray(first).tobytes())
            for f in it:
                proc.stdin.write(np.ascontiguousarray(f).tobytes())
        finally:
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            rc = proc.wait()
        if rc != 0:
            raise RuntimeError(f"ffmpeg failed ({rc}): {err.strip()}")
    return path


def render_video(
    sim: SimModel,
    record: SimRecord,
    path: str,
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera: str | None = "overview",
    shadows: bool = False,
    snapshot: str | None = None,
) -> str:
    """Render ``record`` offscreen and write an MP4 to ``path`` (and the last frame as a PNG
    to ``snapshot`` when given, via matplotlib). Raises RuntimeError naming what is missing
    (GL backend or ffmpeg)."""
    if gl_backend() is None:
        raise RuntimeError(gl_backend_problem())
    _require_ffmpeg()
    last: list[np.ndarray] = []
    n_frames = len(np.arange(0.0, record.n_steps / record.rate, 1.0 / fps)) + 1

    def frames():
        with progress.bar(n_frames, f"rendering {path}") as bar:
            for f in render_frames(
                sim, record, fps=fps, width=width, height=height, camera=camera, shadows=shadows
            ):
                last[:] = [f]
                bar.update()
                yield f

    write_mp4(frames(), path, fps=fps)
    if snapshot and last:
        import matplotlib.image

        with atomic_path(snapshot) as tmp:
            matplotlib.image.imsave(tmp, last[0], format="png")
    return path
