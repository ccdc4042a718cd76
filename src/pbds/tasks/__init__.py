"""Tasks and their components (the names of ``pbds.tasks.components`` and
``pbds.tasks.task``, re-exported from their modules' ``__all__``)."""

from pbds.tasks import components, task
from pbds.tasks.components import *  # noqa: F403
from pbds.tasks.task import *  # noqa: F403

__all__ = [*components.__all__, *task.__all__]
