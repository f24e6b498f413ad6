"""The five tasks of the paper, by name (any case), for each character."""

from __future__ import annotations

import functools

from stepstone.tasks import hill, ice, obstacles, push
from stepstone.tasks.base import InvalidInput, Layout, Parameter, Task

_MAKERS = {"STEPUP": obstacles.stepup, "STEPOVER": obstacles.stepover, "PUSH": push.make,
           "HILL": hill.make, "ICE": ice.make}
TASK_NAMES: tuple[str, ...] = tuple(_MAKERS)


@functools.cache
def _task(name: str, character: str) -> Task:
    return _MAKERS[name](character)


def get_task(name: str, character: str = "planar") -> Task:
    """The task `name` with the parameter set of `character`'s controller."""
    from stepstone.characters import get_character

    key = str(name).upper()
    if key not in _MAKERS:
        raise InvalidInput(f"unknown task {name!r}; known: {', '.join(TASK_NAMES)}")
    return _task(key, get_character(character).name)


def tasks_for(character: str = "planar") -> dict[str, Task]:
    return {name: get_task(name, character) for name in TASK_NAMES}


TASKS: dict[str, Task] = tasks_for("planar")  # the planar character's, the default


__all__ = ["TASKS", "TASK_NAMES", "get_task", "tasks_for", "InvalidInput", "Layout", "Parameter", "Task"]
