"""Claims of docs/math.md not tested elsewhere: what ``pinv_solve`` returns as rcond (a
Cholesky-pivot estimate that can overstate lambda_min / lambda_max, never understate it) and
the condition under which the weighted energy E of ``pbds.energy`` obeys its dE/dt formula."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pbds
from pbds import manifolds, maps, tasks
from pbds.energy import embedding_lyapunov
from pbds.policy import pinv_solve
from pbds.tasks.components import STIFFNESS_REF, stiffness_reference


def coupled(c):
    """P = L L^T with L = [[1, 0], [c, 1]]: Cholesky pivots (1, 1), det P = 1."""
    return np.array([[1.0, c], [c, 1.0 + c * c]])


def test_cholesky_rcond_estimate_overstates_conditioning():
    """docs/math.md's example: P = [[1, 10], [10, 101]]. Cholesky diagonal (1, 1), so the
    estimate is 1; the eigenvalues are 51 -+ sqrt(2600) = 0.0098049, 101.99, ratio 9.61e-5."""
    P, r = coupled(10.0), np.array([1.0, 2.0])
    np.testing.assert_array_equal(np.diagonal(np.linalg.cholesky(P)), [1.0, 1.0])
    qdd, cond = pinv_solve(jnp.asarray(P), jnp.asarray(r))
    assert float(cond) == 1.0
    lam = np.linalg.eigvalsh(P)
    np.testing.assert_allclose(lam, [51 - np.sqrt(2600), 51 + np.sqrt(2600)], rtol=1e-12)
    np.testing.assert_allclose(lam[0] / lam[1], 9.6135359e-5, rtol=1e-7)
    # the solve itself is exact: P^-1 = L^-T L^-1 = [[101, -10], [-10, 1]]
    np.testing.assert_allclose(np.asarray(qdd), [81.0, -8.0], rtol=1e-13)


def test_cholesky_rcond_estimate_passes_a_ratio_below_policy_rcond():
    """c = 1e5: true lambda_min / lambda_max = 1 / lambda_max^2 ~ 1e-20, far below the
    Policy's default rcond (1e-10), and the estimate is still 1: the (A2) check tests the
    Cholesky pivots, not the eigenvalue ratio."""
    c = 1e5
    _, cond = pinv_solve(jnp.asarray(coupled(c)), jnp.ones(2))
    assert float(cond) == 1.0
    lam_max = 0.5 * ((2 + c * c) + np.sqrt((2 + c * c) ** 2 - 4))  # det = 1: lam_min = 1/lam_max
    assert 1.0 / lam_max**2 < 1e-19 < pbds.Policy(manifolds.Euclidean(1), [_damping1()]).rcond


def _damping1():
    return tasks.Damping(maps.Identity(manifolds.Euclidean(1)))


@pytest.mark.parametrize("seed", range(3))
def test_cholesky_rcond_estimate_never_understates(seed):
    """(min diag L / max diag L)^2 >= lambda_min / lambda_max: every pivot d_k^2 lies in
    [lambda_min, lambda_max] (d_k^2 = 1 / (P_k^-1)_kk >= lambda_min(P_k) >= lambda_min(P) by
    interlacing; d_k^2 <= P_kk <= lambda_max). Round-off margin 1e-9 relative."""
    rng = np.random.default_rng(seed)
    solve = jax.jit(lambda P, r: pinv_solve(P, r))  # one compile (op by op: one per matrix)
    for _ in range(20):
        Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        lam = 10.0 ** rng.uniform(-5, 0, size=4)
        P = (Q * lam) @ Q.T
        _, cond = solve(jnp.asarray(P), jnp.zeros(4))
        assert float(cond) >= lam.min() / lam.max() * (1 - 1e-9)


def test_near_singular_falls_back_to_exact_eigen_ratio():
    """Pivot ratio <= 1e-6 (estimate <= 1e-12): the eigendecomposition branch and the exact
    ratio. P = [[1, 1], [1, 1 + delta]], delta = 2^-40 (exact in float64): pivots (1,
    sqrt(delta)), so the Cholesky estimate would be delta = 9.09e-13; the eigenvalues have
    product delta and sum 2 + delta, ratio ~ delta / 4 = 2.27e-13. Tolerance 1e-3: eigh's
    absolute error ~ eps lambda_max = 4e-16 on lambda_min = 4.5e-13. Exactly singular: the
    pseudo-inverse."""
    delta = 2.0**-40
    P = np.array([[1.0, 1.0], [1.0, 1.0 + delta]])
    _, cond = pinv_solve(jnp.asarray(P), jnp.ones(2))
    disc = np.sqrt((2 + delta) ** 2 - 4 * delta)
    exact = (2 * delta / (2 + delta + disc)) / (0.5 * (2 + delta + disc))
    np.testing.assert_allclose(exact, delta / 4, rtol=1e-12)
    np.testing.assert_allclose(float(cond), exact, rtol=1e-3)
    P, r = np.ones((2, 2)), np.array([1.0, 3.0])
    qdd, cond = pinv_solve(jnp.asarray(P), jnp.asarray(r))
    assert float(cond) < 1e-15
    np.testing.assert_allclose(np.asarray(qdd), np.linalg.pinv(P) @ r, rtol=1e-12)


# -- the weighted energy E ------------------------------------------------------------------
CENTRE, RADIUS = np.array([0.0, 1.0]), 0.3
GAIN = 1.5
A, B = 2.0, 2.0


def _square(y):
    return y[0] ** 2


def _energy_policy(attractor_weight):
    R2 = manifolds.Euclidean(2)
    return pbds.Policy(
        R2,
        [
            tasks.Attractor(
                maps.DistanceToPoint(np.array([2.0, 0.5])), _square, weight=attractor_weight
            ),
            tasks.Damping(maps.Identity(R2), gain=GAIN),
            tasks.Obstacle(maps.DistanceToSphere(CENTRE, RADIUS), barrier=(A, B)),
        ],
    )


def test_weighted_energy_rate_needs_metric_weights_off_the_barriers():
    """dE/dt (by a jvp of ``pbds.energy`` along the policy's own (v, a)) equals
    -gain |v|^2 + 1/2 xdot^3 w (d log w/dx - d log g/dx) when the attractor's weight is its
    metric; with weight 3 instead, E increases at the same state (the formula needs every
    non-barrier task's weight to equal its metric)."""
    x, v = jnp.array([0.1, 0.2]), jnp.array([0.3, 0.6])
    dist, xdot = jax.jvp(maps.DistanceToSphere(CENTRE, RADIUS), (x,), (v,))
    d, xd = float(dist[0]), float(xdot[0])
    assert xd < 0  # approaching: the constraint is on
    G = A / (2 * d ** (B + 1))
    w = 1 + G / stiffness_reference(A, B, STIFFNESS_REF)
    dlogw = (-(B + 1) * G / d / stiffness_reference(A, B, STIFFNESS_REF)) / w
    dlogg = -2 * G
    predicted = -GAIN * float(v @ v) + 0.5 * xd**3 * w * (dlogw - dlogg)
    assert predicted < 0

    rates = []
    for weight in (None, 3.0 * np.eye(1)):
        p = _energy_policy(weight)

        @jax.jit  # one compiled program per policy (op by op: ~150 small programs)
        def rate(x, v, p=p):
            a = p.embedding_acceleration(x, v)[0]
            return jax.jvp(lambda x_, v_: embedding_lyapunov(p, x_, v_), (x, v), (v, a))[1]

        rates.append(float(rate(x, v)))
    np.testing.assert_allclose(rates[0], predicted, rtol=1e-12)
    assert rates[1] > 0.5  # measured 0.77
