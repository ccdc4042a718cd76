"""pbds: composable geometric motion policies with Pullback Bundle Dynamical Systems."""

from __future__ import annotations

import jax as _jax

_jax.config.update("jax_enable_x64", True)
# Synchronous CPU dispatch: a policy call is a few microseconds of work, and asynchronous
# dispatch roughly triples its latency on these machines (measured in docs/BENCHMARKS.md).
_jax.config.update("jax_cpu_enable_async_dispatch", False)

from pbds import baselines, errors, manifolds, maps, robots, tasks  # noqa: E402
from pbds.errors import *  # noqa: E402, F403
from pbds.policy import Node, Policy, TaskTree  # noqa: E402
from pbds.rollout import Trajectory, barrier_distances, rollout, rollout_batch, rollout_policies  # noqa: E402

__version__ = "0.1.0"

_SUBMODULES = (
    "batch",
    "bench",
    "compile",
    "energy",
    "files",
    "fold",
    "geometry",
    "paper",
    "plan",
    "realtime",
    "safe",
    "scenes",
    "sim",
    "tangent",
    "tree",
    "viz",
)
"""Subpackages imported on first use (``pbds.scenes``, ``pbds.safe``, ...): the optional
ones (``sim``: MuJoCo, ``viz``: matplotlib) cost nothing until used."""


def __getattr__(name: str):
    if name in _SUBMODULES:
        import importlib

        return importlib.import_module(f"pbds.{name}")
    raise AttributeError(f"module 'pbds' has no attribute {name!r}")


__all__ = [
    *errors.__all__,
    "Node",
    "Policy",
    "TaskTree",
    "Trajectory",
    "__version__",
    "barrier_distances",
    "baselines",
    "manifolds",
    "maps",
    "robots",
    "rollout",
    "rollout_batch",
    "rollout_policies",
    "tasks",
]
