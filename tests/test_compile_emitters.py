"""The tests compile with XLA's loop emitters (tests/conftest.py, for the suite's time); the
library's single-state calls default to XLA's fusion emitters. Both must give the same
accelerations: checked here on a sphere policy (charts chosen at run time), the planar
obstacle policy and a Panda policy with collision families and joint limits."""

import numpy as np
import pytest

from pbds.bench import perf
from pbds.compile import CPU_COMPILE_OPTIONS, jit

READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
POLICIES = {
    "sphere": perf._sphere_policy,
    "planar": perf._planar_policy,
    "panda": perf.panda_small_policy,
}


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_fusion_and_loop_emitters_agree(name):
    policy = POLICIES[name]()
    M = policy.manifold
    rng = np.random.default_rng(3)
    # Panda: near its ready pose (clear of the obstacles and the joint limits)
    x0 = READY if name == "panda" else 0.2
    x = np.asarray(M.project(rng.normal(size=M.embed_dim) * 0.1 + x0))
    v = np.asarray(M.project_tangent(x, rng.normal(size=M.embed_dim) * 0.2))
    out = {}
    for emitters in (True, False):
        opts = {**CPU_COMPILE_OPTIONS, "xla_cpu_use_fusion_emitters": emitters}
        call = jit(lambda x, v: policy.embedding_acceleration(x, v, None)[0], options=opts)
        out[emitters] = np.asarray(call(x, v))
    assert np.all(np.isfinite(out[True]))
    assert np.linalg.norm(out[True]) > 1e-3  # a policy that does something at this state
    np.testing.assert_allclose(out[True], out[False], rtol=1e-12, atol=1e-12)
    # and the library's default call is one of the two
    np.testing.assert_allclose(policy.acceleration(x, v), out[True], rtol=1e-12, atol=1e-12)
