"""The command line: help, listing, clear one-line errors with non-zero exit codes."""

import os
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


def test_help_everywhere(pbds_cli):
    res = run("--help")  # the installed entry point, in a process of its own
    assert res.returncode == 0 and "usage" in res.stdout
    for args in (["demo", "--help"], ["bench", "--help"], ["list", "--help"]):
        res = pbds_cli(*args)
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
def test_errors_are_one_line(pbds_cli, args, message):
    res = pbds_cli(*args)
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_usage_errors(pbds_cli):
    res = run("demo")  # missing NAME (the process's exit status)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    res = pbds_cli("demo", "so3", "--scenario", "x")
    assert res.returncode == 2 and "invalid int" in res.stderr


def test_so3_demo_writes_its_figure(tmp_path):
    res = run("demo", "so3", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "so3_attitude.png").stat().st_size > 10_000
    assert "final angle to goal" in res.stdout and "wrote 1 file" in res.stdout


# -- pbds bench robustness: bad input, and the wiring (tables printed, own section rewritten) --
@pytest.mark.parametrize(
    "args, message, code",
    [
        (["--per-class", "0"], "--per-class must be >= 1", 1),
        (["--panda", "-1"], "--panda must be >= 0", 1),
        (["--per-class", "1", "--out", "/proc/no/such/dir"], "cannot write", 1),
        (["--markdown", "/no/such/BENCHMARKS.md"], "no such file", 1),
        (["--per-class", "x"], "invalid int value", 2),
        (["--panda"], "expected one argument", 2),
        (["--frobnicate"], "unrecognized arguments", 2),
    ],
)
def test_robustness_bad_input_is_one_line(pbds_cli, args, message, code):
    res = pbds_cli("bench", "robustness", *args)
    assert res.returncode == code, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_robustness_markdown_without_markers(pbds_cli, tmp_path):
    md = tmp_path / "B.md"
    md.write_text("# Benchmarks\n\n## Robustness\n\nno markers here\n")
    res = pbds_cli("bench", "robustness", "--markdown", str(md))
    assert res.returncode == 1 and "markers" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    md.chmod(0o444)
    if not os.access(md, os.W_OK):  # (root ignores permissions)
        res = pbds_cli("bench", "robustness", "--markdown", str(md))
        assert res.returncode == 1 and "cannot write" in res.stderr


def test_robustness_wiring_rewrites_only_its_section(tmp_path, monkeypatch, capsys):
    from pbds.bench import panda_robustness, robustness

    calls = {}

    def fake_run(out_dir, seed=0, n_per_class=None):
        calls["stress"] = (seed, n_per_class)
        return {"files": {"md": str(tmp_path / "robustness.md")}}

    def fake_panda(seed, counts):
        calls["panda"] = (seed, counts)
        return {}

    monkeypatch.setattr(robustness, "run", fake_run)
    monkeypatch.setattr(panda_robustness, "run", fake_panda)
    monkeypatch.setattr(
        robustness, "markdown_section", lambda r, p, cmd: f"TABLE for `{cmd}` panda={p is not None}"
    )
    md = tmp_path / "BENCHMARKS.md"
    before = "# Benchmarks\n\n## Speed\n\nhand-edited perf text\n\n## Robustness\n\n"
    after = "\n\nhand-written analysis\n\n## Other\n\nmore\n"
    md.write_text(before + robustness.MARK_BEGIN + "\nold table\n" + robustness.MARK_END + after)
    argv = ["bench", "robustness", "--per-class", "3", "--panda", "2", "--seed", "5"]
    assert main([*argv, "--markdown", str(md), "--out", str(tmp_path / "o")]) == 0
    assert calls == {"stress": (5, 3), "panda": (5, (2, 2, 2))}
    out = capsys.readouterr().out
    assert "TABLE for `pbds bench robustness --per-class 3 --panda 2 --seed 5" in out
    text = md.read_text()
    assert text.startswith(before) and text.endswith(after)
    assert "old table" not in text and "TABLE for" in text and "panda=True" in text
    # --quick: 2 per class, no Panda part, nothing written unless --markdown is given
    calls.clear()
    assert main(["bench", "robustness", "--quick", "--out", str(tmp_path / "o")]) == 0
    assert calls == {"stress": (0, 2)}
