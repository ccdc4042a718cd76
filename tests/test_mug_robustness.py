"""The Panda mug scene under perturbations (issue 6; ``pbds.bench.panda_robustness``).

32 scenes of ``pbds.scenes.mug_grasp`` in one vmapped rollout (8 s at dt = 0.01): 12 random
collision-free starts inside the joint limits, 10 mug placements across the table, 10 mugs
sliding at peak speeds up to 0.3 m/s. Counted: NaN, collisions (exact geometry of
``scene.evaluate``), joint limits, speeds, grasp success.

Finding (seed 0): with the fixed and the moving mug everything is safe and below the Panda's
rated speeds; 6 of the 12 random starts blow up (NaN), every one while the arm rests against
a box (1-3 mm) or a joint limit (6-10 mrad) in mode 0. That is the notch blow-up of
``pbds.safe``: the scene's constraint weights (``ScaledToggleWeight`` = eq. 13 times 100)
only brake, and the arm creeps on with a stiffness that outgrows the fixed control step (at
dt = 0.005 the first one survives 8 s but creeps to 0.6 mm). The test of the random starts
is an expected failure until the scene adopts the stiffness-bounded factor; the last test
applies that factor (the proposed fix) to the scene's weights and finds all 12 random starts
safe. (Measured, not tested here: with the factor, 1 of the 10 sliding mugs then squeezes the
arm against a box and blows up at the 0.01 s control step, because the mug barrier, a = 1e-3,
is not resolved at that step; at dt = 0.005 the same run is safe and grasps. The fix needs
both the factor and a finer step or the safe integrator near the moving mug.)
"""

import jax.numpy as jnp
import numpy as np
import pytest

from pbds.bench import panda_robustness as pr
from pbds.scenes import mug_components, mug_tasks
from pbds.tasks import MAX_WEIGHT, stiffness_reference


@pytest.fixture(scope="module")
def result():
    return pr.run(0)


def _safe(s):
    assert s["nonfinite"] == 0
    assert s["inside"] == 0 and min(s["min_obstacle_clearance"], s["min_self_clearance"]) > 0
    assert s["joint_limit"] == 0 and s["min_joint_margin"] > 0
    # stated speed bound: the Panda's rated joint velocities and Cartesian speed (datasheet);
    # the policy itself knows no speed limit
    assert s["max_speed_ratio"] < 1.0 and s["max_hand_speed"] < pr.HAND_SPEED_LIMIT


def test_perturbations_are_what_they_claim(result):
    cases = result["cases"]
    assert [c.cls for c in cases] == ["random_start"] * 12 + ["placement"] * 10 + ["moving"] * 10
    scene = cases[0].scene
    lo, hi = scene.robot.joint_limits
    starts = np.stack([c.q0 for c in cases[:12]])
    assert np.all(starts >= lo + pr.CONFIG["joint_margin"] - 1e-12)
    assert np.all(starts <= hi - pr.CONFIG["joint_margin"] + 1e-12)
    assert len({tuple(q) for q in starts}) == 12
    f = scene.evaluate_states(starts, np.zeros(12))
    assert np.all(f["obstacle_clearance"] > pr.CONFIG["start_clearance"])
    assert np.all(f["self_clearance"] > pr.CONFIG["start_clearance"])
    for c in cases[12:]:
        t = np.linspace(0.0, pr.CONFIG["duration"], 801)
        p = np.stack([c.scene.mug_position(tk) for tk in t])
        v = np.linalg.norm(np.stack([c.scene.mug_velocity(tk) for tk in t]), axis=1)
        assert np.all(np.abs(p[:, 2]) < 1e-12)  # on the table
        r = np.linalg.norm(p[:, :2], axis=1)
        assert np.all((r > 0.29) & (r < 0.76)) and np.all(p[:, :2] > 0.05)
        if c.cls == "placement":
            assert v.max() == 0.0
        else:
            assert pr.CONFIG["min_mug_speed"] - 1e-3 < v.max() <= pr.CONFIG["max_mug_speed"]
            assert v[-1] < 0.02  # at rest by the end: the grasp mode can start


def test_fixed_and_moving_mugs_are_safe(result):
    s = result["summary"]
    for cls in ("placement", "moving"):
        _safe(s[cls])
    # grasp success (seed 0): placement 9 / 10 (the other reaches grasp mode but not the rim
    # within the 8 s), moving 10 / 10
    assert s["placement"]["success"] >= 9 and s["moving"]["success"] == 10
    text = pr.format_table(result)
    assert "| random_start | 12 |" in text and "| **all** | **32** |" in text


@pytest.mark.xfail(
    strict=True,
    reason="the mug scene's constraint weights (eq. 13 x 100) creep into box and joint-limit "
    "contact and blow up at its control step (6 of 12 random starts; fixed by the "
    "stiffness-bounded factor, see test_stiffness_bounded_weights_make_random_starts_safe); "
    "from random starts the joints also exceed their rated velocity (1.73x)",
)
def test_random_starts_are_safe(result):
    _safe(result["summary"]["random_start"])


def test_stiffness_bounded_weights_make_random_starts_safe(result, monkeypatch):
    # the proposed fix, applied to the scene's own weights: ScaledToggleWeight times
    # min(1 + G(x)/G_ref, MAX_WEIGHT) with G of the task's barrier (identified by its beta)
    D = mug_tasks.MugDesign()
    barriers = {D.beta_box: D.box_barrier, D.beta_self: D.self_barrier}
    barriers[D.beta_joint] = D.joint_barrier

    def bounded(self, y, ydot):
        on = (ydot[0] < 0.0) & (y[0] < self.beta)
        x = jnp.maximum(y[0], 1e-12)
        f = jnp.ones(())
        for beta, (a, b) in barriers.items():
            fb = jnp.minimum(1.0 + 0.5 * a / x ** (b + 1.0) / stiffness_reference(a, b), MAX_WEIGHT)
            f = jnp.where(jnp.abs(self.beta - beta) < 1e-9, fb, f)
        return jnp.where(on, self.scale * f, 0.0).reshape(1, 1)

    monkeypatch.setattr(mug_components.ScaledToggleWeight, "__call__", bounded)
    cases = result["cases"][:12]
    out, _ = pr.rollout_cases(cases)  # a fresh compilation: traces the patched weight
    recs = [pr.evaluate_case(c, out, j) for j, c in enumerate(cases)]
    s = pr.summarize(recs)
    assert s["nonfinite"] == 0 and s["inside"] == 0 and s["joint_limit"] == 0
    assert min(s["min_obstacle_clearance"], s["min_self_clearance"]) > 1e-3
    # bounded, though above the rated limits (1.73x joint velocity, 1.99 m/s at the hand):
    # reported; these starts are far from the goal and no task limits speed
    assert s["max_speed_ratio"] < 2.0 and s["max_hand_speed"] < 2.5
