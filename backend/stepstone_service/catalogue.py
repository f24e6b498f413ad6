"""The catalogue of tasks and methods, and the checks a job request must pass,
for the web layer (which must not import the simulator itself)."""

from __future__ import annotations

import functools
import math

from stepstone.characters import character_names
from stepstone.errors import InvalidInput
from stepstone.methods import METHODS, PAPER_METHODS
from stepstone.tasks import get_task, tasks_for

METHOD_NOTES = {
    "GRAD": "fixed advance, then centred finite-difference gradient descent with a line search",
    "HYBRID": "linear predictor, largest failure-free advance in [0.2, 2] delta_gamma, then GRAD's descent; "
              "stochastic fallback when every advance fails",
    "STOC1": "greedy windowed stochastic search rewarding the advance with c_gamma = c0",
    "STOC2": "as STOC1 with c_gamma = 10 c0",
    "STOC3": "as STOC1 with c_gamma = 100 c0",
    "CMA": "beyond the paper: adaptive advance, CMA-ES on theta at each gamma",
}


def tasks_public(character: str = "planar") -> list[dict]:
    return [t.public() for t in tasks_for(check_character(character)).values()]


@functools.cache
def _task_public(name: str, character: str) -> dict:
    return get_task(name, character).public()


def task_public(name: str, character: str = "planar") -> dict:
    """A task's public description for a character (shared: do not modify it)."""
    return _task_public(task_name(name), check_character(character))


def methods_public() -> list[dict]:
    return [{"name": n, "paper": n in PAPER_METHODS, "description": METHOD_NOTES[n]} for n in METHODS]


def task_name(name: str) -> str:
    return get_task(name).name


def method_name(name: str) -> str:
    key = str(name).upper()
    if key not in METHODS:
        raise InvalidInput(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return key


def characters_public() -> list[dict]:
    from stepstone.characters import get_character

    return [{"name": n, "description": get_character(n).description,
             "torque_limits_nm": get_character(n).torque_limits_nm} for n in character_names()]


def check_character(name: str) -> str:
    key = str(name).lower()
    if key not in character_names():
        raise InvalidInput(f"unknown character {name!r}; known: {', '.join(character_names())}")
    return key


def check_options(task: str, options: dict, character: str = "planar") -> list[tuple[str, str]]:
    """Problems with a job's options for its task, as (field, reason) pairs."""
    t = get_task(task, character)
    errors: list[tuple[str, str]] = []
    lo, hi = sorted((t.gamma0, t.gamma_limit))
    dg = options.get("delta_gamma")
    if dg is not None:
        if dg == 0 or math.copysign(1, dg) != math.copysign(1, t.delta_gamma):
            errors.append(("delta_gamma", f"must be nonzero with the sign of {t.name}'s ({t.delta_gamma:g})"))
        elif abs(dg) > hi - lo:
            errors.append(("delta_gamma", f"is larger than {t.name}'s whole range [{lo:g}, {hi:g}]"))
    for field in ("gamma_target", "compare_gamma"):
        g = options.get(field)
        if g is not None:
            if not lo <= g <= hi:
                errors.append((field, f"must lie in {t.name}'s range [{lo:g}, {hi:g}] {t.gamma_unit}"))
            elif t.advance(g) <= 0:
                errors.append((field, f"must lie beyond gamma0 = {t.gamma0:g}"))
    return errors
