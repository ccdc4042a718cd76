"""Text progress bars for long command-line runs.

A bar is drawn on stderr only when stderr is a terminal (so logs, pipes and the tests see
nothing), or when forced with :func:`set_enabled` / the environment variable
``PBDS_PROGRESS=1`` (``0`` switches it off everywhere). Redraws are throttled to 10 per
second, so calling :meth:`Bar.update` once per control step of a 1 kHz simulation costs one
clock read per call.

    with progress.bar(4, "mug scenario 5") as p:
        p.stage("rolling out")   # shows the stage, counts it done at the next stage()
        ...
"""

from __future__ import annotations

import os
import sys
import time
from typing import IO

__all__ = ["Bar", "bar", "enabled", "set_enabled"]

_FORCED: bool | None = None
_WIDTH = 28


def set_enabled(flag: bool | None) -> None:
    """Force bars on (True) or off (False); None restores the default (stderr is a TTY)."""
    global _FORCED
    _FORCED = flag


def enabled(stream: IO[str] | None = None) -> bool:
    """Whether bars are drawn on ``stream`` (default stderr)."""
    if _FORCED is not None:
        return _FORCED
    env = os.environ.get("PBDS_PROGRESS")
    if env in ("0", "1"):
        return env == "1"
    s = sys.stderr if stream is None else stream
    return bool(getattr(s, "isatty", lambda: False)())


class Bar:
    """``label [#######.......]  k/total  note  elapsed``; a no-op when disabled."""

    def __init__(self, total: int, label: str, stream: IO[str] | None = None) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.on = enabled(self.stream)
        self.done = 0
        self.note = ""
        self.t0 = time.perf_counter()
        self._last = -1.0
        self._stage_open = False

    def update(self, n: int = 1, note: str | None = None) -> None:
        """Count ``n`` more units done (and optionally change the note)."""
        before = self.done
        self.done = min(self.done + n, self.total)
        if note is not None:
            self.note = note
        if self.on:
            now = time.perf_counter()
            finished = self.done == self.total and before < self.total
            if now - self._last >= 0.1 or finished:
                self._draw(now)

    def stage(self, note: str) -> None:
        """Start a named stage; the previous stage (if any) counts as one unit done."""
        if self._stage_open:
            self.done = min(self.done + 1, self.total)
        self._stage_open = True
        self.note = note
        if self.on:
            self._draw(time.perf_counter())

    def close(self) -> None:
        """Complete the bar and end its line."""
        if self.on:
            self.done = self.total
            self.note = "done"
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()
        self.on = False

    def _draw(self, now: float) -> None:
        self._last = now
        filled = round(_WIDTH * self.done / self.total)
        line = (
            f"\r{self.label} [{'#' * filled}{'.' * (_WIDTH - filled)}] "
            f"{self.done}/{self.total} {self.note[:40]:40s} {now - self.t0:6.1f} s"
        )
        self.stream.write(line)
        self.stream.flush()

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bar(total: int, label: str, stream: IO[str] | None = None) -> Bar:
    """A :class:`Bar` over ``total`` units (steps, frames or stages)."""
    return Bar(total, label, stream)
