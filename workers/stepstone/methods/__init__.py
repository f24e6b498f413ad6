"""The continuation methods, by name (any case): GRAD, HYBRID, STOC1/2/3 (the
paper's) and CMA (ours). They see only a `Problem`; see base.py for the
contract they share.

The registry: a method is a `Method` subclass in its own module (its name,
description, paper flag and dashboard colour are class attributes) plus its
entry in `_REGISTERED`. The catalogue, the API's schemas, the dashboard (via
`GET /api/methods`) and the reproduction read `METHODS` in this order."""

from __future__ import annotations

from stepstone.errors import InvalidInput
from stepstone.methods.base import Method, MethodState
from stepstone.methods.cmaes import Cma
from stepstone.methods.gradient import Grad, Hybrid
from stepstone.methods.path import Path, PathPoint, PointKind, StopReason
from stepstone.methods.problem import Outcome, Problem
from stepstone.methods.stochastic import Stoc1, Stoc2, Stoc3

_REGISTERED = (Grad, Hybrid, Stoc1, Stoc2, Stoc3, Cma)
METHODS: dict[str, type[Method]] = {m.name: m for m in _REGISTERED}
PAPER_METHODS = tuple(n for n, m in METHODS.items() if m.paper)


def get_method(name: str) -> type[Method]:
    method = METHODS.get(str(name).upper())
    if method is None:
        raise InvalidInput(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return method


def methods_public() -> list[dict]:
    """The registry as the catalogue shows it, in order."""
    return [{"name": n, "paper": m.paper, "description": m.description, "colour": m.colour}
            for n, m in METHODS.items()]


__all__ = ["METHODS", "PAPER_METHODS", "get_method", "methods_public", "Method", "MethodState", "Outcome", "Path",
           "PathPoint", "PointKind", "Problem", "StopReason"]
