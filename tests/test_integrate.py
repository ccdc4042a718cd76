"""The integrator core (``pbds.integrate``): tableaux, the stepping function, the fixed-step
loop with a carried controller state, and the rollouts built on it (identical results)."""

import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from helpers import START_5A, policy_5a, policy_5c, rotate, v0_5a
from pbds import integrate
from pbds.errors import DomainError


# -- the tableaux ---------------------------------------------------------------------------------
@pytest.mark.parametrize("tab", [integrate.RK4, integrate.DP5], ids=lambda t: t.name)
def test_tableaux_satisfy_their_order_conditions(tab):
    A, b, c, e = tab.matrices()
    np.testing.assert_allclose(A.sum(1), c, atol=1e-15)  # row sums are the nodes
    # order conditions up to 4 (both methods reach at least 4)
    np.testing.assert_allclose(b.sum(), 1.0, rtol=1e-15)
    np.testing.assert_allclose(b @ c, 1 / 2, rtol=1e-14)
    np.testing.assert_allclose(b @ c**2, 1 / 3, rtol=1e-14)
    np.testing.assert_allclose(b @ A @ c, 1 / 6, rtol=1e-14)
    np.testing.assert_allclose(b @ c**3, 1 / 4, rtol=1e-14)
    np.testing.assert_allclose(b @ (c * (A @ c)), 1 / 8, rtol=1e-14)
    np.testing.assert_allclose(b @ A @ c**2, 1 / 12, rtol=1e-14)
    np.testing.assert_allclose(b @ A @ A @ c, 1 / 24, rtol=1e-14)
    if e is not None:  # the embedded solution b - e is consistent too
        np.testing.assert_allclose((b - e).sum(), 1.0, rtol=1e-14)
        np.testing.assert_allclose((b - e) @ c, 1 / 2, rtol=1e-14)
    hash(tab)  # static data: usable as a static jit argument
    with pytest.raises(DomainError):
        integrate.Tableau("bad", a=((), (1.0,)), b=(1.0,), c=(0.0, 1.0), order=1)


@pytest.mark.parametrize("scan", [False, True])
@pytest.mark.parametrize("tab", [integrate.RK4, integrate.DP5], ids=lambda t: t.name)
def test_convergence_order_on_a_pytree_state(tab, scan):
    # y' = (y1, -y0) on a dict state, with a time-dependent forcing: the global error of N
    # steps falls as h^order
    def f(t, y):
        return {"a": y["b"], "b": -y["a"] + jnp.cos(t)}, jnp.zeros(())

    def solve(n):
        h = 2.0 / n

        def step(y, k):
            return integrate.rk_step(tab, f, k * h, y, h, scan_stages=scan).y, None

        y, _ = jax.lax.scan(step, {"a": jnp.ones(()), "b": jnp.zeros(())}, jnp.arange(n) * 1.0)
        return y

    # exact: a'' + a = cos t, a(0) = 1, a'(0) = 0 -> a = cos t + t sin t / 2
    T = 2.0
    exact = np.cos(T) + T * np.sin(T) / 2
    errs = [abs(float(solve(n)["a"]) - exact) for n in (10, 20)]
    assert np.log2(errs[0] / errs[1]) > tab.order - 0.3


def test_scanned_and_unrolled_stages_agree_and_the_error_estimate_is_small():
    f = integrate.second_order(lambda t, q, qd: (-jnp.sin(q) - 0.1 * qd + t, jnp.ones(())))
    y = (jnp.array([0.3, -1.0]), jnp.array([0.2, 0.5]))
    a = integrate.rk_step(integrate.DP5, f, 0.1, y, 0.05)
    b = integrate.rk_step(integrate.DP5, f, 0.1, y, 0.05, scan_stages=True)
    for u, w in zip(jax.tree.leaves((a.y, a.error)), jax.tree.leaves((b.y, b.error)), strict=True):
        np.testing.assert_allclose(u, w, rtol=1e-14, atol=1e-17)
    assert a.stages[0].shape == (7, 2) and b.stages[1].shape == (7, 2)
    assert 0 < float(integrate.error_norm(a.error, y, a.y, 1e-6, 1e-8)) < 1.0
    assert integrate.rk_step(integrate.RK4, f, 0.0, y, 0.05).error is None


# -- identical results: the old hand-written RK4 of pbds.rollout, frozen here -------------------
@functools.partial(jax.jit, static_argnums=(3,))
def _old_rollout_core(policy, x0, v0, n, dt):
    """``pbds.rollout._rollout_core`` before the integrator core (automatic charts)."""
    M = policy.manifold

    def accel(c, q, qd):
        return policy.chart_acceleration(c, q, qd)

    c0 = M.choose_chart(x0)
    q0, qd0 = M.tangent_to_chart(c0, x0, v0)

    def step(state, _):
        c, q, qd = state
        x, v, _ = M.tangent_to_embedding(c, q, qd)
        c = M.choose_chart(x)
        q, qd = M.tangent_to_chart(c, x, v)
        x, v, _ = M.tangent_to_embedding(c, q, qd)
        k1v, cond = accel(c, q, qd)
        V, lb = policy.chart_lyapunov(c, q, qd)
        k1x = qd
        k2x = qd + 0.5 * dt * k1v
        k2v, _ = accel(c, q + 0.5 * dt * k1x, k2x)
        k3x = qd + 0.5 * dt * k2v
        k3v, _ = accel(c, q + 0.5 * dt * k2x, k3x)
        k4x = qd + dt * k3v
        k4v, _ = accel(c, q + dt * k3x, k4x)
        q1 = q + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        qd1 = qd + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out = (x, v, jnp.asarray(c, jnp.int32), V, lb, cond)
        return (jnp.asarray(c, jnp.int32), q1, qd1), out

    _, outs = jax.lax.scan(step, (jnp.asarray(c0, jnp.int32), q0, qd0), None, length=n)
    return outs


def test_rk4_rollout_equals_the_old_scheme_on_fig5c():
    policy = policy_5c()
    for k in (0, 7, 31):
        v0 = rotate(START_5A, k * np.pi / 25, v0_5a())
        new = pbds.rollout(policy, START_5A, v0, duration=18.0, dt=0.05)
        x, v, c, V, _, cond = (
            np.asarray(o) for o in _old_rollout_core(policy, START_5A, v0, 360, 0.05)
        )
        np.testing.assert_allclose(new.x, x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(new.v, v, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(new.chart_index, c)
        np.testing.assert_allclose(new.V, V, rtol=1e-12)
        np.testing.assert_allclose(new.rcond, cond, rtol=1e-12)
        if "optimization_level=0" not in os.environ.get("XLA_FLAGS", ""):
            # in fact bit for bit (same arithmetic, same order) with XLA's default LLVM
            # optimisation; the suite's O0 (tests/conftest.py) emits the two programs'
            # operations differently, and they then agree to the 1e-12 above, not bit for bit
            assert np.array_equal(new.x, x)


# -- the carried controller state -------------------------------------------------------------
def _switching_attractor(goals=(1.0, -1.0), threshold=0.9, k=4.0, d=3.0):
    """A 1-D attractor to goals[s] whose discrete state s switches to 1 once q has crossed
    ``threshold`` (checked once per control period), and stays there."""
    g = jnp.asarray(goals)

    def update(t, y, s):
        q, _ = y
        return y, jnp.where((s == 0) & (q[0] > threshold), 1, s).astype(jnp.int32)

    def field(t, y, s):
        q, qd = y
        return (qd, -k * (q - g[s]) - d * qd), s

    return update, field


def test_fixed_step_carries_a_state_machine_across_periods():
    update, field = _switching_attractor()
    y0 = (jnp.zeros(1), jnp.zeros(1))

    def observe(t, y, s, aux):
        return t, y[0][0], s, aux

    (yN, sN), (t, q, s, aux) = jax.jit(
        lambda y: integrate.fixed_step(
            integrate.RK4, field, y, jnp.zeros((), jnp.int32), 400, 0.02, substeps=2,
            update=update, observe=observe,
        )
    )(y0)  # fmt: skip
    t, q, s, aux = (np.asarray(a) for a in (t, q, s, aux))
    np.testing.assert_allclose(t, np.arange(400) * 0.02)
    k = int(np.argmax(s == 1))
    assert 0 < k < 400 and np.all(s[k:] == 1) and np.all(s[:k] == 0)
    assert q[k - 1] <= 0.9 < q[k]  # switched in the first period after the crossing...
    assert np.all(aux == s)  # ...and the field saw the state of its own period
    assert q.max() > 0.9 and abs(float(yN[0][0]) + 1.0) < 1e-3  # then went to the second goal
    assert int(sN) == 1
    # the same with a Python loop of single steps (the definition of the hook); each step
    # compiled once (op by op, the 800 steps' dispatches took ~4 s)
    y, st, h = (np.zeros(1), np.zeros(1)), 0, 0.01
    one_update = jax.jit(update)
    one_step = jax.jit(
        lambda t, y, st: (
            integrate.rk_step(integrate.RK4, lambda ti, yi: field(ti, yi, st), t, y, h).y
        )
    )
    for j in range(400):
        tj = j * 0.02
        y, st = one_update(tj, y, st)
        for i in range(2):
            y = one_step(tj + i * h, y, st)
    np.testing.assert_allclose(np.asarray(y[0]), np.asarray(yN[0]), atol=1e-13)
    with pytest.raises(DomainError):
        integrate.fixed_step(integrate.RK4, field, y0, 0, 3, 0.1, substeps=0)


def test_substeps_refine_the_solution():
    # a linear oscillator: S substeps of dt / S are S^4 times more accurate than one
    def f(t, y, s):
        return (y[1], -25.0 * y[0]), jnp.zeros(())

    y0 = (jnp.ones(1), jnp.zeros(1))
    exact = np.cos(5.0 * 2.0)
    err = {}
    for S in (1, 2):
        (y, _), _ = integrate.fixed_step(integrate.RK4, f, y0, 0, 100, 0.02, substeps=S)
        err[S] = abs(float(y[0][0]) - exact)
    assert 10 < err[1] / err[2] < 25


# -- checks before any work -------------------------------------------------------------------
def test_sample_count_convention_and_limits():
    assert integrate.sample_count(15.0, 0.01) == 1500
    assert integrate.sample_count(0.001, 0.01) == 1  # shorter than dt: one sample
    for bad in ((-1.0, 0.01), (1.0, 0.0), (np.nan, 0.1), (1.0, np.inf), ("x", 0.1)):
        with pytest.raises(DomainError):
            integrate.sample_count(*bad)
    with pytest.raises(DomainError, match="samples"):
        integrate.sample_count(1e9, 1e-3)
    with pytest.raises(DomainError, match="GiB"):
        integrate.check_output_size(10**9, 10)
    integrate.check_output_size(1500, 10)
    for ok in integrate.ON_ERROR:
        assert integrate.check_on_error(ok) == ok
    for bad in ("rasie", None, "RAISE", 1):
        with pytest.raises(DomainError, match="on_error"):
            integrate.check_on_error(bad)


def test_fig5a_still_agrees_across_charts():
    policy = policy_5a()
    a = pbds.rollout(policy, START_5A, v0_5a(), 3.0, 0.01, charts="north")
    b = pbds.rollout(policy, START_5A, v0_5a(), 3.0, 0.01, charts="switch")
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)


def test_interval_resolves_a_stiff_decay_with_error_control():
    """y' = -lam (y - 1) over one interval far beyond RK4's stable step: the adaptive steps
    reach the exact solution; too few attempts give NaN and ok False."""
    from pbds import integrate

    lam = 3000.0

    def f(t, y):
        return -lam * (y - 1.0), ()

    run = jax.jit(
        lambda y0, m: integrate.interval(integrate.DP5, f, 0.0, y0, 0.01, 0.01, max_steps=m),
        static_argnums=1,
    )
    y, h, ok = run(jnp.asarray(0.0), 4000)
    assert bool(ok) and float(h) > 0
    assert float(y) == pytest.approx(1.0 - np.exp(-lam * 0.01), abs=1e-6)
    y, _, ok = run(jnp.asarray(0.0), 3)
    assert not bool(ok) and np.isnan(float(y))
    with pytest.raises(pbds.DomainError, match="embedded"):
        integrate.interval(integrate.RK4, f, 0.0, jnp.asarray(0.0), 0.01, 0.01)
