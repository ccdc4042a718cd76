"""The API reference (``make docs``): one pdoc page per public module, and every name the
README and docs/*.md cite exists in the library and on its module's page.

pdoc runs in-process here on the modules the docs cite most (the JAX start-up is shared
with the other tests); the full build (all public modules) is behind ``-m slow``."""

from __future__ import annotations

import importlib
import importlib.util
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# BENCHMARKS.md records measurements of earlier versions and may cite modules since removed
# (pbds.scenes.fast_tree); the user documentation may not.
DOCS = [
    ROOT / "README.md",
    *sorted(p for p in (ROOT / "docs").glob("*.md") if p.name != "BENCHMARKS.md"),
]
RENDERED = ("pbds.policy", "pbds.safe", "pbds.paper", "pbds.viz.robot", "pbds.realtime")

_spec = importlib.util.spec_from_file_location("api_modules", ROOT / "docs" / "api_modules.py")
api_modules = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(api_modules)
MODULES = api_modules.public_modules()

# `pbds.a.b.C.m` in any code span or block of the docs, and `tasks.X`, `maps.X`, ... (the
# subpackages as the README imports them)
SPANS = re.compile(r"```.*?```|`[^`\n]+`", re.S)
CITED = re.compile(
    r"(?<![\w.])((?:pbds|tasks|maps|manifolds|robots|scenes|baselines)(?:\.[A-Za-z_]\w*)+)"
)


def cited_names() -> list[str]:
    out = set()
    for doc in DOCS:
        for span in SPANS.findall(doc.read_text(encoding="utf-8")):
            for name in CITED.findall(span):
                out.add(name if name.startswith("pbds") else f"pbds.{name}")
    return sorted(out)


def resolve(name: str) -> tuple[str, str]:
    """(module, qualified name in it) of a dotted name; ImportError/AttributeError if none."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        mod = ".".join(parts[:k])
        try:
            obj = importlib.import_module(mod)
        except ImportError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return mod, ".".join(parts[k:])
    raise ImportError(name)


def test_every_public_module_gets_a_page():
    recipe = (ROOT / "Makefile").read_text().split("\ndocs:", 1)[1].split("\n\n", 1)[0]
    assert "$(PY) docs/api_modules.py site" in recipe
    for m in ("pbds", "pbds.policy", "pbds.safe", "pbds.realtime", "pbds.scenes", "pbds.viz"):
        assert m in MODULES
    for m in ("pbds.energy", "pbds.paper", "pbds.viz.robot", "pbds.maps.robot"):
        assert m in MODULES
    assert not [m for m in MODULES if any(p.startswith("_") for p in m.split("."))]
    import pbds

    lazy = {f"pbds.{m}" for m in pbds._SUBMODULES}
    assert lazy <= set(MODULES), lazy - set(MODULES)


def test_names_cited_in_the_docs_exist():
    names = cited_names()
    assert len(names) > 30, names  # the pattern finds the docs' names
    missing = []
    for name in names:
        try:
            resolve(name)
        except (ImportError, AttributeError) as e:
            missing.append(f"{name}: {type(e).__name__}: {e}")
    assert not missing, "\n".join(missing)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("pdoc")
    import pdoc
    import pdoc.render

    out = tmp_path_factory.mktemp("site")
    pdoc.render.configure(docformat="google")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*RENDERED, output_directory=out)
    pdoc_warnings = [str(w.message) for w in caught if "pdoc" in (w.filename or "")]
    return out, pdoc_warnings


def test_pages_render_without_warnings(site):
    out, pdoc_warnings = site
    assert not pdoc_warnings, pdoc_warnings
    for m in RENDERED:
        assert (out / (m.replace(".", "/") + ".html")).is_file(), m


def test_policy_page_lists_acceleration_and_jit(site):
    html = (site[0] / "pbds" / "policy.html").read_text(encoding="utf-8")
    for name in ("Policy.acceleration", "Policy.jit", "Policy.batched_acceleration"):
        assert f'id="{name}"' in html, name


def test_cited_names_are_on_their_pages(site):
    """Every cited name defined in a rendered module has an anchor on that module's page."""
    out = site[0]
    checked = 0
    for name in cited_names():
        mod, qual = resolve(name)
        if mod not in RENDERED or not qual:
            continue
        obj = importlib.import_module(mod)
        for attr in qual.split("."):
            obj = getattr(obj, attr)
        home = getattr(obj, "__module__", mod)
        if home != mod:  # re-exported: documented on its defining module's page
            continue
        html = (out / (mod.replace(".", "/") + ".html")).read_text(encoding="utf-8")
        assert f'id="{qual}"' in html, name
        checked += 1
    assert checked >= 5


@pytest.mark.slow
def test_make_docs_builds_every_page(tmp_path):
    """What ``make docs`` does: every public module's page (a minute or more), no warning;
    only modules needing an optional package that is not installed are left out."""
    res = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "api_modules.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert res.returncode == 0, res.stderr
    assert "warn" not in res.stderr.lower(), res.stderr
    left_out = re.findall(r"left out (\S+): needs", res.stdout)
    assert set(left_out) <= {"pbds.bench.fabrics_reference"}, left_out
    for m in MODULES:
        if m not in left_out:
            assert (tmp_path / (m.replace(".", "/") + ".html")).is_file(), m
