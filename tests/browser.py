"""Headless-Chromium helpers for the tests of the 3D pages (shared by several test files)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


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
    return b


def run(browser: str, tmp: Path, url: str, *extra: str) -> subprocess.CompletedProcess:
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--hide-scrollbars",
        "--mute-audio",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=0",
        "--window-size=800,600",
        "--virtual-time-budget=3000",
        *extra,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def status(browser: str, tmp: Path, page: Path) -> tuple[str, str]:
    res = run(browser, tmp, page.as_uri() + "?play=0", "--dump-dom")
    m = re.search(r'data-pbds-status="([^"]*)"', res.stdout)
    assert m, f"page never reported a status; stderr:\n{res.stderr[-2000:]}"
    return m.group(1), res.stderr


def screenshot(browser: str, tmp: Path, page: Path, name: str) -> np.ndarray:
    Image = pytest.importorskip("PIL.Image")

    out = tmp / name
    res = run(browser, tmp, page.as_uri() + "?play=0&t=0.5", f"--screenshot={out}")
    assert out.is_file(), f"no screenshot written; stderr:\n{res.stderr[-2000:]}"
    with Image.open(out) as im:
        return np.asarray(im.convert("RGB"), dtype=float)


def console_errors(stderr: str) -> list[str]:
    return [
        line
        for line in stderr.splitlines()
        if "Uncaught" in line or ("CONSOLE" in line and "error" in line.lower())
    ]
