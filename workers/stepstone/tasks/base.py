"""A task: a scene for any gamma, the modifiable parameters, and a style term.

A task is data plus three small functions: `build_scene(spec, gamma, layout)`
adds terrain and props to the character's spec, `scene_row(gamma, layout)`
gives the controller its per-simulation scene inputs, and `style(records, k0,
gamma)` turns one episode's step records into the named terms of g (SPEC §3).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import mujoco
import numpy as np

from stepstone.characters import kernel as kn
from stepstone.completion import Goal
from stepstone.errors import InvalidInput


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One modifiable controller parameter: a field of some FSM states."""

    name: str
    field: str  # FSM table field (the character's fields)
    states: tuple[int, ...]  # the states it sets (two for a symmetric parameter)
    unit: str
    nominal: float
    lower: float
    upper: float
    window: float  # STOC's half-width, delta-theta

    def public(self) -> dict:
        return {"name": self.name, "field": self.field, "states": list(self.states),
                "unit": self.unit, "nominal": self.nominal, "lower": self.lower,
                "upper": self.upper, "window": self.window}


AXIS_ACTS_ON = ("placement", "friction", "backpack")


@dataclasses.dataclass(frozen=True)
class Axis:
    """A second continuation parameter of a task (multidimensional continuation, stepstone.region):
    what it changes in the scene, where it starts, its step and how far it may go. `placement`
    moves the task's obstacle along x (metres; STEPUP: the step edge's distance from the footfall
    that invokes the controller), `friction` sets every scene surface's sliding friction
    coefficient (the floor's is gait.FLOOR_FRICTION at value0), `backpack` straps a load of that
    many kg to the torso's back (`evaluation.add_backpack`; none at 0)."""

    name: str
    title: str
    unit: str
    acts_on: str  # one of AXIS_ACTS_ON
    value0: float  # where the task's own continuation runs (theta0 does the task there)
    delta: float  # continuation step along the axis (positive; a rib runs either way)
    lower: float
    upper: float
    c0: float  # STOC's reward per unit of the axis advanced (as Task.c0)

    def __post_init__(self):
        if self.acts_on not in AXIS_ACTS_ON:
            raise ValueError(f"axis {self.name}: acts_on must be one of {AXIS_ACTS_ON}")
        if not (self.lower <= self.value0 <= self.upper and self.delta > 0):
            raise ValueError(f"axis {self.name}: value0 must lie in [lower, upper] and delta be positive")

    def candidate_fields(self, value: float) -> dict:
        """The `evaluation.Candidate` fields that put a run at `value` on this axis."""
        from stepstone import gait

        if self.acts_on == "placement":
            return {"obstacle_shift_m": float(value) - self.value0}
        if self.acts_on == "backpack":
            return {"backpack_kg": float(value)}
        return {"friction_scale": float(value) / gait.FLOOR_FRICTION}

    def field_items(self, value: float) -> tuple[tuple[str, float], ...]:
        """`candidate_fields` as sorted (name, value) pairs: hashable, for a render clip or a cache key."""
        return tuple(sorted((k, float(v)) for k, v in self.candidate_fields(value).items()))

    def check(self, value: float, field: str) -> float:
        if not math.isfinite(value) or not self.lower - 1e-12 <= value <= self.upper + 1e-12:
            raise InvalidInput(f"{field}: {value!r} is outside axis {self.name}'s range "
                               f"[{self.lower:g}, {self.upper:g}] {self.unit}")
        return float(value)

    def public(self) -> dict:
        return {"name": self.name, "title": self.title, "unit": self.unit, "acts_on": self.acts_on,
                "value0": self.value0, "delta": self.delta, "lower": self.lower, "upper": self.upper,
                "c0": self.c0}


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where the nominal gait puts its feet: x of footfalls 0, 1, ... from the start."""

    footfalls_x: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Physics:
    """A task's simulation settings where they differ from its character's model (`None`: the
    character's own): the physics time step, the feet's contact dimensionality (4: sliding
    plus torsional friction, 3: sliding only) and a factor on every geom's torsional friction
    (what resists a planted foot's turn; a surface's is its sliding coefficient times the sole's
    patch radius, `gait.TORSION_PATCH_M`), and whether the two legs collide with each other
    (`leg_contacts`: the character's geoms collide with the world only, so without it a leg can
    swing through the other; with it, the left and right thigh, shank and foot are nine explicit
    contact pairs, frictionless, and a sensor measures the legs' push on each other,
    `kernel.LEGS_SENSOR`: docs/measurements.md#crossing-legs). Applied to every scene of the task
    (`evaluation.scene_spec`, the courses), so an evaluation, a replay, a video and an exported
    controller all run the same model; the controller's clocks follow the model's time step."""

    timestep_s: float | None = None
    foot_condim: int | None = None
    torsion_scale: float | None = None
    leg_contacts: bool | None = None

    def apply(self, spec: mujoco.MjSpec) -> None:
        if self.timestep_s is not None:
            spec.option.timestep = self.timestep_s
        if self.foot_condim is not None:
            for side in ("r", "l"):
                spec.geom(f"{side}_foot").condim = self.foot_condim
        if self.torsion_scale is not None:
            for geom in spec.geoms:
                mu = list(geom.friction)
                geom.friction = [mu[0], mu[1] * self.torsion_scale, mu[2]]
        if self.leg_contacts:
            add_leg_contacts(spec)

    def public(self) -> dict:
        """The settings as a path document's and a job's `physics` stamp records them (the
        torsional factor and the legs' contacts only where set: stamps from before they existed
        name the same model)."""
        out = {"timestep_s": self.timestep_s, "foot_condim": self.foot_condim}
        if self.torsion_scale is not None:
            out["torsion_scale"] = self.torsion_scale
        if self.leg_contacts is not None:
            out["leg_contacts"] = self.leg_contacts
        return out

    def __str__(self) -> str:
        parts = [f"{self.timestep_s * 1e3:g} ms steps" if self.timestep_s is not None else None,
                 f"feet condim {self.foot_condim}" if self.foot_condim is not None else None,
                 f"torsional friction ×{self.torsion_scale:g}" if self.torsion_scale is not None else None,
                 "legs colliding with each other" if self.leg_contacts else None]
        return ", ".join(p for p in parts if p) or "the character's model"


# Each character's lighter model (issue #15, item 2; measured in docs/bench/model-options-3d.md,
# docs/measurements.md#time-step, #planted-feet and #crossing-legs): 2 ms steps (the contacts'
# solref time constant, 5 ms, stays above two steps) with the feet's torsional friction kept and
# made 1.5x as large, and legs that collide with each other. At 2 ms a planted foot reaches its
# torsional friction limit in the nominal walk and swivels (a median 5° per stance, at most 18°,
# where the 1 ms model holds it within 3°); with 1.5x it holds again (about 1.5°, at most 3°).
# About 1.85x fewer microseconds per simulated second on STEPUP, STEPOVER, PUSH and HILL, theta0
# still doing gamma0 and failing the target. The legs' nine contact pairs leave the nominal walk
# as it is (its legs never touch) and stop an adapted controller from swinging a leg through the
# other. A task that uses it: `physics=LIGHT.get(character, Physics())`.
# The planar character has none: no lighter planar model was measured (its legs, in one plane,
# pass each other by construction).
LIGHT = {"3d": Physics(timestep_s=0.002, torsion_scale=1.5, leg_contacts=True)}
# ICE keeps the character's 1 ms model with only the legs' contacts added: at 2 ms with feet of
# condim 3 the nominal walk's stance feet slide past the slip bound below µ 0.6 (its gamma0 at
# 1 ms is 0.34).
LEGS_COLLIDE = {"3d": Physics(leg_contacts=True)}


@dataclasses.dataclass(frozen=True)
class Task:
    name: str
    character: str  # the character whose controller the parameters belong to
    title: str
    gamma_unit: str
    gamma0: float
    delta_gamma: float  # negative when gamma decreases towards the target (ICE)
    gamma_target: float
    gamma_limit: float  # the farthest gamma the scene supports, beyond the target
    compare_gamma: float  # where final quality is compared (the paper's dashed line)
    c0: float  # STOC's reward per unit of gamma advanced, scaled by 1, 10, 100
    w_theta: float  # weight of delta-theta' W delta-theta (W = I)
    parameters: tuple[Parameter, ...]
    n_warm: int  # nominal footfalls before the modifiable controller (footfall-invoked)
    n_task: int  # steps scored after the invocation
    n_active: int  # steps the modifiable controller acts for after the invocation
    invoke_on_hand: bool
    horizon_s: float
    build_scene: Callable  # (spec, gamma, layout) -> None
    scene_row: Callable  # (gamma, layout) -> dict of kernel.P_* inputs
    style: Callable  # (records (MAX_STEPS, N_RECORD), k0, gamma) -> dict of terms
    arm_pose: tuple[float, float] = (0.0, -0.2)  # nominal shoulder, elbow (rad)
    goal: Goal = Goal()  # what completing the task means (stepstone.completion)
    region_x: Callable = lambda gamma, layout: -math.inf  # (gamma, layout) -> x where the region starts
    slope_rad: Callable = lambda gamma: 0.0  # (gamma) -> the ground's incline in the region
    # non-foot contact with the scene past this impulse fails the run (bracing a thigh on the
    # step): about 1.5 % of the body-weight impulse of one nominal step
    max_body_impulse_ns: float = 10.0
    # what gamma measures, as a region's first axis is named (height, slope, density, friction)
    gamma_name: str = "gamma"
    # further continuation parameters (stepstone.region): gamma is always the first axis
    axes: tuple[Axis, ...] = ()
    # the simulation settings where they differ from the character's model
    physics: Physics = Physics()

    # --- gamma
    @property
    def direction(self) -> float:
        return 1.0 if self.delta_gamma > 0 else -1.0

    def advance(self, gamma: float) -> float:
        """How far gamma is from gamma0 towards the target (>= 0 on the way)."""
        return (gamma - self.gamma0) * self.direction

    def check_gamma(self, gamma: float) -> float:
        gamma = float(gamma)
        lo, hi = sorted((self.gamma0, self.gamma_limit))
        if not math.isfinite(gamma) or not lo - 1e-12 <= gamma <= hi + 1e-12:
            raise InvalidInput(f"gamma {gamma} is outside {self.name}'s range "
                               f"[{lo:g}, {hi:g}] {self.gamma_unit}")
        return gamma

    # --- parameters
    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def theta0(self) -> np.ndarray:
        return np.array([p.nominal for p in self.parameters])

    def lower(self) -> np.ndarray:
        return np.array([p.lower for p in self.parameters])

    def upper(self) -> np.ndarray:
        return np.array([p.upper for p in self.parameters])

    def window(self) -> np.ndarray:
        return np.array([p.window for p in self.parameters])

    def clip(self, theta: np.ndarray) -> np.ndarray:
        return np.clip(theta, self.lower(), self.upper())

    def theta_from(self, values: Mapping[str, float] | None) -> np.ndarray:
        """theta by name; names not given keep theta0. Rejects unknown names,
        non-numbers and values outside the bounds."""
        theta = self.theta0()
        index = {p.name: i for i, p in enumerate(self.parameters)}
        for name, value in (values or {}).items():
            if name not in index:
                raise InvalidInput(f"unknown parameter {name!r} for {self.name}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvalidInput(f"parameter {name!r} must be a number, got {value!r}")
            p = self.parameters[index[name]]
            if not math.isfinite(value):
                raise InvalidInput(f"parameter {name!r} is {value}, not a finite number")
            if not p.lower <= value <= p.upper:
                raise InvalidInput(f"parameter {name!r} = {value} is outside "
                                   f"[{p.lower}, {p.upper}] {p.unit}")
            theta[index[name]] = float(value)
        return theta

    def named(self, theta: Sequence[float]) -> dict[str, float]:
        return {p.name: float(v) for p, v in zip(self.parameters, theta, strict=True)}

    def nominal_table(self, character) -> np.ndarray:
        shoulder, elbow = self.arm_pose
        return character.nominal_table(shoulder=shoulder, elbow=elbow)

    def table(self, nominal: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The modifiable controller's FSM table: nominal, with theta written in."""
        from stepstone.characters import get_character

        column = get_character(self.character).field_index
        table = nominal.copy()
        for p, value in zip(self.parameters, theta, strict=True):
            for s in p.states:
                table[s, column[p.field]] = value
        return table

    def public(self) -> dict:
        return {
            "name": self.name, "character": self.character, "title": self.title, "gamma_unit": self.gamma_unit,
            "gamma0": self.gamma0, "delta_gamma": self.delta_gamma,
            "gamma_target": self.gamma_target, "gamma_limit": self.gamma_limit,
            "compare_gamma": self.compare_gamma, "c0": self.c0, "w_theta": self.w_theta,
            "n_parameters": len(self.parameters), "goal": self.goal.public(),
            "max_body_impulse_ns": self.max_body_impulse_ns,
            "parameters": [p.public() for p in self.parameters],
            "gamma_name": self.gamma_name, "axes": [a.public() for a in self.axes],
            "physics": self.physics.public(),
        }

    def axis(self, name: str) -> Axis:
        """A further axis by name (any case), or InvalidInput naming the ones there are."""
        for a in self.axes:
            if a.name == str(name).lower():
                return a
        known = ", ".join(a.name for a in self.axes) or "none"
        raise InvalidInput(f"{self.name} has no axis {name!r}; its axes besides {self.gamma_name}: {known}")


# --- parameter-space helpers shared by the tasks

_ANGLE_WINDOW_RAD = 0.05
_CD_WINDOW = 0.1
_DWELL_WINDOW_S = 0.02
# Bounds of each target: the joint's range in the model (hip targets are thigh
# angles in the world frame), so no target asks for a pose the joint cannot reach.
_FIELD_RANGE_RAD = {"swing_hip": (-1.5, 2.2), "swing_knee": (-2.5, 0.0), "stance_knee": (-2.5, 0.0),
                    "swing_ankle": (-0.9, 0.9), "stance_ankle": (-0.9, 0.9), "waist": (-0.9, 0.9),
                    "torso": (-0.8, 0.8), "shoulder": (-3.0, 3.0), "elbow": (-2.5, 0.0),
                    "swing_hip_lat": (-0.6, 0.8)}


def state_parameters(nominal: np.ndarray, fields: Sequence[str],
                     state_groups: Sequence[tuple[int, ...]], character: str = "planar",
                     window_scale: float = 1.0) -> tuple[Parameter, ...]:
    """Parameters `s{state}_{field}` for each group of states (a group of two
    states is one left-right symmetric parameter); `window_scale` multiplies
    the default windows (0.05 rad, 0.1 for cd, 0.02 s). A task names every field
    it adapts on any character; a field the character's controller does not have
    (the planar walker has no lateral ones) is left out, so a new character needs
    no edit to the tasks."""
    from stepstone.characters import get_character

    column = get_character(character).field_index
    out = []
    for group in state_groups:
        for field in (f for f in fields if f in column):
            value = float(nominal[group[0], column[field]])
            if field == "dwell":
                unit, lo, hi, win = "s", 0.0, max(0.6, value + 0.3), _DWELL_WINDOW_S
            elif field in ("cd", "cd_lat"):
                unit, lo, hi, win = "rad/m", value - 3.0, value + 3.0, _CD_WINDOW
            else:
                lo, hi = _FIELD_RANGE_RAD[field]
                unit, win = "rad", _ANGLE_WINDOW_RAD
            out.append(Parameter(name=f"s{group[0]}_{field}", field=field, states=group,
                                 unit=unit, nominal=value, lower=lo, upper=hi, window=win * window_scale))
    return tuple(out)


_CONTACT_FORCE, _REDUCE_NETFORCE = 2, 3  # mjtConDataBit's force bit; mjtConReduce's netforce


def _contact_sensor(spec, name: str, objtype, objname: str, reftype, refname: str) -> None:
    s = spec.add_sensor()
    s.name = name
    s.type = mujoco.mjtSensor.mjSENS_CONTACT
    s.objtype, s.objname = objtype, objname
    s.reftype, s.refname = reftype, refname
    s.intprm[:3] = [_CONTACT_FORCE, _REDUCE_NETFORCE, 1]


def add_leg_contacts(spec) -> None:
    """The left and right legs collide: a contact pair for every left and right thigh, shank and
    foot geom (nine), normal force only (condim 1: a leg slides along the other, as in clothes)
    at the character's contact softness; and the sensors of the legs' push on each other
    (`kernel.LEGS_SENSOR`: the right leg's subtree on the left's, net force) and of one foot's on
    the other (`kernel.FEET_SENSOR`, which the kernel counts as bracing: a foot standing on the
    other foot is held up by a body that is not the ground)."""
    from stepstone.characters import planar

    solref = [float(v) for v in planar.CONTACT_SOLREF.split()]
    for a in kn.LEG_SEGMENTS:
        for b in kn.LEG_SEGMENTS:
            pair = spec.add_pair()
            pair.name, pair.geomname1, pair.geomname2 = f"legs_r_{a}_l_{b}", f"r_{a}", f"l_{b}"
            pair.condim, pair.solref = 1, solref
    obj = mujoco.mjtObj
    _contact_sensor(spec, kn.LEGS_SENSOR, obj.mjOBJ_XBODY, "r_thigh", obj.mjOBJ_XBODY, "l_thigh")
    _contact_sensor(spec, kn.FEET_SENSOR, obj.mjOBJ_BODY, "r_foot", obj.mjOBJ_BODY, "l_foot")


def add_obstacle_sensors(spec, geom: str, *, hands: bool = False) -> None:
    """Contact sensors the kernel's watch layout reads: the net force of the whole walker (the
    pelvis's subtree, feet included) on the scene geom `geom`, and with `hands` each hand's
    (forearm's) part of it (kernel.OBSTACLE_SENSOR, kernel.PROP_HAND_SENSOR)."""
    obj = mujoco.mjtObj
    _contact_sensor(spec, kn.OBSTACLE_SENSOR, obj.mjOBJ_XBODY, "pelvis", obj.mjOBJ_GEOM, geom)
    if hands:
        for side in ("r", "l"):
            _contact_sensor(spec, kn.PROP_HAND_SENSOR + side, obj.mjOBJ_BODY, f"{side}_forearm", obj.mjOBJ_GEOM, geom)


def scored_lengths(records: np.ndarray, k0: int, first: int, last: int) -> np.ndarray:
    return records[k0 + first: k0 + last + 1, kn.R_LEN]
