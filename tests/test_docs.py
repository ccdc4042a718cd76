"""README and tutorial code blocks run; the API reference builds without warnings."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = re.search(r"pdoc --docformat google -o site (.*)", (ROOT / "Makefile").read_text())[
    1
].split()


def python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/tutorial.md", "docs/robot.md"])
def test_code_blocks_run(doc, capsys):
    blocks = python_blocks(ROOT / doc)
    assert blocks, f"no python blocks in {doc}"
    namespace = {}
    for block in blocks:
        exec(compile(block, doc, "exec"), namespace)
    assert capsys.readouterr().out  # the blocks print what they claim


def test_readme_quick_start_is_two_commands():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    commands = [ln.split("#")[0].strip() for ln in quick.strip().splitlines()]
    assert commands == ["make demo", "make test"]


def test_api_reference_builds_without_warnings(tmp_path):
    pytest.importorskip("pdoc")
    res = subprocess.run(
        [sys.executable, "-m", "pdoc", "--docformat", "google", "-o", str(tmp_path), *MODULES],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    assert "warn" not in res.stderr.lower(), res.stderr
    assert (tmp_path / "pbds.html").exists()
    assert (tmp_path / "pbds" / "policy.html").exists()
