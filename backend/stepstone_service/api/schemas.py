"""Request and response schemas (the JobCreate / JobPublic / JobsPublic ladder); requests are run specs."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema, create_model

from stepstone.methods.path import SCHEMA, STOP_REASONS, point_fields
from stepstone.region import RegionSpec
from stepstone.runspec import MAX_BUDGET, ExperimentSpec, RobustOptions, RunOptions, RunSpec
from stepstone_service import courses

_STRICT = ConfigDict(extra="forbid")

# A request body is the run spec itself: the API, the CLI and the runner build and check runs
# through stepstone.runspec (RunSpec.check is the one validation, with the server's budget cap).
JobOptions = RunOptions
JobCreate = RunSpec
ExperimentCreate = ExperimentSpec
RegionCreate = RegionSpec  # POST /api/regions: a 2-D continuation job (stepstone.region)


class ResumeRequest(BaseModel):
    model_config = _STRICT
    budget: int | None = Field(None, ge=1, strict=True, json_schema_extra={"maximum": MAX_BUDGET},  # check() caps it
                               description="a new budget: more than the evaluations spent (for a finished job, "
                                           "more than its budget), at most the server's cap")


class ErrorItem(BaseModel):
    type: str = Field(..., description="a stable word for the kind of problem (value_error, not_found, busy, ...)")
    loc: list[str | int] = Field(..., description='where: ["body", "budget"], ["query", "gamma"], ["header", '
                                                  '"authorization"], ["path"]; empty for the request as a whole')
    msg: str


class ErrorPublic(BaseModel):
    """Every refusal, whatever its status (401, 404, 409, 413, 415, 422, 429, 503, ...)."""

    detail: list[ErrorItem]


class JobPublic(BaseModel):
    id: int
    experiment_id: int | None
    task: str
    method: str
    character: str
    budget: int
    seed: int
    options: dict[str, Any]
    state: str
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    age_s: float
    gamma0: float
    gamma_target: float
    gamma_unit: str
    gamma_reached: float | None
    evaluations: int
    simulations: int
    best_f: float | None
    stop_reason: str | None
    failure_reason: str | None
    wall_s: float
    points_count: int
    attempts: int
    cancel_requested: bool
    final: dict[str, Any] | None
    kind: Literal["path", "region"] = Field("path", description="one continuation path, or a region "
                                                                "(GET /api/jobs/{id}/region)")
    region: dict[str, Any] | None = Field(None, description="a region job's spec (POST /api/regions)")
    model: dict[str, Any] | None = Field(None, description="what its controllers were tuned on besides θ, as "
                                                          "the runner that first ran it had it: `physics` and "
                                                          "`controller`, as in its path document; null: not "
                                                          "recorded (not run yet, or stored before it was)")


class JobsPublic(BaseModel):
    data: list[JobPublic]
    count: int
    limit: int
    offset: int


class ExperimentPublic(BaseModel):
    id: int
    task: str
    methods: list[str]
    budget: int
    seed: int
    character: str
    options: dict[str, Any]
    compare_gamma: float | None
    created_at: dt.datetime
    state: str
    jobs: list[JobPublic]


class ExperimentsPublic(BaseModel):
    data: list[ExperimentPublic]
    count: int
    limit: int
    offset: int


# A point as the API shows it: its seq and PathPoint's fields (stepstone.methods.path), whatever they are.
PointPublic = create_model("PointPublic", seq=(int, ...), **{name: (tp, ...) for name, tp in point_fields().items()})


class PointsPublic(BaseModel):
    job_id: int
    data: list[PointPublic]
    count: int
    last_seq: int


class RegionPointPublic(BaseModel):
    sub: int = Field(..., description="the sub-run (spine, rib or line) that made it")
    i: int = Field(..., description="its place on that sub-run's path")
    role: Literal["spine", "rib", "line"]
    gamma: float
    value: float = Field(..., description="its value on the region's axis")
    f: float
    kind: str
    evaluations: int
    survived: float | None = Field(None, description="a robust region's: the share of its step's K scenarios it "
                                                      "survived when stored (else null)")


class RegionAxisPublic(BaseModel):
    model_config = ConfigDict(extra="allow")
    name: str
    unit: str
    from_: float = Field(..., alias="from")
    to: float


class RegionPublic(BaseModel):
    """A region job's map: the box, every controller so far, its sub-runs and, once finished, the
    dense check of theta(gamma, value) at the box's cell centres."""

    model_config = ConfigDict(populate_by_name=True)
    job_id: int
    state: str
    task: str
    character: str
    method: str
    strategy: str
    axes: list[RegionAxisPublic]
    points: list[RegionPointPublic]
    subruns: list[dict[str, Any]]
    refine: int = Field(..., description="rounds of refinement asked for")
    extend_ribs: bool = Field(False, description="whether refinement also continues ribs that ran out of budget")
    gamma_margin: float = Field(0.0, description="how much farther along gamma every controller also does the task")
    interpolation: str = Field("linear", description="theta(gamma, value) between two lines: 'linear' (blended), "
                                                     "or 'line-before-up' / 'line-before-down' (a gamma margin's: "
                                                     "the controller of a line before the point, nearer gamma0)")
    robust: RobustOptions | None = Field(None, description="the robust evaluation of every sub-run (null: off)")
    refinement: list[dict[str, Any]] = Field(..., description="per round run so far: centres probed, "
                                                              "how many failed, the gammas of the ribs it added "
                                                              "and of the ribs it continued (extended)")
    evaluations: int
    budget: int
    check: dict[str, Any] | None


class ControllerPublic(BaseModel):
    job_id: int
    task: str
    gamma: float
    gamma_unit: str
    theta: dict[str, float]
    units: dict[str, str]


class RegionControllerPublic(ControllerPublic):
    """A region's controller: at gamma and a value on the region's axis."""

    axis: str
    value: float
    axis_unit: str


# --- courses (POST /api/jobs/{id}/course): a built-in course by name, or a course document. The
# document is checked by stepstone.course.parse (every problem with its field, a 422 located at
# ["body", "course", <field>, ...]), so pydantic takes any JSON here and the schema documents it.

CourseSpec = Annotated[Any, WithJsonSchema({
    "oneOf": [{"type": "string", "description": "a built-in course's name (GET /api/courses)",
               "examples": courses.course_names()}, courses.document_schema()],
    "description": "a built-in course by name, or a course document of your own"})]


class CourseRequest(BaseModel):
    """Walk a course with the job's path: its controllers used online, θ(γ) of what lies ahead."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"course": "changing-slope"}, {
        "course": {"task": "HILL", "name": "two-slopes", "footfalls": 30,
                   "segments": [{"gamma": 10, "length_m": 3}, {"gamma": 20, "length_m": 10}]}}]})
    course: CourseSpec = Field(..., description="a course's name (GET /api/courses) or a course document "
                                                "(stepstone.course/1)")


_RESULT = ConfigDict(extra="allow")


class CourseObstacle(BaseModel):
    model_config = _RESULT
    gamma: float | None
    reached: bool
    passed: bool
    reason: str | None


class CourseResult(BaseModel):
    """`stepstone.course.CourseRun.public()`: done or why not, per obstacle, per footfall."""

    model_config = _RESULT
    done: bool
    reason: str | None = Field(..., description="why the course is not done (the first broken rule); null if done")
    footfalls: int
    status: str
    obstacles: list[CourseObstacle]
    controllers: list[dict[str, Any]] = Field(..., description="per footfall that switched: the γ the controller "
                                                               "ran (null: nominal)")
    sim_time_s: float
    distance_m: float


class CourseMotion(BaseModel):
    """The run as the replay draws it (the format of /motion, without its γ, result and checks)."""

    model_config = _RESULT
    task: str
    character: str
    course: str
    fps: int
    view: Literal["side", "3d"]
    geoms: list[dict[str, Any]]
    moving: list[int]
    frames: list[list[list[float]]]
    frame_times_s: list[float]


class CourseWalkPublic(BaseModel):
    job_id: int
    course: dict[str, Any] = Field(..., description="the course's document, as checked (stepstone.course/1)")
    result: CourseResult
    motion: CourseMotion


# --- the path document (stepstone.path/2, `continuation.path_document`), for the OpenAPI schema of
# GET /api/jobs/{id}/path and the published JSON Schema docs/path-schema.json (`path_json_schema()`)

_DOC = ConfigDict(extra="forbid")
_OPEN = ConfigDict(extra="allow")


class PathParameter(BaseModel):
    model_config = _DOC
    name: str
    field: str
    states: list[int]
    unit: str
    nominal: float
    lower: float
    upper: float
    window: float


PathDocumentPoint = create_model("PathDocumentPoint", __config__=_DOC,
                                 **{name: (tp, ...) for name, tp in point_fields().items()})


class PathEvent(BaseModel):
    model_config = _OPEN
    kind: str
    gamma: float
    evaluations: int


class Robustness(BaseModel):
    model_config = _OPEN
    share: float
    survived: int
    runs: int
    reasons: list[str]


class WalksOn(BaseModel):
    model_config = _OPEN
    gamma: float
    done: bool
    reason: str | None
    walked_on: int
    of: int
    measures: dict[str, Any]


class Interpolation(BaseModel):
    model_config = _OPEN
    share: float | None
    done: int | None = None
    samples: int
    failed_at: list[dict[str, Any]]


class FinalReport(BaseModel):
    """`continuation.final_report`: quality at the comparison gamma, robustness, walks on,
    the interpolation check."""

    model_config = _OPEN
    gamma: float
    f: float
    compare_gamma: float
    f_compare: float | None
    fails_at_compare: bool
    robustness: Robustness | None = None
    # with the robustness_report_runs option: continuation.robustness_report, the final controller under the
    # perturbation family (stepstone.perturb), survival per kind and magnitude
    robustness_report: dict[str, Any] | None = None
    walks_on: WalksOn
    walks_on_compare: WalksOn | None = None
    interpolation: Interpolation


class PathPhysics(BaseModel):
    """`Task.physics`: the model settings the path's task ran, where they differ from its
    character's (null: the character's own)."""

    model_config = _DOC
    timestep_s: float | None
    foot_condim: int | None
    torsion_scale: float | None = Field(None, description="the factor on every surface's torsional friction; "
                                                          "absent where the model keeps the character's")
    leg_contacts: bool | None = Field(None, description="true where the left and right legs collide with each "
                                                         "other; absent where, as in the character's model, "
                                                         "they collide with the world only")


class PathController(BaseModel):
    """`Character.controller_stamp`: the character's control-law revision and the constants it
    reads (gains, the state machine's and the stop rules' thresholds), by name."""

    model_config = _DOC
    revision: int
    constants: dict[str, float]


class PathJob(BaseModel):
    model_config = _DOC
    id: int
    experiment_id: int | None
    state: str


class PathExperiment(BaseModel):
    model_config = _DOC
    task: str
    seed: int
    methods: list[str]


class PathDocument(BaseModel):
    """A solution path: the points, the spec they were run with, every parameter with its unit,
    the resolved gammas, the final report and the software versions."""

    model_config = _DOC
    schema_: Literal[SCHEMA] = Field(..., alias="schema")  # type: ignore[valid-type]
    task: str
    method: str
    character: str
    physics: PathPhysics | None = Field(None, description="the model it ran on; absent in documents written "
                                                          "before it was added")
    controller: PathController | None = Field(None, description="the controller it was adapted under; absent "
                                                                "in documents written before it was added")
    parameters: list[PathParameter]
    theta0: dict[str, float]
    points: list[PathDocumentPoint]
    events: list[PathEvent]
    evaluations: int
    simulations: int
    stop_reason: Literal[tuple(STOP_REASONS)] | None  # type: ignore[valid-type]
    gamma_reached: float | None
    seed: int
    budget: int
    gamma_unit: str
    gamma0: float
    delta_gamma: float
    gamma_target: float
    options: RunOptions
    spec: RunSpec | None = Field(None, description="absent in documents written before it was added")
    final: FinalReport | None
    versions: dict[str, str]
    job: PathJob | None = Field(None, description="the job, in a document the service wrote")
    experiment: PathExperiment | None = Field(None, description="the experiment, in a reproduction's document")


def path_json_schema() -> dict:
    """The JSON Schema (2020-12) of a path document, as published in docs/path-schema.json."""
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **PathDocument.model_json_schema(by_alias=True), "title": SCHEMA}
