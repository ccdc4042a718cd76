"""Tests of pbds.geometry: values vs brute-force numpy references, derivatives vs finite
differences, unit gradients, finiteness at singular points, jit / vmap."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pbds  # noqa: F401  (enables float64)
from pbds import geometry as g
from pbds.errors import ShapeError

SETTINGS = settings(max_examples=10, deadline=None, derandomize=True)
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


@functools.cache
def _jeval(fn, nparams):
    """Values, gradients and central finite-difference gradients at the rows of X."""
    batch = (0,) + (None,) * nparams

    def run(X, *params):
        N, n = X.shape
        E = jnp.eye(n) * FD_STEP
        Xs = jnp.concatenate([(X[:, None] + E).reshape(-1, n), (X[:, None] - E).reshape(-1, n)])
        val, grad = jax.vmap(jax.value_and_grad(fn), batch)(X, *params)
        f = jax.vmap(fn, batch)(Xs, *params)
        return val, grad, (f[: N * n] - f[N * n :]).reshape(N, n) / (2 * FD_STEP)

    return jax.jit(run)


def check_grads(fn, X, mask, *params, unit=True):
    """Gradient vs finite differences at the rows where mask; optionally |grad| == 1 there.

    Returns the values and gradients at all rows."""
    assert mask.sum() >= 3, "too few admissible points"
    val, gr, fd = (np.asarray(a) for a in _jeval(fn, len(params))(jnp.asarray(X), *params))
    np.testing.assert_allclose(gr[mask], fd[mask], atol=1e-6, rtol=0)
    if unit:
        np.testing.assert_allclose(np.linalg.norm(gr[mask], axis=1), 1.0, atol=1e-10)
    return val, gr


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


@functools.cache
def _everything(fn, nargs):
    def run(*args):
        gx = lambda y: jax.grad(fn)(y, *args[1:])  # noqa: E731
        n = args[0].shape[0]
        dirs = jnp.concatenate([jnp.eye(n), jnp.linspace(0.3, -0.7, n)[None]])
        hvps = jax.vmap(lambda v: jax.jvp(gx, (args[0],), (v,))[1])(dirs)  # [:n]: the Hessian
        grads = jax.grad(fn, argnums=tuple(range(nargs)))(*args)
        return fn(*args), grads, hvps

    return jax.jit(run)


def everything(fn, x, *params):
    """Value and grads w.r.t. every argument; asserts these, the Hessian and HVPs in x are
    finite."""
    args = tuple(jnp.asarray(a, dtype=float) for a in (x, *params))
    val, grads, hvps = _everything(fn, len(args))(*args)
    for a in (val, *grads, hvps):
        assert np.all(np.isfinite(np.asarray(a))), (fn.__name__, x, a)
    return np.asarray(val), [np.asarray(a) for a in grads]


def finite_everything(fn, x, *params):
    """Value and gradient in x; asserts finiteness as :func:`everything`."""
    val, grads = everything(fn, x, *params)
    return val, grads[0]


vec3 = st.tuples(*[st.floats(-1, 1)] * 3)
quat = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.2)
unit3 = vec3.filter(lambda v: np.linalg.norm(v) > 0.2).map(
    lambda v: np.divide(v, np.linalg.norm(v))
)
seeds = st.integers(0, 2**32 - 1)

# --------------------------------------------------------------------------------------------
# norms
# --------------------------------------------------------------------------------------------


def test_safe_norm_values_and_zero():
    v = np.random.default_rng(0).normal(size=(50, 3))
    np.testing.assert_allclose(values(g.safe_norm, v), np.linalg.norm(v, axis=1), rtol=1e-15)
    val, gr = finite_everything(g.safe_norm, np.zeros(3))
    assert val == 0.0 and np.all(gr == 0.0)
    assert np.all(_everything(g.safe_norm, 1)(jnp.zeros(3))[2] == 0.0)  # zero Hessian, HVPs
    # tiny and huge vectors: exact value and gradient, finite Hessian (no under/overflow)
    for s in (1e-200, 1e200):
        val, gr = finite_everything(g.safe_norm, np.array([s, 0.0, 0.0]))
        assert val == s
        np.testing.assert_array_equal(gr, [1.0, 0.0, 0.0])


def test_smooth_norm():
    v = np.random.default_rng(1).normal(size=(20, 3))
    np.testing.assert_allclose(
        values(g.smooth_norm, v, 0.1), np.sqrt((v**2).sum(1) + 0.01), rtol=1e-15, atol=0
    )
    val, gr = finite_everything(g.smooth_norm, np.zeros(3), 1e-3)
    assert val == pytest.approx(1e-3) and np.all(gr == 0.0)
    hess = _everything(g.smooth_norm, 2)(jnp.zeros(3), jnp.asarray(1e-3))[2]
    np.testing.assert_allclose(hess[:3], np.eye(3) / 1e-3)
    finite_everything(g.smooth_norm, np.zeros(3), 0.0)  # eps = 0 degrades to safe_norm
    _, gr = values_grads(g.smooth_norm, v * 1e-3, 1e-3)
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
    val, _ = check_grads(g.sphere_distance, X, np.linalg.norm(X - c, axis=1) > MARGIN, c, r)
    np.testing.assert_allclose(val, ref, atol=1e-14, rtol=0)


def test_sphere_centre_is_safe():
    for dim in (2, 3):
        c = np.linspace(0.1, 0.3, dim)
        val, gr = finite_everything(g.sphere_distance, c, c, 0.5)
        assert val == -0.5 and np.all(gr == 0.0)
        # gradient w.r.t. the centre and radius away from the centre
        x = c + 0.3
        _, (gx, gc, gr_) = everything(g.sphere_distance, x, c, 0.5)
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
    val, _ = check_grads(g.segment_distance, X, ref > MARGIN + tol, a, b)
    assert np.all(val <= ref + 1e-12) and np.all(ref - val <= tol)
    np.testing.assert_allclose(values(g.capsule_distance, X, a, b, radius), val - radius, atol=0)
    # translation invariance: d/da + d/db = -d/dx
    x = X[0]
    _, (gx, ga, gb) = everything(g.segment_distance, x, a, b)
    np.testing.assert_allclose(ga + gb, -gx, atol=1e-12)


def test_segment_explicit_and_singular():
    a, b = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    X = np.array([[0.5, 0.3, 0.4], [-3.0, 4, 0], [2.0, 0, 0], [0.5, 0.1, 0]])
    np.testing.assert_allclose(values(g.segment_distance, X, a, b), [0.5, 5, 1, 0.1], atol=1e-15)
    assert finite_everything(g.capsule_distance, X[3], a, b, 0.25)[0] == pytest.approx(-0.15)
    val, _ = finite_everything(g.segment_distance, np.array([3.0, 4.0]), np.ones(2), np.ones(2))
    assert val == pytest.approx(math.hypot(2, 3))
    for x in (a, b, (a + b) / 2, np.array([0.25, 0, 0])):
        val, gr = finite_everything(g.segment_distance, x, a, b)
        assert val == 0.0 and np.all(gr == 0.0)
        finite_everything(g.capsule_distance, x, a, b, 0.1)
    # degenerate and nearly degenerate segments, at and off the point
    for tiny in (0.0, 1e-102, 1e-45, 1e-20):
        b = a + np.array([0.0, tiny, 0.0])
        for x in (a, a + 0.2, np.array([-1.6e-4, 5.4e-4, 0])):
            val, _ = finite_everything(g.segment_distance, x, a, b)
            assert val == pytest.approx(np.linalg.norm(x - a), abs=1e-15)
            finite_everything(g.capsule_distance, x, a, b, 0.1)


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
    qs = np.sort(q, axis=1)
    smooth = (np.abs(ref) > MARGIN) & ((ref > 0) | (qs[:, -1] - qs[:, -2] > MARGIN))
    val, gr = check_grads(g.box_distance, X, smooth, c, R, h)
    np.testing.assert_allclose(val, ref, atol=1e-14, rtol=0)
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
    _, gr = finite_everything(g.box_distance, local((0.1, 0.05, 0.1)), c, R, h)
    np.testing.assert_allclose(gr, R[:, 2], atol=1e-15)
    # 2-D rectangle, at its centre and corner
    R2, h2 = rot2(0.3), np.array([0.4, 0.1])
    assert finite_everything(g.box_distance, np.zeros(2), np.zeros(2), R2, h2)[0] == -0.1
    corner = R2 @ h2
    assert finite_everything(g.box_distance, corner, np.zeros(2), R2, h2)[0] == pytest.approx(0)
    # translation invariance of the gradient
    _, (gx, gc, *_) = everything(g.box_distance, local((0.5, 0.3, -0.2)), c, R, h)
    np.testing.assert_allclose(gc, -gx, atol=1e-15)


def smooth_bound(n):
    return math.sqrt(n) - 1 + 3 * math.sqrt(n) / 16


@SETTINGS
@given(c=vec3, rot=quat, h=half, seed=seeds, n=st.sampled_from([2, 3]), frac=st.floats(0.01, 0.49))
def test_box_smooth_error_and_grads(c, rot, h, seed, n, frac):
    c, R, h, X = box_case(c, rot, h, seed, n)
    rho = frac * h.min()
    # add points near edges and corners, where the blend acts
    rng = np.random.default_rng(seed + 1)
    Xe = c + ((rng.choice([-1, 1], (64, n)) * h + rng.normal(size=(64, n)) * 2 * rho) @ R.T)
    X = np.concatenate([X, Xe])
    d, _ = box_ref(X, c, R, h)
    ds, gr = check_grads(g.box_distance_smooth, X, d > MARGIN, c, R, h, rho, unit=False)
    err = ds - d
    assert err.min() >= -1e-13 and err.max() <= smooth_bound(n) * rho + 1e-13
    norms = np.linalg.norm(gr, axis=1)
    assert np.all(norms[ds > 0] <= 1 + 1e-12) and np.all(norms <= 1.5 + 1e-12)
    # exact in the face regions >= 2 rho from the edges, and deep inside
    P = (X - c) @ R
    q = np.abs(P) - h + rho
    qs = np.sort(q, axis=1)
    exact = ((qs[:, -1] >= rho) & (qs[:, -2] <= -rho)) | (qs[:, -1] <= -rho)
    np.testing.assert_allclose(ds[exact], d[exact], atol=1e-14, rtol=0)
    # rounding = 0 is box_distance, values and gradients
    v0, g0, _ = _jeval(g.box_distance_smooth, 4)(X, c, R, h, 0.0)
    v1, g1, _ = _jeval(g.box_distance, 3)(X[:64], c, R, h)
    np.testing.assert_allclose(v0, d, atol=1e-14)
    v0, g0 = v0[:64], g0[:64]
    np.testing.assert_allclose(v0, v1, atol=1e-15)
    np.testing.assert_allclose(g0, g1, atol=1e-15)


def test_box_smooth_tiny_rounding_is_safe():
    h = np.array([0.3, 0.2, 0.1])
    for rho in (1e-200, 1e-60, 1e-40, 1e-12):
        for x in ([0.5, 0.3, 0.2], [0.3, 0.0, 0.0], [0.3, 0.2, 0.1], [0.0, 0.0, 0.0]):
            val, _ = finite_everything(g.box_distance_smooth, x, np.zeros(3), np.eye(3), h, rho)
            exact = box_ref(np.array([x]), np.zeros(3), np.eye(3), h)[0][0]
            assert val == pytest.approx(exact, abs=2 * rho + 1e-15)


def test_box_smooth_error_attained_at_corner():
    h, rho = np.array([0.3, 0.2, 0.1]), 0.02
    x = h + 0.05 / math.sqrt(3)  # on the corner diagonal, 0.05 from the corner
    d, _ = finite_everything(g.box_distance_smooth, x, np.zeros(3), np.eye(3), h, rho)
    assert d - 0.05 == pytest.approx((math.sqrt(3) - 1) * rho, abs=1e-14)


@functools.cache
def _jh(fn, nparams):
    return jax.jit(jax.vmap(jax.hessian(fn), (0,) + (None,) * nparams))


def _hessian_jumps(fn, X, *params):
    H = np.asarray(_jh(fn, len(params))(X, *params))
    return np.abs(np.diff(H, axis=0)).max(axis=(1, 2))


@pytest.mark.parametrize("n", [2, 3])
def test_box_smooth_is_c2_outside_and_exact_is_not(n):
    """Hessians along lines outside the box that cross every region and blend boundary."""
    h = np.array([0.3, 0.2, 0.1])[:n]
    R = rotation((0.9, 0.1, 0.3, -0.2)) if n == 3 else rot2(0.7)
    c, rho, step = np.full(n, 0.5), 0.02, 4e-5
    s = np.arange(-0.1, 0.1, step)
    lines = []  # local coordinates; every line stays >= 0.01 outside the box
    for k in range(n):  # vary axis k, hold another axis 0.01-0.03 beyond its face
        j = (k + 1) % n
        for offset in (0.01, 0.03):
            L = np.zeros((len(s), n))
            L[:, k] = h[k] + s
            L[:, j] = h[j] + offset
            if n == 3:
                L[:, 3 - k - j] = h[3 - k - j] - 0.02 + 0.5 * s  # also crosses the third face
            lines.append(L)
    jumps_s, jumps_e = [], []
    for L in lines:
        X = c + L @ R.T
        assert values(g.box_distance, X, c, R, h).min() >= 0.01 - 1e-12
        jumps_s.append(_hessian_jumps(g.box_distance_smooth, X, c, R, h, rho).max())
        jumps_e.append(_hessian_jumps(g.box_distance, X, c, R, h).max())
    # C^2 (Lipschitz Hessian, constant O(1 / rho^2)): the jumps are O(step); the exact distance
    # is only C^{1,1}: its Hessian jumps by ~1 / d across the face / edge / corner regions
    assert max(jumps_s) < 10 / rho**2 * step
    assert min(jumps_e) > 10.0


# --------------------------------------------------------------------------------------------
# cylinder and cup: dense sampling of the surface
# --------------------------------------------------------------------------------------------

NTH, NZ, NR = 360, 160, 80


def surface_samples(r, h, caps):
    """Samples (local coords, z along the axis) of the lateral surface and of discs at caps."""
    th = np.linspace(0, 2 * np.pi, NTH, endpoint=False)
    ct, st_ = np.cos(th), np.sin(th)
    z = np.linspace(0, h, NZ)
    lat = np.stack([np.repeat(r * ct, NZ), np.repeat(r * st_, NZ), np.tile(z, NTH)], axis=1)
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
    L[:8] = (
        np.stack([r * np.cos(phi[:8]), r * np.sin(phi[:8]), rng.uniform(0, h, 8)], axis=1)
        + rng.normal(size=(8, 3)) * 0.02 * r
    )
    L[8:12, 2] = rng.choice([0, h], 4) + rng.normal(size=4) * 0.02 * h
    X = np.asarray(base) + L @ E.T
    return E, L, X


cyl_params = dict(base=vec3, axis=unit3, r=st.floats(0.02, 0.2), h=st.floats(0.05, 0.4), seed=seeds)


@SETTINGS
@given(**cyl_params)
def test_cylinder_values_and_grads(base, axis, r, h, seed):
    base = np.array(base)
    _, L, X = cyl_case(base, axis, r, h, seed)
    lat, discs, eps = surface_samples(r, h, caps=(0.0, h))
    ref_u = min_dist(L, np.concatenate([lat, *discs.values()]))
    rho = np.linalg.norm(L[:, :2], axis=1)
    inside = (rho < r) & (L[:, 2] > 0) & (L[:, 2] < h)
    inner = np.sort(np.stack([rho - r, -L[:, 2], L[:, 2] - h], axis=1), axis=1)
    smooth = (ref_u > MARGIN + eps) & (rho > MARGIN)
    smooth &= ~inside | (inner[:, -1] - inner[:, -2] > MARGIN)
    val, gr = check_grads(g.cylinder_distance, X, smooth, base, axis, r, h)
    assert np.all(np.sign(val[ref_u > eps]) == np.where(inside, -1, 1)[ref_u > eps])
    assert np.all(np.abs(val) <= ref_u + 1e-12) and np.all(ref_u - np.abs(val) <= eps + 1e-12)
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
    _, L, X = cyl_case(base, axis, r, h, seed)
    lat, discs, eps = surface_samples(r, h, caps=(0.0,))
    d_wall, d_disc = min_dist(L, lat), min_dist(L, discs[0.0])
    ref = np.minimum(d_wall, d_disc)
    rho = np.linalg.norm(L[:, :2], axis=1)
    smooth = (ref > MARGIN + eps) & (rho > MARGIN) & (np.abs(d_wall - d_disc) > MARGIN + 2 * eps)
    val, _ = check_grads(g.cup_distance, X, smooth, base, axis, r, h)
    assert np.all(val >= 0)
    assert np.all(val <= ref + 1e-12) and np.all(ref - val <= eps + 1e-12)
    _, (gx, gb, *_) = everything(g.cup_distance, X[0], base, axis, r, h)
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
    _, gr = finite_everything(g.cup_distance, base + np.array([0.03, 0, 0.05]), base, axis, r, h)
    np.testing.assert_allclose(gr, [-1, 0, 0], atol=1e-14)


# --------------------------------------------------------------------------------------------
# jit, vmap, shapes
# --------------------------------------------------------------------------------------------

AXIS = np.array([0.0, 0.0, 1.0])
ROT = rotation((1, 2, 3, 4))
HALF = np.array([0.1, 0.2, 0.3])
CALLS = [  # (function, parameters, indices of the parameters that are positions)
    (g.sphere_distance, (np.zeros(3), 0.3), (0,)),
    (g.segment_distance, (np.zeros(3), np.ones(3)), (0, 1)),
    (g.capsule_distance, (np.zeros(3), np.ones(3), 0.1), (0, 1)),
    (g.box_distance, (np.zeros(3), ROT, HALF), (0,)),
    (g.box_distance_smooth, (np.zeros(3), ROT, HALF, 0.02), (0,)),
    (g.cylinder_distance, (np.zeros(3), AXIS, 0.1, 0.3), (0,)),
    (g.cup_distance, (np.zeros(3), AXIS, 0.04, 0.105), (0,)),
]


@pytest.mark.parametrize("fn, params, pos", CALLS, ids=[c[0].__name__ for c in CALLS])
def test_jit_and_vmap(fn, params, pos):
    X = np.random.default_rng(3).normal(size=(5, 3)) * 0.3
    axes = (None, *(0 if i in pos else None for i in range(len(params))))

    @jax.jit
    def run(X, *params):
        over_x = jax.vmap(fn, (0,) + (None,) * len(params))(X, *params)
        # a batch of obstacles: translate the obstacle by x0 - x_i instead of the point
        moved = [p + (X[0] - X) if i in pos else p for i, p in enumerate(params)]
        over_obstacles = jax.vmap(fn, axes)(X[0], *moved)
        # Hessian-vector product at the obstacle's reference point (a singular point for most)
        y0 = jnp.asarray(params[0])
        hvp = jax.jvp(lambda y: jax.grad(fn)(y, *params), (y0,), (y0 + 1,))[1]
        return over_x, over_obstacles, hvp

    params = tuple(jnp.asarray(p, dtype=float) for p in params)
    over_x, over_obstacles, hvp = run(jnp.asarray(X), *params)
    eager = fn(X[1], *params)  # also works un-jitted
    assert eager.shape == () and eager.dtype == jnp.float64
    np.testing.assert_allclose(over_x[1], eager, atol=1e-15)
    np.testing.assert_allclose(over_obstacles, over_x, atol=1e-14)
    assert np.all(np.isfinite(hvp))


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
