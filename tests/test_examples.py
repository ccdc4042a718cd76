"""Every example script runs (as a script, and through its run() with the asserted figures)."""

import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="example")


def test_r1_point_attractor():
    out = load("r1_point_attractor")["run"]()
    assert abs(out["final"] - 1.0) < 2e-2
    assert np.all(np.diff(out["traj"].V) <= 1e-9)


def test_r2_point_attractor():
    out = load("r2_point_attractor")["run"]()
    assert out["final_error"] < 1e-2


@pytest.mark.parametrize("kind", ["spheres", "boxes"])
def test_r2_distance_attractor_s1_damping(kind):
    out = load("r2_distance_attractor_s1_damping")["run"](kind)
    assert out["final_error"] < 1e-2
    assert out["min_clearance"] > 0


@pytest.mark.parametrize("kind", ["spheres", "boxes"])
def test_r3_distance_attractor_s2_damping(kind):
    out = load("r3_distance_attractor_s2_damping")["run"](kind)
    assert out["final_error"] < 1e-2
    assert out["min_clearance"] > 0


def test_s2_consistency():
    out = load("s2_consistency")["run"]()
    assert out["summed_distance"] < 1e-4
    assert out["final_error"] < 5e-3


def test_s2_obstacles():
    out = load("s2_obstacles")["run"]()
    assert out["max_final_error"] < 5e-2
    assert out["min_clearance"] > 0


def test_so3_attractor():
    out = load("so3_attractor")["run"]()
    assert out["final_angle"] < np.radians(0.5)
    assert len(out["charts"]) >= 2  # the chart was re-centred on the way


def test_an_example_runs_as_a_plain_script():
    res = subprocess.run(
        [sys.executable, str(EXAMPLES / "r1_point_attractor.py")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert "final position" in res.stdout
