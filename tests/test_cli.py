"""The command line: help, listing, clear one-line errors with non-zero exit codes."""

import subprocess
import sys

import pytest

from pbds.cli import main


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "pbds.cli", *args], capture_output=True, text=True, timeout=600
    )


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("consistency", "sphere", "planar", "so3", "mug", "minima"):
        assert name in out


def test_help_everywhere():
    for args in (["--help"], ["demo", "--help"], ["bench", "--help"], ["list", "--help"]):
        res = run(*args)
        assert res.returncode == 0 and "usage" in res.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["demo", "nope"], "unknown demo"),
        (["demo", "so3", "--out", "/proc/no/such/dir"], "cannot write"),
        (["demo", "mug", "--scenario", "9"], "--scenario"),
        (["bench", "nope"], "unknown benchmark"),
        (["bench", "minima", "--scenes", "0"], "--scenes"),
    ],
)
def test_errors_are_one_line(args, message):
    res = run(*args)
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_usage_errors():
    res = run("demo")  # missing NAME
    assert res.returncode == 2 and "Traceback" not in res.stderr
    res = run("demo", "so3", "--scenario", "x")
    assert res.returncode == 2 and "invalid int" in res.stderr


def test_so3_demo_writes_its_figure(tmp_path):
    res = run("demo", "so3", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "so3_attitude.png").stat().st_size > 10_000
    assert "final angle to goal" in res.stdout and "wrote 1 file" in res.stdout
