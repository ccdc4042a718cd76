"""The safe rollout mode and the stiffness-bounded constraint weight (``pbds.safe``).

Covers the notch diagnosis (eq. 13's weight creeps into a concave corner, so fixed-step RK4
blows up at every dt; the stiffness-bounded weight does not), the weighted energy E behind
the speed bound, fast approaches, and the Fig. 5a/5c acceptance figures in the safe mode.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pbds
from helpers import GOAL_5A, START_5A, obstacles_5c, policy_5a, rotate, v0_5a
from pbds import energy, manifolds, maps, safe, tasks
from pbds.errors import ConstraintViolationError, DomainError, IllPosedPolicyError

R2 = manifolds.Euclidean(2)
S2 = manifolds.Sphere(2)
CENTRES = np.array([[0.0, 0.8], [0.0, -0.8]])  # two unit circles: a notch of 74 degrees
RADII = np.array([1.0, 1.0])
X0 = np.array([-4.0, 0.01])
N = 2000  # samples of every planar rollout here: one compilation per integrator and structure


def _square(y):
    return y[0] ** 2


def notch_policy(stiffness=safe.STIFFNESS_REF, goal=(5.0, 0.0), damping=3.0):
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(maps.DistanceToPoint(np.asarray(goal)), potential=_square),
            tasks.Damping(
                maps.Identity(R2), gain=tasks.LinearDamping(damping) if damping == 0 else damping
            ),
            tasks.Obstacle(maps.DistanceToSphere(CENTRES, RADII), stiffness=stiffness),
        ],
    )


def clearance(x):
    return np.min(np.linalg.norm(x[..., None, :] - CENTRES, axis=-1) - RADII, axis=-1)


E_batch = jax.jit(jax.vmap(energy.embedding_lyapunov, in_axes=(None, 0, 0)))


# -- the weight -----------------------------------------------------------------------------------
def test_weight_is_eq13_far_away_and_grows_with_gamma_near():
    w = tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0)).weight
    y, approach, recede = jnp.array([10.0]), jnp.array([-1.0]), jnp.array([1.0])
    assert float(w(y, recede)[0, 0]) == 0.0
    assert abs(float(w(y, approach)[0, 0]) - 1.0) < 1e-4
    for x in (1e-2, 1e-3):
        G = 1.0 / x**3  # a / (2 x^(b+1)) for (2, 2)
        got = float(w(jnp.array([x]), approach)[0, 0])
        np.testing.assert_allclose(got, 1.0 + G / safe.STIFFNESS_REF, rtol=1e-12)
    assert float(w(jnp.array([1e-9]), approach)[0, 0]) == safe.MAX_WEIGHT
    assert float(w(jnp.array([-1.0]), approach)[0, 0]) == safe.MAX_WEIGHT  # inside: finite
    # the engine's default is the stiffness-bounded weight; stiffness=inf is eq. 13 exactly
    assert isinstance(w, tasks.BarrierWeight)
    assert isinstance(tasks.JointLimit(-np.ones(2), np.ones(2)).weight, tasks.BarrierWeight)
    paper = tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0), stiffness=np.inf).weight
    assert type(paper) is tasks.ToggleWeight
    inf_ref = tasks.BarrierWeight(*(jnp.asarray(v) for v in (2.0, 2.0, np.inf, np.inf, 1e8, 1, 1)))
    for x in (1e-12, 1e-3, 0.5, 3.0):
        for xd in (-1.0, 0.0, 1.0):
            a = (jnp.array([x]), jnp.array([xd]))
            assert float(paper(*a)[0, 0]) == float(tasks.ToggleWeight(jnp.inf)(*a)[0, 0])
            assert float(inf_ref(*a)[0, 0]) == float(paper(*a)[0, 0])
    with pytest.raises(DomainError):
        tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0), stiffness=0.0)
    with pytest.raises(DomainError):
        tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0), stiffness=np.nan)
    with pytest.raises(DomainError):
        tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0), barrier=(1.0,))


def test_smooth_variant_is_the_smooth_toggle_times_the_factor():
    m = maps.DistanceToSphere(CENTRES[0], 1.0)
    w = tasks.Obstacle(m, weight="smooth", beta=2.0).weight
    s = tasks.SmoothToggleWeight(jnp.asarray(2.0), jnp.asarray(0.05), jnp.asarray(0.1))
    for x, xd in [(0.05, -0.01), (1.95, -1.0), (0.3, -0.2), (0.3, 0.1)]:
        y, u = jnp.array([x]), jnp.array([xd])
        np.testing.assert_allclose(
            float(w(y, u)[0, 0]), float(s(y, u)[0, 0]) * float(w.factor(y[0])), rtol=1e-12
        )


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-3, 2),  # log10 a
    st.floats(1.05, 8.0),  # b
    st.floats(-2, 4),  # log10 stiffness
)
def test_weight_keeps_the_energy_dissipative(log_a, b, log_s):
    # dE/dt has the barrier term 1/2 xdot^3 w (dlog w/dx - dlog g/dx): <= 0 while approaching
    # iff dlog w/dx >= dlog g/dx = -a / x^(b+1); stiffness_reference() guarantees it.
    a = 10.0**log_a
    ob = tasks.Obstacle(maps.DistanceToSphere(CENTRES[0], 1.0), (a, b), stiffness=10.0**log_s)
    w = ob.weight
    xs = jnp.logspace(-4, 2, 400)
    dlogw = jax.vmap(jax.grad(lambda x: jnp.log(w.factor(x))))(xs)
    dlogg = -a / xs ** (b + 1.0)
    assert np.all(np.asarray(dlogw - dlogg) >= -1e-9 * np.abs(np.asarray(dlogg)))


def test_stiffness_reference_is_needed():
    # below b / (2 a^(1/b)) the weight would grow faster than the metric somewhere
    a, b = 1e-3, 2.0
    low = 0.5 * b / (2 * a ** (1 / b))
    assert safe.stiffness_reference(a, b, low) > low
    w = safe.BarrierWeight(*(jnp.asarray(v) for v in (a, b, np.inf, low, 1e8, 0.05, 0.1)))
    xs = jnp.logspace(-3, 1, 400)
    dlogw = jax.vmap(jax.grad(lambda x: jnp.log(w.factor(x))))(xs)
    assert np.any(np.asarray(dlogw + a / xs ** (b + 1.0)) < 0)
    with pytest.raises(DomainError):
        safe.stiffness_reference(a, b, -1.0)


# -- the notch ------------------------------------------------------------------------------------
def test_paper_weight_blows_up_in_the_notch_at_every_dt():
    # eq. 13's weight: the continuous solution creeps into the corner (x ~ 1/t^2), its
    # stiffness ~ x^(-3/2) outgrows any fixed step; blow-up at a clearance ~ dt^(2/3)
    # The blow-up time is a knife edge of the discontinuous toggle (rounding moves it: at
    # dt = 0.01 measured at t = 19.2 s and at 4.6 s, at dt = 0.004 at 7.9 s and at 11.1 s,
    # before and after a change of floating-point evaluation order only), so the horizon is
    # three times the other rollouts' (60 s and 24 s), not tuned to one build.
    p = notch_policy(stiffness=np.inf)
    hit = {}
    for dt in (0.01, 0.004):
        tr = pbds.rollout(p, X0, np.zeros(2), duration=3 * N * dt, dt=dt, on_error="return")
        speed = np.linalg.norm(tr.v, axis=1)
        assert np.nanmax(speed) > 1e3, dt
        k = int(np.argmax(~(speed < 100)))
        hit[dt] = clearance(tr.x[k - 50 : k - 10]).min()
    assert hit[0.004] < hit[0.01]


@pytest.mark.parametrize("dt", [0.004, 0.01, 0.02])
def test_bounded_weight_is_stable_in_the_notch(dt):
    p = notch_policy()
    tr = pbds.rollout(p, X0, np.zeros(2), duration=N * dt, dt=dt)
    bound = safe.speed_bound(p, X0, np.zeros(2))
    assert np.max(np.linalg.norm(tr.v, axis=1)) < bound
    assert clearance(tr.x).min() > 0.02
    assert np.linalg.norm(tr.v[-1]) < 1e-2


def test_continuous_creep_and_its_cost():
    # the safe mode follows the continuous solution: with eq. 13 the clearance shrinks like
    # 1/t^2 and the work (sub-steps) grows; with the bounded weight it stays put, cheaply
    dt = 10.0 / N
    paper, ps = safe.rollout(
        notch_policy(stiffness=np.inf), X0, np.zeros(2), N * dt, dt, return_stats=True
    )
    fixed, fs = safe.rollout(notch_policy(), X0, np.zeros(2), N * dt, dt, return_stats=True)
    cp, cf = clearance(paper.x), clearance(fixed.x)
    assert cp[-1] < 1e-2 and cf[-1] > 0.05
    assert 3.0 < cp[N // 2] / cp[-1] < 5.0  # t = 5 -> 10: ~ (10 / 5)^2
    work_p = (ps["accepted"] + ps["rejected"]).sum()
    work_f = (fs["accepted"] + fs["rejected"]).sum()
    assert work_p > 3 * work_f and work_f < 1.1 * len(fixed)
    for traj, p in ((paper, notch_policy(np.inf)), (fixed, notch_policy())):
        E = np.asarray(E_batch(p, jnp.asarray(traj.x), jnp.asarray(traj.v)))
        assert np.all(np.diff(E) <= 1e-7 * E[0])  # the weighted energy never increases


# -- fast approach --------------------------------------------------------------------------------
def test_fast_approach_needs_the_safe_mode():
    # 5 cm above the upper circle of the notch pair at 8 m/s towards it
    p = notch_policy(goal=(-3.0, 0.5))
    x0, v0 = np.array([0.0, 1.85]), np.array([0.5, -8.0])
    bound = safe.speed_bound(p, x0, v0)
    fixed = pbds.rollout(p, x0, v0, N * 0.01, 0.01, on_error="return")
    bad = (
        ~np.all(np.isfinite(fixed.x))
        or np.nanmin(clearance(fixed.x)) <= 0
        or np.nanmax(np.linalg.norm(fixed.v, axis=1)) > bound
    )
    assert bad
    assert safe.fixed_step_bound((2.0, 2.0), speed=8.0, clearance=0.05) < 1e-3
    tr, stats = safe.rollout(p, x0, v0, N * 0.01, 0.01, return_stats=True)
    assert clearance(tr.x).min() > 0
    assert np.max(np.linalg.norm(tr.v, axis=1)) <= bound
    assert np.linalg.norm(tr.x[-1] - [-3.0, 0.5]) < 5e-2
    assert stats["accepted"][0] > 10  # the first sample interval is resolved finely


# -- interface ------------------------------------------------------------------------------------
def test_safe_rollout_interface_and_errors():
    p = notch_policy()
    tr = safe.rollout(p, X0, np.zeros(2), duration=N * 0.01, dt=0.01, log_tasks=True)
    # same grid as pbds.rollout; agrees with a fine fixed-step reference (the toggle makes
    # RK4 first order at its switching points, so the reference needs a small step)
    ref = pbds.rollout(p, X0, np.zeros(2), duration=N * 0.004, dt=0.004)
    np.testing.assert_array_equal(tr.t, np.arange(N) * 0.01)
    np.testing.assert_allclose(tr.x[0], X0)
    np.testing.assert_allclose(tr.x[:800:2], ref.x[:2000:5], atol=2e-3)
    assert tr.task_values is not None and len(tr.task_values) == 3
    assert tr.task_values[2].shape == (N, 2, 1)
    with pytest.raises(ConstraintViolationError):
        safe.rollout(p, np.array([0.0, 0.5]), np.zeros(2), 1.0, 0.02)
    with pytest.raises(DomainError):
        safe.rollout(p, X0, np.zeros(2), 1.0, 0.02, guard=1.5)
    with pytest.raises(DomainError):
        safe.rollout(p, X0, np.zeros(2), 1.0, 0.02, rtol=0.0)
    # (A2) fails (no damping, from rest): the cause is reported, not the NaN it leads to
    degenerate = notch_policy(damping=0.0)
    degenerate = pbds.Policy(R2, [degenerate.children[0], degenerate.children[2]])
    with pytest.raises(IllPosedPolicyError):
        safe.rollout(degenerate, X0, np.zeros(2), N * 0.01, 0.01)
    out = safe.rollout(degenerate, X0, np.zeros(2), N * 0.01, 0.01, on_error="return")
    assert out.rcond[0] <= degenerate.rcond


def test_fixed_step_bound_formula():
    b = safe.fixed_step_bound((2.0, 2.0), push=32.0)
    np.testing.assert_allclose(b, 2.785 / (2 * np.sqrt(30.0 * 2.0 * 32.0)))
    assert safe.fixed_step_bound((2.0, 2.0), push=32.0, stiffness=None) == 0.0
    # a stable step at the bound in the notch with a far goal (push 2 k d ~ 32)
    p = notch_policy(goal=(15.0, 0.0))
    tr = pbds.rollout(p, X0, np.zeros(2), duration=N * b, dt=b)
    assert np.max(np.linalg.norm(tr.v, axis=1)) < safe.speed_bound(p, X0, np.zeros(2))


# -- Fig. 5a / 5c in the safe mode ----------------------------------------------------------------
def test_fig5a_in_the_safe_mode():
    policy = policy_5a()
    runs = {c: safe.rollout(policy, START_5A, v0_5a(), 15.0, 0.01, charts=c) for c in
            ("north", "south", "switch")}  # fmt: skip
    xn, xs, xw = (runs[c].x for c in ("north", "south", "switch"))
    total = np.sum(
        np.linalg.norm(xn - xs, axis=1)
        + np.linalg.norm(xs - xw, axis=1)
        + np.linalg.norm(xw - xn, axis=1)
    )
    assert total < 1e-4
    for traj in runs.values():
        assert traj.x.shape == (1500, 3)
        assert np.linalg.norm(traj.x[-1] - GOAL_5A) < 5e-3
        np.testing.assert_allclose(traj.t, np.arange(1500) * 0.01)
    assert set(runs["north"].charts) == {"north"} and set(runs["south"].charts) == {"south"}
    w = runs["switch"]
    assert np.all(w.charts == np.where(w.x[:, 2] < 0, "north", "south"))


@pytest.mark.parametrize("stiffness", [np.inf, safe.STIFFNESS_REF], ids=["eq13", "bounded"])
def test_fig5c_in_the_safe_mode(stiffness):
    c, r = obstacles_5c()
    policy = pbds.Policy(
        S2,
        [
            tasks.Attractor(maps.DistanceToPoint(GOAL_5A), potential=_square),
            tasks.Damping(maps.Identity(S2), gain=4.0),
            tasks.Obstacle(maps.DistanceToSphere(c, r), barrier=(2.0, 2.0), stiffness=stiffness),
        ],
    )
    V0 = np.array([rotate(START_5A, k * np.pi / 25, v0_5a()) for k in range(50)])
    traj = safe.rollout_batch(policy, np.tile(START_5A, (50, 1)), V0, 18.0, 0.05)
    assert traj.x.shape == (50, 360, 3)
    final = np.linalg.norm(traj.x[:, -1] - GOAL_5A, axis=1)
    assert np.all(final < 5e-2), final.max()
    assert (np.linalg.norm(traj.x[:, :, None, :] - c, axis=-1) - r).min() > 0
    assert np.ptp(traj.x[:, 30, 0]) > 0.3
