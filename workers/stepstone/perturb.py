"""The declared perturbation family: what a robust controller must survive.

Five kinds, each at two magnitudes (`FAMILY`, every range here and measured in
docs/measurements.md#perturbation-family):

* `placement`: the task's obstacle or region moved along x (the step's edge, the
  sill, the box, the incline's foot, the ice's edge), as `Candidate.obstacle_shift_m`;
* `speed`: the start state's velocity scaled, as `Candidate.speed_scale`;
* `push`: a horizontal force on the root's x (the pelvis: the planar root_x slide, the
  3D free joint's x) for a fixed time from the landing of a drawn scored footfall,
  forwards or backwards (written by the kernel's `mjcb_control` into qfrc_applied);
* `friction`: the sliding (and torsional) friction of every surface of the scene
  scaled — the floor, the step, the sill, the incline, the box, and on ICE the ice
  itself, whose friction is gamma: ICE at gamma 0.1 under a friction scale of 0.95
  walks on ice of 0.095;
* `mass`: each of the character's segments (every body with mass) scaled on its own,
  geometry kept (its inertia scales with it).

A magnitude is a band: the size of a change is drawn uniformly in [lo, hi] and its sign
at random (a mass perturbation draws one per segment), so a `large` change is never a
small one. A drawn scenario is one frozen `Perturbation`, carried by
`evaluation.Candidate`; placement and speed go into the scene and the start state as
the candidate's own fields do, friction and mass into the compiled model
(`evaluation.scene_model`, one per distinct scenario), the push into the kernel's
params row. Draws come from numpy generators keyed by (seed, stream, kind, magnitude,
replicate), never from global state, so a scenario does not depend on the batch it
runs in or on the others drawn with it.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import mujoco
import numpy as np

from stepstone.characters import get_character
from stepstone.errors import InvalidInput
from stepstone.tasks import Task

KINDS = ("placement", "speed", "push", "friction", "mass")
MAGNITUDES = ("small", "large")
CELLS: tuple[tuple[str, str], ...] = tuple((k, m) for k in KINDS for m in MAGNITUDES)


@dataclasses.dataclass(frozen=True)
class Band:
    """A change's size, drawn uniformly in [lo, hi]; its sign at random."""

    lo: float
    hi: float
    unit: str

    def public(self) -> dict:
        return {"lo": self.lo, "hi": self.hi, "unit": self.unit}


# The family. placement in m; speed, friction and mass as a fraction of the nominal; push in N.
FAMILY: dict[str, dict[str, Band]] = {
    "placement": {"small": Band(0.0, 0.02, "m"), "large": Band(0.02, 0.04, "m")},
    "speed": {"small": Band(0.0, 0.03, "fraction"), "large": Band(0.03, 0.08, "fraction")},
    "push": {"small": Band(20.0, 40.0, "N"), "large": Band(40.0, 80.0, "N")},
    "friction": {"small": Band(0.0, 0.03, "fraction"), "large": Band(0.03, 0.10, "fraction")},
    "mass": {"small": Band(0.0, 0.05, "fraction"), "large": Band(0.05, 0.10, "fraction")},
}
PUSH_S = {"small": 0.2, "large": 0.2}  # how long a push lasts
PUSH_FOOTFALLS = 6  # a push starts at the landing of scored footfall 0 .. 5 (every task scores >= 8)
_TAG = 14  # in every generator's key: these draws are no other code's


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """One drawn scenario. The fields of the kinds it is not stay at their no-change values.

    `mass_scales` pairs segment names (`segments(character)`) with factors; `push_footfall`
    counts scored footfalls (0 the first); `push_force_n` is signed (+x forward)."""

    kind: str
    magnitude: str
    obstacle_shift_m: float = 0.0
    speed_scale: float = 1.0
    push_footfall: int = -1
    push_force_n: float = 0.0
    push_s: float = 0.0
    friction_scale: float = 1.0
    mass_scales: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidInput(f"unknown perturbation kind {self.kind!r}; known: {', '.join(KINDS)}")
        if self.magnitude not in MAGNITUDES:
            raise InvalidInput(f"unknown magnitude {self.magnitude!r}; known: {', '.join(MAGNITUDES)}")
        numbers = (self.obstacle_shift_m, self.speed_scale, self.push_force_n, self.push_s, self.friction_scale,
                   *(s for _, s in self.mass_scales))
        if not all(math.isfinite(x) for x in numbers):
            raise InvalidInput("a perturbation's values must be finite")
        if self.friction_scale <= 0 or self.speed_scale <= 0 or any(s <= 0 for _, s in self.mass_scales):
            raise InvalidInput("friction, speed and mass scales must be positive")
        if self.push_force_n != 0 and (self.push_footfall < 0 or self.push_s <= 0):
            raise InvalidInput("a push needs a footfall (>= 0) and a duration (> 0)")

    @property
    def model_key(self) -> tuple:
        """What changes the compiled model: () when nothing does."""
        masses = tuple((n, s) for n, s in self.mass_scales if s != 1.0)
        return () if self.friction_scale == 1.0 and not masses else (self.friction_scale, masses)

    @property
    def pushes(self) -> bool:
        return self.push_force_n != 0.0

    def public(self) -> dict:
        """Its kind, magnitude and the values that differ from no change."""
        out: dict = {"kind": self.kind, "magnitude": self.magnitude}
        if self.obstacle_shift_m != 0.0:
            out["obstacle_shift_m"] = self.obstacle_shift_m
        if self.speed_scale != 1.0:
            out["speed_scale"] = self.speed_scale
        if self.pushes:
            out.update(push_footfall=self.push_footfall, push_force_n=self.push_force_n, push_s=self.push_s)
        if self.friction_scale != 1.0:
            out["friction_scale"] = self.friction_scale
        if self.mass_scales:
            out["mass_scales"] = dict(self.mass_scales)
        return out


@functools.cache
def character_bodies(character_name: str) -> tuple[str, ...]:
    """The bodies of a character (everything a scene adds is not one of them)."""
    spec = get_character(character_name).make_spec()
    return tuple(b.name for b in spec.bodies if b.name != "world")


@functools.cache
def segments(character_name: str) -> tuple[str, ...]:
    """The character's bodies that carry mass, in its model's order: what `mass` scales."""
    spec = get_character(character_name).make_spec()
    return tuple(b.name for b in spec.bodies if b.name != "world"
                 and any((g.mass > 0) if math.isfinite(g.mass) else (g.density > 0) for g in b.geoms))


def apply_to_spec(spec: mujoco.MjSpec, character_name: str, friction_scale: float = 1.0,
                  mass_scales: tuple[tuple[str, float], ...] = ()) -> None:
    """Scale a scene's friction (every geom that is not the character's: sliding and torsional,
    rolling kept) and the character's segment masses (every geom of the segment: its mass, or
    its density where the mass comes from one), in place, before it is compiled."""
    mine = set(character_bodies(character_name))
    scales = dict(mass_scales)
    unknown = set(scales) - set(segments(character_name))
    if unknown:
        raise InvalidInput(f"not segments of the {character_name} character: {', '.join(sorted(unknown))}")
    for geom in spec.geoms:
        body = geom.parent.name
        if body not in mine:
            if friction_scale != 1.0:
                mu = np.array(geom.friction, dtype=float)
                mu[:2] *= friction_scale
                geom.friction = mu
        elif body in scales and scales[body] != 1.0:
            if math.isfinite(geom.mass):
                geom.mass = geom.mass * scales[body]
            else:
                geom.density = geom.density * scales[body]


def _signed(rng: np.random.Generator, band: Band) -> float:
    size = float(rng.uniform(band.lo, band.hi))
    return size if rng.random() < 0.5 else -size


def draw(task: Task, kind: str, magnitude: str, *, seed: int = 0, stream: int = 0,
         replicate: int = 0) -> Perturbation:
    """One scenario of `kind` at `magnitude`, from its own generator: the same (seed, stream,
    kind, magnitude, replicate) always gives the same scenario."""
    if kind not in KINDS or magnitude not in MAGNITUDES:
        Perturbation(kind, magnitude)  # raises, naming what is wrong
    band = FAMILY[kind][magnitude]
    rng = np.random.default_rng([int(seed), _TAG, int(stream), KINDS.index(kind), MAGNITUDES.index(magnitude),
                                 int(replicate)])
    if kind == "placement":
        return Perturbation(kind, magnitude, obstacle_shift_m=_signed(rng, band))
    if kind == "speed":
        return Perturbation(kind, magnitude, speed_scale=1.0 + _signed(rng, band))
    if kind == "push":
        footfall = int(rng.integers(0, min(PUSH_FOOTFALLS, task.n_task)))
        return Perturbation(kind, magnitude, push_footfall=footfall, push_force_n=_signed(rng, band),
                            push_s=PUSH_S[magnitude])
    if kind == "friction":
        return Perturbation(kind, magnitude, friction_scale=1.0 + _signed(rng, band))
    return Perturbation(kind, magnitude, mass_scales=tuple(
        (name, 1.0 + _signed(rng, band)) for name in segments(task.character)))


def scenarios(task: Task, n: int, *, seed: int = 0, stream: int = 0) -> list[Perturbation]:
    """n scenarios spread evenly over every kind and magnitude: scenario i is of cell
    i % len(CELLS) (CELLS in order), its replicate i // len(CELLS)."""
    if n < 0:
        raise InvalidInput(f"the number of scenarios must be >= 0, got {n}")
    out = []
    for i in range(int(n)):
        kind, magnitude = CELLS[i % len(CELLS)]
        out.append(draw(task, kind, magnitude, seed=seed, stream=stream, replicate=i // len(CELLS)))
    return out


def describe() -> str:
    """The family in one line: each kind's small and large band."""
    def band(k, m):
        b = FAMILY[k][m]
        scale, unit = {"m": (100, " cm"), "fraction": (100, " %"), "N": (1, " N")}[b.unit]
        return f"{b.lo * scale:g}-{b.hi * scale:g}{unit}"

    lasts = "/".join(dict.fromkeys(f"{PUSH_S[m]:g}" for m in MAGNITUDES))
    extra = {"push": f" for {lasts} s from a scored footfall",
             "mass": " per segment", "friction": " (ICE's ice too)"}
    return "; ".join(f"{k} {band(k, 'small')} / {band(k, 'large')}{extra.get(k, '')}" for k in KINDS)


def public() -> dict:
    """The family, as the report and `stepstone robustness --json` show it."""
    return {"kinds": {k: {m: {**FAMILY[k][m].public(), **({"push_s": PUSH_S[m]} if k == "push" else {})}
                          for m in MAGNITUDES} for k in KINDS},
            "push_footfalls": PUSH_FOOTFALLS}
