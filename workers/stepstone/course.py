"""Courses: a path's family of controllers used online, over several obstacles in one run.

A course is a scene with several obstacles of different sizes (a staircase of rising steps, a
hill whose slope changes in stages, ice patches of different friction, boxes of different
density pushed one after another). The walker starts on
flat ground at a nominal footfall, as every evaluation does, and *before each footfall* the
controller reads the γ of what lies ahead and runs θ(γ) from the path (interpolated between
its points: `theta_at`), the nominal controller on plain ground. One simulation, one MjData,
stepped by `simulation.run_stepped`; the honest-body checks of the kernel hold throughout.

Three kinds of course, by task:

* **obstacles placed at footfalls** (STEPUP): each step's edge is put `obstacles.EDGE_AHEAD_M`
  (plus a seeded jitter of up to `jitter_m`) ahead of the walker's footfall that ends the
  stretch before it — the place the task adapted its controllers for — and that footfall
  invokes θ(γ of the step) for the task's `n_active` footfalls, then the nominal controller
  walks the flat top. A step is a mocap body, parked under the floor until its footfall places it
  (ahead of the walker, never under it). The controllers have no step-length adjustment, so a
  step at an arbitrary distance would test something they were never adapted for; the
  jitter (default 2 cm, the robustness report's small placement) says how exact it must be.
* **boxes placed at footfalls** (PUSH): one box, its density the segment's γ, is put at rest
  `push.BOX_AHEAD_M` ahead of the footfall that starts the segment, as the task puts it; the
  controller θ(γ) takes over when the hands touch it (the task's invocation), and the kernel's
  rule holds: hands off the box for `push.LOSE_CONTACT_S` loses it. `BOX_GAP_FOOTFALLS` before
  the next segment the walker lets go — the box is taken away (parked far behind the start) and
  the nominal controller walks on — and the next box, with its own density (the body's mass and
  inertia set before it is placed), waits at the next segment's footfall. Each box must move the
  task's `prop_travel_m`, pushed by the hands (the other bodies' share of the horizontal impulse
  on it at most the task's).
* **terrain laid out in metres** (HILL, ICE): stretches of ground, each a slope (HILL, in
  degrees) or a friction coefficient (ICE) over a length along the ground, from where the task
  puts its own incline or ice; between and after them plain ground. At each footfall the
  controller takes the γ farthest from γ0 of the ground under the new stance foot and one
  nominal step ahead of it.

A course is done when the walker makes the course's footfalls with nothing failing: the run's
status (no fall, stall, overload, bracing beyond the task's bound per obstacle), no sinking past
`completion.MAX_PENETRATION_M`, walking (every stride at least a quarter of the nominal, the
mean speed at least a quarter of the nominal walk's), and per kind: every footfall after a step
on its top (within `completion.Z_TOL_M`, none on the riser), every box pushed its distance by the
hands, each footfall on an incline
`completion.RISE_MIN_M` farther up the ground than the last, no stance foot slipping farther
than ICE's `MAX_SLIP_M`, ICE's minimum speed; and the walker reaches the last stretch.

The course document (`stepstone.course/1`, JSON) is validated here (`parse`), every problem
named with its field; `COURSES` holds the built-in ones.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from stepstone import completion, gait, simulation
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.tasks import get_task, hill, ice, obstacles, push

SCHEMA = "stepstone.course/1"
FOOTFALL_TASKS = ("STEPUP", "PUSH")  # obstacles placed at the walker's footfalls
TERRAIN_TASKS = ("HILL", "ICE")  # ground laid out in metres
TASKS = FOOTFALL_TASKS + TERRAIN_TASKS
MAX_FOOTFALLS = kn.MAX_STEPS - 4  # the kernel records this many footfalls, with room to settle
MAX_SEGMENTS = 16
MAX_JITTER_M = 0.1
_PARK_BELOW_M = 1.0  # a step waits this far below the floor until its footfall places it
_STEP_LENGTH_M = 40.0
_SECONDS_PER_FOOTFALL = 1.5  # the course's time limit: generous, a stall is caught earlier
_STEP_RGBA = [0.55, 0.6, 0.7, 1]
BOX_GAP_FOOTFALLS = 2  # PUSH: nominal footfalls between letting one box go and the next box
_BOX_PARK_X = -30.0  # where a box waits, at rest on the floor, far behind the walker


def _min_footfalls(task) -> int:
    """A footfall-placed segment's least footfalls: STEPUP's active footfalls and two on the top;
    PUSH's scored footfalls, the gap and one."""
    return task.goal.n_region + BOX_GAP_FOOTFALLS + 1 if task.name == "PUSH" else task.n_active + 2


class InvalidCourse(InvalidInput):
    """A course document with problems, each one `field: reason`."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("invalid course: " + "; ".join(problems))


@dataclasses.dataclass(frozen=True)
class Segment:
    gamma: float | None  # None: plain ground (terrain courses only)
    footfalls: int = 0  # STEPUP: footfalls from this step's invoking footfall to the next one's
    length_m: float = 0.0  # terrain: its length along the ground

    def public(self) -> dict:
        out: dict = {"gamma": self.gamma}
        out.update({"footfalls": self.footfalls} if self.footfalls else {"length_m": self.length_m})
        return out


@dataclasses.dataclass(frozen=True)
class Course:
    name: str
    task: str
    title: str
    segments: tuple[Segment, ...]
    footfalls: int  # footfalls the walker makes in all (the lead included)
    lead_footfalls: int = 3  # STEPUP: flat footfalls before the first step's invoking one
    jitter_m: float = 0.02  # STEPUP: each edge moves by up to this, seeded
    seed: int = 0

    @property
    def gammas(self) -> list[float]:
        return [s.gamma for s in self.segments if s.gamma is not None]

    def public(self) -> dict:
        out = {"schema": SCHEMA, "name": self.name, "task": self.task, "title": self.title,
               "footfalls": self.footfalls, "segments": [s.public() for s in self.segments]}
        if self.task in FOOTFALL_TASKS:
            out.update(lead_footfalls=self.lead_footfalls, jitter_m=self.jitter_m, seed=self.seed)
        return out


def _number(problems, field, value, *, lo=None, hi=None, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
        problems.append(f"{field}: must be {'an integer' if integer else 'a number'}, got {value!r}")
        return None
    if not math.isfinite(value):
        problems.append(f"{field}: must be finite, got {value}")
        return None
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        problems.append(f"{field}: {value} is outside [{lo:g}, {hi:g}]")
        return None
    return value


def parse(doc, character: str = "planar") -> Course:
    """A course from its JSON document; raises InvalidCourse naming every bad field."""
    if not isinstance(doc, dict):
        raise InvalidCourse([f"course: must be a JSON object, got {type(doc).__name__}"])
    problems: list[str] = []
    known = {"schema", "name", "title", "task", "footfalls", "segments", "lead_footfalls", "jitter_m", "seed"}
    problems += [f"{k}: unknown field" for k in doc if k not in known]
    if doc.get("schema", SCHEMA) != SCHEMA:
        problems.append(f"schema: expected {SCHEMA!r}, got {doc.get('schema')!r}")
    name = doc.get("name", "custom")
    if not isinstance(name, str) or not name.strip() or len(name) > 80:
        problems.append("name: must be a non-empty string of at most 80 characters")
    task_name = doc.get("task")
    if not isinstance(task_name, str) or task_name.upper() not in TASKS:
        problems.append(f"task: must be one of {', '.join(TASKS)}, got {task_name!r}")
        raise InvalidCourse(problems)
    task = get_task(task_name.upper(), character)
    lo, hi = sorted((task.gamma0, task.gamma_limit))
    footfall_kind = task.name in FOOTFALL_TASKS
    segs_doc = doc.get("segments")
    segments: list[Segment] = []
    if not isinstance(segs_doc, list) or not segs_doc:
        problems.append("segments: must be a non-empty list")
        segs_doc = []
    elif len(segs_doc) > MAX_SEGMENTS:
        problems.append(f"segments: at most {MAX_SEGMENTS}, got {len(segs_doc)}")
        segs_doc = []
    for i, s in enumerate(segs_doc):
        where = f"segments[{i}]"
        if not isinstance(s, dict):
            problems.append(f"{where}: must be an object")
            continue
        allowed = {"gamma", "footfalls"} if footfall_kind else {"gamma", "length_m"}
        problems += [f"{where}.{k}: unknown field for a {task.name} course" for k in s if k not in allowed]
        gamma = s.get("gamma")
        if gamma is None and footfall_kind:
            what = "the box's density" if task.name == "PUSH" else "the step's rise"
            problems.append(f"{where}.gamma: required ({what}, {task.gamma_unit})")
            continue
        if gamma is not None:
            gamma = _number(problems, f"{where}.gamma", gamma, lo=lo, hi=hi)
            if gamma is None:
                continue
        if footfall_kind:
            n = _number(problems, f"{where}.footfalls", s.get("footfalls"), lo=_min_footfalls(task),
                        hi=MAX_FOOTFALLS, integer=True)
            if n is not None:
                segments.append(Segment(gamma=float(gamma), footfalls=int(n)))
        else:
            length = _number(problems, f"{where}.length_m", s.get("length_m"), lo=0.2, hi=100.0)
            if length is not None:
                segments.append(Segment(gamma=None if gamma is None else float(gamma), length_m=float(length)))
    lead = _number(problems, "lead_footfalls", doc.get("lead_footfalls", 3), lo=1, hi=20, integer=True)
    jitter = _number(problems, "jitter_m", doc.get("jitter_m", 0.02), lo=0.0, hi=MAX_JITTER_M)
    seed = _number(problems, "seed", doc.get("seed", 0), lo=0, hi=2**32 - 1, integer=True)
    if footfall_kind:
        total = (lead or 0) + sum(s.footfalls for s in segments)
        if "footfalls" in doc and doc["footfalls"] != total:
            problems.append(f"footfalls: {doc['footfalls']!r}, but the lead and the segments make {total} "
                            f"(a {task.name} course's footfalls follow from them; leave it out)")
    else:
        total = _number(problems, "footfalls", doc.get("footfalls"), lo=4, hi=MAX_FOOTFALLS, integer=True)
    if footfall_kind and total > MAX_FOOTFALLS:
        problems.append(f"segments: {total} footfalls in all, more than the {MAX_FOOTFALLS} a run records")
    if problems:
        raise InvalidCourse(problems)
    return Course(name=name.strip(), task=task.name, title=str(doc.get("title") or name), segments=tuple(segments),
                  footfalls=int(total), lead_footfalls=int(lead), jitter_m=float(jitter), seed=int(seed))


# The built-in courses. Each is at least 40 footfalls long.
COURSES = {
    "staircase": {"name": "staircase", "task": "STEPUP",
                  "title": "a staircase of rising steps, 0.15, 0.3, 0.45 and 0.6 m, with flat stretches between",
                  "lead_footfalls": 3, "jitter_m": 0.02,
                  "segments": [{"gamma": 0.15, "footfalls": 10}, {"gamma": 0.3, "footfalls": 10},
                               {"gamma": 0.45, "footfalls": 10}, {"gamma": 0.6, "footfalls": 10}]},
    "low-staircase": {"name": "low-staircase", "task": "STEPUP",
                      "title": "a staircase of rising steps, 0.1, 0.2, 0.3 and 0.4 m, with flat stretches between",
                      "lead_footfalls": 3, "jitter_m": 0.02,
                      "segments": [{"gamma": 0.1, "footfalls": 10}, {"gamma": 0.2, "footfalls": 10},
                                   {"gamma": 0.3, "footfalls": 10}, {"gamma": 0.4, "footfalls": 10}]},
    "changing-slope": {"name": "changing-slope", "task": "HILL",
                       "title": "a hill whose slope changes in stages: 5, 15 and 25 degrees",
                       "footfalls": 44,
                       "segments": [{"gamma": 5.0, "length_m": 2.5}, {"gamma": 15.0, "length_m": 2.5},
                                    {"gamma": 25.0, "length_m": 20.0}]},
    "ice-patches": {"name": "ice-patches", "task": "ICE",
                    "title": "ice patches of friction 0.15, 0.11, 0.08 and 0.1, each 2.5 m, with dry floor between",
                    "footfalls": 44,
                    "segments": [{"gamma": 0.15, "length_m": 2.5}, {"gamma": None, "length_m": 1.5},
                                 {"gamma": 0.11, "length_m": 2.5}, {"gamma": None, "length_m": 1.5},
                                 {"gamma": 0.08, "length_m": 2.5}, {"gamma": None, "length_m": 1.5},
                                 {"gamma": 0.1, "length_m": 2.5}, {"gamma": None, "length_m": 20.0}]},
    "boxes": {"name": "boxes", "task": "PUSH",
              "title": "four boxes pushed one after another, of density 7, 14, 21 and 28 kg/m^3",
              "lead_footfalls": 3, "jitter_m": 0.02,
              "segments": [{"gamma": 7.0, "footfalls": 12}, {"gamma": 14.0, "footfalls": 12},
                           {"gamma": 21.0, "footfalls": 12}, {"gamma": 28.0, "footfalls": 12}]},
    "light-boxes": {"name": "light-boxes", "task": "PUSH",
                    "title": "four boxes pushed one after another, of density 3, 6, 9 and 6 kg/m^3",
                    "lead_footfalls": 3, "jitter_m": 0.02,
                    "segments": [{"gamma": 3.0, "footfalls": 12}, {"gamma": 6.0, "footfalls": 12},
                                 {"gamma": 9.0, "footfalls": 12}, {"gamma": 6.0, "footfalls": 12}]},
    "ice-sheet": {"name": "ice-sheet", "task": "ICE",
                  "title": "a sheet of ice of friction 0.08, 30 m long: the whole course on the target's ice",
                  "footfalls": 44, "segments": [{"gamma": 0.08, "length_m": 30.0}]},
}


def named(name: str, character: str = "planar") -> Course:
    if name not in COURSES:
        raise InvalidInput(f"unknown course {name!r}; the courses are {', '.join(COURSES)}")
    return parse(COURSES[name], character)


def check_path_covers(course: Course, task, gamma_reached: float) -> None:
    """A course asks only for γ the path reached (InvalidInput otherwise: a user's mismatch)."""
    beyond = [g for g in course.gammas if task.advance(g) > task.advance(gamma_reached) + 1e-9]
    if beyond:
        raise InvalidInput(
            f"course {course.name!r} needs {task.name} at γ {', '.join(f'{g:g}' for g in beyond)} {task.gamma_unit}, "
            f"beyond what the path reached ({gamma_reached:g} {task.gamma_unit})")


# --- the scene

@dataclasses.dataclass(frozen=True)
class _Stretch:  # a terrain stretch, laid out: [x0, x1) horizontally, surface from (x0, z0)
    gamma: float | None
    x0: float
    x1: float
    z0: float


def _terrain(course: Course, task, character: str) -> list[_Stretch]:
    lay = simulation.nominal_footfalls_x(character)
    from stepstone.tasks import Layout

    layout = Layout(tuple(lay))
    x = hill.incline_x(layout) if task.name == "HILL" else ice.ice_x(layout)
    z = 0.0
    out = []
    for s in course.segments:
        a = math.radians(s.gamma or 0.0) if task.name == "HILL" else 0.0
        x1 = x + s.length_m * math.cos(a)
        out.append(_Stretch(s.gamma, x, x1, z))
        z += s.length_m * math.sin(a)
        x = x1
    return out


def scene_spec(course: Course, character: str = "planar") -> mujoco.MjSpec:
    """The course's scene as a fresh MjSpec (its steps parked until their footfalls place them)."""
    return _build(course, get_task(course.task, character), character)[0]


def _build(course: Course, task, character: str) -> tuple[mujoco.MjSpec, list[_Stretch]]:
    spec = get_character(character).make_spec()
    stretches: list[_Stretch] = []
    if task.name == "STEPUP":
        gait.add_floor(spec)
        top = 0.0
        for i, s in enumerate(course.segments):
            top += s.gamma
            body = spec.worldbody.add_body(name=f"step{i}", mocap=True, pos=_parked(i, top))
            half_z = (top + 0.5) / 2  # from 0.5 m below the floor to the step's top
            body.add_geom(name=f"step{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[_STEP_LENGTH_M / 2, 2.0, half_z],
                          pos=[0, 0, top - half_z], friction=gait.surface(gait.FLOOR_FRICTION), contype=1,
                          conaffinity=2, rgba=_STEP_RGBA)
    elif task.name == "PUSH":
        push.add_scene(spec, course.segments[0].gamma, _BOX_PARK_X)
    elif task.name == "HILL":
        gait.add_floor(spec)
        stretches = _terrain(course, task, character)
        end = (0.0, 0.0)
        for i, (s, seg) in enumerate(zip(stretches, course.segments, strict=True)):
            end = hill.add_incline(spec, f"slope{i}", s.x0, s.z0, seg.gamma or 0.0, seg.length_m / 2)
        hill.add_incline(spec, "top", *end, 0.0, 20.0)
    else:  # ICE
        ice.slippery_contacts(spec)
        stretches = _terrain(course, task, character)
        ice.add_ground(spec, "floor", -20.0, stretches[0].x0, gait.FLOOR_FRICTION, ice.FLOOR_RGBA)
        for i, s in enumerate(stretches):
            mu = gait.FLOOR_FRICTION if s.gamma is None else s.gamma
            ice.add_ground(spec, f"ground{i}", s.x0, s.x1, mu, ice.FLOOR_RGBA if s.gamma is None else ice.ICE_RGBA)
        ice.add_ground(spec, "beyond", stretches[-1].x1, stretches[-1].x1 + 40.0, gait.FLOOR_FRICTION, ice.FLOOR_RGBA)
    task.physics.apply(spec)
    return spec, stretches


def _parked(i: int, top: float) -> list[float]:
    """Where step i (its top at `top`) waits: under the floor, out of the walker's way."""
    return [_STEP_LENGTH_M / 2, 0.0, -top - _PARK_BELOW_M]


def _gamma_at(stretches: Sequence[_Stretch], x: float) -> float | None:
    for s in stretches:
        if s.x0 <= x < s.x1:
            return s.gamma
    return None


# --- the run

@dataclasses.dataclass
class CourseRun:
    """What happened on a course: done or why not, per obstacle, and the motion when recorded."""

    course: Course
    character: str
    done: bool
    reason: str | None
    footfalls: int  # footfalls made
    status: str
    obstacles: list[dict]  # per segment: gamma, reached (footfalls got there), passed, reason
    controllers: list[dict]  # per footfall: the γ the controller ran (None: nominal)
    footfall_x: list[float]
    footfall_z: list[float]
    sim_time_s: float
    distance_m: float
    max_penetration_m: float
    model: mujoco.MjModel | None = None
    qpos: np.ndarray | None = None  # (nframe, nq) at RECORD_FPS
    mocap_pos: np.ndarray | None = None  # where each placed step stood

    def public(self) -> dict:
        return {"course": self.course.public(), "done": self.done, "reason": self.reason,
                "footfalls": self.footfalls, "status": self.status, "obstacles": self.obstacles,
                "controllers": self.controllers, "footfall_x": self.footfall_x, "footfall_z": self.footfall_z,
                "sim_time_s": self.sim_time_s, "distance_m": self.distance_m,
                "max_penetration_m": self.max_penetration_m}


def run(course: Course, theta_at: Callable[[float], Sequence[float]], *, character: str = "planar",
        gamma_reached: float | None = None, record: bool = False) -> CourseRun:
    """Walk the course with θ(γ) = theta_at(γ), the nominal controller on plain ground.

    `gamma_reached` (the path's farthest γ), when given, is checked to cover the course first."""
    task = get_task(course.task, character)
    if gamma_reached is not None:
        check_path_covers(course, task, gamma_reached)
    char = get_character(character)
    spec, stretches = _build(course, task, character)
    model = spec.compile()
    nominal = task.nominal_table(char)
    params = kn.open_ended_params(1, t_max_s=_SECONDS_PER_FOOTFALL * course.footfalls + 2.0)
    params[0, kn.P_N_ACTIVE] = 1e9
    params[0, kn.P_ALONG_SLOPE] = 1.0 if task.name == "HILL" else 0.0
    n_obstacles = max(1, len([g for g in course.gammas if g != task.gamma0]))
    params[0, kn.P_MAX_BODY_IMPULSE] = task.max_body_impulse_ns * n_obstacles
    boxes: list[dict] = []  # PUSH: each box's placement and letting go
    if task.name == "PUSH":  # the hands invoke θ(γ) on the box, and may not leave it for long
        params[0, kn.P_INVOKE_ON_HAND] = 1.0
        params[0, kn.P_LOSE_CONTACT_S] = push.LOSE_CONTACT_S
        params[0, kn.P_HANDS_FREE] = 1.0
        box = _Box(model)
    inputs = simulation.EpisodeInputs(character=char, models=[model], nominal=nominal,
                                      modified=nominal[None].copy(), params=params, speed_scale=np.ones(1))
    walk = simulation.nominal_walk(character)
    step_ahead = walk.stride_m / 2
    rng = np.random.default_rng([int(course.seed), 14, 4])
    jitters = rng.uniform(-course.jitter_m, course.jitter_m, len(course.segments))
    # footfall-placed obstacles: the footfall (count) that invokes each step
    invoke_at = []
    n = course.lead_footfalls
    for s in course.segments:
        invoke_at.append(n)
        n += s.footfalls
    edges: dict[int, float] = {}
    controllers: list[dict] = []
    tables: dict[float, np.ndarray] = {}
    active_until = [0]

    def table(gamma: float) -> np.ndarray:
        if gamma not in tables:
            tables[gamma] = task.table(nominal, np.asarray(theta_at(gamma), dtype=float))
        return tables[gamma]

    def use(ctl, gamma: float | None, n: int) -> None:
        if gamma is None or gamma == task.gamma0:
            ctl.ist[0, kn.I_ACTIVE] = 0
        else:
            ctl.modified[0][...] = table(gamma)
            ctl.ist[0, kn.I_ACTIVE] = 1
        controllers.append({"footfall": n, "gamma": gamma})

    def on_footfall(n: int, ctl, data) -> bool:
        x = float(ctl.rec[0, n - 1, kn.R_LAND_X])
        if task.name == "PUSH":
            if boxes and boxes[-1]["let_go_at"] == n:  # let the box go: it is taken away
                boxes[-1].update(box.leave(data, ctl), invoked=bool(ctl.ist[0, kn.I_INVOKED] >= 0))
                ctl.ist[0, kn.I_INVOKED] = -1
                use(ctl, None, n)
            if n in invoke_at:  # the next box, at rest ahead of this footfall; the hands invoke θ(γ)
                i = invoke_at.index(n)
                gamma = course.segments[i].gamma
                face = x + push.BOX_AHEAD_M + float(jitters[i])
                boxes.append({"gamma": gamma, "placed_at": n, "near_face_x": face,
                              "let_go_at": n + course.segments[i].footfalls - BOX_GAP_FOOTFALLS,
                              **box.place(data, ctl, gamma, face)})
                ctl.modified[0][...] = table(gamma)
                ctl.ist[0, kn.I_INVOKED] = -1
                controllers.append({"footfall": n, "gamma": gamma})
        elif task.name in FOOTFALL_TASKS:
            if n in invoke_at:
                i = invoke_at.index(n)
                edge = x + obstacles.EDGE_AHEAD_M + float(jitters[i])
                edges[i] = edge
                data.mocap_pos[i] = [edge + _STEP_LENGTH_M / 2, 0.0, 0.0]
                active_until[0] = n + task.n_active
                use(ctl, course.segments[i].gamma, n)
            elif n == active_until[0]:
                use(ctl, None, n)
        else:
            here, ahead = _gamma_at(stretches, x), _gamma_at(stretches, x + step_ahead)
            known = [g for g in (here, ahead) if g is not None]
            gamma = max(known, key=task.advance) if known else None
            if gamma is not None and task.advance(gamma) < 0:
                gamma = None  # easier than γ0: plain ground
            if not controllers or controllers[-1]["gamma"] != gamma:
                use(ctl, gamma, n)
        return n >= course.footfalls

    placed = []

    def on_end(data):
        placed.append(data.mocap_pos.copy())

    episodes = simulation.run_stepped(inputs, on_footfall, record=record, teardown=on_end)
    out = _judge(course, task, character, episodes, stretches, edges, invoke_at, controllers, boxes)
    if record:
        out.model = model
        out.qpos = episodes.frames[0]
        out.mocap_pos = placed[0].reshape(model.nmocap, 3)
    return out


class _Box:
    """PUSH's one box, placed for each segment with that segment's density and taken away after."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.body = model.body("box").id
        self.mass0, self.inertia0 = float(model.body_mass[self.body]), model.body_inertia[self.body].copy()
        jx, jz = model.joint("box_x"), model.joint("box_z")
        self.qx, self.qz = int(jx.qposadr[0]), int(jz.qposadr[0])
        self.vx, self.vz = int(jx.dofadr[0]), int(jz.dofadr[0])

    def _put(self, data, x: float) -> None:
        # the slide joints move the body from where the scene put it (at _BOX_PARK_X)
        cx, cz = push.box_centre(x)
        x0, _ = push.box_centre(_BOX_PARK_X)
        data.qpos[self.qx], data.qpos[self.qz] = cx - x0, 0.0
        data.qvel[self.vx] = data.qvel[self.vz] = 0.0

    def place(self, data, ctl, gamma: float, near_face_x: float) -> dict:
        mass = push.box_mass_kg(gamma)
        self.model.body_mass[self.body] = mass
        self.model.body_inertia[self.body] = self.inertia0 * (mass / self.mass0)
        self._put(data, near_face_x)
        return {"mass_kg": mass, "x0": float(data.qpos[self.qx]), "obstacle_x0": float(ctl.summ[0, kn.S_OBSTACLE_X]),
                "hands_x0": float(ctl.summ[0, kn.S_PROP_HANDS_X])}

    def leave(self, data, ctl) -> dict:
        out = {"x1": float(data.qpos[self.qx]), "obstacle_x1": float(ctl.summ[0, kn.S_OBSTACLE_X]),
               "hands_x1": float(ctl.summ[0, kn.S_PROP_HANDS_X])}
        self._put(data, _BOX_PARK_X)
        return out


def _box_verdict(b: dict, task) -> str | None:
    """Why a box was not pushed as the task asks (None: it was)."""
    if "x1" not in b:
        return f"let go of at footfall {b['let_go_at']}, not reached"
    if not b["invoked"]:
        return "the hands never touched it"
    travel = b["x1"] - b["x0"]
    if travel < task.goal.prop_travel_m:
        return f"moved only {travel:.2f} m (at least {task.goal.prop_travel_m:g})"
    total, hands = b["obstacle_x1"] - b["obstacle_x0"], b["hands_x1"] - b["hands_x0"]
    other = max(0.0, 1.0 - hands / total) if total > 0 else 0.0
    if other > task.goal.max_prop_other_share:
        return f"{100 * other:.0f} % of the push came from bodies other than the hands"
    return None


def _judge(course, task, character, ep, stretches, edges, invoke_at, controllers, boxes) -> CourseRun:
    walk = simulation.nominal_walk(character)
    foot_half = get_character(character).foot_half_length_m
    n = int(ep.steps[0])
    rec = ep.records[0]
    x, z = rec[:n, kn.R_LAND_X], rec[:n, kn.R_LAND_Z]
    status = kn.Status(int(ep.status[0]))
    pen = float(ep.summary[0, kn.S_MAX_PEN])
    reason = None
    if status != kn.Status.DONE:
        reason = kn.STATUS_REASON[int(status)] or status.name.lower()
        reason = f"{reason} after {n} of {course.footfalls} footfalls"
    elif pen > completion.MAX_PENETRATION_M:
        reason = f"sank {pen * 1000:.0f} mm into the ground (at most {completion.MAX_PENETRATION_M * 1000:.0f})"
    # walking: strides (a foot's travel between its footfalls) and speed after the lead
    first = course.lead_footfalls if task.name in FOOTFALL_TASKS else 1
    if reason is None:
        strides = x[first + 1:] - x[first - 1:-2] if n > first + 1 else np.zeros(0)
        if task.name == "HILL":
            strides = np.hypot(strides, z[first + 1:] - z[first - 1:-2])
        short = np.flatnonzero(strides < completion.MIN_STRIDE_SHARE * walk.stride_m)
        if short.size:
            reason = f"stepped in place at footfall {int(short[0]) + first + 2}"
    t = rec[:n, kn.R_TIME]
    speed = float((x[-1] - x[first]) / (t[-1] - t[first])) if n > first + 1 and t[-1] > t[first] else 0.0
    if reason is None and speed < completion.MIN_SPEED_SHARE * walk.speed_m_s:
        reason = f"too slow: {speed:.2f} m/s (at least {completion.MIN_SPEED_SHARE * walk.speed_m_s:.2f})"
    obstacles_out = []
    flat_z = walk.land_z_m
    if task.name == "PUSH":
        for i, s in enumerate(course.segments):
            b = boxes[i] if i < len(boxes) else None
            item = {"gamma": s.gamma, "reached": b is not None, "passed": False, "reason": "not reached"}
            if b is not None:
                item.update(near_face_x=b["near_face_x"], mass_kg=b["mass_kg"],
                            travel_m=b["x1"] - b["x0"] if "x1" in b else None, reason=_box_verdict(b, task))
                item["passed"] = item["reason"] is None
            obstacles_out.append(item)
    elif task.name in FOOTFALL_TASKS:
        level = 0.0
        for i, s in enumerate(course.segments):
            lo = invoke_at[i]  # footfall counts: the invoking footfall is record lo - 1
            hi = invoke_at[i + 1] if i + 1 < len(invoke_at) else course.footfalls
            prev_level, level = level, level + s.gamma
            item = {"gamma": s.gamma, "edge_x": edges.get(i), "reached": n >= lo, "passed": False, "reason": None}
            if i not in edges or n < hi:
                item["reason"] = "not reached" if i not in edges else f"stopped at footfall {n} of {hi}"
            else:
                impulse = float(rec[lo - 1:hi, kn.R_IMPULSE].sum())
                on_top = ((np.abs(z[lo:hi] - (flat_z + level)) <= completion.Z_TOL_M)
                          & (x[lo:hi] >= edges[i] + foot_half * 0.5))  # three quarters of the sole on it
                low = np.abs(z[lo:hi] - (flat_z + prev_level)) <= completion.Z_TOL_M
                tops = np.flatnonzero(on_top)
                if not tops.size or tops[0] > 1:
                    item["reason"] = "did not get onto the step within two footfalls"
                elif not on_top[tops[0]:].all():
                    j = lo + tops[0] + int(np.flatnonzero(~on_top[tops[0]:])[0])
                    item["reason"] = f"footfall {j + 1} left the step's top"
                elif not (on_top[:tops[0]] | low[:tops[0]]).all():
                    item["reason"] = "a footfall landed on the riser"
                elif impulse > task.max_body_impulse_ns:
                    item["reason"] = f"a body other than the feet pressed on the scene ({impulse:.1f} N·s)"
                else:
                    item["passed"] = True
            obstacles_out.append(item)
    else:
        for s in stretches:
            in_it = np.flatnonzero((x >= s.x0) & (x < s.x1))
            item = {"gamma": s.gamma, "x0": s.x0, "x1": s.x1, "reached": bool(in_it.size or (n and x[-1] >= s.x1)),
                    "passed": False, "reason": None, "footfalls": int(in_it.size)}
            if not item["reached"]:
                item["reason"] = "not reached"
            elif task.name == "HILL" and s.gamma:
                a = math.radians(s.gamma)
                # distance along the ground from each footfall to the next, while on this incline
                j = in_it[in_it >= 1]
                gain = (x[j] - x[j - 1]) * math.cos(a) + (z[j] - z[j - 1]) * math.sin(a)
                bad = np.flatnonzero(gain < completion.RISE_MIN_M)
                item["reason"] = f"footfall {int(j[bad[0]]) + 1} did not climb" if bad.size else None
            elif task.name == "ICE" and s.gamma is not None:
                slips = rec[in_it, kn.R_SLIP]
                bad = np.flatnonzero(slips > ice.MAX_SLIP_M)
                item["reason"] = (f"footfall {int(in_it[bad[0]]) + 1} slipped {slips[bad[0]] * 100:.0f} cm"
                                  if bad.size else None)
            item["passed"] = item["reason"] is None
            obstacles_out.append(item)
        if reason is None and task.name == "ICE" and speed < task.goal.min_speed_m_s:
            reason = f"too slow on the ice: {speed:.2f} m/s (at least {task.goal.min_speed_m_s:g})"
        if reason is None and (not n or x[-1] < stretches[-1].x0):
            reason = "did not reach the last stretch"
    if reason is None:
        bad = [i for i, o in enumerate(obstacles_out) if not o["passed"]]
        if bad:
            o = obstacles_out[bad[0]]
            reason = f"obstacle {bad[0] + 1} (γ {o['gamma']}): {o['reason']}"
    return CourseRun(course=course, character=character, done=reason is None, reason=reason, footfalls=n,
                     status=status.name.lower(),
                     obstacles=obstacles_out, controllers=controllers,
                     footfall_x=[round(float(v), 4) for v in x], footfall_z=[round(float(v), 4) for v in z],
                     sim_time_s=float(ep.end_time_s[0]), distance_m=float(ep.distance_m[0]), max_penetration_m=pen)
