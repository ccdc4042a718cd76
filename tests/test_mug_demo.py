"""`pbds demo mug`: success table, trajectory (NPZ), figures over time (PNG), 3D page (HTML)."""

import numpy as np
import pytest

from pbds.demos import mug


def test_mug_demo_scenario_1(tmp_path):
    pytest.importorskip("matplotlib")
    result = mug.run(1, tmp_path)
    fig = result["figures"]
    assert fig["success"] is True
    assert fig["rim_distance"] < 0.005
    names = sorted(p.rsplit("/", 1)[-1] for p in result["files"])
    assert names == ["mug_scenario1.html", "mug_scenario1.npz", "mug_scenario1.png"]
    for p in result["files"]:
        assert (tmp_path / p.rsplit("/", 1)[-1]).stat().st_size > 1000
    data = np.load(tmp_path / "mug_scenario1.npz")
    assert data["q"].shape == (400, 7) and data["t"].shape == (400,)
    assert np.all(data["obstacle_clearance"] > 0)
    np.testing.assert_allclose(data["rim_distance"][-1], fig["rim_distance"])
    page = (tmp_path / "mug_scenario1.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "mug" in page
    table = mug.format_table(result)
    for key in ("rim_distance", "approach_angle_deg", "closing_angle_deg", "success"):
        assert key in table
    assert "scenario 1" in table
