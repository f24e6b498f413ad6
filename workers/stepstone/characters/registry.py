"""The characters by name: the one place that knows every character module."""

from __future__ import annotations

import functools
from collections.abc import Callable

from stepstone.characters import planar_simbicon, simbicon3d
from stepstone.characters.base import Character
from stepstone.errors import InvalidInput

_REGISTRY: dict[str, Callable[[], Character]] = {"planar": planar_simbicon.character, "3d": simbicon3d.character}


def character_names() -> list[str]:
    return list(_REGISTRY)


@functools.cache
def get_character(name: str = "planar") -> Character:
    key = name.lower()
    if key not in _REGISTRY:
        raise InvalidInput(f"unknown character {name!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[key]()
