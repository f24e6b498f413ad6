"""The catalogue of characters, tasks and methods for the web layer (which must
not import the simulator itself), read from their registries. A job request is
checked by its run spec (stepstone.runspec), not here."""

from __future__ import annotations

import functools

from stepstone import methods
from stepstone.characters import character_names
from stepstone.errors import InvalidInput
from stepstone.tasks import TASK_NAMES, get_task, tasks_for


def tasks_public(character: str = "planar") -> list[dict]:
    return [t.public() for t in tasks_for(check_character(character)).values()]


@functools.cache
def _task_public(name: str, character: str) -> dict:
    return get_task(name, character).public()


def task_public(name: str, character: str = "planar") -> dict:
    """A task's public description for a character (shared: do not modify it)."""
    return _task_public(task_name(name), check_character(character))


def methods_public() -> list[dict]:
    return methods.methods_public()


def task_name(name: str) -> str:
    return get_task(name).name


def characters_public() -> list[dict]:
    from stepstone.characters import get_character

    return [{"name": n, "description": get_character(n).description,
             "torque_limits_nm": get_character(n).torque_limits_nm} for n in character_names()]


def names() -> dict[str, tuple[str, ...]]:
    """The registries' canonical names, for the API's filters: task, method, character."""
    return {"task": TASK_NAMES, "method": tuple(methods.METHODS), "character": tuple(character_names())}


def check_character(name: str) -> str:
    key = str(name).lower()
    if key not in character_names():
        raise InvalidInput(f"unknown character {name!r}; known: {', '.join(character_names())}")
    return key
