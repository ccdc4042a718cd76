"""Global plans for reaching scenes, executed by the reactive policy (``pbds.plan``).

- :mod:`pbds.plan.validity`: state and segment validity from the scene's own collision model
  (the barrier tasks' values of a ``pbds.scenes.reach`` policy), batched, on the host
  (:mod:`pbds.plan.host`) or compiled;
- :mod:`pbds.plan.relief`: the world objects a required configuration contradicts in the
  conservative sphere model, shrunk (optional);
- :mod:`pbds.plan.planner`: LBKPIECE1 (or any OMPL planner) in joint space (the optional extra
  ``pip install 'pbds[plan]'``; imported only when a plan is made), simplified by OMPL;
- :mod:`pbds.plan.path`: a piecewise-linear joint path by arc length, projection and carrot;
- :mod:`pbds.plan.track`: the plan-guided policy: the reach policy's joint goal becomes a
  carrot along the path (a runtime input: no recompiles), all constraint tasks active,
  replanning when progress stalls or the world invalidates the path.
"""
