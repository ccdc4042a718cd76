"""The Panda mug scene under perturbations (issue 6; ``pbds.bench.panda_robustness``).

32 scenes of ``pbds.scenes.mug_grasp`` in one vmapped rollout (15 s at dt = 0.01): 12 random
collision-free starts inside the joint limits, 10 mug placements across the table, 10 mugs
sliding at peak speeds up to 0.3 m/s. Counted: NaN, collisions (exact geometry of
``scene.evaluate``), joint limits, speeds, grasp success.

Finding (seed 0), before and after the fix: with the scene's constraint weights at eq. 13
times 100, 6 of the 12 random starts blew up (NaN), every one while the arm rested against
a box (1-3 mm) or a joint limit (6-10 mrad): the notch blow-up of ``pbds.safe`` (the
weights only brake, the arm creeps on with a stiffness that outgrows the control step).
The scene now multiplies them by the stiffness-bounded factor of ``tasks.BarrierWeight``
(``MugDesign.stiffness``, G_ref = 100) and integrates with 2 RK4 steps per control period
(``MugDesign.substeps``; with 1, an arm squeezed between a sliding mug and a box still blew
up in 1 of the 10 sliding-mug runs). All 32 runs are now finite, collision-free and inside
the joint limits.
"""

import copy

import numpy as np
import pytest

from pbds.bench import panda_robustness as pr


@pytest.fixture(scope="module")
def result():
    return pr.run(0)


def _safe(s, speed_ratio=1.0, hand_speed=pr.HAND_SPEED_LIMIT):
    assert s["nonfinite"] == 0
    assert s["inside"] == 0 and min(s["min_obstacle_clearance"], s["min_self_clearance"]) > 0
    assert s["joint_limit"] == 0 and s["min_joint_margin"] > 0
    # stated speed bound: the Panda's rated joint velocities and Cartesian speed (datasheet);
    # the policy itself knows no speed limit
    assert s["max_speed_ratio"] < speed_ratio and s["max_hand_speed"] < hand_speed
    assert s["goal_or_rest"] == s["n"]  # every run grasps or has come to rest


@pytest.mark.slow  # the 32 perturbed runs: ~110 s of CPU, beyond `make test`'s budget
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


@pytest.mark.slow  # the 32 perturbed runs: ~110 s of CPU, beyond `make test`'s budget
def test_fixed_and_moving_mugs_are_safe(result):
    s = result["summary"]
    for cls in ("placement", "moving"):
        _safe(s[cls])
    # grasp success (seed 0) within the 15 s: placement 9 / 10 (the other reaches grasp mode
    # but not the rim in time and has come to rest; 7 / 10 within 8 s: the stiffness-bounded
    # weights slow approaches that pass close to a box), moving 10 / 10
    assert s["placement"]["success"] >= 9 and s["moving"]["success"] == 10
    text = pr.format_table(result)
    assert "| random_start | 12 |" in text and "| **all** | **32** |" in text


@pytest.mark.slow  # the 32 perturbed runs: ~110 s of CPU, beyond `make test`'s budget
def test_random_starts_are_safe(result):
    # Safe, but not within the rated speeds: these starts are far from the goal, the bounded
    # pull of the soft attractors against the damping reaches 1.73x the rated joint velocity
    # and 1.84 m/s at the hand (measured, seed 0). The stated bound here is 2x / 2.5 m/s; a
    # real arm needs a velocity-limit task or slower attractors for such starts.
    s = result["summary"]["random_start"]
    _safe(s, speed_ratio=2.0, hand_speed=2.5)
    assert s["success"] >= 7  # the other 5 never reach the above-mug goal aligned: at rest


@pytest.mark.slow  # ~26 s of CPU
def test_eq13_weights_reproduce_the_blow_up():
    """The fix is needed: the same 12 random starts with eq. 13's weights (stiffness inf) and
    one RK4 step per control period blow up (6 of 12 measured, seed 0)."""
    from pbds.scenes import mug_grasp
    from pbds.scenes.mug_tasks import MugDesign

    paper = MugDesign(stiffness=np.inf, substeps=1)
    cases = []
    for c in pr.generate(0, (12, 0, 0)):
        c = copy.copy(c)
        c.scene = mug_grasp(
            mug_position=c.mug, duration=pr.CONFIG["duration"], q0=c.q0, design=paper
        )
        cases.append(c)
    out, _ = pr.rollout_cases(cases)
    recs = [pr.evaluate_case(c, out, j) for j, c in enumerate(cases)]
    assert pr.summarize(recs)["nonfinite"] >= 3
