"""The benchmark harness runs and produces well-formed output (no timed assertions)."""

import json
import subprocess
import sys

import pytest


def test_perf_rows_in_process():
    """The harness's row builders (each compiled policy timed a few times) give well-formed
    rows; the whole harness runs in ``test_bench_perf_quick`` (-m slow: 2-3 minutes)."""
    from pbds.bench import perf

    rows = perf.bench_sphere(20) + perf.bench_panda_public(5, quick=True)
    figures = [r["figure"] for r in rows]
    assert any("Fig. 5a" in f for f in figures) and any("validated" in f for f in figures)
    assert any("batched_acceleration" in f for f in figures)
    for r in rows:
        t = r["ours"]
        assert 0 < t["p10_us"] <= t["median_us"] <= t["p90_us"]
        assert isinstance(r["ok"], bool) and r["value"] and r["target"]


def test_time_pair_alternates_and_the_header_gives_the_machine_speed():
    """time_pair times both calls, alternated (each call sees the other's count of calls
    before it); the table header states the trivial-call time and the load."""
    from pbds.bench import perf
    from pbds.bench.timing import time_pair

    order: list[str] = []
    a, b = time_pair(lambda: order.append("a"), lambda: order.append("b"), 5, warmup=1)
    assert order == ["a", "b"] * 6
    assert a["calls"] == b["calls"] == 5 and 0 < a["p10_us"] <= a["median_us"] <= a["p90_us"]
    m = perf.machine()
    assert m["trivial_jit_us"] > 0
    assert "a trivial jax.jit call" in perf.machine_line(m)


@pytest.mark.slow
def test_bench_perf_quick(tmp_path):
    out = tmp_path / "perf.json"
    res = subprocess.run(
        [sys.executable, "-m", "pbds.cli", "bench", "perf", "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert res.returncode == 0, res.stderr
    assert "| figure | pbds | target |" in res.stdout
    data = json.loads(out.read_text())
    assert data["quick"] is True and data["machine"]["x64"] is True
    figures = [r["figure"] for r in data["rows"]]
    assert any("S^2" in f for f in figures) and any("2-D point" in f for f in figures)
    # the control-loop call, pinned (its own process) and with the default threads
    assert any("pinned to one CPU" in f for f in figures)
    assert any("default threads" in f for f in figures)
    assert any("batched_acceleration" in f for f in figures)
    for r in data["rows"]:
        if "ours" in r:
            t = r["ours"]
            assert 0 < t["p10_us"] <= t["median_us"] <= t["p90_us"]
    s = data["scaling"]
    assert len(s["tasks"]) == len(s["per_call_us_vs_tasks"]) >= 3
    assert all(t > 0 for t in s["per_call_us_vs_batch"])
