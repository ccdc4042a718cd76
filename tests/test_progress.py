"""Progress bars: silent unless stderr is a terminal or forced, and well-formed when drawn."""

from __future__ import annotations

import io

from pbds import progress


def test_bar_is_silent_on_a_pipe() -> None:
    buf = io.StringIO()
    with progress.bar(10, "work", stream=buf) as b:
        for _ in range(10):
            b.update()
    assert buf.getvalue() == ""


def test_forced_bar_draws_stages_and_completes() -> None:
    buf = io.StringIO()
    progress.set_enabled(True)
    try:
        with progress.bar(3, "demo", stream=buf) as b:
            b.stage("first")
            b.stage("second")
            b.stage("third")
    finally:
        progress.set_enabled(None)
    out = buf.getvalue()
    frames = [f for f in out.split("\r") if f]
    assert "first" in frames[0] and "0/3" in frames[0]
    assert "1/3" in frames[1] and "second" in frames[1]
    assert frames[-1].startswith("demo [" + "#" * 28 + "] 3/3 done")
    assert out.endswith("\n")


def test_update_is_throttled_and_clamped() -> None:
    buf = io.StringIO()
    progress.set_enabled(True)
    try:
        b = progress.bar(5, "steps", stream=buf)
        for _ in range(1000):  # far more updates than units, drawn at most 10 per second
            b.update()
        assert b.done == 5
        assert buf.getvalue().count("\r") <= 3
        b.close()
    finally:
        progress.set_enabled(None)


def test_cli_no_progress_flag_parses() -> None:
    from pbds.cli import build_parser

    args = build_parser().parse_args(["--no-progress", "list"])
    assert args.no_progress
