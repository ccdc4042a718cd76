"""The API reference of pbds: one pdoc page per public module.

``python docs/api_modules.py`` prints the public modules (every module whose dotted name has
no part starting with an underscore), found from the source tree without importing pbds.
``python docs/api_modules.py SITE`` (what ``make docs`` runs) writes their pages into SITE,
e.g. SITE/pbds/safe.html, with pdoc (Google-style docstrings). A module that needs an
optional package that is not installed (``pbds.bench.fabrics_panda`` needs ``fabrics``) is
left out and named. tests/test_api_reference.py checks the pages and the names the docs cite.
"""

from __future__ import annotations

import importlib
import pathlib
import sys
import warnings

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"


def public_modules(src: pathlib.Path = SRC) -> list[str]:
    """Dotted names of the public modules under ``src/pbds``, sorted."""
    names = []
    for path in sorted((src / "pbds").rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not any(p.startswith("_") for p in parts):
            names.append(".".join(parts))
    return sorted(names)


def importable(modules: list[str]) -> tuple[list[str], dict[str, str]]:
    """(the modules that import, {module: missing package} for those that need one)."""
    ok, missing = [], {}
    for m in modules:
        try:
            importlib.import_module(m)
        except ModuleNotFoundError as e:
            if e.name is None or e.name.split(".")[0] == "pbds":
                raise
            missing[m] = e.name
        else:
            ok.append(m)
    return ok, missing


def build(site: pathlib.Path) -> dict[str, str]:
    """Write the pages into ``site``; returns the modules left out and what they need."""
    import pdoc
    import pdoc.render

    modules, missing = importable(public_modules())
    for m in modules:
        # pdoc reads a module's __dict__: resolve the names a package exports lazily (its
        # module-level __getattr__, e.g. pbds.viz) so their documentation is found.
        mod = sys.modules[m]
        for name in getattr(mod, "__all__", ()):
            vars(mod).setdefault(name, getattr(mod, name))
    pdoc.render.configure(docformat="google")
    with warnings.catch_warnings():
        # Naming a package and its submodules both is the point here (pdoc alone would
        # follow only the submodules a package lists in __all__): not a repeated spec.
        warnings.filterwarnings("ignore", message="The module specification")
        # pdoc cannot evaluate string annotations of the __init__ a dataclass decorator
        # writes (``pbds._pytree.pytree``) when the names are imported only for typing; the
        # page then shows them as written.
        warnings.filterwarnings("ignore", message="Error parsing type annotation")
        pdoc.pdoc(*modules, output_directory=site)
    return missing


if __name__ == "__main__":
    if len(sys.argv) == 1:
        sys.stdout.write("\n".join(public_modules()) + "\n")
    else:
        out = pathlib.Path(sys.argv[1])
        left_out = build(out)
        for m, need in left_out.items():
            print(f"left out {m}: needs the optional package {need!r}")
        print(f"API reference written to {out}/ (start at {out}/index.html)")
