"""The paper demos through the command line: each writes its files, lists them and prints
its summary table (issue 7). Run in-process (``pbds.cli.main``) to share the compiled code."""

from __future__ import annotations

import pytest

from pbds.cli import main

EXPECTED = {
    "consistency": (["fig5ab_consistency.png"], "chart-to-chart"),
    "sphere": (
        [
            "sphere_fan.png",
            "sphere_fan.gif",
            "sphere_paper_vs_default.png",
            "sphere_fan.npz",
            "sphere_fan.html",
        ],
        "smallest obstacle clearance",
    ),
    "planar": (["planar_circles.png", "planar_boxes.png"], "saddle"),
    "velocity-metrics": ([], ""),
}


@pytest.mark.parametrize(
    "name",
    # the consistency demo's figures are computed in tests/test_baselines.py too (and its
    # paper mode in tests/test_paper_mode.py), the sphere demo's policy in tests/test_fig5.py
    # and tests/test_examples.py: their CLI runs (the sphere's 25-40 s) are behind -m slow,
    # for the budget
    [
        pytest.param(n, marks=pytest.mark.slow) if n in ("consistency", "sphere") else n
        for n in EXPECTED
    ],
)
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
    if name in ("consistency", "sphere", "planar"):  # the paper's figures, in paper mode
        assert "paper formulation: eq. 13 weight, exact distances" in out
    if name == "sphere":
        page = (tmp_path / "sphere_fan.html").read_text()
        assert "__VISER_EMBED_DATA__" in page and "S² (unit sphere)" in page


@pytest.mark.slow
def test_shelf_demo_plans_executes_and_runs_in_mujoco(tmp_path, capsys):
    """pbds demo shelf: the shipped bookshelf problem is reached without a mesh collision,
    the files are written and listed, and (with MuJoCo's Panda) the closed loop reaches it."""
    pytest.importorskip("ompl")
    pytest.importorskip("yaml")
    pytest.importorskip("mujoco")
    from pbds.demos import shelf

    assert main(["--no-progress", "demo", "shelf", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| outcome (mesh-judged) | success |" in out
    for name in ("shelf.npz", "shelf_success.png", "shelf.html"):
        assert (tmp_path / name).stat().st_size > 1000
        assert str(tmp_path / name) in out
    assert "__VISER_EMBED_DATA__" in (tmp_path / "shelf.html").read_text()
    assert (shelf.data_dir() / "NOTICE").exists() and (shelf.data_dir() / "LICENSE").exists()
    from pbds.sim import panda_model_available

    if panda_model_available():
        import json

        m = json.loads((tmp_path / "shelf_mujoco.json").read_text())
        assert m["success"], m
        assert m["speed_use"] < 1.0
