"""`pbds demo mug`: success table, trajectory (NPZ), figures over time (PNG), 3D page (HTML)."""

import numpy as np
import pytest

from browser import console_errors, need_browser, offline, visit
from pbds.demos import mug


# behind -m slow for the 10-minute `make test` (25-30 s): scenario 1's closed loop is
# checked in tests/test_mug_scene.py::test_scenario_succeeds[1], a 3D page's offline
# rendering in tests/test_web.py
@pytest.mark.slow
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
    assert page.lower().startswith("<!doctype html>") and "mug" in page
    for entry in ("Panda", "table", "boxes", "mug", "hand_centre path"):  # the legend
        assert f"</span>{entry}</div>" in page, entry
    table = mug.format_table(result)
    for key in ("rim_distance", "approach_angle_deg", "closing_angle_deg", "success"):
        assert key in table
    assert "scenario 1" in table

    # the page itself, in headless Chromium: loads offline without errors, shows the scene
    browser = need_browser()
    from pbds.viz import web

    empty = web.scene_page(tmp_path / "empty.html", data["t"], [], title="empty")
    v, bare = visit(browser, tmp_path / "mug_scenario1.html"), visit(browser, empty, frames=2)
    assert v["status"] == "ok", v["status"]
    assert not console_errors(v["log"]), console_errors(v["log"])
    assert not offline(v["requests"]), offline(v["requests"])
    img = v["image"]
    assert img.mean(axis=2).std() > 15.0, "screenshot of the mug page looks blank"
    changed = np.abs(img - bare["image"]).max(axis=2) > 30
    assert changed.mean() > 0.05, f"only {changed.mean():.2%} of the pixels show the scene"
