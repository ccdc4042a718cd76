"""The paper demos through the command line: each writes its files, lists them and prints
its summary table (issue 7). Run in-process (``pbds.cli.main``) to share the compiled code."""

from __future__ import annotations

import pytest

from pbds.cli import main

EXPECTED = {
    "consistency": (["consistency_pbds.png", "consistency_rmpflow.png"], "chart-to-chart"),
    "sphere": (
        ["sphere_fan.png", "sphere_fan.gif", "sphere_fan.npz", "sphere_fan.html"],
        "smallest obstacle clearance",
    ),
    "planar": (["planar_circles.png", "planar_boxes.png"], "reached goal"),
    "velocity-metrics": ([], ""),
}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_demo_writes_and_reports(name, tmp_path, capsys):
    assert main(["--no-progress", "demo", name, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    files, phrase = EXPECTED[name]
    assert "wrote" in out and phrase in out
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written, "the demo wrote nothing"
    for f in files:
        assert f in written, (f, written)
        assert (tmp_path / f).stat().st_size > 1000
        assert str(tmp_path / f) in out  # listed
    if name == "sphere":
        page = (tmp_path / "sphere_fan.html").read_text()
        assert "http://" not in page.split("<body", 1)[0] and "S2" in page
