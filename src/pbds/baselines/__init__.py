"""Baselines PBDS is compared against: RMPflow (GDS/RMP) and an artificial potential field.

- ``RMPflow(manifold, tasks)``: Cheng et al.'s GDS/RMP combination built from the same
  ``pbds.tasks.Task`` objects as a ``pbds.Policy`` (see ``pbds.baselines.rmpflow``).
- ``APF(goal, obstacles, ...)``: Khatib's attractive potential with FIRAS repulsion and viscous
  damping on R^n (see ``pbds.baselines.apf``).
- ``consistency(framework)``: the geometric consistency test of Fig. 5a/b;
  ``pbds.baselines.figures`` draws it.

All have the ``Policy`` interface used by ``pbds.rollout``: ``manifold``,
``chart_acceleration(chart, q, qd) -> (qdd, rcond)``, ``acceleration(x, v)``.
"""

from pbds.baselines.apf import APF
from pbds.baselines.geometric import CHART_SCHEMES, consistency, fig5_start, fig5_tasks
from pbds.baselines.rmpflow import GDSMetric, RMPflow, gds_rmp

__all__ = [
    "APF",
    "CHART_SCHEMES",
    "GDSMetric",
    "RMPflow",
    "consistency",
    "fig5_start",
    "fig5_tasks",
    "gds_rmp",
]
