"""Courses for a finished job: its path's controllers used online over several obstacles in one
run (`stepstone.course`), recorded for replay. Results are cached per (job, character, course
document, the path points' gamma and theta).

A course run is one simulation of ~40 footfalls (~0.5 s of CPU); it takes one of the motion slots
(STEPSTONE_MOTION_WORKERS, shared with /motion and the video renders): with every slot taken, a
request for an uncached course is refused with `motion.Busy` at once (the API's 503 with
Retry-After). Cached courses are always served.
"""

from __future__ import annotations

import json
import re
import threading
from collections import OrderedDict

from stepstone import continuation, course, replay, simulation
from stepstone.characters import get_character
from stepstone.errors import InvalidInput
from stepstone_service import paths
from stepstone_service.motion import Busy
from stepstone_service.records import JobRecord, PointRecord

__all__ = ["Busy", "CourseRefused", "NoPoints", "course_names", "course_walk", "courses_public", "document_schema"]

CACHE_SIZE = 16  # a course's motion is ~1000 frames: larger than a /motion answer
_cache: OrderedDict[tuple, dict] = OrderedDict()
_cache_lock = threading.Lock()


class CourseRefused(InvalidInput):
    """The course asked for cannot be walked: each problem as (loc within the course field, reason).
    `loc` is () for the course as a whole, else the document's field (("segments", 0, "gamma"))."""

    def __init__(self, items: list[tuple[tuple[str | int, ...], str]]):
        self.items = items
        super().__init__("; ".join(msg for _, msg in items))


class NoPoints(InvalidInput):
    """The job has no path points yet: there are no controllers to walk a course with."""


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _field_loc(field: str) -> tuple[str | int, ...] | None:
    """ "segments[0].gamma" as ("segments", 0, "gamma"); None when it is not a field path."""
    loc: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(field):
        between = field[pos:m.start()]
        if between not in ("", "."):
            return None
        loc.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    return tuple(loc) if loc and pos == len(field) else None


def problem_items(problems: list[str]) -> list[tuple[tuple[str | int, ...], str]]:
    """`course.InvalidCourse.problems` ("field: reason") as (loc, reason); "course: ..." (the
    document as a whole) and anything not shaped so as ((), the text)."""
    out = []
    for text in problems:
        field, sep, reason = text.partition(": ")
        loc = _field_loc(field) if sep else None
        if loc is None:
            out.append(((), text))
        else:
            out.append((() if loc == ("course",) else loc, reason))
    return out


def document_schema() -> dict:
    """The JSON Schema of a course document (`stepstone.course/1`), for the API's OpenAPI schema.
    `course.parse` is the one validation: it checks more than this says (each γ within the task's
    range, the footfall counts), every problem named with its field."""
    segment = {"type": "object", "additionalProperties": False, "properties": {
        "gamma": {"type": ["number", "null"], "description": "the obstacle's γ in the task's unit (a step's rise, "
                                                              "a slope, a friction); null: plain ground (HILL, ICE)"},
        "footfalls": {"type": "integer", "minimum": 1, "maximum": int(course.MAX_FOOTFALLS),
                      "description": "STEPUP: footfalls from this step's invoking footfall to the next one's"},
        "length_m": {"type": "number", "minimum": 0.2, "maximum": 100.0,
                     "description": "HILL, ICE: the stretch's length along the ground"}}}
    return {"type": "object", "title": "CourseDocument", "additionalProperties": False,
            "description": f"a course document ({course.SCHEMA}); every field is checked, each problem named "
                           "with its field",
            "required": ["task", "segments"],
            "properties": {
                "schema": {"type": "string", "enum": [course.SCHEMA]},
                "name": {"type": "string", "minLength": 1, "maxLength": 80},
                "title": {"type": "string"},
                "task": {"type": "string", "enum": list(course.TASKS)},
                "footfalls": {"type": "integer", "minimum": 4, "maximum": int(course.MAX_FOOTFALLS),
                              "description": "HILL, ICE: the footfalls the walker makes in all (STEPUP: leave it out, "
                                             "it follows from lead_footfalls and the segments)"},
                "segments": {"type": "array", "minItems": 1, "maxItems": course.MAX_SEGMENTS, "items": segment},
                "lead_footfalls": {"type": "integer", "minimum": 1, "maximum": 20,
                                   "description": "STEPUP: flat footfalls before the first step's invoking one"},
                "jitter_m": {"type": "number", "minimum": 0, "maximum": course.MAX_JITTER_M,
                             "description": "STEPUP: each step's edge moves by up to this, seeded"},
                "seed": {"type": "integer", "minimum": 0, "maximum": 2**32 - 1}}}


def course_names() -> list[str]:
    return list(course.COURSES)


def courses_public() -> list[dict]:
    """The built-in courses' documents (`Course.public()`: name, task, title, footfalls, segments)."""
    return [course.named(name).public() for name in course.COURSES]


def _parse(spec: str | dict, character: str) -> course.Course:
    if isinstance(spec, str):
        try:
            return course.named(spec, character)
        except course.InvalidCourse as err:  # a built-in course this character's task cannot take
            raise CourseRefused([((), f"course {spec!r}: {p}") for p in err.problems]) from None
        except InvalidInput as err:
            raise CourseRefused([((), str(err))]) from None
    if not isinstance(spec, dict):
        got = ("null" if spec is None else "a boolean" if isinstance(spec, bool) else "a number"
               if isinstance(spec, (int, float)) else "an array" if isinstance(spec, list) else type(spec).__name__)
        raise CourseRefused([((), f"must be a course's name (GET /api/courses) or a course document (a JSON object), "
                                 f"got {got}")])
    try:
        return course.parse(spec, character)
    except course.InvalidCourse as err:
        raise CourseRefused(problem_items(err.problems)) from None


def _cached(key: tuple) -> dict | None:
    with _cache_lock:
        out = _cache.get(key)
        if out is not None:
            _cache.move_to_end(key)
        return out


def _store(key: tuple, value: dict) -> None:
    with _cache_lock:
        _cache[key] = value
        _cache.move_to_end(key)
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)


def _checked_path(job: JobRecord, points: list[PointRecord], chosen: course.Course):
    """The job's path, once the course is of its task and asks for no gamma beyond it (the
    checks `walk_course` makes, here before a slot is taken)."""
    path = paths.job_path(job, points)
    try:
        if chosen.task != path.task:
            raise InvalidInput(f"course {chosen.name!r} is a {chosen.task} course, and job {job.id} runs {path.task}")
        course.check_path_covers(chosen, job.spec.task_for(), path.gamma_reached)
    except InvalidInput as err:
        raise CourseRefused([((), str(err))]) from None
    return path


def _walk(job: JobRecord, path, chosen: course.Course) -> dict:
    try:
        run = continuation.walk_course(path, chosen, character=job.character, record=True)
    except InvalidInput as err:  # checked before; walk_course checks again
        raise CourseRefused([((), str(err))]) from None
    planar = get_character(job.character).planar
    # frames are recorded every `every` physics steps (as simulation.run_stepped does: 33 ms at
    # 1 ms steps) and once more where the run stopped
    dt = float(run.model.opt.timestep)
    every = int(round(1.0 / (simulation.RECORD_FPS * dt)))
    times = [round(k * every * dt, 4) for k in range(len(run.qpos) - 1)]
    times.append(round(max(float(run.sim_time_s), times[-1] if times else 0.0), 4))
    return {"course": chosen.public(), "result": run.public(),
            "motion": {"task": chosen.task, "character": job.character, "course": chosen.name,
                       "fps": simulation.RECORD_FPS, "view": "side" if planar else "3d",
                       **replay.scene_frames(run.model, run.qpos, planar=planar, mocap_pos=run.mocap_pos),
                       "frame_times_s": times}}


def course_walk(job: JobRecord, points: list[PointRecord], course_spec: str | dict, *,
                slots: threading.Semaphore | None = None) -> dict:
    """Walk a course (a built-in one by name, or a `stepstone.course/1` document) with the job's
    path: {"job_id", "course": the course's document, "result": `CourseRun.public()` (done, reason,
    footfalls, obstacles, controllers, ...), "motion": the run as a replay (task, character, fps,
    view, geoms, moving, frames, frame_times_s)}.

    Raises NoPoints for a job without points, CourseRefused for a course that cannot be walked
    with this job (unknown name, a bad document — each problem with its field —, another task, a
    gamma beyond the path), Busy when every slot is taken. A course the walker fails is a result
    (done false, with the reason), not an error."""
    if not points:
        raise NoPoints(f"job {job.id} has no path points yet")
    chosen = _parse(course_spec, job.character)
    path = _checked_path(job, points, chosen)
    doc = json.dumps(chosen.public(), sort_keys=True)
    key = (job.id, job.character, doc,
           tuple((float(p.gamma), tuple(float(v) for v in p.theta.values())) for p in points))
    out = _cached(key)
    if out is None:
        if slots is not None and not slots.acquire(blocking=False):
            raise Busy("every motion slot is simulating")
        try:
            out = _cached(key)  # another request may have walked it meanwhile
            if out is None:
                out = _walk(job, path, chosen)
                _store(key, out)
        finally:
            if slots is not None:
                slots.release()
    return {"job_id": job.id, **out}
