import os
from pathlib import Path

import jax
import pytest
from hypothesis import settings

# XLA's CPU loop emitters for every program the tests compile (in this process and in the
# `pbds` commands the tests run, which inherit the environment). The suite is compile-bound
# (about 70 % of its time in XLA), and the loop emitters compile the same programs about 30 %
# faster (measured: tests/test_examples.py + tests/test_mug_scene.py, 172 -> 125 s CPU; a
# 4-task S^2 program 1.4 -> 0.8 s). The library's own choice stays as it is (the arm and
# batched calls already use them, pbds.compile.LOOP_EMITTERS; single calls default to the
# fusion emitters, faster at run time for arms); what the tests check is the same program
# either way, and tests/test_compile_emitters.py checks that both emitters give the same
# accelerations. LLVM's optimisation level 0 for the same reason: the suite's programs run
# a few thousand times at most, and O0 compiles them faster (measured, cache off, same hour,
# user CPU: tests/test_mug_scene.py -k "tree_flat or scenario_succeeds" 89 and 85 s -> 57 and
# 66 s; tests/test_sim.py + tests/test_rollout_reliability.py 102 -> 76 s; the example
# scenes 31 -> 26 s). O0 changes the machine code, not the arithmetic (no fast-math either
# way): every tolerance in the suite holds as before. PBDS_TEST_XLA_FLAGS="" runs the suite
# with XLA's defaults.
_flags = os.environ.setdefault(
    "PBDS_TEST_XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=0"
)
if _flags:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _flags).strip()

jax.config.update("jax_enable_x64", True)

# JAX's persistent compilation cache, shared by the xdist workers and by the `pbds` commands
# the tests run as subprocesses (they inherit the environment): the same policy programs are
# compiled by many tests and processes, and a fresh clone's first `make test` fills the cache
# as it goes. Results are unchanged (a cache hit is the same executable). Point
# PBDS_TEST_JAX_CACHE at another folder, or at "" to switch the cache off.
_cache = os.environ.setdefault(
    "PBDS_TEST_JAX_CACHE", str(Path(__file__).resolve().parent.parent / ".jax-cache")
)
if _cache:
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update(
        "jax_persistent_cache_min_compile_time_secs",
        float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
    )

# Deterministic property tests in CI (the same examples every run); run locally with
# HYPOTHESIS_PROFILE=random for fresh examples.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("random", derandomize=False)
settings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "ci"))


class CLIResult:
    """What a ``pbds`` command printed and returned (the fields of ``subprocess.run``'s)."""

    def __init__(self, returncode: int, stdout: str, stderr: str):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def pbds_cli(monkeypatch):
    """``pbds_cli(*args, cwd=None)`` runs ``pbds.cli.main`` in this process (exit code,
    stdout, stderr; argparse's exits caught): the tests of flag checks and one-line errors,
    which need no fresh process, without a JAX import per case (~2 s each). The entry point
    itself (`python -m pbds_cli`, interrupts, exit status) keeps its subprocess tests."""
    import contextlib
    import io

    from pbds.cli import main

    def run(*args: str, cwd=None) -> CLIResult:
        out, err = io.StringIO(), io.StringIO()
        with monkeypatch.context() as m:
            if cwd is not None:
                m.chdir(cwd)
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    code = main(list(args))
                except SystemExit as e:
                    code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        return CLIResult(code, out.getvalue(), err.getvalue())

    return run


# The longest test files first (ranked by a `--durations=0` run, 2026-12-17, re-ranked after
# the tests' compiled-call changes of the same day): `make test` hands
# whole files to its two workers (`--dist loadfile`, so a file's compiled fixtures are
# shared), in collection order, and in alphabetical order several of the longest files come
# near the end, where one worker can be left to run them alone. Measured once on a machine
# that was slowing down: 643 s against 629 s alphabetically, i.e. no clear gain either way;
# kept for the schedule it guarantees (longest first). Order within a file is kept.
_LONGEST_FIRST = (
    "test_mug_scene.py",
    "test_plan.py",
    "test_reach.py",
    "test_rollout_reliability.py",
    "test_examples.py",
    "test_tangent.py",
    "test_safe_rollout.py",
    "test_sim.py",
    "test_baselines.py",
    "test_web.py",
    "test_engine.py",
    "test_docs.py",
    "test_invariance.py",
    "test_mbm.py",
    "test_derivatives.py",
    "test_geometry.py",
    "test_viz.py",
    "test_cli_files.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
