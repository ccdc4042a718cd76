"""Benchmarks that measure the paper's claims (``pbds bench ...``).

- ``pbds.bench.scenes2d``: seeded planar scenes among circles and classic potential-field traps.
- ``pbds.bench.minima``: the local-minima benchmark, PBDS vs APF vs RMPflow
  (``minima.run(n_scenes, seed, out_dir)``, ``minima.format_table(result)``).

Submodules are imported on use, so ``import pbds.bench`` stays cheap.
"""

__all__ = ["minima", "scenes2d"]
