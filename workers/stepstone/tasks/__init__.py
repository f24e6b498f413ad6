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


def document_character(doc: dict) -> str | None:
    """The character a path document names (at its top, or in its spec); None if it names none."""
    return doc.get("character") or (doc.get("spec") or {}).get("character")


def check_path_model(doc: dict) -> None:
    """A path is only as good as the model it was adapted on: a path document that names its model
    (`physics`, written since the 3D tasks got their lighter one) is refused for a task that now
    runs another, since its controllers were tuned there and need not do the task here. A
    document without it was written before documents carried their model and passes. (Read a
    document for use with `continuation.read_path`, which applies this.)"""
    from stepstone.tasks.base import Physics

    stored = doc.get("physics")
    if stored is None:
        return
    character = document_character(doc) or "planar"
    try:
        then = Physics(**stored)
    except TypeError:
        raise InvalidInput(f"malformed path file: physics {stored!r} is not a model's settings") from None
    now = get_task(str(doc.get("task")), character).physics
    if then != now:
        def named(p: Physics) -> str:
            return "the character's own model" if p == Physics() else f"a model with {p}"
        raise InvalidInput(f"this {doc['task']} path of the {character} character was adapted on {named(then)}, but "
                           f"the task now runs {named(now)}: its controllers were tuned for the other model and need "
                           "not do the task on this one; run the job again")


TASKS: dict[str, Task] = tasks_for("planar")  # the planar character's, the default


__all__ = ["TASKS", "TASK_NAMES", "check_path_model", "document_character", "get_task", "tasks_for", "InvalidInput",
           "Layout", "Parameter", "Task"]
