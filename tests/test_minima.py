"""Local-minima benchmark: scene generator, metrics, and a small run of the benchmark."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pbds.bench import minima, scenes2d


def test_random_scenes_are_reproducible_and_valid():
    a = scenes2d.random_scenes(20, seed=3)
    b = scenes2d.random_scenes(20, seed=3)
    for s, t in zip(a, b, strict=True):
        np.testing.assert_array_equal(s.centres, t.centres)
        np.testing.assert_array_equal(s.goal, t.goal)
    # scene i does not depend on how many scenes are drawn
    np.testing.assert_array_equal(scenes2d.random_scene(3, 7).start, a[7].start)
    assert not np.array_equal(a[0].centres, scenes2d.random_scene(4, 0).centres)
    for s in a:
        assert s.n_circles == 8
        assert np.all((s.radii >= 0.5) & (s.radii <= 1.5))
        assert np.all(np.abs(s.centres) <= 8.0)
        gaps = (
            np.linalg.norm(s.centres[:, None] - s.centres[None], axis=-1)
            - s.radii[:, None]
            - s.radii[None]
        )
        assert gaps[~np.eye(8, dtype=bool)].min() >= 0.4
        assert s.clearance(s.start) >= 0.5
        assert s.clearance(s.goal) >= 0.3
        assert np.all(s.v0 == 0)


def test_classic_traps():
    traps = scenes2d.classic_traps()
    assert [t.name for t in traps] == [
        "goal_behind",
        "narrow_passage",
        "obstacle_between",
        "corridor",
    ]
    for t in traps:
        assert t.clearance(t.start) > 0.5 and t.clearance(t.goal) >= 0.3


def test_evaluate_metrics():
    s = scenes2d.Scene2D(
        "line",
        np.array([[0.0, 5.0]]),
        np.array([1.0]),
        np.zeros(2),
        np.array([1.0, 0.0]),
        np.zeros(2),
    )
    x = np.stack([np.linspace(0, 1, 11), np.zeros(11)], axis=1)
    v = np.zeros_like(x)
    r = minima.evaluate(s, x, v, dt=0.1)
    assert r["success"] and not r["collision"] and r["failure"] is None
    assert r["path_length"] == pytest.approx(1.0)
    assert r["time_to_goal"] == pytest.approx(1.0)  # reaches the 5 cm ball at the last sample
    assert r["min_clearance"] == pytest.approx(4.0)
    # through the obstacle, and stopping short of the goal
    x2 = np.stack([np.zeros(11), np.linspace(0, 4.5, 11)], axis=1)
    r2 = minima.evaluate(s, x2, v, dt=0.1)
    assert r2["collision"] and not r2["success"] and r2["failure"] == "collision"
    x3 = x.copy()
    x3[-1] = [np.nan, 0]
    assert minima.evaluate(s, x3, v, dt=0.1)["diverged"]


def test_padding_does_not_change_the_policy():
    trap = scenes2d.classic_traps()[0]
    x, v = np.array([-1.9, 0.3]), np.array([0.8, -0.1])
    for m in ("PBDS", "RMPflow"):
        a1 = minima.build_policy(m, trap).acceleration(x, v)
        a8 = minima.build_policy(m, trap, 8).acceleration(x, v)
        np.testing.assert_allclose(a1, a8, rtol=1e-12, atol=1e-12)


@pytest.mark.slow  # 20 s, compile-bound (every method on every trap); the 10-minute budget
def test_benchmark_small(tmp_path):
    res = minima.run(n_scenes=1, seed=0, out_dir=tmp_path)  # 200 scenes: -m slow
    table = minima.format_table(res)
    for m in minima.METHODS:
        assert m in table
    assert "corridor" in table
    assert res["summary"]["PBDS"]["success"] == 1
    assert res["summary"]["PBDS"]["collisions"] == 0
    for name, per in res["traps"].items():
        assert per["PBDS"]["success"] and not per["PBDS"]["collision"], name
    data = json.loads((tmp_path / "minima.json").read_text())
    assert data["n_scenes"] == 1 and len(data["records"]["APF"]) == 1 + 4
    assert (tmp_path / "minima.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow  # ~35 s of CPU
def test_benchmark_acceptance(tmp_path):
    res = minima.run(n_scenes=200, seed=0, out_dir=tmp_path, quick=True)
    s = res["summary"]["PBDS"]
    assert s["success_rate"] >= 0.99
    assert s["collisions"] == 0
