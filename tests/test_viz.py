"""Figures of pbds.viz: every function writes a PNG (or GIF) of the promised pixel size."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from PIL import Image

from pbds.viz import (
    plot_attitude,
    plot_planar,
    plot_series,
    plot_sphere_fan,
    plot_sphere_panels,
    plot_sphere_trajectories,
)
from pbds.viz._geom import cap, cap_boundary, start_direction_angles
from pbds.viz.planar import box_corners
from pbds.viz.so3 import angle_to_goal

START = np.array([0.0, 0.0, 1.0])
GOAL = np.array([1.0, -1.0, -1.0]) / np.sqrt(3.0)
OBSTACLES = [(np.array([0.9, 0.1, 0.5]), 0.4), (np.array([-0.2, -0.9, 0.0]), 0.5)]


def _arc(a, b, n, bend=0.0):
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = (1 - t) * a + t * b + bend * np.sin(np.pi * t) * np.cross(a, b)
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _fan(b=8, n=60):
    out = []
    for th in np.linspace(0, 2 * np.pi, b, endpoint=False):
        mid = np.array([np.cos(th), np.sin(th), 0.3])
        mid /= np.linalg.norm(mid)
        out.append(np.vstack([_arc(START, mid, n // 2)[:-1], _arc(mid, GOAL, n - n // 2 + 1)]))
    return np.array(out)


def _rot(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _png_size(path):
    assert path.is_file() and path.stat().st_size > 5000, path
    with Image.open(path) as im:
        assert im.format == "PNG"
        arr = np.asarray(im.convert("L"), dtype=float)
        assert arr.std() > 5.0, "image looks blank"
        return im.size


def test_import_pbds_does_not_import_matplotlib():
    code = (
        "import sys, pbds; "
        "bad = [m for m in ('matplotlib', 'pbds.viz') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_sphere_trajectories_png(tmp_path):
    trajs = {
        "south": _arc(START, GOAL, 100),
        "north": _arc(START, GOAL, 100, 0.3),
        "switch": _arc(START, GOAL, 100, -0.3),
    }
    out = plot_sphere_trajectories(
        trajs, START, GOAL, OBSTACLES, title="three charts", path=tmp_path / "fig5a.png"
    )
    assert out == tmp_path / "fig5a.png"
    assert _png_size(out) == (900, 900)


def test_sphere_panels_png(tmp_path):
    trajs = {"south": _arc(START, GOAL, 50), "switch": _arc(START, GOAL, 50, 0.2)}
    out = plot_sphere_panels(
        [("(a) one", trajs), ("(b) two", trajs)],
        START,
        GOAL,
        path=tmp_path / "ab.png",
        title="two panels",
        note="a note",
    )
    assert _png_size(out) == (1650, 900)
    with pytest.raises(ValueError, match="panel"):
        plot_sphere_panels([], START, GOAL, path=tmp_path / "x.png")


def test_sphere_trajectories_deterministic(tmp_path):
    trajs = {"switch": _arc(START, GOAL, 50)}
    a = plot_sphere_trajectories(trajs, START, GOAL, path=tmp_path / "a.png")
    b = plot_sphere_trajectories(trajs, START, GOAL, path=tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()


def test_sphere_fan_png_and_gif(tmp_path):
    png, gif = plot_sphere_fan(
        _fan(), START, GOAL, OBSTACLES, tmp_path / "fan.png", tmp_path / "fan.gif", n_frames=4
    )
    assert _png_size(png) == (900, 900)
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames > 1
        assert im.n_frames <= 60
        assert im.size == (450, 450)


def test_sphere_fan_of_antipodal_start_and_goal(tmp_path):
    """Fig. 5's start and goal are antipodal: no one view shows both, so the fan is drawn
    from both sides; the GIF holds every trajectory's colour exactly (one palette) and is
    stamped with the time."""
    b, n = 8, 40
    fan = np.array([_arc(-GOAL, GOAL + 0.3 * np.cross(GOAL, d), n) for d in np.eye(3)] * 3)[:b]
    fan[:, -1] = GOAL
    t = np.linspace(0.0, 4.0, n)
    png, gif = plot_sphere_fan(
        fan,
        -GOAL,
        GOAL,
        path_png=tmp_path / "f.png",
        path_gif=tmp_path / "f.gif",
        times=t,
        n_frames=3,
        note="a note",
    )
    assert _png_size(png) == (1650, 825)
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm

    from pbds.viz._geom import start_direction_angles

    cm = colormaps["hsv"]
    cols = cm(BoundaryNorm(np.linspace(0, 360, b + 1), cm.N)(start_direction_angles(fan)))
    with Image.open(gif) as im:
        assert im.size == (825, 412) and im.n_frames == 3
        pal = np.asarray(im.getpalette()[: 3 * 256]).reshape(-1, 3)  # the global palette
    want = np.round(cols[:, :3] * 255)
    assert all(np.any(np.all(pal == w, axis=1)) for w in want)
    with pytest.raises(ValueError, match="times"):
        plot_sphere_fan(fan, -GOAL, GOAL, path_png=tmp_path / "x.png", times=t[:-1])


def test_sphere_view_sees_start_and_goal():
    from pbds.viz._geom import view_direction

    s = np.array([0.0, 0.6, 0.8])
    d = view_direction(s, GOAL)
    assert d @ s > 0.3 and d @ GOAL > 0.3  # both face the camera
    d = view_direction(-GOAL, GOAL)  # antipodal: a side view turned towards the start
    assert abs(d @ GOAL + np.sin(np.radians(30.0))) < 1e-12


def test_sphere_fan_without_gif(tmp_path):
    png, gif = plot_sphere_fan(_fan(4, 20), START, GOAL, path_png=tmp_path / "f.png")
    assert gif is None and png.is_file()


def test_planar_png(tmp_path):
    g = np.array([0.0, 0.0])
    starts = np.array([[x, 2.0] for x in np.linspace(-2, 2, 5)])
    t = np.linspace(0, 1, 80)[None, :, None]
    trajs = starts[:, None, :] * (1 - t) + g * t
    obstacles = {
        "circles": (np.array([[0.5, 1.0], [-1.0, 1.0]]), np.array([0.3, 0.2])),
        "boxes": [(np.array([1.5, 0.5]), np.array([0.3, 0.1]), 0.4)],
    }
    out = plot_planar(
        trajs,
        obstacles,
        g,
        tmp_path / "planar.png",
        starts=starts,
        highlight=(starts[:1], "a saddle start"),
        note="a note",
    )
    assert _png_size(out) == (900, 900)
    # named groups (PBDS vs. a baseline) and circles given as (centre, radius) pairs
    out2 = plot_planar(
        {"PBDS": trajs, "APF": trajs[:, ::-1]},
        [((0.5, 1.0), 0.3)],
        g,
        tmp_path / "planar2.png",
        title="compare",
    )
    assert _png_size(out2) == (900, 900)


def test_box_corners():
    c = box_corners([1.0, 2.0], [0.5, 0.25], np.pi / 2)
    np.testing.assert_allclose(c.mean(axis=0), [1.0, 2.0])
    np.testing.assert_allclose(np.ptp(c, axis=0), [0.5, 1.0], atol=1e-12)


def test_attitude_png(tmp_path):
    t = np.linspace(0, 5, 100)
    axis = np.array([1.0, 2.0, 0.5])
    R = np.array([_rot(axis, 2.0 * np.exp(-tk)) for tk in t])
    out = plot_attitude(t, R, np.eye(3), tmp_path / "so3.png", threshold_deg=1.0)
    assert _png_size(out) == (1650, 750)


def test_angle_to_goal():
    G = _rot([0, 0, 1], 0.3)
    R = np.array([G @ _rot([1, 1, 0], a) for a in (0.0, 1e-9, 0.5, np.pi - 1e-7)])
    np.testing.assert_allclose(
        angle_to_goal(R, G), np.degrees([0.0, 1e-9, 0.5, np.pi - 1e-7]), atol=1e-9
    )


def test_series_png(tmp_path):
    t = np.linspace(0, 10, 200)
    series = {
        "clearance": 0.1 + 0.05 * np.sin(t),
        "joint-limit margin": 0.3 - 0.01 * t,
        "rim distance": np.where(t > 5, np.exp(-(t - 5)), np.nan),
        "hand angle": 40 * np.exp(-t),
    }
    out = plot_series(
        t,
        series,
        tmp_path / "mug_series.png",
        groups={
            "distances": ["clearance", "rim distance"],
            "margin": ["joint-limit margin"],
            "angle": ["hand angle"],
        },
        ylabels={"distances": "distance [m]", "margin": "margin [rad]", "angle": "angle [deg]"},
        thresholds={"distances": [(0.0, "contact"), 0.01], "angle": (5.0, "success: 5°")},
        events={"grasp": 5.0},
        title="mug scenario 1",
    )
    assert _png_size(out) == (1200, 960)
    # default: one panel per series
    assert _png_size(plot_series(t, series, tmp_path / "s.png")) == (1200, 1200)


def test_series_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="samples"):
        plot_series(np.arange(3.0), {"a": np.arange(4.0)}, tmp_path / "x.png")
    with pytest.raises(KeyError):
        plot_series(np.arange(3.0), {"a": np.arange(3.0)}, tmp_path / "x.png", groups=[["b"]])


def test_cap_geometry():
    c, r = np.array([0.9, 0.1, 0.5]), 0.4
    ring = cap_boundary(c, r)
    np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ring - c, axis=1), r, atol=1e-12)
    assert cap(np.array([3.0, 0, 0]), 0.5) is None  # misses the sphere
    assert cap(np.zeros(3), 2.0)[1] == np.pi  # swallows it
    assert cap_boundary(np.zeros(3), 2.0) is None


def test_start_direction_angles_cover_the_circle():
    ang = start_direction_angles(_fan(8, 20))
    assert ang.shape == (8,)
    steps = np.diff(np.sort(ang))
    np.testing.assert_allclose(steps, 45.0, atol=1.0)
