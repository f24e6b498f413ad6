"""Solution paths: the points a continuation run visits, as versioned JSON, and
the controller for any gamma on the path by linear interpolation."""

from __future__ import annotations

import dataclasses
import enum
import typing

import numpy as np

from stepstone.errors import InvalidInput

# path/2: every point was scored under the task-completion rules (stepstone.completion);
# a path/1 file's points were scored under the old success test, which let controllers
# step in place, stand on the sill or brace on the step, so it is refused, never re-scored.
SCHEMA = "stepstone.path/2"
OLD_SCHEMAS = {"stepstone.path/1": "its points were scored under the old success test, before the task-completion "
                                   "rules (onto the step, beyond the sill, up the hill, honest joint torques); "
                                   "run the job again to get a stepstone.path/2 path"}


class PointKind(enum.StrEnum):
    """How a path point was reached (the figures' markers)."""

    START = "start"
    ADVANCE = "advance"
    REFINEMENT = "refinement"
    STOCHASTIC_FALLBACK = "stochastic fallback"
    GRADIENT_FAILURE = "gradient failure"


class StopReason(enum.StrEnum):
    """Why a run stopped; the text is the value (what the API, the CLI and the path say)."""

    REACHED = "reached target"
    BUDGET = "budget spent"
    STALLED = "stalled"
    FAILED = "failed"
    CANCELLED = "cancelled"


KINDS = tuple(PointKind)
STOP_REASONS = tuple(StopReason)


@dataclasses.dataclass(frozen=True)
class PathPoint:
    """One point of a solution path: the one definition of a point. Storage's columns, the
    API's point schema, the stored records and the path document's points all follow these
    fields (a new field here, its value in `Method.accept` and a migration is all it takes)."""

    gamma: float
    theta: dict[str, float]  # by parameter name, in the task's order
    f: float  # without the c_gamma term
    terms: dict[str, float]
    evaluations: int  # the method's count when the point was reached
    simulations: int  # simulations run so far, speculative ones included
    wall_s: float
    kind: str  # a PointKind

    def to_json(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(PathPoint)}

    @classmethod
    def from_json(cls, obj: dict, names: typing.Sequence[str] | None = None) -> PathPoint:
        """From a path document's (or a checkpoint's) point; `names` orders theta (and
        reads the list form older checkpoints stored)."""
        theta = obj["theta"]
        if isinstance(theta, dict):
            theta = {n: float(theta[n]) for n in (names if names is not None else theta)}
        else:
            theta = {n: float(v) for n, v in zip(names, theta, strict=True)}
        return cls(gamma=float(obj["gamma"]), theta=theta, f=float(obj["f"]), terms=dict(obj.get("terms", {})),
                   evaluations=int(obj["evaluations"]), simulations=int(obj.get("simulations", 0)),
                   wall_s=float(obj.get("wall_s", 0.0)), kind=str(obj["kind"]))

    def vector(self, names: typing.Sequence[str]) -> np.ndarray:
        return np.array([self.theta[n] for n in names], dtype=float)

    def same_as(self, other: PathPoint) -> bool:
        """Equal in everything but how it was run: wall time and speculative simulations."""
        def key(p):
            return dataclasses.replace(p, wall_s=0.0, simulations=0)
        return key(self) == key(other)


def point_fields() -> dict[str, type]:
    """A point's fields and their Python types, for the schemas and columns that follow it."""
    return typing.get_type_hints(PathPoint)


@dataclasses.dataclass
class Path:
    task: str
    method: str
    parameter_names: tuple[str, ...]
    theta0: tuple[float, ...]
    points: list[PathPoint]
    events: list[dict]  # markers: {"kind", "gamma", "evaluations"}
    evaluations: int
    simulations: int
    stop_reason: str | None
    meta: dict = dataclasses.field(default_factory=dict)  # units, settings, versions

    @property
    def gamma_reached(self) -> float:
        return self.points[-1].gamma

    def theta_at(self, gamma: float) -> np.ndarray:
        """theta(gamma), linear between the neighbouring path points."""
        gammas = np.array([p.gamma for p in self.points])
        lo, hi = min(gammas), max(gammas)
        if not np.isfinite(gamma) or not lo - 1e-12 <= gamma <= hi + 1e-12:
            raise InvalidInput(f"gamma {gamma} is outside the path, which covers [{lo:g}, {hi:g}]")
        order = np.argsort(gammas, kind="stable")
        g, thetas = gammas[order], np.array([self.points[i].vector(self.parameter_names) for i in order])
        j = int(np.searchsorted(g, gamma, side="right"))
        if j == 0:
            return thetas[0].copy()
        if j >= len(g):
            return thetas[-1].copy()
        g0, g1 = g[j - 1], g[j]
        if g1 == g0:
            return thetas[j].copy()
        w = (gamma - g0) / (g1 - g0)
        return (1 - w) * thetas[j - 1] + w * thetas[j]

    def to_json(self) -> dict:
        return {
            "schema": SCHEMA, "task": self.task, "method": self.method,
            "parameters": self.meta.get("parameters", [{"name": n} for n in self.parameter_names]),
            "theta0": dict(zip(self.parameter_names, self.theta0, strict=True)),
            "points": [p.to_json() for p in self.points],
            "events": self.events, "evaluations": self.evaluations, "simulations": self.simulations,
            "stop_reason": self.stop_reason,
            "gamma_reached": self.gamma_reached if self.points else None,
            **{k: v for k, v in self.meta.items() if k != "parameters"},
        }

    @classmethod
    def from_json(cls, obj: dict) -> Path:
        if obj.get("schema") in OLD_SCHEMAS:
            raise InvalidInput(f"this is a {obj['schema']} file, which Stepstone no longer reads: "
                               f"{OLD_SCHEMAS[obj['schema']]}")
        if obj.get("schema") != SCHEMA:
            raise InvalidInput(f"not a Stepstone path (schema {obj.get('schema')!r}, expected {SCHEMA!r})")
        try:
            names = tuple(p["name"] for p in obj["parameters"])
            meta = {k: v for k, v in obj.items() if k not in (
                "schema", "task", "method", "theta0", "points", "events", "evaluations", "simulations",
                "stop_reason", "gamma_reached")}
            return cls(task=obj["task"], method=obj["method"], parameter_names=names,
                       theta0=tuple(float(obj["theta0"][n]) for n in names),
                       points=[PathPoint.from_json(p, names) for p in obj["points"]],
                       events=list(obj.get("events", [])), evaluations=int(obj["evaluations"]),
                       simulations=int(obj.get("simulations", 0)), stop_reason=obj.get("stop_reason"),
                       meta=meta)
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidInput(f"malformed path file: {err}") from None
