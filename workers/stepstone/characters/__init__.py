"""Characters, by name. Each bundles a model, its SIMBICON controller kernel and
the field names of its state-machine table; nothing above the simulation layer
depends on which one runs."""

from __future__ import annotations

from stepstone.characters.base import Character
from stepstone.characters.registry import character_names, get_character

__all__ = ["Character", "get_character", "character_names"]
