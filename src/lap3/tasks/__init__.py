"""Task families: one protocol (:mod:`lap3.tasks.base`), one factory (:func:`make_task`).

Families: synthetic functions (appendix D, :mod:`lap3.tasks.synthetic`), navigation
(appendix H.1, :mod:`lap3.tasks.nav`), policy search on navigation (appendix F.4,
:mod:`lap3.tasks.nav_policy`) and MiniGrid (:mod:`lap3.tasks.minigrid`).
"""

from lap3.tasks.base import PlanningTask, Task
from lap3.tasks.registry import available_tasks, make_task, register_task_family, task_family_name

__all__ = ["PlanningTask", "Task", "available_tasks", "make_task", "register_task_family", "task_family_name"]
