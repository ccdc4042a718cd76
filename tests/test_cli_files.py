"""The command line never creates, deletes or overwrites what the user did not name, validates
every flag before any work, and exits 130 with one line on Ctrl-C (issue 19)."""

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pbds import OutputError
from pbds.cli import main
from pbds.files import PARTIAL_TAG, atomic_path, check_output_dir

PBDS = [sys.executable, "-m", "pbds_cli"]

DECOYS = (".pbds-write-test", ".pbds-partial", "so3_attitude.png.pbds-partial.png")
"""Names the CLI used or could use internally: a user's files of these names must survive."""


def run(*args, cwd=None):
    return subprocess.run([*PBDS, *args], capture_output=True, text=True, timeout=600, cwd=cwd)


def _plant(folder: Path, outside: Path) -> dict[Path, bytes]:
    """Decoy files of the internal names and links to a file outside; what each holds."""
    folder.mkdir(parents=True, exist_ok=True)
    planted = {}
    for name in DECOYS:
        (folder / name).write_bytes(b"user data " + name.encode())
        planted[folder / name] = (folder / name).read_bytes()
    for name in ("link_to_outside", ".pbds-link"):
        (folder / name).symlink_to(outside)
    return planted


def _intact(planted: dict[Path, bytes], folder: Path, outside: Path, content: bytes) -> None:
    for path, data in planted.items():
        assert path.read_bytes() == data, path
    for name in ("link_to_outside", ".pbds-link"):
        assert (folder / name).is_symlink() and os.readlink(folder / name) == str(outside)
    assert outside.read_bytes() == content
    assert not [p for p in folder.rglob("*") if PARTIAL_TAG in p.name and p not in planted]


@pytest.fixture
def outside(tmp_path):
    p = tmp_path / "elsewhere" / "precious.txt"
    p.parent.mkdir()
    p.write_bytes(b"precious")
    return p


def test_decoys_and_links_survive_a_demo(pbds_cli, tmp_path, outside):
    out = tmp_path / "out"
    planted = _plant(out, outside)
    res = pbds_cli("demo", "so3", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert (out / "so3_attitude.png").stat().st_size > 10_000
    _intact(planted, out, outside, b"precious")
    assert oct((out / "so3_attitude.png").stat().st_mode & 0o777) != oct(0o600)


@pytest.mark.parametrize(
    "args, message",
    [
        (["demo", "so3", "--scenario", "2"], "--scenario does not apply to the so3 demo"),
        (["demo", "so3", "--video", "v.mp4"], "--video does not apply"),
        (["demo", "mug", "--rate", "500"], "--rate does not apply"),
        (["demo", "mug", "--sim", "mujoco", "--rate", "0"], "--rate must be"),
        (["demo", "mug", "--sim", "mujoco", "--rate", "nan"], "--rate must be"),
        (["demo", "mug", "--sim", "bullet"], "unknown simulator"),
        (["demo", "mug", "--sim", "mujoco", "--video", "v.avi"], "--video must name a .mp4"),
        (["demo", "planar", "--out", ""], "--out must not be empty"),
        (["bench", "perf", "--scenes", "3"], "--scenes does not apply to pbds bench perf"),
        (["bench", "minima", "--json", "x.json"], "--json does not apply"),
        (["bench", "perf", "--markdown", "B.md"], "--markdown does not apply"),
        (["bench", "perf", "--json", "x.txt"], "--json must name a .json"),
        (["bench", "robustness", "--markdown", ""], "--markdown must not be empty"),
    ],
)
def test_bad_flags_fail_before_any_work(pbds_cli, tmp_path, outside, args, message):
    out = tmp_path / "new" / "tree"
    planted = _plant(tmp_path / "cwd", outside)
    res = (
        pbds_cli(*args, "--out", str(out), cwd=tmp_path / "cwd")
        if "--out" not in args
        else pbds_cli(*args, cwd=tmp_path / "cwd")
    )
    assert res.returncode == 1, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert not (tmp_path / "new").exists()  # a failed command creates no --out tree
    _intact(planted, tmp_path / "cwd", outside, b"precious")


def test_output_that_is_a_link_is_refused(pbds_cli, tmp_path, outside):
    out = tmp_path / "out"
    out.mkdir()
    (out / "so3_attitude.png").symlink_to(outside)
    res = pbds_cli("demo", "so3", "--out", str(out))
    assert res.returncode == 1 and "symbolic link" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert outside.read_bytes() == b"precious" and (out / "so3_attitude.png").is_symlink()


def test_out_is_a_file_or_under_one(pbds_cli, tmp_path):
    f = tmp_path / "afile"
    f.write_text("mine")
    for out in (f, f / "sub"):
        res = pbds_cli("demo", "so3", "--out", str(out))
        assert res.returncode == 1 and "not a folder" in res.stderr, res.stderr
    assert f.read_text() == "mine"


def test_read_only_folder(pbds_cli, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        res = pbds_cli("demo", "so3", "--out", str(ro / "sub"))
        if os.access(ro, os.W_OK):  # root ignores permissions: then the write just works
            assert res.returncode == 0, res.stderr
        else:
            assert res.returncode == 1 and "read-only" in res.stderr, res.stderr
            assert not (ro / "sub").exists()
        assert "Traceback" not in res.stderr
    finally:
        ro.chmod(0o755)


def test_robustness_without_markdown_writes_no_documentation(tmp_path, monkeypatch, outside):
    from pbds.bench import robustness

    monkeypatch.setattr(robustness, "run", lambda out_dir, seed=0, n_per_class=None: {"files": {}})
    monkeypatch.setattr(robustness, "markdown_section", lambda r, p, cmd: "TABLE")
    docs = tmp_path / "docs"
    docs.mkdir()
    md = docs / "BENCHMARKS.md"
    text = f"# B\n\n{robustness.MARK_BEGIN}\nold\n{robustness.MARK_END}\n"
    md.write_text(text)
    (docs / "link.md").symlink_to(outside)
    monkeypatch.chdir(tmp_path)
    # the full run (no --quick, no --per-class) used to rewrite ./docs/BENCHMARKS.md
    assert main(["bench", "robustness", "--panda", "0", "--out", str(tmp_path / "o")]) == 0
    assert md.read_text() == text
    assert outside.read_bytes() == b"precious"
    # and a markdown that is a link is refused
    assert main(["bench", "robustness", "--markdown", str(docs / "link.md")]) == 1


# -- pbds.files ------------------------------------------------------------------------------
def test_atomic_path_leaves_the_target_alone_on_failure(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".txt" and tmp.parent == tmp_path and PARTIAL_TAG in tmp.name
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_atomic_path_refuses_links_and_folders(tmp_path):
    (tmp_path / "real").write_text("x")
    (tmp_path / "link").symlink_to(tmp_path / "real")
    (tmp_path / "dir").mkdir()
    for name, msg in (("link", "symbolic link"), ("dir", "not a regular file"), ("", "empty")):
        with (
            pytest.raises(OutputError, match=msg),
            atomic_path(str(tmp_path / name) if name else ""),
        ):
            pass
    assert (tmp_path / "real").read_text() == "x"
    with pytest.raises(OutputError, match="not a folder"):
        check_output_dir(tmp_path / "real" / "sub")


# -- Ctrl-C -----------------------------------------------------------------------------------
def _interrupt_trials(n: int, tmp_path: Path, seed: int) -> list[tuple[float, int, str]]:
    """``pbds demo sphere`` interrupted after a random delay (0.05-8 s: during the import of
    JAX, compilation, the rollout, plotting and file writing), n times."""
    rng = random.Random(seed)
    results = []
    for i in range(n):
        out = tmp_path / f"o{i}"
        proc = subprocess.Popen(
            [*PBDS, "demo", "sphere", "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        delay = rng.uniform(0.05, 8.0)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        results.append((delay, proc.returncode, err))
        if out.exists():  # whatever was written is complete; nothing partial is left
            assert not [p for p in out.iterdir() if PARTIAL_TAG in p.name]
            for npz in out.glob("*.npz"):
                assert np.load(npz)["x"].ndim == 3
            shutil.rmtree(out)
    return results


def _check_trials(results):
    for delay, code, err in results:
        if code == 0:  # finished before the signal arrived
            continue
        assert code == 130 and err == "pbds: interrupted\n", (delay, code, err)


def test_ctrl_c_exits_130_cleanly(tmp_path):
    # two trials in every run (each a fresh process: ~10 s); twenty behind -m slow
    _check_trials(_interrupt_trials(2, tmp_path, seed=1))


@pytest.mark.slow
def test_twenty_ctrl_c_trials(tmp_path):
    results = _interrupt_trials(20, tmp_path, seed=2)
    _check_trials(results)
    assert sum(code == 130 for _, code, _ in results) >= 18
