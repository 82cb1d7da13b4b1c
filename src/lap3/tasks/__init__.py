"""Task families (SPEC section 2). Synthetic functions live in :mod:`lap3.tasks.synthetic`."""

from lap3.tasks.synthetic import SyntheticTask, available_tasks, get_task

__all__ = ["SyntheticTask", "available_tasks", "get_task"]
