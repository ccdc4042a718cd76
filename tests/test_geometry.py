"""Tests of pbds.geometry: values vs brute-force numpy references, derivatives vs finite
differences, unit gradients, finiteness at singular points, jit / vmap."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import pbds  # noqa: F401  (enables float64)
from pbds import geometry as g
from pbds.errors import ShapeError

SETTINGS = settings(max_examples=12, deadline=None, derandomize=True)
FD_STEP = 1e-7
MARGIN = 1e-3  # points this close to a non-smooth set are left out of derivative checks

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


@functools.cache
def _jv(fn, nparams):
    return jax.jit(jax.vmap(fn, in_axes=(0,) + (None,) * nparams))


@functools.cache
def _jvg(fn, nparams):
    return jax.jit(jax.vmap(jax.value_and_grad(fn), in_axes=(0,) + (None,) * nparams))


def values(fn, X, *params):
    return np.asarray(_jv(fn, len(params))(jnp.asarray(X), *params))


def values_grads(fn, X, *params):
    v, gr = _jvg(fn, len(params))(jnp.asarray(X), *params)
    return np.asarray(v), np.asarray(gr)


def fd_grad(fn, X, *params):
    """Central finite-difference gradients of fn at the rows of X (one batched call)."""
    N, n = X.shape
    E = np.eye(n) * FD_STEP
    Xs = np.concatenate([(X[:, None, :] + E).reshape(-1, n), (X[:, None, :] - E).reshape(-1, n)])
    f = values(fn, Xs, *params)
    return (f[: N * n] - f[N * n :]).reshape(N, n) / (2 * FD_STEP)


def check_grads(fn, X, mask, *params, unit=True):
    """Gradient vs finite differences at the rows where mask; optionally |grad| == 1."""
    assert mask.sum() >= 3, "too few admissible points"
    _, gr = values_grads(fn, X, *params)
    fd = fd_grad(fn, X, *params)
    np.testing.assert_allclose(gr[mask], fd[mask], atol=1e-6, rtol=0)
    norms = np.linalg.norm(gr, axis=1)
    if unit:
        np.testing.assert_allclose(norms[mask], 1.0, atol=1e-10)
    return gr


def rotation(quat):
    w, x, y, z = np.asarray(quat) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot2(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def frame(axis):
    """Orthonormal (3, 3) matrix with columns e1, e2, axis."""
    a = np.asarray(axis) / np.linalg.norm(axis)
    t = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, t)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(a, e1), a], axis=1)


def min_dist(P, S, chunk=8):
    """min_j |P_i - S_j| by brute force."""
    out = []
    for i in range(0, len(P), chunk):
        d2 = ((P[i : i + chunk, None, :] - S[None, :, :]) ** 2).sum(-1)
        out.append(np.sqrt(d2.min(axis=1)))
    return np.concatenate(out)


def finite_everything(fn, x, *params):
    """Value, grads w.r.t. every argument, the Hessian and HVPs in x are finite."""
    args = (jnp.asarray(x),) + tuple(jnp.asarray(p) for p in params)
    val = fn(*args)
    grads = jax.grad(fn, argnums=tuple(range(len(args))))(*args)
    hess = jax.hessian(fn)(*args)
    gx = lambda y: jax.grad(fn)(y, *args[1:])  # noqa: E731
    hvps = [jax.jvp(gx, (args[0],), (v,))[1] for v in jnp.eye(args[0].shape[0])]
    hvps.append(jax.jvp(gx, (args[0],), (jnp.linspace(0.3, -0.7, args[0].shape[0]),))[1])
    for a in (val, *grads, hess, *hvps):
        assert np.all(np.isfinite(np.asarray(a))), (fn.__name__, x, a)
    return np.asarray(val), np.asarray(grads[0])


vec3 = st.tuples(*[st.floats(-1, 1)] * 3)
quat = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.2)
unit3 = vec3.filter(lambda v: np.linalg.norm(v) > 0.2).map(lambda v: np.array(v) / np.linalg.norm(v))
seeds = st.integers(0, 2**32 - 1)

# --------------------------------------------------------------------------------------------
# norms
# --------------------------------------------------------------------------------------------


def test_safe_norm_values_and_zero():
    v = np.random.default_rng(0).normal(size=(50, 3))
    np.testing.assert_allclose(g.safe_norm(v), np.linalg.norm(v, axis=1), rtol=1e-15)
    val, gr = finite_everything(g.safe_norm, np.zeros(3))
    assert val == 0.0 and np.all(gr == 0.0)
    assert np.all(jax.hessian(g.safe_norm)(jnp.zeros(3)) == 0.0)
    # tiny and huge vectors: exact gradient, finite Hessian (no under/overflow)
    for s in (1e-200, 1e200):
        x = jnp.array([s, 0.0, 0.0])
        assert g.safe_norm(x) == s
        np.testing.assert_array_equal(jax.grad(g.safe_norm)(x), [1.0, 0.0, 0.0])
        assert np.all(np.isfinite(jax.hessian(g.safe_norm)(x)))


def test_smooth_norm():
    v = np.random.default_rng(1).normal(size=(20, 3))
    np.testing.assert_allclose(
        g.smooth_norm(v, 0.1), np.sqrt((v**2).sum(1) + 0.01), rtol=1e-15, atol=0
    )
    val, gr = finite_everything(g.smooth_norm, np.zeros(3), 1e-3)
    assert val == pytest.approx(1e-3) and np.all(gr == 0.0)
    np.testing.assert_allclose(jax.hessian(g.smooth_norm)(jnp.zeros(3), 1e-3), np.eye(3) / 1e-3)
    finite_everything(g.smooth_norm, np.zeros(3), 0.0)  # eps = 0 degrades to safe_norm
    # gradient norm < 1 and Hessian bounded by 1 / eps everywhere
    gr = jax.vmap(jax.grad(g.smooth_norm), (0, None))(jnp.asarray(v) * 1e-3, 1e-3)
    assert np.all(np.linalg.norm(gr, axis=1) < 1.0)


# --------------------------------------------------------------------------------------------
# sphere
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(c=vec3, r=st.floats(0.0, 1.0), seed=seeds, dim=st.sampled_from([2, 3]))
def test_sphere_values_and_grads(c, r, seed, dim):
    c = np.array(c[:dim])
    X = c + np.random.default_rng(seed).normal(size=(32, dim)) * np.geomspace(1e-2, 2, 32)[:, None]
    ref = np.linalg.norm(X - c, axis=1) - r
    val = values(g.sphere_distance, X, c, r)
    np.testing.assert_allclose(val, ref, atol=1e-14, rtol=0)
    check_grads(g.sphere_distance, X, np.linalg.norm(X - c, axis=1) > MARGIN, c, r)


def test_sphere_centre_is_safe():
    for dim in (2, 3):
        c = np.linspace(0.1, 0.3, dim)
        val, gr = finite_everything(g.sphere_distance, c, c, 0.5)
        assert val == -0.5 and np.all(gr == 0.0)
        # gradient w.r.t. the centre and radius away from the centre
        x = c + 0.3
        gx, gc, gr_ = jax.grad(g.sphere_distance, argnums=(0, 1, 2))(x, c, 0.5)
        np.testing.assert_allclose(gc, -gx, atol=1e-15)
        assert gr_ == -1.0


# --------------------------------------------------------------------------------------------
# segment and capsule
# --------------------------------------------------------------------------------------------


@SETTINGS
@given(a=vec3, b=vec3, seed=seeds, dim=st.sampled_from([2, 3]), radius=st.floats(0, 0.5))
def test_segment_and_capsule(a, b, seed, dim, radius):
    a, b = np.array(a[:dim]), np.array(b[:dim])
    rng = np.random.default_rng(seed)
    t = rng.uniform(-0.3, 1.3, 32)[:, None]
    X = a + t * (b - a) + rng.normal(size=(32, dim)) * np.geomspace(1e-3, 1, 32)[:, None]
    n = 40001
    S = a + np.linspace(0, 1, n)[:, None] * (b - a)
    ref = min_dist(X, S)
    tol = np.linalg.norm(b - a) / (2 * (n - 1)) + 1e-12
    val = values(g.segment_distance, X, a, b)
    assert np.all(val <= ref + 1e-12) and np.all(ref - val <= tol)
    np.testing.assert_allclose(values(g.capsule_distance, X, a, b, radius), val - radius, atol=0)
    check_grads(g.segment_distance, X, ref > MARGIN + tol, a, b)
    check_grads(g.capsule_distance, X, ref > MARGIN + tol, a, b, radius)
    # translation invariance: d/da + d/db = -d/dx
    x = X[0]
    gx, ga, gb = jax.grad(g.segment_distance, argnums=(0, 1, 2))(x, a, b)
    np.testing.assert_allclose(ga + gb, -gx, atol=1e-12)


def test_segment_explicit_and_singular():
    a, b = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    assert g.segment_distance(np.array([0.5, 0.3, 0.4]), a, b) == pytest.approx(0.5)
    assert g.segment_distance(np.array([-3.0, 4, 0]), a, b) == pytest.approx(5.0)
    assert g.segment_distance(np.array([2.0, 0, 0]), a, b) == pytest.approx(1.0)
    assert g.capsule_distance(np.array([0.5, 0.1, 0]), a, b, 0.25) == pytest.approx(-0.15)
    assert g.segment_distance(np.array([3.0, 4.0]), np.ones(2), np.ones(2)) == pytest.approx(
        math.hypot(2, 3)
    )
    for x in (a, b, (a + b) / 2, np.array([0.25, 0, 0])):
        val, gr = finite_everything(g.segment_distance, x, a, b)
        assert val == 0.0 and np.all(gr == 0.0)
        finite_everything(g.capsule_distance, x, a, b, 0.1)
    # degenerate segment a == b, at and off the point
    for x in (a, a + 0.2):
        finite_everything(g.segment_distance, x, a, a)
        finite_everything(g.capsule_distance, x, a, a, 0.1)


# --------------------------------------------------------------------------------------------
# box
# --------------------------------------------------------------------------------------------


def box_ref(X, c, R, h):
    P = (X - c) @ R  # rows: R^T (x - c)
    outside = np.linalg.norm(P - np.clip(P, -h, h), axis=1)
    q = np.abs(P) - h
    return np.where(np.all(q <= 0, axis=1), q.max(axis=1), outside), q


def box_case(c, rot, h, seed, n):
    c = np.array(c[:n])
    R = rotation(rot) if n == 3 else rot2(4 * rot[0])
    h = np.array(h[:n])
    rng = np.random.default_rng(seed)
    X = c + rng.uniform(-1, 1, size=(64, n)) * 2 * h.max()
    X[:16] = c + (rng.uniform(-1, 1, size=(16, n)) * h) @ R.T  # inside
    return c, R, h, X


half = st.tuples(*[st.floats(0.02, 0.5)] * 3)


@SETTINGS
@given(c=vec3, rot=quat, h=half, seed=seeds, n=st.sampled_from([2, 3]))
def test_box_values_and_grads(c, rot, h, seed, n):
    c, R, h, X = box_case(c, rot, h, seed, n)
    ref, q = box_ref(X, c, R, h)
    np.testing.assert_allclose(values(g.box_distance, X, c, R, h), ref, atol=1e-14, rtol=0)
    qs = np.sort(q, axis=1)
    smooth = (np.abs(ref) > MARGIN) & ((ref > 0) | (qs[:, -1] - qs[:, -2] > MARGIN))
    gr = check_grads(g.box_distance, X, smooth, c, R, h)
    assert np.all(np.linalg.norm(gr, axis=1) <= 1 + 1e-12)


def test_box_explicit_and_singular():
    c, R, h = np.array([1.0, 2, 3]), rotation((1, 0.2, -0.3, 0.5)), np.array([0.3, 0.2, 0.1])
    local = lambda p: c + R @ np.asarray(p, float)  # noqa: E731
    cases = {  # local point -> exact distance
        (0, 0, 0): -0.1,
        (0, 0, 0.1): 0.0,  # face centre
        (0.3, 0.2, 0): 0.0,  # edge midpoint
        (0.3, 0.2, 0.1): 0.0,  # corner
        (0.6, 0.6, 0.5): math.sqrt(0.09 + 0.16 + 0.16),
        (0.0, 0.5, 0.0): 0.3,
        (0.25, 0.15, 0.0): -0.05,  # on the inner medial set (two faces equally near)
    }
    for p, d in cases.items():
        val, gr = finite_everything(g.box_distance, local(p), c, R, h)
        assert val == pytest.approx(d, abs=1e-14)
        assert np.linalg.norm(gr) <= 1 + 1e-12
    # on a face: the gradient is the outward normal (not half of it)
    gr = jax.grad(g.box_distance)(local((0.1, 0.05, 0.1)), c, R, h)
    np.testing.assert_allclose(gr, R[:, 2], atol=1e-15)
    # 2-D rectangle, at its centre and corner
    R2, h2 = rot2(0.3), np.array([0.4, 0.1])
    assert finite_everything(g.box_distance, np.zeros(2), np.zeros(2), R2, h2)[0] == -0.1
    corner = R2 @ h2
    assert finite_everything(g.box_distance, corner, np.zeros(2), R2, h2)[0] == pytest.approx(0)
    # translation invariance of the gradient
    gx, gc = jax.grad(g.box_distance, argnums=(0, 1))(local((0.5, 0.3, -0.2)), c, R, h)
    np.testing.assert_allclose(gc, -gx, atol=1e-15)


def smooth_bound(n):
    return math.sqrt(n) - 1 + 3 * math.sqrt(n) / 16


@SETTINGS
@given(
    c=vec3, rot=quat, h=half, seed=seeds, n=st.sampled_from([2, 3]), frac=st.floats(0.01, 0.49)
)
def test_box_smooth_error_and_grads(c, rot, h, seed, n, frac):
    c, R, h, X = box_case(c, rot, h, seed, n)
    rho = frac * h.min()
    # add points near edges and corners, where the blend acts
    rng = np.random.default_rng(seed + 1)
    Xe = c + ((rng.choice([-1, 1], (64, n)) * h + rng.normal(size=(64, n)) * 2 * rho) @ R.T)
    X = np.concatenate([X, Xe])
    d, _ = box_ref(X, c, R, h)
    ds = values(g.box_distance_smooth, X, c, R, h, rho)
    err = ds - d
    assert err.min() >= -1e-13 and err.max() <= smooth_bound(n) * rho + 1e-13
    gr = check_grads(g.box_distance_smooth, X, ds > MARGIN, c, R, h, rho, unit=False)
    assert np.all(np.linalg.norm(gr, axis=1) <= 1 + 1e-12)
    # exact in the face regions >= 2 rho from the edges, and deep inside
    P = (X - c) @ R
    q = np.abs(P) - h + rho
    qs = np.sort(q, axis=1)
    exact = ((qs[:, -1] >= rho) & (qs[:, -2] <= -rho)) | (qs[:, -1] <= -rho)
    np.testing.assert_allclose(ds[exact], d[exact], atol=1e-14, rtol=0)
    # rounding = 0 is box_distance, values and gradients
    v0, g0 = values_grads(g.box_distance_smooth, X, c, R, h, 0.0)
    v1, g1 = values_grads(g.box_distance, X, c, R, h)
    np.testing.assert_allclose(v0, v1, atol=1e-15)
    np.testing.assert_allclose(g0, g1, atol=1e-15)


def test_box_smooth_error_attained_at_corner():
    h, rho = np.array([0.3, 0.2, 0.1]), 0.02
    x = h + 0.05 / math.sqrt(3)  # on the corner diagonal, 0.05 from the corner
    d = g.box_distance_smooth(x, np.zeros(3), np.eye(3), h, rho)
    assert d - 0.05 == pytest.approx((math.sqrt(3) - 1) * rho, abs=1e-14)


def _hessian_jumps(fn, X, *params):
    H = np.asarray(jax.jit(jax.vmap(jax.hessian(fn), (0,) + (None,) * len(params)))(X, *params))
    return np.abs(np.diff(H, axis=0)).max(axis=(1, 2))


@pytest.mark.parametrize("n", [2, 3])
def test_box_smooth_is_c2_outside_and_exact_is_not(n):
    """Hessian along lines crossing every region / blend boundary outside the box."""
    h = np.array([0.3, 0.2, 0.1])[:n]
    R = rotation((0.9, 0.1, 0.3, -0.2)) if n == 3 else rot2(0.7)
    c, rho, step = np.full(n, 0.5), 0.02, 2e-5
    s = np.arange(-0.1, 0.1, step)[:, None]
    jumps_s, jumps_e = [], []
    for off in ([0.01, 0.03, 0.005], [0.002, -0.05, 0.04], [-0.1, 0.015, 0.02]):
        base = h + np.array(off)[:n]
        direction = np.ones(n) / math.sqrt(n)
        X = c + (base + s * direction[::-1] * np.array([1, -1, 1])[:n]) @ R.T
        ok = values(g.box_distance, X, c, R, h) > 5e-3
        X = X[ok]
        jumps_s.append(_hessian_jumps(g.box_distance_smooth, X, c, R, h, rho).max())
        jumps_e.append(_hessian_jumps(g.box_distance, X, c, R, h).max())
    # Lipschitz Hessian: jumps O(step); the exact distance jumps by ~1/d across region borders
    assert max(jumps_s) < 300 * step
    assert max(jumps_e) > 1.0


# --------------------------------------------------------------------------------------------
# cylinder and cup: dense sampling of the surface
# --------------------------------------------------------------------------------------------

NTH, NZ, NR = 360, 160, 80


def surface_samples(r, h, caps):
    """Samples (local coords, z along the axis) of the lateral surface and of discs at caps."""
    th = np.linspace(0, 2 * np.pi, NTH, endpoint=False)
    ct, st_ = np.cos(th), np.sin(th)
    z = np.linspace(0, h, NZ)
    lat = np.stack(
        [np.repeat(r * ct, NZ), np.repeat(r * st_, NZ), np.tile(z, NTH)], axis=1
    )
    rr = np.linspace(0, r, NR)
    discs = {
        zc: np.stack(
            [np.outer(rr, ct).ravel(), np.outer(rr, st_).ravel(), np.full(NR * NTH, zc)], axis=1
        )
        for zc in caps
    }
    eps = 0.5 * math.hypot(2 * np.pi * r / NTH, max(h / (NZ - 1), r / (NR - 1)))
    return lat, discs, eps


def cyl_case(base, axis, r, h, seed):
    E = frame(axis)
    rng = np.random.default_rng(seed)
    L = rng.uniform([-2 * r, -2 * r, -0.5 * h], [2 * r, 2 * r, 1.5 * h], size=(32, 3))
    # points near the surface
    phi = rng.uniform(0, 2 * np.pi, 16)
    L[:8] = np.stack(
        [r * np.cos(phi[:8]), r * np.sin(phi[:8]), rng.uniform(0, h, 8)], axis=1
    ) + rng.normal(size=(8, 3)) * 0.02 * r
    L[8:12, 2] = rng.choice([0, h], 4) + rng.normal(size=4) * 0.02 * h
    X = np.asarray(base) + L @ E.T
    return E, L, X


cyl_params = dict(
    base=vec3, axis=unit3, r=st.floats(0.02, 0.2), h=st.floats(0.05, 0.4), seed=seeds
)


@SETTINGS
@given(**cyl_params)
def test_cylinder_values_and_grads(base, axis, r, h, seed):
    base = np.array(base)
    E, L, X = cyl_case(base, axis, r, h, seed)
    lat, discs, eps = surface_samples(r, h, caps=(0.0, h))
    ref_u = min_dist(L, np.concatenate([lat, *discs.values()]))
    rho = np.linalg.norm(L[:, :2], axis=1)
    inside = (rho < r) & (L[:, 2] > 0) & (L[:, 2] < h)
    val = values(g.cylinder_distance, X, base, axis, r, h)
    assert np.all(np.sign(val[np.abs(ref_u) > eps]) == np.where(inside, -1, 1)[ref_u > eps])
    assert np.all(np.abs(val) <= ref_u + 1e-12) and np.all(ref_u - np.abs(val) <= eps + 1e-12)
    inner = np.sort(np.stack([rho - r, -L[:, 2], L[:, 2] - h], axis=1), axis=1)
    smooth = (ref_u > MARGIN + eps) & (rho > MARGIN)
    smooth &= ~inside | (inner[:, -1] - inner[:, -2] > MARGIN)
    gr = check_grads(g.cylinder_distance, X, smooth, base, axis, r, h)
    assert np.all(np.linalg.norm(gr, axis=1) <= 1 + 1e-12)


def test_cylinder_explicit_and_singular():
    base, axis, r, h = np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.6, 0.8]), 0.05, 0.2
    E = frame(axis)
    at = lambda p: base + E @ np.asarray(p, float)  # noqa: E731
    cases = {
        (0, 0, 0): 0.0,  # base centre
        (0, 0, 0.1): -0.05,  # centre of the axis (lateral wall nearest)
        (0, 0, 0.02): -0.02,
        (0, 0, 0.3): 0.1,  # on the axis above
        (0, 0, -0.1): 0.1,
        (0.05, 0, 0.2): 0.0,  # rim
        (0.05, 0, 0.1): 0.0,
        (0.0, 0.08, 0.1): 0.03,
        (0.0, 0.08, 0.24): 0.05,
        (0.03, 0, 0.02): -0.02,  # inner medial set
    }
    for p, d in cases.items():
        val, _ = finite_everything(g.cylinder_distance, at(p), base, axis, r, h)
        assert val == pytest.approx(d, abs=1e-14), p


@SETTINGS
@given(**cyl_params)
def test_cup_values_and_grads(base, axis, r, h, seed):
    base = np.array(base)
    E, L, X = cyl_case(base, axis, r, h, seed)
    lat, discs, eps = surface_samples(r, h, caps=(0.0,))
    d_wall, d_disc = min_dist(L, lat), min_dist(L, discs[0.0])
    ref = np.minimum(d_wall, d_disc)
    val = values(g.cup_distance, X, base, axis, r, h)
    assert np.all(val >= 0)
    assert np.all(val <= ref + 1e-12) and np.all(ref - val <= eps + 1e-12)
    rho = np.linalg.norm(L[:, :2], axis=1)
    smooth = (ref > MARGIN + eps) & (rho > MARGIN) & (np.abs(d_wall - d_disc) > MARGIN + 2 * eps)
    check_grads(g.cup_distance, X, smooth, base, axis, r, h)
    gx, gb = jax.grad(g.cup_distance, argnums=(0, 1))(X[0], base, axis, r, h)
    np.testing.assert_allclose(gb, -gx, atol=1e-14)


def test_cup_mug_scene_explicit_and_singular():
    """The mug of scenes/mug_grasp.md: r = 0.04, h = 0.105, axis +z."""
    base, axis, r, h = np.array([0.5, 0.5, 0.0]), np.array([0.0, 0, 1]), 0.04, 0.105
    cases = {  # offset from the bottom centre -> distance to the cup surface
        (0, 0, -0.05): 0.05,  # axis, below
        (0, 0, 0.0): 0.0,  # bottom centre (on the surface)
        (0, 0, 0.02): 0.02,  # axis, bottom nearest
        (0, 0, 0.04): 0.04,  # axis, bottom and whole wall circle equally near
        (0, 0, 0.07): 0.04,  # axis, wall nearest (every wall point of the circle)
        (0, 0, h): 0.04,
        (0, 0, 0.2): math.hypot(0.04, 0.095),  # axis, above: the rim circle
        (0.04, 0, h): 0.0,  # rim
        (0.04, 0, 0.0): 0.0,  # bottom edge
        (0, 0.04, 0.05): 0.0,  # wall
        (0.02, 0, 0.0): 0.0,  # bottom
        (0.03, 0, 0.05): 0.01,  # inside, near the wall: a finger inside the mug
        (0.05, 0, 0.05): 0.01,  # outside, near the wall
        (0.02, 0, 0.02): 0.02,  # inner medial set (disc and wall equally near)
        (0.06, 0, -0.02): math.hypot(0.02, 0.02),  # below the outer bottom edge
        (0.01, 0, -0.01): 0.01,
        (0.0, 0.03, 0.15): math.hypot(0.01, 0.045),
    }
    for p, d in cases.items():
        val, gr = finite_everything(g.cup_distance, base + np.array(p), base, axis, r, h)
        assert val == pytest.approx(d, abs=1e-14), p
        assert np.linalg.norm(gr) <= 1 + 1e-12
    # off the singular sets the gradient points away from the nearest surface point
    gr = jax.grad(g.cup_distance)(base + np.array([0.03, 0, 0.05]), base, axis, r, h)
    np.testing.assert_allclose(gr, [-1, 0, 0], atol=1e-14)


# --------------------------------------------------------------------------------------------
# jit, vmap, shapes
# --------------------------------------------------------------------------------------------

AXIS = np.array([0.0, 0.0, 1.0])
CALLS = [
    (g.sphere_distance, (np.zeros(3), 0.3)),
    (g.segment_distance, (np.zeros(3), np.ones(3))),
    (g.capsule_distance, (np.zeros(3), np.ones(3), 0.1)),
    (g.box_distance, (np.zeros(3), rotation((1, 2, 3, 4)), np.array([0.1, 0.2, 0.3]))),
    (
        g.box_distance_smooth,
        (np.zeros(3), rotation((1, 2, 3, 4)), np.array([0.1, 0.2, 0.3]), 0.02),
    ),
    (g.cylinder_distance, (np.zeros(3), AXIS, 0.1, 0.3)),
    (g.cup_distance, (np.zeros(3), AXIS, 0.04, 0.105)),
]


@pytest.mark.parametrize("fn, params", CALLS, ids=lambda c: getattr(c, "__name__", ""))
def test_jit_and_vmap(fn, params):
    X = np.random.default_rng(3).normal(size=(5, 3)) * 0.3
    eager = np.array([fn(x, *params) for x in X])
    assert np.asarray(fn(X[0], *params)).shape == ()
    np.testing.assert_allclose(jax.jit(fn)(X[1], *params), eager[1], atol=1e-15)
    np.testing.assert_allclose(jax.vmap(fn, (0,) + (None,) * len(params))(X, *params), eager)
    # vmap over the obstacle position (first parameter), e.g. a batch of obstacles
    batched = jax.jit(jax.vmap(fn, (None, 0) + (None,) * (len(params) - 1)))
    shifted = batched(X[0], X - X[0] + np.asarray(params[0]), *params[1:])
    np.testing.assert_allclose(shifted, [fn(X[0] - x + X[0], *params) for x in X], atol=1e-14)
    # the singular point (x at the obstacle's reference point) is finite under jit
    hvp = jax.jit(lambda x: jax.jvp(lambda y: jax.grad(fn)(y, *params), (x,), (x + 1,))[1])
    assert np.all(np.isfinite(hvp(jnp.asarray(params[0], dtype=float))))


def test_shape_errors():
    with pytest.raises(ShapeError):
        g.sphere_distance(np.zeros(4), np.zeros(4), 1.0)
    with pytest.raises(ShapeError):
        g.sphere_distance(np.zeros(3), np.zeros(2), 1.0)
    with pytest.raises(ShapeError):
        g.box_distance(np.zeros(2), np.zeros(2), np.eye(3), np.ones(2))
    with pytest.raises(ShapeError):
        g.cup_distance(np.zeros(2), np.zeros(2), np.ones(2), 0.1, 0.1)
    with pytest.raises(ShapeError):
        g.box_distance(np.zeros((2, 3)), np.zeros(3), np.eye(3), np.ones(3))
    with pytest.raises(ShapeError):
        g.capsule_distance(np.zeros(3), np.zeros(3), np.ones(3), np.ones(2))
