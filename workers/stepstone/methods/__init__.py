"""The continuation methods, by name (any case): GRAD, HYBRID, STOC1/2/3 (the
paper's) and CMA (ours). They see only a `Problem`; see base.py for the
contract they share."""

from __future__ import annotations

from stepstone.errors import InvalidInput
from stepstone.methods.base import Method
from stepstone.methods.cmaes import Cma
from stepstone.methods.gradient import Grad, Hybrid
from stepstone.methods.path import Path, PathPoint
from stepstone.methods.problem import Outcome, Problem
from stepstone.methods.stochastic import Stoc1, Stoc2, Stoc3

METHODS: dict[str, type[Method]] = {m.name: m for m in (Grad, Hybrid, Stoc1, Stoc2, Stoc3, Cma)}
PAPER_METHODS = ("GRAD", "HYBRID", "STOC1", "STOC2", "STOC3")


def get_method(name: str) -> type[Method]:
    method = METHODS.get(str(name).upper())
    if method is None:
        raise InvalidInput(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return method


__all__ = ["METHODS", "PAPER_METHODS", "get_method", "Method", "Outcome", "Path", "PathPoint", "Problem"]
