"""Headless-Chromium helpers for the tests of the 3D pages (shared by several test files).

The page is driven over the DevTools protocol (a WebSocket, through the ``websockets``
package that viser depends on): the page's own status attribute is polled, the console and
every network request are recorded, and a screenshot is taken once the scene is drawn.
(``--virtual-time-budget`` cannot be used: viser's playback timer keeps virtual time busy.)
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
STATUS = "document.documentElement.getAttribute('data-pbds-status')"


def browser() -> str | None:
    env = os.environ.get("PBDS_CHROMIUM")
    if env and Path(env).is_file():
        return env
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if Path("/usr/bin/chromium").is_file() else None


def need_browser() -> str:
    b = browser()
    if b is None:
        pytest.skip(
            "no Chromium binary found (install Debian's 'chromium' package or set "
            "PBDS_CHROMIUM); skipping the headless-browser checks of the 3D page"
        )
    pytest.importorskip("websockets.sync.client")
    return b


class _DevTools:
    def __init__(self, ws_url: str) -> None:
        from websockets.sync.client import connect

        port = ws_url.split(":")[2].split("/")[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10) as r:
            targets = json.load(r)
        page = next(t for t in targets if t["type"] == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=20)
        self.n = 0
        self.events: list[dict] = []

    def call(self, method: str, **params):
        self.n += 1
        me = self.n
        self.ws.send(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=180))
            if msg.get("id") == me:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return res.get("result", {}).get("value")


def _log_lines(events: list[dict]) -> list[str]:
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.consoleAPICalled":
            args = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            out.append(f"CONSOLE {p['type']}: {args}")
        elif m == "Runtime.exceptionThrown":
            out.append(f"Uncaught {p['exceptionDetails'].get('text', '')}")
        elif m == "Log.entryAdded":
            out.append(f"LOG {p['entry']['level']}: {p['entry']['text']}")
    return out


FRAMES = (
    "new Promise(function (done) { var n = 0, t0 = performance.now();"
    " function f() { n++; if (n < %d && performance.now() - t0 < 20000)"
    " requestAnimationFrame(f); else done((performance.now() - t0) / n); }"
    " requestAnimationFrame(f); })"
)


def visit(browser: str, page: Path, *, frames: int = 16, timeout: float = 90.0) -> dict:
    """Open ``page`` in headless Chromium (640 x 480); wait until its status is no longer
    ``loading``, then ``frames`` animation frames more (viser fades new objects in over a
    number of frames; software WebGL on a busy machine draws only a few per second), and
    return ``status``, ``log`` (console lines, one string), ``requests`` (every URL asked
    for), ``image`` (the screenshot, (H, W, 3) floats), ``seconds`` (load time) and
    ``frame_ms`` (mean time per animation frame while waiting)."""
    profile = tempfile.mkdtemp(prefix="pbds-chromium-")
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--enable-unsafe-swiftshader",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--hide-scrollbars",
        "--mute-audio",
        f"--user-data-dir={profile}",
        "--remote-debugging-port=0",
        "--window-size=640,480",
        "about:blank",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        ws_url = None
        for line in proc.stderr:
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                ws_url = m.group(1)
                break
        assert ws_url, "Chromium did not start its DevTools endpoint"
        dt = _DevTools(ws_url)
        for domain in ("Runtime", "Page", "Network", "Log"):
            dt.call(f"{domain}.enable")
        t0 = time.perf_counter()
        dt.call("Page.navigate", url=page.resolve().as_uri())
        status = None
        while time.perf_counter() - t0 < timeout:
            status = dt.evaluate(STATUS)
            if status not in (None, "loading"):
                break
            time.sleep(0.2)
        seconds = time.perf_counter() - t0
        res = dt.call(
            "Runtime.evaluate", expression=FRAMES % frames, awaitPromise=True, returnByValue=True
        )
        frame_ms = float(res.get("result", {}).get("value") or np.nan)
        status = dt.evaluate(STATUS)
        shot = dt.call("Page.captureScreenshot", format="png")["data"]
        time.sleep(0.1)
        dt.evaluate("1")  # collect the events that arrived meanwhile
        dt.ws.close()
    finally:
        proc.kill()
        proc.wait()
        with contextlib.suppress(OSError):
            shutil.rmtree(profile)
    from PIL import Image

    with Image.open(io.BytesIO(base64.b64decode(shot))) as im:
        image = np.asarray(im.convert("RGB"), dtype=float)
    requests = [
        e["params"]["request"]["url"]
        for e in dt.events
        if e.get("method") == "Network.requestWillBeSent"
    ]
    return {
        "status": status,
        "log": "\n".join(_log_lines(dt.events)),
        "requests": requests,
        "image": image,
        "seconds": seconds,
        "frame_ms": frame_ms,
    }


def status(browser: str, tmp: Path, page: Path) -> tuple[str, str]:
    """(status, console log) of ``page`` (see :func:`visit`)."""
    v = visit(browser, page)
    return v["status"], v["log"]


def screenshot(browser: str, tmp: Path, page: Path, name: str) -> np.ndarray:
    """The page once drawn, (H, W, 3) floats; also written to ``tmp / name``."""
    v = visit(browser, page)
    from PIL import Image

    Image.fromarray(v["image"].astype(np.uint8)).save(tmp / name)
    return v["image"]


def console_errors(log: str) -> list[str]:
    return [
        line
        for line in log.splitlines()
        if line.startswith("Uncaught") or line.startswith("CONSOLE error")
    ]


def offline(requests: list[str]) -> list[str]:
    """The requests that would need a network (anything but file:, data: and blob:)."""
    return [u for u in requests if not u.startswith(("file:", "data:", "blob:"))]
