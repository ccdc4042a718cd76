"""pbds.plan: arc-length paths, the validity checker against the scene model, the missing
planner extra, and a few MotionBenchMaker problems planned and executed (no collision in the
pbds model nor on the meshes)."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pbds
from pbds.plan.path import JointPath
from pbds.plan.track import advance

DATA = Path(__file__).parent / "data" / "mbm"

_point = jax.jit(lambda path, s: path.point(s))  # one compile per path size, not per op
_project = jax.jit(lambda path, q, lo, hi: path.project(q, lo, hi))


# -- paths (no compile) ---------------------------------------------------------------------
def test_path_point_and_project_on_a_polyline():
    W = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    path = JointPath.of(W, 6)
    assert float(path.length) == pytest.approx(3.0)
    np.testing.assert_allclose(_point(path, 0.5), [0.5, 0.0])
    np.testing.assert_allclose(_point(path, 2.0), [1.0, 1.0])
    np.testing.assert_allclose(_point(path, 9.0), [1.0, 2.0])  # clipped to the end
    s, d = _project(path, np.array([1.5, 1.0]), 0.0, 3.0)
    assert float(s) == pytest.approx(2.0) and float(d) == pytest.approx(0.5)
    s, _ = _project(path, np.array([1.5, 1.0]), 0.0, 1.2)  # the window stops the jump
    assert float(s) == pytest.approx(1.2)
    np.testing.assert_allclose(path.waypoints(), W)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 9), st.integers(0, 10_000))
def test_path_projection_of_a_path_point_is_itself(m, seed):
    rng = np.random.default_rng(seed)
    path = JointPath.of(rng.normal(size=(m, 3)), 12)
    s = rng.uniform(0.0, float(path.length))
    s_hat, d = _project(path, _point(path, s), 0.0, float(path.length))
    assert float(d) < 1e-9
    np.testing.assert_allclose(_point(path, s_hat), _point(path, s), atol=1e-9)


def test_long_paths_are_resampled_to_the_capacity():
    W = np.stack([np.linspace(0, 1, 50), np.zeros(50)], axis=1)
    path = JointPath.of(W, 8)
    assert path.q.shape == (8, 2)
    assert float(path.length) == pytest.approx(1.0)


def test_lead_is_interpolated_like_the_waypoints():
    W = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    path = JointPath.of(W, 5)
    assert float(jax.jit(lambda p: p.lead_at(1.0))(path)) == 0.0  # none unless set
    path = path.with_lead([0.0, 0.2, 0.6, 0.6, 0.6])
    lead = jax.jit(lambda p, s: p.lead_at(s))
    assert float(lead(path, 0.5)) == pytest.approx(0.1)
    assert float(lead(path, 2.0)) == pytest.approx(0.4)
    assert float(lead(path, 9.0)) == pytest.approx(0.6)
    with pytest.raises(pbds.ShapeError):
        path.with_lead([0.0, 1.0])
    with pytest.raises(pbds.NonFiniteError):
        path.with_lead([np.nan, 0, 0, 0, 0])
    # a negative lead shortens the lookahead; the carrot never falls behind the progress
    back = path.with_lead([-1.0, -1.0, -1.0, -1.0, -1.0])
    sigma, carrot = jax.jit(lambda p: advance(p, jnp.array([0.5, 0.0]), 0.0, 0.4, 1.0))(back)
    assert float(sigma) == pytest.approx(0.5)
    np.testing.assert_allclose(carrot, [0.5, 0.0], atol=1e-12)


def test_bad_paths_are_pbds_errors():
    with pytest.raises(pbds.NonFiniteError):
        JointPath.of([[0.0, np.nan]], 4)
    with pytest.raises(pbds.ShapeError):
        JointPath.of(np.zeros(3), 4)
    with pytest.raises(pbds.DomainError):
        JointPath.of(np.zeros((2, 2)), 1)


def test_plan_figures_aggregate_over_a_refused_start():
    """A refused start has no planning figures: the runner's aggregation skips it (it raised
    KeyError on MBM problems 1-50)."""
    from pbds.bench.mbm.run import _aggregate

    base = {"outcome": "success", "collided": False, "time_to_goal": 4.0, "speed_use": 0.3}
    base |= {"per_call_us": 300.0}
    planned = base | {"planning_s": 1.0, "plan_status": "exact", "replans": 1}
    planned |= {"path_length": 5.0}
    refused = base | {"outcome": "refused", "time_to_goal": float("nan")}
    a = _aggregate([planned, refused])
    assert a["refused"] == 1 and a["success"] == 1
    assert a["path_length_median"] == 5.0 and a["planning_s_median"] == 1.0


# -- the greedy shortcut (a disc obstacle in the plane, no compile) --------------------------
class _Disc:
    """A Validity stand-in: q (2,) is valid outside the unit disc; segments sampled at 0.02."""

    resolution = 0.02

    def segment(self, a, b):
        m = max(int(np.ceil(np.max(np.abs(b - a)) / self.resolution)), 1)
        return a + np.linspace(0.0, 1.0, m + 1)[:, None] * (b - a)

    def motion(self, a, b):
        return bool(np.all(np.linalg.norm(self.segment(a, b), axis=1) > 1.0))

    def path(self, P):
        return np.array(
            [
                np.linalg.norm(self.segment(a, b), axis=1).min() - 1.0
                for a, b in itertools.pairwise(P)
            ]
        )


@settings(max_examples=25, deadline=None)
@given(st.floats(1.05, 3.0), st.integers(5, 30), st.floats(-0.3, 0.3))
def test_shortcut_keeps_the_ends_and_validity_and_shortens(r, k, tilt):
    """Around the disc along an arc of radius r (k waypoints, chords outside the disc): the
    shortcut is valid, has the same endpoints, is no longer, and shorter when a chord that
    skips a waypoint clears the disc."""
    from pbds.plan.shortcut import length, shortcut

    th = np.linspace(np.pi + tilt, tilt, k)
    path = r * np.stack([np.cos(th), np.sin(th)], 1)
    v = _Disc()
    if not np.all(v.path(path) > 0):
        return  # a chord through the disc: not a valid input
    out = shortcut(v, path, step=0.2)
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[-1], path[-1])
    assert np.all(v.path(out) > 0)
    assert length(out) <= length(path)
    if r * np.cos(np.pi / (k - 1)) > 1.05:  # room to skip a waypoint: strictly shorter
        assert length(out) < length(path) - 1e-9
    # a detour in the open is cut to the direct segment
    zig = np.array([[-2.0, 2.0], [-1.0, 3.0], [0.0, 2.0], [1.0, 3.0], [2.0, 2.0]])
    np.testing.assert_array_equal(shortcut(v, zig), zig[[0, -1]])


def test_bad_shortcut_input_is_a_pbds_error():
    from pbds.plan.shortcut import shortcut

    with pytest.raises(pbds.DomainError):
        shortcut(_Disc(), np.zeros((3, 2)), step=0.0)
    with pytest.raises(pbds.ShapeError):
        shortcut(_Disc(), np.zeros((1, 2)))
    from pbds.plan.planner import PlannerSettings

    with pytest.raises(pbds.DomainError, match="shortcut"):
        PlannerSettings(shortcut=-0.1)
    with pytest.raises(pbds.DomainError, match="tries"):
        PlannerSettings(tries=0)


# -- the missing extra ----------------------------------------------------------------------
def test_planning_without_ompl_names_the_extra(monkeypatch):
    from pbds.plan import planner

    planner.require_ompl.cache_clear()
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl -> ImportError
    try:
        with pytest.raises(pbds.MissingDependencyError, match=r"pip install 'pbds\[plan\]'"):
            planner.require_ompl()
    finally:
        monkeypatch.undo()
        planner.require_ompl.cache_clear()


def test_the_reactive_core_does_not_import_ompl():
    import subprocess

    code = (
        "import sys, pbds.plan.track, pbds.bench.mbm.plan_controller; print('ompl' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# -- the scene model ------------------------------------------------------------------------
pytest.importorskip("yaml")
pytest.importorskip("mujoco")
pytest.importorskip("ompl")


@pytest.fixture(scope="module")
def problems():
    from pbds.bench.mbm.loader import ProblemSet

    return ProblemSet(DATA)


@pytest.fixture(scope="module")
def controller():
    from pbds.bench.mbm.controllers import open_hand_panda
    from pbds.bench.mbm.plan_controller import PlanController

    return PlanController(open_hand_panda())


@pytest.fixture(scope="module")
def judge():
    from pbds.bench.mbm.judge import MeshJudge

    return MeshJudge(0.04, 1e-3, 5)


def _scene(problems, judge, scenario, index):
    from pbds.bench.mbm.reach_controller import to_world

    p = problems.load(scenario, index)
    allowed = judge.grasped_object(p.world, p.q_goal)
    return p, allowed, to_world(p.world, allowed)


def test_validity_is_the_scene_models_clearance(controller, problems, judge):
    """c(q) with zero margins = the smallest distance of every constraint task of the
    policy (ReachPolicy.clearances), state by state (the compiled reference)."""
    from pbds.plan.validity import Validity

    _, _, world = _scene(problems, judge, "bookshelf_small", 1)
    v = Validity(controller.policy, world, margin=0.0, host=False)
    lo, hi = controller.robot.joint_limits
    Q = np.random.default_rng(3).uniform(lo, hi, size=(12, 7))
    c = v.clearance(Q)
    want = [min(float(d.min()) for d in controller.policy.clearances(q, world).values()) for q in Q]
    np.testing.assert_allclose(c, want, atol=1e-12)
    assert (c < 0).any() and (c > 0).any()  # the sample sees both sides
    assert v.valid(Q[int(np.argmax(c))]) and not v.valid(Q[int(np.argmin(c))])
    # the margin counts on the obstacle rows only, fully away from the query's endpoints
    m = Validity(controller.policy, world, margin=0.01, host=False).clearance(Q)
    assert np.all(m <= c + 1e-12) and np.all(m >= c - 0.01 - 1e-12)
    # a segment is valid when its samples are
    a, b = Q[int(np.argmax(c))], Q[int(np.argmin(c))]
    assert not v.motion(a, b)
    assert v.motion(a, a + 1e-3)


@pytest.mark.parametrize(
    ("scenario", "index"), [("bookshelf_thin", 2), ("cage", 1), ("table_under_pick", 2)]
)
def test_host_clearance_agrees_with_the_compiled_tree(controller, problems, judge, scenario, index):
    """The NumPy model (pbds.plan.host) = the compiled tree program below the cap, with the
    margin ramp, its floors and the endpoint slack of a query; >= the cap elsewhere."""
    import dataclasses

    from pbds.plan.validity import Validity

    p, _, world = _scene(problems, judge, scenario, index)
    lo, hi = controller.robot.joint_limits
    rng = np.random.default_rng(index)
    goal = np.clip(p.q_goal, lo, hi)
    near = np.clip(goal + 0.05 * rng.normal(size=(40, 7)), lo, hi)
    Q = np.concatenate([rng.uniform(lo, hi, size=(40, 7)), near, [p.q_start, goal]])
    host = Validity(controller.policy, world, margin=0.01).for_query(p.q_start, goal)
    ref = dataclasses.replace(host, host=False)
    a, b = host.clearance(Q), ref.clearance(Q)
    cap = host.model().cap
    np.testing.assert_allclose(np.minimum(a, cap), np.minimum(b, cap), atol=1e-12)
    assert np.all(a[b >= cap] >= cap - 1e-12)
    assert (b < 0).any() and (b > 0).any()
    # the endpoints are valid (the floors keep half their own clearance or the slack)
    assert host.valid(p.q_start) and host.valid(goal)
    np.testing.assert_array_equal(host.motion(near[0], near[1]), ref.motion(near[0], near[1]))


def test_bad_settings_are_domain_errors(controller):
    from pbds.plan.planner import PlannerSettings
    from pbds.plan.track import PlanGuided, TrackSettings

    with pytest.raises(pbds.DomainError, match="framework"):
        PlanGuided(controller.policy, framework="apf")
    with pytest.raises(pbds.DomainError, match="planners"):
        PlannerSettings(planners=())
    with pytest.raises(pbds.DomainError, match="planners"):
        PlannerSettings(planners=("not a name",))
    for bad in ({"extra": -0.1}, {"relief": np.nan}, {"relief_radius": 0.0}, {"settle": -1.0}):
        with pytest.raises(pbds.DomainError):
            TrackSettings(**bad)


def test_relief_shrinks_only_the_objects_a_required_configuration_contradicts(controller):
    """A box the configuration's spheres penetrate shrinks until every sphere keeps
    ``keep``; a box it stays clear of is untouched; bad arguments are DomainErrors."""
    from pbds.bench.mbm.reach_controller import CAPACITY
    from pbds.plan.relief import relieved
    from pbds.world import World

    policy = controller.policy
    q = controller._mid
    centres = np.asarray(controller.robot.collision_spheres(q)[0])
    c = centres[np.argmax(centres[:, 0])]  # the outermost sphere along x
    world = World.empty(CAPACITY)  # a box whose face is 1 cm beyond that sphere's centre
    world = world.with_box(0, (0.2, 0.2, 0.2), c + np.array([0.21, 0.0, 0.0]), np.eye(3))
    world = world.with_box(1, (0.05, 0.05, 0.05), (0.0, 2.0, 0.5), np.eye(3))
    before = policy.clearances(q, world)["arm_vs_box"].min(0)
    assert before[0] < 0 < 0.005 < before[1]
    out, delta = relieved(policy, world, q[None], keep=0.005, most=0.1)
    after = policy.clearances(q, out)["arm_vs_box"].min(0)
    assert after[0] >= 0.005 - 1e-9 and after[1] == before[1]
    assert delta["box"][0] == pytest.approx(0.005 - before[0]) and delta["box"][1] == 0
    capped, delta = relieved(policy, world, q[None], keep=0.005)  # at most 1 cm
    assert delta["box"][0] == pytest.approx(0.01)
    assert policy.clearances(q, capped)["arm_vs_box"].min(0)[0] >= before[0] + 0.01 - 1e-9
    np.testing.assert_array_equal(np.asarray(out.boxes.size)[1], np.asarray(world.boxes.size)[1])
    with pytest.raises(pbds.DomainError):
        relieved(policy, world, q[None], keep=-1.0)
    with pytest.raises(pbds.DomainError):
        relieved(policy, world, q[None], least=0.0)


WRIST_GOAL = np.array([2.183145, -0.898144, -1.243865, -2.271888, 0.212482, 3.568959, 2.8973])
"""MBM bookshelf_small 24's goal: the sphere model's wrist pair link5/1 - link7/3 overlaps
3.2 mm there (the meshes do not collide)."""


def test_goal_relief_removes_the_goals_contradictions(controller):
    """The self-collision pair the goal contradicts keeps ``keep`` with its relieved radius
    sum (for the whole run); a sphere the goal puts inside a static box shrinks against
    boxes only (``near``: within the radius of the goal), a moving box is not relieved;
    with the near radii the goal clears every obstacle and pair by ``keep``; keep 0: none."""
    from pbds import fold
    from pbds.bench.mbm.reach_controller import CAPACITY
    from pbds.plan.relief import goal_relief, radii, with_radii
    from pbds.plan.validity import Validity
    from pbds.scenes.reach import fill
    from pbds.world import World

    policy, q, keep = controller.policy, WRIST_GOAL, 0.005
    c, r = (np.asarray(x) for x in controller.robot.collision_spheres(q))
    i = np.argmax(c[:, 0] + r)  # a box 4 mm into the outermost sphere (along x)
    x = c[i] + [0.2 + r[i] - 0.004, 0, 0]
    world = World.empty(CAPACITY).with_box(0, (0.2, 0.2, 0.2), x, np.eye(3))
    world = world.with_box(
        1, (0.2, 0.2, 0.2), np.add(c[i], [-0.21, 0, 0]), np.eye(3), v_world_obj=(0, 0, 1)
    )
    d = policy.clearances(q, world)
    own = radii(policy)
    R = goal_relief(policy, world, controller._mid, q, keep, radius=0.3, keep_world=keep)
    assert float(R.radius) == 0.3
    pair = d["self_collision"]
    assert pair.min() < -0.003
    cut = own["self_collision"] - np.asarray(R.far["self_collision"])
    np.testing.assert_allclose(cut, np.clip(keep - pair, 0.0, 0.01), atol=1e-12)
    np.testing.assert_array_equal(R.near["self_collision"], R.far["self_collision"])
    box = d["arm_vs_box"]  # (S, K)
    assert box[:, 0].min() < 0 and box[:, 1].min() < 0  # the moving box is left alone
    cut = own["arm_vs_box"] - np.asarray(R.near["arm_vs_box"])
    want = np.minimum(np.clip(keep - box[:, 0], 0.0, 0.02), 0.5 * own["arm_vs_box"])
    assert want.max() > 0.005
    np.testing.assert_allclose(cut, want, atol=1e-12)  # at least half of each radius kept
    np.testing.assert_array_equal(R.far["arm_vs_box"], own["arm_vs_box"])
    np.testing.assert_array_equal(R.near["arm_vs_cylinder"], own["arm_vs_cylinder"])
    static = world.with_box(1, (0.01,) * 3, (0.0, 2.0, 0.5), np.eye(3))
    R = goal_relief(policy, static, controller._mid, q, keep, keep_world=keep)
    tree = fill(with_radii(policy, R.near), static, policy.goal)
    names = [t.name for t in policy.template.tasks if t.metric.is_barrier]
    for name, v in zip(names, fold.barrier_values(tree.children, q), strict=True):
        if name != "joint_limits":  # the goal lies on joint 7's limit
            assert float(np.min(v)) >= keep - 1e-9, name
    # the planner's checker with the relieved pairs, host and compiled reference alike
    empty = World.empty(CAPACITY)
    for host in (True, False):
        v = Validity(policy, empty, margin=0.0, host=host, radius_sum=R.far["self_collision"])
        assert (
            v.clearance(q)[0] > 0 > Validity(policy, empty, margin=0.0, host=host).clearance(q)[0]
        )
    none = goal_relief(policy, static, controller._mid, q, keep=0.0)
    assert float(none.radius) < 0
    np.testing.assert_array_equal(none.near["arm_vs_box"], own["arm_vs_box"])
    with pytest.raises(pbds.DomainError):
        Validity(policy, static, radius_sum=np.zeros(3))


def test_the_tracker_relieves_only_near_the_goal(controller):
    """The chunk program's latch: off while the arm stays farther than the radius from the
    path's end, on (and kept) once it comes within it."""
    from pbds.bench.mbm.reach_controller import CAPACITY
    from pbds.plan.relief import goal_relief
    from pbds.plan.track import _chunk_program
    from pbds.world import World

    guided, S = controller.guided, controller.guided.settings
    program = _chunk_program(
        controller.policy, 50, S.lookahead, S.window, S.substeps, S.adaptive, "pbds"
    )
    world = World.empty(CAPACITY)
    q0 = controller._mid
    for step, want in ((1.5, False), (0.1, True)):
        goal = q0 + np.r_[step, np.zeros(6)]
        R = goal_relief(controller.policy, world, q0, goal, 0.005, radius=0.3)
        path = guided.joint_path(np.stack([q0, goal]), world)
        (_, _, _, on), (Q, _, _) = program(q0, np.zeros(7), 0.0, False, 0.0, world, R, path, 0.01)
        near = np.max(np.abs(np.asarray(Q) - goal), axis=1) < 0.3
        assert bool(on) == bool(near.any()) == want


def test_shortcut_of_a_plan_in_a_scene(controller, problems, judge):
    """On an OMPL plan in a MotionBenchMaker scene: the greedy shortcut keeps the endpoints,
    is no longer and valid at the planner's resolution (the scene's own checker)."""

    from pbds.plan.planner import PlannerSettings, plan
    from pbds.plan.shortcut import length, shortcut
    from pbds.plan.validity import Validity

    p, _, world = _scene(problems, judge, "bookshelf_small", 1)
    lo, hi = controller.robot.joint_limits
    goal = np.clip(p.q_goal, lo, hi)
    S = PlannerSettings(planners=("LBKPIECE1",), margin=0.0)
    pl = plan(Validity(controller.policy, world), p.q_start, goal, S)
    assert pl.ok and len(pl.path) > 2
    v = Validity(controller.policy, world, margin=0.0, ramp=S.ramp, resolution=S.resolution)
    v = v.for_query(p.q_start, goal)
    out = shortcut(v, pl.path)
    np.testing.assert_array_equal(out[[0, -1]], pl.path[[0, -1]])
    assert length(out) <= pl.length + 1e-12
    assert np.all(v.path(out) > 0)


@pytest.mark.parametrize(
    "scenario",
    # three kinds in every `make test`, three more behind -m slow (10-16 s each; the
    # 10-minute budget), cage (10-25 s of planning) in the slow test below
    [
        "box",
        "table_pick",
        "bookshelf_thin",
        *(
            pytest.param(s, marks=pytest.mark.slow)
            for s in ("bookshelf_small", "bookshelf_tall", "table_under_pick")
        ),
    ],
)
def test_planned_and_executed_without_collision(controller, problems, judge, scenario):
    """Problem 1 of six of the seven kinds (cage's plans take 10-25 s of CPU: its problems 1
    and 2 are in the slow test below): planned, executed to the goal within the joint speed
    limits, no mesh collision, the run inside the policy's own model."""
    from pbds.bench.mbm.run import Settings, evaluate

    p, allowed, world = _scene(problems, judge, scenario, 1)
    r = controller.rollout(p.q_start, p.world, p.q_goal, 15.0, 0.01, allowed)
    assert r.status == "ran" and r.info["plan_status"] in ("exact", "trivial")
    # the plan is valid in the planner's own model, the run in the policy's
    assert np.isfinite(r.q).all()
    d = [
        min(float(x.min()) for x in controller.policy.clearances(q, world).values())
        for q in r.q[::10]
    ]
    assert min(d) > 0
    rec = evaluate(p, r, judge.judge(p.world, r.q, r.t, allowed), Settings(duration=15.0))
    assert rec["outcome"] == "success", rec
    assert rec["speed_use"] < 1.0  # within the Panda's rated joint speeds


@pytest.mark.slow
def test_every_scenario_is_reached_without_mesh_collision(controller, problems, judge):
    """Problems 1 and 2 of every scenario: no mesh collision in any, at least 10 of the 14
    at the goal (a regression guard, short of the issue's 97 %: measured 10, 11 and 12 / 14
    in three query orders; OMPL is seeded once per process, so a query's plan depends on
    the queries before it, and long LBKPIECE1 paths or a stall and replan end ``unfinished``
    at 10 s; docs/BENCHMARKS.md)."""
    from pbds.bench.mbm.loader import SCENARIOS
    from pbds.bench.mbm.run import Settings, evaluate

    outcomes = {}
    for scenario in SCENARIOS:
        for index in (1, 2):
            p, allowed, _ = _scene(problems, judge, scenario, index)
            r = controller.rollout(p.q_start, p.world, p.q_goal, 10.0, 0.01, allowed)
            rec = evaluate(p, r, judge.judge(p.world, r.q, r.t, allowed), Settings())
            assert not rec["collided"], rec
            outcomes[p.name] = rec["outcome"]
    assert sum(o == "success" for o in outcomes.values()) >= 10, outcomes


@pytest.mark.slow
def test_crossing_balls_are_avoided(tmp_path):
    """20 seeded balls crossing the path at its middle: no collision (meshes and model),
    every run at the goal; the figure and the 3D page are written."""
    from pbds.bench import plan_dynamic

    result = plan_dynamic.run(20, seed=0)
    collided = [r for r in result["records"] if r["collided"]]
    assert not collided, collided
    assert result["passed"], [(r["status"], r["final_error"]) for r in result["records"]]
    plan_dynamic.figure(result, tmp_path / "balls.png")
    page = plan_dynamic.page(result, tmp_path / "ball.html")
    assert (tmp_path / "balls.png").stat().st_size > 1000
    assert "__VISER_EMBED_DATA__" in page.read_text()


class _DiscModel:
    """A stand-in host model in a 2-D joint space: one 'sphere' at the configuration, one
    disc obstacle (centre c, radius r); the clearance capped at 5 cm like the host model."""

    def __init__(self, c, r):
        self.c, self.r = np.asarray(c, float), float(r)

    def sphere_clearance(self, Q):
        d = np.linalg.norm(np.atleast_2d(Q) - self.c, axis=1) - self.r
        return np.minimum(d, 0.05)[:, None]


def test_carrot_reach_shortens_where_the_chord_cuts_a_corner_near_the_world():
    """The carrot's reach (pbds.plan.carrot): the room rule's full lookahead + extra on a
    straight stretch in free space; before a bend whose chord would pass through an
    obstacle that the path clears, the reach drops so that the chord clears it too."""
    from pbds.plan.carrot import reach_path

    W = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    disc = _DiscModel([0.85, 0.15], 0.05)  # the path keeps 0.1 from it; the chord 0.6 -> 1.4 not
    path = reach_path(disc, W, 16, lookahead=0.4, extra=0.4, shortest=0.1)
    np.testing.assert_allclose(path.waypoints()[[0, -1]], W[[0, -1]])
    reach = lambda s: 0.4 + float(path.lead_at(s))  # noqa: E731
    assert reach(0.0) == pytest.approx(0.8)  # straight and roomy: the longest reach
    for s in (0.6, 0.7, 0.8):  # a chord across the corner would pass through the disc
        assert 0.1 - 1e-9 <= reach(s) < 0.4
        a, b = np.asarray(path.point(s)), np.asarray(path.point(s + reach(s)))
        chord = a + np.linspace(0, 1, 21)[:, None] * (b - a)
        assert disc.sphere_clearance(chord).min() > 0.0
    assert reach(1.6) == pytest.approx(0.8, abs=0.1)  # past the corner: straight again
    # without the chord rule (shortest = lookahead) nothing is shortened below lookahead
    plain = reach_path(disc, W, 16, lookahead=0.4, extra=0.4, shortest=0.4)
    assert min(float(plain.lead_at(s)) for s in np.linspace(0, 2, 41)) >= -1e-12


def test_rmpflow_plan_baseline_resolves_its_tree(problems, judge):
    """The rmpflow-plan baseline's reach policy has no hardware-limit tasks (RMPflow folds
    weights into metrics, scalar weights only), so RMPflow accepts its tree."""
    from pbds.baselines import RMPflow
    from pbds.bench.mbm.controllers import open_hand_panda
    from pbds.bench.mbm.plan_controller import PlanController
    from pbds.scenes.reach import fill
    from pbds.scenes.reach_tasks import JointGoal

    c = PlanController(open_hand_panda(), framework="rmpflow")
    assert c.name == "rmpflow-plan"
    names = [t.name for t in c.policy.template.tasks]
    assert not any("speed_limit" in n or "braking" in n for n in names), names
    _, _, world = _scene(problems, judge, "box", 1)
    tree = fill(c.policy.template, world, JointGoal(c._mid))
    RMPflow(tree.manifold, tree.children)  # raised DomainError with the limit tasks
