"""The five tasks of the paper, by name (any case)."""

from __future__ import annotations

from stepstone.tasks.base import InvalidInput, Layout, Parameter, Task
from stepstone.tasks.hill import HILL
from stepstone.tasks.ice import ICE
from stepstone.tasks.obstacles import STEPOVER, STEPUP
from stepstone.tasks.push import PUSH

TASKS: dict[str, Task] = {t.name: t for t in (STEPUP, STEPOVER, PUSH, HILL, ICE)}


def get_task(name: str) -> Task:
    task = TASKS.get(str(name).upper())
    if task is None:
        raise InvalidInput(f"unknown task {name!r}; known: {', '.join(TASKS)}")
    return task


__all__ = ["TASKS", "get_task", "InvalidInput", "Layout", "Parameter", "Task"]
