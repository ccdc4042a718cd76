"""The MotionBenchMaker runner's plan-guided controller (``pbds bench mbm --plan``).

``PlanController(robot)`` is :class:`pbds.bench.mbm.reach_controller.ReachSceneController`'s
policy (one :func:`pbds.scenes.reach` policy of the benchmark's capacity, the fingers allowed
on the grasped object) executed by :class:`pbds.plan.track.PlanGuided`: an OMPL LBKPIECE1
plan in the scene's own sphere model, the reach policy's joint goal a carrot along it, all
constraint tasks active, replanning on a stall. Its rollouts carry ``info`` (planning time,
replans, plan and executed path lengths) that the runner adds to each record.
``PlanController(robot, framework="rmpflow")`` (``rmpflow-plan``) is the baseline: RMPflow
resolving the same tasks (without the hardware-limit tasks, whose vector weights RMPflow
cannot fold into its metrics), guided by the same plans (the planner is seeded once per process,
so the two controllers' plans are the same planner's, not identical paths).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pbds.bench.mbm.controllers import Rollout
from pbds.bench.mbm.reach_controller import ReachSceneController
from pbds.errors import ConstraintViolationError, IllPosedPolicyError, NonFiniteError
from pbds.plan.planner import PlannerSettings, require_ompl
from pbds.plan.track import PlanGuided, TrackSettings
from pbds.scenes.reach_tasks import ReachDesign
from pbds.world import World

__all__ = ["PlanController"]


class PlanController(ReachSceneController):
    """The runner's controller protocol on :class:`pbds.plan.track.PlanGuided`."""

    name = "pbds-plan"

    def __init__(
        self,
        robot: Any,
        planner: PlannerSettings | None = None,
        settings: TrackSettings | None = None,
        framework: str = "pbds",
    ) -> None:
        require_ompl()
        # RMPflow folds a task's weight into its metric (scalar weights only), so the
        # rmpflow-plan baseline runs the reach policy without the hardware-limit tasks
        super().__init__(robot, None if framework == "pbds" else ReachDesign(hardware_limits=False))
        self.guided = PlanGuided(self.policy, planner, settings, framework)
        self.name = "pbds-plan" if framework == "pbds" else f"{framework}-plan"

    def compile(self, duration: float, dt: float) -> float:
        """Compile the chunk program and the validity checks (empty world, a short plan)."""
        first = self.rollout(self._mid, None, self._mid + 0.1, 2 * self.guided.settings.chunk, dt)
        again = self.rollout(self._mid, None, self._mid + 0.1, 2 * self.guided.settings.chunk, dt)
        return max(first.seconds + first.info["planning_s"] - again.seconds, 0.0)

    def run_from_rest(
        self, q0: np.ndarray, world: World, q_goal: np.ndarray, duration: float, dt: float
    ) -> Rollout:
        """The plan-guided execution from rest at ``q0`` (the base class's ``rollout`` gives
        the scene as a World and the goal clipped to the joint limits)."""
        z = np.zeros_like(q0)
        try:
            ex = self.guided.execute(q0, world, q_goal, duration, dt)
        except ConstraintViolationError as e:
            return Rollout(np.zeros(1), q0[None], z[None], "start_refused", str(e))
        except (NonFiniteError, IllPosedPolicyError) as e:  # pragma: no cover (defensive)
            status = "ill_posed" if isinstance(e, IllPosedPolicyError) else "diverged"
            return Rollout(np.zeros(1), q0[None], z[None], status, str(e))
        first = ex.plans[0]
        info = {
            "planning_s": ex.planning_s,
            "first_plan_s": first.seconds,
            "plan_status": first.status,
            "plans": len(ex.plans),
            "replans": ex.replans,
            "plan_length": first.length,
            "path_length": ex.path_length,
            "plan_checks": int(sum(p.checks for p in ex.plans)),
        }
        return Rollout(ex.t, ex.q, ex.qd, ex.status, ex.message, ex.seconds, info)
