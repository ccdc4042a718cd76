"""Charts: round trips, transitions, Jacobians, the automatic choice, projections."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pbds import manifolds
from pbds.errors import DomainError
from pbds.manifolds import so3_exp, so3_log

unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(unit, unit, unit).map(np.array)
FAST = settings(max_examples=40, deadline=None)


@FAST
@given(x=vec3)
def test_sphere2_round_trips_and_transition(x):
    assume(np.linalg.norm(x) > 0.1)
    x = x / np.linalg.norm(x)
    S2 = manifolds.Sphere(2)
    pn = np.asarray(S2.embedding_to_chart(0, jnp.asarray(x)))
    ps = np.asarray(S2.embedding_to_chart(1, jnp.asarray(x)))
    assume(abs(x[2]) < 0.999)
    np.testing.assert_allclose(S2.chart_to_embedding(0, pn), x, atol=1e-12)
    np.testing.assert_allclose(S2.chart_to_embedding(1, ps), x, atol=1e-12)
    # north = x[:2] / (1 - x3), south = x[:2] / (1 + x3), transition p -> p / |p|^2
    np.testing.assert_allclose(pn, x[:2] / (1 - x[2]), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ps, pn / (pn @ pn), rtol=1e-10, atol=1e-12)
    assert int(S2.choose_chart(jnp.asarray(x))) == (0 if x[2] < 0 else 1)


@FAST
@given(x=vec3, v=vec3)
def test_tangent_maps_are_inverse(x, v):
    assume(np.linalg.norm(x) > 0.1)
    S2 = manifolds.Sphere(2)
    x = x / np.linalg.norm(x)
    v = v - (v @ x) * x
    for c in (0, 1):
        assume(float(S2.chart_margin(c, jnp.asarray(x))) > 0.1)
        p, pd = S2.tangent_to_chart(c, jnp.asarray(x), jnp.asarray(v))
        x2, v2, _ = S2.tangent_to_embedding(c, p, pd)
        np.testing.assert_allclose(x2, x, atol=1e-12)
        np.testing.assert_allclose(v2, v, atol=1e-10 * (1 + np.linalg.norm(v)))


@FAST
@given(t=st.floats(-10, 10))
def test_circle_charts(t):
    C = manifolds.Sphere(1)
    x = jnp.array([np.cos(t), np.sin(t)])
    for c in (0, 1):
        assume(float(C.chart_margin(c, x)) > 0.05)
        p = C.embedding_to_chart(c, x)
        np.testing.assert_allclose(C.chart_to_embedding(c, p), x, atol=1e-12)
    assert -np.pi <= float(C.embedding_to_chart(0, x)[0]) <= np.pi
    assert 0 <= float(C.embedding_to_chart(1, x)[0]) <= 2 * np.pi


@FAST
@given(w=vec3)
def test_so3_exp_log_and_choice(w):
    w = 2.5 * w
    assume(np.linalg.norm(w) < 3.0)
    R = so3_exp(jnp.asarray(w))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(so3_log(R), w, atol=1e-9)
    M = manifolds.SO3()
    c = int(M.choose_chart(R.reshape(9)))
    # the chosen centre is at most 2 pi / 3 away: at least pi / 3 from the chart's singular set
    assert float(M.chart_margin(c, R.reshape(9))) >= np.pi / 3 - 1e-9
    p = M.embedding_to_chart(c, R.reshape(9))
    np.testing.assert_allclose(M.chart_to_embedding(c, p), R.reshape(9), atol=1e-10)


def test_so3_small_angle_derivatives_are_finite():
    J = jax.jacfwd(so3_exp)(jnp.zeros(3))
    assert np.all(np.isfinite(J))
    Jl = jax.jacfwd(so3_log)(jnp.eye(3))
    assert np.all(np.isfinite(Jl))


def test_product_charts_and_names():
    P = manifolds.Product(manifolds.Sphere(2), manifolds.Euclidean(1), manifolds.Sphere(1))
    assert P.dim == 4 and P.embed_dim == 6
    assert P.chart_names[0] == "north*identity*angle"
    assert len(P.chart_names) == 4
    x = jnp.array([0.0, 0.6, -0.8, 2.0, -1.0, 0.0])
    c = int(P.choose_chart(x))
    assert P.chart_names[c] == "north*identity*angle_shifted"
    p = P.embedding_to_chart(c, x)
    np.testing.assert_allclose(P.chart_to_embedding(c, p), x, atol=1e-12)


def test_projection_and_bad_arguments():
    S2 = manifolds.Sphere(2)
    np.testing.assert_allclose(S2.project(jnp.array([0.0, 0.0, 2.0])), [0, 0, 1.0])
    with pytest.raises(DomainError):
        manifolds.Sphere(0)
    with pytest.raises(DomainError):
        manifolds.Euclidean(0)
    with pytest.raises(DomainError):
        S2.chart_index("east")
    assert manifolds.Sphere(2) == manifolds.Sphere(2)  # value equality: shared jit caches


@FAST
@given(x=vec3, v=vec3, n=st.sampled_from([1, 2]))
def test_sphere_project_state_fast_path_equals_the_default(x, v, n):
    """Sphere.project_state (one norm, one dot product) == the base class's composition
    of project, project_tangent, distance_to_manifold and tangent_residual."""
    assume(np.linalg.norm(x[: n + 1]) > 1e-3)
    M = manifolds.Sphere(n)
    x, v = jnp.asarray(x[: n + 1]), jnp.asarray(v[: n + 1])
    fast = M.project_state(x, v)
    default = manifolds.Manifold.project_state(M, x, v)
    for a, b in zip(fast, default, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
