"""README and tutorial code blocks run (the API reference: tests/test_api_reference.py)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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


def test_links_and_cited_files_exist():
    """Every relative link of the README and docs/*.md, and every file `pbds list` names,
    is in the repository (the mug scene's specification used to be cited from outside it)."""
    from pbds.cli import SCENES

    docs = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    missing = []
    for doc in docs:
        for target in re.findall(r"\]\(([^)#\s]+)", doc.read_text(encoding="utf-8")):
            if "://" not in target and not (doc.parent / target).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {target}")
    for text in SCENES.values():
        for path in re.findall(r"[\w/]+\.md", text):
            if not (ROOT / path).is_file():
                missing.append(f"pbds list: {path}")
    assert not missing, missing
