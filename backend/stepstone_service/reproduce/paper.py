"""What the paper reports (SPEC §5): the one table of its results per task and method, and
the γ landmarks its figures name. A task the table does not know (a newly registered
one) reads "—" for the paper's result and is timed to its own target."""

from __future__ import annotations

from stepstone.methods import PAPER_METHODS
from stepstone.tasks import get_task

# per task: the paper's result for each of its methods, and the γ values its figures mark
PAPER = {
    "STEPUP": {"results": {"GRAD": "fails above 0.11 m", "HYBRID": "0.65 m; slower than STOC2/3, best quality",
                           "STOC1": "0.27 m, crawls", "STOC2": "0.65 m", "STOC3": "0.65 m, like STOC2"},
               "landmarks": (0.11, 0.27, 0.48, 0.65)},
    "STEPOVER": {"results": {"GRAD": "≤ 0.07 m", "HYBRID": "0.55 m", "STOC1": "stalls at 0.14 m", "STOC2": "0.55 m",
                             "STOC3": "0.55 m"},
                 "landmarks": (0.07, 0.14, 0.35, 0.55)},
    "PUSH": {"results": {"GRAD": "succeeds", "HYBRID": "succeeds, best quality", "STOC1": "stuck early",
                         "STOC2": "succeeds, quality ≈ HYBRID", "STOC3": "fastest, worst quality"},
             "landmarks": (9.0, 18.0, 28.0)},
    "HILL": {"results": {"GRAD": "fails after 22°", "HYBRID": "≥ 30°", "STOC1": "stalls at 26°", "STOC2": "≥ 30°",
                         "STOC3": "≥ 30°"},
             "landmarks": (12.0, 22.0, 26.0, 30.0)},
    "ICE": {"results": {"GRAD": "(not reported)", "HYBRID": "µ 0.08, best, 10× slower", "STOC1": "(not reported)",
                        "STOC2": "µ 0.08", "STOC3": "µ 0.08, worst quality"},
            "landmarks": (0.15, 0.12, 0.08)},
}
TARGET_METHODS = ("HYBRID", "STOC2", "STOC3")  # the paper's: these reach every target
UNKNOWN = "—"


def paper_result(task: str, method: str) -> str:
    """The paper's result for `method` on `task`; a method beyond the paper says so."""
    if method not in PAPER_METHODS:
        return "(beyond the paper)"
    return PAPER.get(task, {}).get("results", {}).get(method, UNKNOWN)


def landmarks(task: str, character: str = "planar") -> tuple[float, ...]:
    """The γ values at which the evaluations spent are reported: the paper's, else the task's target."""
    known = PAPER.get(task, {}).get("landmarks")
    return tuple(known) if known else (get_task(task, character).gamma_target,)
