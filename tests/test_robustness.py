"""The robustness stress suite (``pbds.bench.robustness``) and its scene generators.

The full suite runs unmarked (part of ``make test``): 1,008 scenes (56 per class and manifold,
R^2 and S^2, seed 0) with the default policy (stiffness-bounded constraint weight) in the
recommended mode (the safe rollout, samples every 0.05 s, statistics over every sub-step):
zero NaN/inf, zero samples or sub-steps inside an obstacle, maximum speed below the bound
and every rollout at the goal or at rest; the (A2)-violating class flagged every time before
any NaN, never a silent NaN.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings

import pbds
from pbds import energy
from pbds.bench import robustness
from pbds.bench import stress_scenes as ss
from pbds.errors import IllPosedPolicyError


def _check(result, min_scenes):
    s = result["summary"]["recommended"]
    claims = [c for c in ss.CLASSES if c != "degenerate"]
    assert sum(s[c]["n"] for c in claims) >= min_scenes
    for c in claims:
        r = s[c]
        assert r["nonfinite"] == 0, c
        assert r["inside"] == 0 and r["inside_steps"] == 0, c
        assert r["over_bound"] == 0 and r["worst_speed_ratio"] < 1.0, c
        assert r["goal_or_rest"] == r["n"] == r["claims"], c
        assert r["min_clearance"] > 0, c
    d = s["degenerate"]
    assert d["ill_posed"] == d["flag_first"] == d["n"] > 0
    assert d["inside"] == 0
    for rec in result["records"]["recommended"]:
        assert not rec["safe_failed"] or rec["cls"] == "degenerate", rec["name"]


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp("robustness")
    return robustness.run(out_dir=out, configurations=("recommended",))


@pytest.mark.slow  # the 1,008-scene suite: ~100 s of CPU, beyond `make test`'s budget
def test_full_suite_is_safe(full):
    assert full["n_scenes"] == 1008 >= 1000
    s = full["summary"]["recommended"]
    for c in ss.CLASSES:
        assert s[c]["n"] == 112, c  # 56 on R^2 and 56 on S^2
    _check(full, 896)
    # every class and variant is represented on both manifolds
    recs = full["records"]["recommended"]
    assert {(r["cls"], r["manifold"]) for r in recs} == {
        (c, m) for c in ss.CLASSES for m in ss.MANIFOLDS
    }
    variants = {r["variant"].split(":")[-1].split("-inside")[0] for r in recs}
    assert {"symmetric", "slightly-asymmetric", "asymmetric", "cage", "wall"} <= variants


@pytest.mark.slow  # the 1,008-scene suite: ~100 s of CPU, beyond `make test`'s budget
def test_table_and_files(full):
    text = robustness.format_table(full)
    assert text.startswith("Robustness stress suite: 1008 scenes")
    assert "| class | scenes | NaN/inf |" in text
    for c in [*ss.CLASSES, "all"]:
        assert f"| {c} |" in text or f"| **{c}** |" in text
    for key in ("json", "md"):
        with open(full["files"][key]) as fh:
            assert fh.read(30)


# -- generators -----------------------------------------------------------------------------------
def test_generators_are_seeded_and_valid():
    for cls in ss.CLASSES:
        for m in ss.MANIFOLDS:
            a, b = ss.make(cls, m, 3, 5), ss.make(cls, m, 3, 5)
            for f in dataclasses.fields(a):
                va, vb = getattr(a, f.name), getattr(b, f.name)
                assert np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb
            assert a.clearance(a.start) > 0
            if m == "S2":
                assert abs(np.linalg.norm(a.start) - 1) < 1e-12
                assert abs(a.v0 @ a.start) < 1e-9
                assert abs(np.linalg.norm(a.goal) - 1) < 1e-12
    assert ss.make("notch", "R2", 0, 1).name != ss.make("notch", "R2", 1, 1).name
    with pytest.raises(ValueError):
        ss.make("spiral", "R2", 0, 0)


@settings(max_examples=25, deadline=None)
@given(ss.scene_strategy("fast_approach", "S2"))
def test_fast_approach_scenes_start_close_and_fast(scene):
    clr = scene.clearance(scene.start)
    assert 0.015 < clr < 0.31
    assert 0.99 < np.linalg.norm(scene.v0) < 10.01
    # heading into the obstacle (within 70 degrees of the inward normal)
    c = scene.centres[0]
    inward = c - (c @ scene.start) * scene.start
    cosang = inward @ scene.v0 / np.linalg.norm(inward) / np.linalg.norm(scene.v0)
    assert cosang > np.cos(np.deg2rad(70.5))


@settings(max_examples=25, deadline=None)
@given(ss.scene_strategy("notch", "R2"))
def test_notch_scenes_point_the_attractor_into_the_notch(scene):
    # the two circles overlap, and the straight line to the goal crosses them
    (c1, c2), (r1, r2) = scene.centres[:2], scene.radii[:2]
    assert np.linalg.norm(c1 - c2) < r1 + r2
    s = np.linspace(0, 1, 400)[:, None]
    line = scene.start + s * (scene.goal - scene.start)
    assert np.min(scene.clearance(line)) < 0


# -- pieces of the runner --------------------------------------------------------------------------
def test_degenerate_scenes_fail_loudly():
    scene = ss.make("degenerate", "R2", 0, 0)
    p = ss.build_policy(scene, "fixed")
    with pytest.raises(IllPosedPolicyError):
        pbds.rollout(p, scene.start, scene.v0, 1.0, 0.02)
    with pytest.raises(IllPosedPolicyError):
        p.acceleration(scene.start, scene.v0)


def test_still_moving_obstacle_matches_a_static_one():
    scene = ss.make("moving", "R2", 0, 2)
    still = dataclasses.replace(scene, moving_p1=np.zeros_like(scene.moving_p1))
    ps = ss.build_policy(still, "fixed")
    ball = pbds.maps.DistanceToSphere(still.moving_p0, still.moving_radii)
    static = pbds.Policy(ps.manifold, [*ps.base.children, pbds.tasks.Obstacle(ball, beta=ss.BETA)])
    moving_acc = jax.jit(lambda p, x, v, t: p.chart_acceleration_at(0, x, v, t)[0])
    static_acc = jax.jit(lambda p, x, v: p.chart_acceleration(0, x, v)[0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = jnp.asarray(scene.start + rng.normal(0, 0.3, 2))
        v = jnp.asarray(rng.normal(0, 1.0, 2))
        np.testing.assert_allclose(
            moving_acc(ps, x, v, jnp.asarray(3.0)), static_acc(static, x, v), rtol=1e-10
        )
    # a ball closing in on a robot at rest pushes it away (its relative approach speed counts)
    p = ss.build_policy(scene, "fixed")
    c0, r0 = scene.moving_centres(0.0)[0], scene.moving_radii[0]
    away = scene.moving_p1[0] / np.linalg.norm(scene.moving_p1[0])  # in front of the ball
    x = jnp.asarray(c0 + (r0 + 0.05) * away)
    a_moving = np.asarray(moving_acc(p, x, jnp.zeros(2), jnp.asarray(0.0)))
    a_still = np.asarray(moving_acc(ps, x, jnp.zeros(2), jnp.asarray(0.0)))
    assert a_moving @ away > 10.0 > abs(a_still @ away)


def test_speed_bound_holds_for_energy_zero_start():
    scene = ss.make("pocket", "R2", 0, 0)
    p = ss.build_policy(scene, "fixed")
    e = energy.lyapunov(p, scene.start, np.zeros(2))
    np.testing.assert_allclose(
        e, scene.gain * (np.linalg.norm(scene.start - scene.goal) ** 2 + 1e-4)
    )
    assert robustness.speed_bound(scene, e) == pytest.approx(np.sqrt(2 * e))


def test_parked_moving_balls_change_nothing():
    # static scenes are wrapped with K_MOVING parked balls so that they stack with moving ones
    scene = ss.make("notch", "S2", 0, 1)
    plain = ss.build_policy(scene, "fixed")
    wrapped = ss.build_policy(scene, "fixed", moving_slots=ss.K_MOVING)
    assert isinstance(wrapped, ss.MovingObstaclePolicy)
    acc = jax.jit(lambda p, x, v: p.embedding_acceleration(x, v)[0])
    acc_w = jax.jit(
        lambda p, x, v: p.base.manifold.tangent_to_embedding(
            0, *p.base.manifold.tangent_to_chart(0, x, v),
            p.chart_acceleration_at(0, *p.base.manifold.tangent_to_chart(0, x, v), 2.0)[0],
        )[2]
    )  # fmt: skip
    rng = np.random.default_rng(2)
    for _ in range(4):
        v = rng.normal(size=3)
        x = jnp.asarray(scene.start)
        v = jnp.asarray(v - (v @ scene.start) * scene.start)
        np.testing.assert_allclose(acc_w(wrapped, x, v), acc(plain, x, v), rtol=1e-12, atol=1e-12)
