"""Storage: jobs, experiments, path points and events, on SQLite or PostgreSQL.

The rules every backend keeps (the storage test suite runs on both):
- Records returned are immutable snapshots (records.py); ORM rows stay here.
- A job is claimed by one runner at a time: `claim_job` is atomic (PostgreSQL
  `FOR UPDATE SKIP LOCKED`; SQLite a conditional update inside BEGIN IMMEDIATE)
  and takes queued jobs and running jobs whose lease has gone stale.
- Every write a runner makes for a job is fenced by its lease: if another
  runner has taken the job over, the write is refused (returns False) and the
  old runner must drop the job.
- A continuation step's points, progress, checkpoint and events are written in
  one transaction, so a checkpoint never lags or leads the stored path.
- Event ids only grow, and within a stream (one experiment's events, or one job's) they become
  visible in id order: an id is never committed after a larger id of the same stream was readable.
  So a reader that has seen id N will never see a new id below N, and SSE clients resume after the
  last id they saw without losing or repeating an event. SQLite gets this from BEGIN IMMEDIATE (one
  writer at a time, holding the lock from before the insert to the commit); PostgreSQL, where ids
  are assigned at INSERT and become visible at COMMIT, from `_order_events`.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from typing import Any

from sqlalchemy import and_, func, or_, select, text, update
from sqlalchemy.orm import Session, sessionmaker

from stepstone import tasks
from stepstone.methods.path import PathPoint, point_fields
from stepstone.region import RegionSpec
from stepstone.runspec import ExperimentSpec, RunOptions, RunSpec
from stepstone_service import db
from stepstone_service.models import Event, Experiment, Job, Point
from stepstone_service.records import ACTIVE_STATES, JOB_STATES, EventRecord, ExperimentRecord, JobRecord, PointRecord

# Advisory lock spaces (pg_advisory_xact_lock(space, key)) for the event streams; 727274, the
# migration lock (db.py), is a one-key lock and never meets these two-key ones.
_STREAM_EXPERIMENT, _STREAM_JOB = 0x57E9, 0x57EA


class NotFound(LookupError):
    pass


class Conflict(RuntimeError):
    """The request conflicts with the stored state; `loc` names the field that does, if one does."""

    def __init__(self, message: str, loc: tuple = ()):
        super().__init__(message)
        self.loc = loc


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _aware(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


def _job_record(j: Job) -> JobRecord:
    return JobRecord(
        id=j.id, experiment_id=j.experiment_id, task=j.task, method=j.method, character=j.character,
        budget=j.budget, seed=j.seed, options=dict(j.options or {}), state=j.state,
        created_at=_aware(j.created_at), started_at=_aware(j.started_at), finished_at=_aware(j.finished_at),
        gamma_reached=j.gamma_reached, evaluations=j.evaluations, simulations=j.simulations, best_f=j.best_f,
        stop_reason=j.stop_reason, failure_reason=j.failure_reason, wall_s=j.wall_s,
        points_count=j.points_count, attempts=j.attempts, cancel_requested=j.cancel_requested,
        lease_owner=j.lease_owner, lease_expires_at=_aware(j.lease_expires_at),
        final=dict(j.final) if j.final else None, region=dict(j.region) if j.region else None,
        model=dict(j.model) if j.model else None)


_POINT_FIELDS = tuple(point_fields())


def _point_record(p: Point) -> PointRecord:
    return PointRecord(job_id=p.job_id, seq=p.seq, **{
        k: dict(v) if isinstance(v, dict) else v for k, v in ((k, getattr(p, k)) for k in _POINT_FIELDS)})


def _event_record(e: Event) -> EventRecord:
    return EventRecord(id=e.id, job_id=e.job_id, experiment_id=e.experiment_id, type=e.type,
                       data=dict(e.data), created_at=_aware(e.created_at))


def resume_refusal(job: Job | JobRecord, budget: int | None) -> Conflict | None:
    """Why resuming this job (with this new budget) is refused, or None: only a job that is not
    queued or running resumes; a finished one only if it spent its budget, and with a larger one;
    a new budget must be larger than the evaluations already spent; a job adapted on another model
    or controller than this version's (`tasks.model_mismatch`) does not resume: its path would
    mix two controllers."""
    if job.state in ACTIVE_STATES:
        return Conflict(f"job {job.id} is {job.state}; only finished, failed or cancelled jobs resume")
    changed = tasks.model_mismatch(job.model, job.task, job.character)
    if changed is not None:
        return Conflict(f"job {job.id} does not resume here: {changed}")
    if job.region is not None and (budget is not None or job.state == "finished"):
        return Conflict(f"job {job.id} is a region: its budgets are its spec's, and a finished region is done; "
                        "only a cancelled or failed one resumes", ("body", "budget") if budget is not None else ())
    if job.state == "finished" and job.stop_reason != "budget spent":
        return Conflict(f"job {job.id} finished ({job.stop_reason}); resuming would not change it")
    if budget is not None and budget <= job.evaluations:
        return Conflict(f"budget {budget} must be larger than the {job.evaluations} evaluations already spent",
                        ("body", "budget"))
    if job.state == "finished" and (budget is None or budget <= job.budget):
        return Conflict(f"job {job.id} spent its budget of {job.budget}; resume it with a larger one",
                        ("body", "budget"))
    return None


def _job_summary(j: Job) -> dict[str, Any]:
    return {"id": j.id, "state": j.state, "method": j.method, "task": j.task,
            "gamma_reached": j.gamma_reached, "evaluations": j.evaluations, "best_f": j.best_f,
            "stop_reason": j.stop_reason, "failure_reason": j.failure_reason, "points_count": j.points_count}


# The orders a list can be sorted in ("-" for descending); ties go by id in the same direction.
SORTS = ("-created_at", "created_at", "-id", "id")


def _order(model, sort: str) -> tuple:
    if sort not in SORTS:
        raise ValueError(f"unknown sort {sort!r}; known: {', '.join(SORTS)}")
    desc = sort.startswith("-")
    cols = (model.created_at, model.id) if sort.lstrip("-") == "created_at" else (model.id,)
    return tuple(c.desc() if desc else c.asc() for c in cols)


def _has_job(*conds):
    """The experiment has a job meeting the conditions."""
    return select(Job.id).where(Job.experiment_id == Experiment.id, *conds).exists()


def _experiment_in_state(state: str):
    """An experiment's state from its jobs', as the API shows it (api/convert.experiment_state):
    running if any job runs, else queued if any is queued, else failed if any failed, else
    cancelled if every job was cancelled, else finished."""
    def any_in(*states):
        return _has_job(Job.state.in_(states))

    if state == "running":
        return any_in("running")
    if state == "queued":
        return and_(~any_in("running"), any_in("queued"))
    if state == "failed":
        return and_(~any_in(*ACTIVE_STATES), any_in("failed"))
    if state == "cancelled":
        return and_(any_in("cancelled"), ~any_in(*(s for s in JOB_STATES if s != "cancelled")))
    if state == "finished":
        return and_(~any_in(*ACTIVE_STATES, "failed"), or_(any_in("finished"), ~any_in(*JOB_STATES)))
    raise ValueError(f"unknown state {state!r}; known: {', '.join(JOB_STATES)}")


class Storage:
    def __init__(self, url: str, *, migrate: bool = True):
        self.url = db.normalise_url(url)
        if migrate:
            db.upgrade(self.url)
        self._read_engine, self._write_engine = db.make_engines(self.url)
        self._read = sessionmaker(self._read_engine, expire_on_commit=False)
        self._write = sessionmaker(self._write_engine, expire_on_commit=False)
        self.dialect = self._write_engine.dialect.name
        self.writes = 0  # write transactions this Storage has run (the API's response cache reads it)

    def close(self) -> None:
        self._read_engine.dispose()
        self._write_engine.dispose()

    @contextmanager
    def _reading(self):
        with self._read() as s, s.begin():
            yield s

    @contextmanager
    def _writing(self):
        try:
            with self._write() as s, s.begin():
                yield s
        finally:  # committed or not: a reader of this process must not trust what it cached before
            self.writes += 1

    def ping(self) -> bool:
        with self._reading() as s:
            return s.execute(select(1)).scalar() == 1

    def changes_since(self, after: int) -> dict[int, int]:
        """Each job with events after id `after`, and its newest event id (the API's response
        cache drops what changed). One grouped query on a plain connection."""
        with self._read_engine.connect() as conn:
            q = select(Event.job_id, func.max(Event.id)).where(Event.id > after).group_by(Event.job_id)
            return {int(job): int(last) for job, last in conn.execute(q)}

    def latest_event_id(self) -> int:
        """The newest event's id: every write to a job or an experiment adds an event, so this
        changes whenever anything a read shows does (the API's response cache keys on it). One
        indexed query on a plain connection, no session: it is asked for often."""
        with self._read_engine.connect() as conn:
            return int(conn.execute(select(func.max(Event.id))).scalar() or 0)

    # --- creating

    def create_job(self, spec: RunSpec) -> JobRecord:
        """Queue a checked spec (`RunSpec.check()`: names canonical, defaults resolved)."""
        with self._writing() as s:
            return _job_record(self._new_job(s, spec, None))

    def create_region_job(self, spec: RegionSpec, *, budget: int) -> JobRecord:
        """Queue a checked region spec (`RegionSpec.check()`); `budget` bounds the evaluations its
        family may spend (`Region.budget()`: exact once the ribs are planned)."""
        with self._writing() as s:
            job = Job(task=spec.task, method=spec.method, budget=budget, seed=spec.seed, character=spec.character,
                      options=RunOptions().model_dump(), region=spec.model_dump(mode="json"), experiment_id=None,
                      state="queued", created_at=utcnow(), evaluations=0, simulations=0, wall_s=0.0,
                      points_count=0, attempts=0, cancel_requested=False)
            s.add(job)
            s.flush()
            self._event(s, job, "state")
            return _job_record(job)

    def _new_job(self, s: Session, spec: RunSpec, experiment_id: int | None) -> Job:
        job = Job(task=spec.task, method=spec.method, budget=spec.budget, seed=spec.seed, character=spec.character,
                  options=spec.options.model_dump(), experiment_id=experiment_id, state="queued", created_at=utcnow(),
                  evaluations=0, simulations=0, wall_s=0.0, points_count=0, attempts=0, cancel_requested=False)
        s.add(job)
        s.flush()
        self._event(s, job, "state")
        return job

    def create_experiment(self, spec: ExperimentSpec) -> ExperimentRecord:
        """Queue a checked experiment spec: one job per method."""
        with self._writing() as s:
            exp = Experiment(task=spec.task, methods=list(spec.methods), budget=spec.budget, seed=spec.seed,
                             character=spec.character, options=spec.options.model_dump(),
                             compare_gamma=spec.options.compare_gamma, created_at=utcnow())
            s.add(exp)
            s.flush()
            ids = [self._new_job(s, run, exp.id).id for run in spec.runs()]
            return self._experiment_record(exp, ids)

    def import_experiment(self, *, task: str, seed: int, budget: int, character: str, options: dict,
                          compare_gamma: float | None, jobs: Sequence[dict]) -> ExperimentRecord:
        """Store a finished experiment from path documents (the reproduction's examples).
        Each job dict has method, points (as stored), evaluations, simulations, stop_reason, final, and
        model (the document's `physics` and `controller`; None where it names neither)."""
        with self._writing() as s:
            now = utcnow()
            exp = Experiment(task=task, methods=[j["method"] for j in jobs], budget=budget, seed=seed,
                             character=character, options=options, compare_gamma=compare_gamma, created_at=now)
            s.add(exp)
            s.flush()
            ids = []
            for j in jobs:
                pts = j["points"]
                job = Job(task=task, method=j["method"], budget=budget, seed=seed, character=character,
                          options=options, experiment_id=exp.id, state="finished", created_at=now, started_at=now,
                          finished_at=now, gamma_reached=pts[-1]["gamma"] if pts else None,
                          evaluations=j["evaluations"], simulations=j["simulations"],
                          best_f=pts[-1]["f"] if pts else None, stop_reason=j["stop_reason"],
                          wall_s=pts[-1]["wall_s"] if pts else 0.0, points_count=len(pts), attempts=0,
                          cancel_requested=False, final=j.get("final"), model=j.get("model"))
                s.add(job)
                s.flush()
                for seq, p in enumerate(pts):
                    s.add(Point(job_id=job.id, seq=seq, **PathPoint.from_json(p).to_json()))
                self._event(s, job, "state")
                ids.append(job.id)
            return self._experiment_record(exp, ids)

    # --- reading

    def get_job(self, job_id: int) -> JobRecord:
        with self._reading() as s:
            job = s.get(Job, job_id)
            if job is None:
                raise NotFound(f"no job {job_id}")
            return _job_record(job)

    def list_jobs(self, *, state: str | None = None, task: str | None = None, method: str | None = None,
                  character: str | None = None, experiment_id: int | None = None, sort: str = "-created_at",
                  limit: int = 50, offset: int = 0) -> tuple[list[JobRecord], int]:
        """A page of jobs and how many match. Filters take canonical names (the API checks them)."""
        conds = [c for c in (Job.state == state if state else None, Job.task == task if task else None,
                             Job.method == method if method else None,
                             Job.character == character if character else None,
                             Job.experiment_id == experiment_id if experiment_id is not None else None)
                 if c is not None]
        with self._reading() as s:
            where = and_(*conds) if conds else True
            total = s.execute(select(func.count()).select_from(Job).where(where)).scalar_one()
            rows = s.execute(select(Job).where(where).order_by(*_order(Job, sort)).limit(limit)
                             .offset(offset)).scalars()
            return [_job_record(j) for j in rows], total

    def get_checkpoint(self, job_id: int) -> dict | None:
        with self._reading() as s:
            job = s.get(Job, job_id)
            if job is None:
                raise NotFound(f"no job {job_id}")
            return job.checkpoint

    def _experiment_record(self, exp: Experiment, job_ids: list[int]) -> ExperimentRecord:
        return ExperimentRecord(id=exp.id, task=exp.task, methods=list(exp.methods), budget=exp.budget,
                                seed=exp.seed, character=exp.character, options=dict(exp.options or {}),
                                compare_gamma=exp.compare_gamma, created_at=_aware(exp.created_at),
                                job_ids=job_ids)

    def get_experiment(self, experiment_id: int) -> ExperimentRecord:
        with self._reading() as s:
            exp = s.get(Experiment, experiment_id)
            if exp is None:
                raise NotFound(f"no experiment {experiment_id}")
            ids = list(s.execute(select(Job.id).where(Job.experiment_id == exp.id).order_by(Job.id)).scalars())
            return self._experiment_record(exp, ids)

    def list_experiments(self, *, state: str | None = None, task: str | None = None, method: str | None = None,
                         character: str | None = None, sort: str = "-created_at", limit: int = 50,
                         offset: int = 0) -> tuple[list[ExperimentRecord], int]:
        """A page of experiments and how many match: `method` is one of its methods, `state` the
        experiment's state as `_experiment_in_state` derives it from its jobs'."""
        conds = [c for c in (Experiment.task == task if task else None,
                             Experiment.character == character if character else None,
                             _has_job(Job.method == method) if method else None,
                             _experiment_in_state(state) if state else None) if c is not None]
        with self._reading() as s:
            where = and_(*conds) if conds else True
            total = s.execute(select(func.count()).select_from(Experiment).where(where)).scalar_one()
            exps = list(s.execute(select(Experiment).where(where).order_by(*_order(Experiment, sort)).limit(limit)
                                  .offset(offset)).scalars())
            ids: dict[int, list[int]] = {e.id: [] for e in exps}
            if exps:
                for jid, eid in s.execute(select(Job.id, Job.experiment_id)
                                          .where(Job.experiment_id.in_(list(ids))).order_by(Job.id)):
                    ids[eid].append(jid)
            return [self._experiment_record(e, ids[e.id]) for e in exps], total

    def points(self, job_id: int, *, after: int = -1, limit: int | None = None) -> list[PointRecord]:
        with self._reading() as s:
            if s.get(Job, job_id) is None:
                raise NotFound(f"no job {job_id}")
            q = select(Point).where(Point.job_id == job_id, Point.seq > after).order_by(Point.seq)
            if limit is not None:
                q = q.limit(limit)
            return [_point_record(p) for p in s.execute(q).scalars()]

    def events(self, *, job_id: int | None = None, experiment_id: int | None = None, after: int = 0,
               limit: int = 500) -> list[EventRecord]:
        with self._reading() as s:
            q = select(Event).where(Event.id > after)
            if job_id is not None:
                q = q.where(Event.job_id == job_id)
            if experiment_id is not None:
                q = q.where(Event.experiment_id == experiment_id)
            return [_event_record(e) for e in s.execute(q.order_by(Event.id).limit(limit)).scalars()]

    # --- user actions

    def request_cancel(self, job_id: int) -> JobRecord:
        with self._writing() as s:
            job = self._locked(s, job_id)
            if job.state not in ACTIVE_STATES:
                raise Conflict(f"job {job_id} is {job.state}; only queued or running jobs can be cancelled")
            self._cancel(s, job)
            return _job_record(job)

    def cancel_experiment(self, experiment_id: int) -> ExperimentRecord:
        """Cancel every active job of an experiment in one transaction: queued ones at once, running
        ones at their next step. Conflict if none is queued or running."""
        with self._writing() as s:
            exp = s.get(Experiment, experiment_id)
            if exp is None:
                raise NotFound(f"no experiment {experiment_id}")
            q = select(Job).where(Job.experiment_id == experiment_id, Job.state.in_(ACTIVE_STATES)).order_by(Job.id)
            if self.dialect == "postgresql":
                q = q.with_for_update()  # every row first, then the stream lock (_order_events)
            active = list(s.execute(q).scalars())
            if not active:
                raise Conflict(f"experiment {experiment_id} has no queued or running job to cancel")
            for job in active:
                self._cancel(s, job)
            ids = list(s.execute(select(Job.id).where(Job.experiment_id == exp.id).order_by(Job.id)).scalars())
            return self._experiment_record(exp, ids)

    def _cancel(self, s: Session, job: Job) -> None:
        """A locked, active job: a queued one is cancelled now, a running one flagged for its runner."""
        if job.state == "queued":
            job.state, job.stop_reason, job.finished_at = "cancelled", "cancelled", utcnow()
            job.lease_owner = job.lease_expires_at = None
            self._event(s, job, "state")
        else:
            job.cancel_requested = True
            self._event(s, job, "state")  # every change a read shows writes an event (the API caches on them)

    def resume_job(self, job_id: int, *, budget: int | None = None) -> JobRecord:
        """Queue a cancelled, failed or finished job again; it carries on from its checkpoint.
        A new budget must be larger than the evaluations spent; a finished job resumes only if it
        spent its budget, and only with a larger one. A resume that could change nothing is a
        Conflict (the server's budget cap is the API's check, as for a new job)."""
        with self._writing() as s:
            job = self._locked(s, job_id)
            refusal = resume_refusal(job, budget)
            if refusal is not None:
                raise refusal
            if budget is not None:
                job.budget = budget
            job.state, job.cancel_requested, job.failure_reason = "queued", False, None
            job.finished_at = None
            self._event(s, job, "state")
            return _job_record(job)

    def queued_evaluations(self) -> int:
        """Evaluations the queued and running jobs may still spend (budget minus spent), server-wide."""
        with self._reading() as s:
            left = func.sum(func.max(Job.budget - Job.evaluations, 0)) if self.dialect == "sqlite" else \
                func.sum(func.greatest(Job.budget - Job.evaluations, 0))
            return int(s.execute(select(func.coalesce(left, 0)).where(Job.state.in_(ACTIVE_STATES))).scalar())

    def is_cancel_requested(self, job_id: int) -> bool:
        with self._reading() as s:
            return bool(s.execute(select(Job.cancel_requested).where(Job.id == job_id)).scalar())

    # --- the queue

    def claim_job(self, owner: str, *, lease_s: float) -> tuple[JobRecord, dict | None] | None:
        """Take the oldest claimable job: queued, or running with a stale lease.
        Returns the job and its checkpoint, or None."""
        now = utcnow()
        claimable = or_(Job.state == "queued", and_(Job.state == "running", Job.lease_expires_at < now))
        with self._writing() as s:
            q = select(Job.id).where(claimable).order_by(Job.id).limit(1)
            if self.dialect == "postgresql":
                q = q.with_for_update(skip_locked=True)
            job_id = s.execute(q).scalar()
            if job_id is None:
                return None
            res = s.execute(update(Job).where(Job.id == job_id, claimable).values(
                state="running", lease_owner=owner, lease_expires_at=now + dt.timedelta(seconds=lease_s),
                attempts=Job.attempts + 1, started_at=func.coalesce(Job.started_at, now)))
            if res.rowcount != 1:
                return None
            job = s.get(Job, job_id)
            s.refresh(job)
            self._event(s, job, "state")
            return _job_record(job), job.checkpoint

    def renew_leases(self, owner: str, job_ids: Iterable[int], *, lease_s: float) -> set[int]:
        """Extend the leases this owner still holds; returns the ids still held."""
        ids = list(job_ids)
        if not ids:
            return set()
        with self._writing() as s:
            s.execute(update(Job).where(Job.id.in_(ids), Job.lease_owner == owner, Job.state == "running")
                      .values(lease_expires_at=utcnow() + dt.timedelta(seconds=lease_s)))
            return set(s.execute(select(Job.id).where(Job.id.in_(ids), Job.lease_owner == owner,
                                                      Job.state == "running")).scalars())

    def _owned(self, s: Session, job_id: int, owner: str) -> Job | None:
        q = select(Job).where(Job.id == job_id, Job.lease_owner == owner, Job.state == "running")
        if self.dialect == "postgresql":
            q = q.with_for_update()
        return s.execute(q).scalar()

    def record_step(self, job_id: int, owner: str, *, points: Sequence[dict], progress: dict[str, Any],
                    checkpoint: dict, lease_s: float, region_points: Sequence[dict] = (),
                    model: dict | None = None) -> bool:
        """Append new path points (each with its seq), update progress and the checkpoint,
        all at once; `model` (`tasks.model_stamp`) is recorded if the job has none yet. A region
        job stores no path points: its step's new controllers on the map (`Region.map_points`) go
        out as one `region` event instead. False if this owner no longer holds the job."""
        with self._writing() as s:
            job = self._owned(s, job_id, owner)
            if job is None:
                return False
            if model is not None and job.model is None:
                job.model = model
            for p in points:
                if p["seq"] < job.points_count:
                    continue  # already stored (a retried write)
                row = {"seq": p["seq"], **PathPoint.from_json(p).to_json()}  # every field, defaults filled
                s.add(Point(job_id=job_id, **row))
                job.points_count = p["seq"] + 1
                s.flush()
                self._event(s, job, "point", {"point": row})
            for key, value in progress.items():
                setattr(job, key, value)
            job.checkpoint = checkpoint
            job.lease_expires_at = utcnow() + dt.timedelta(seconds=lease_s)
            if region_points:
                self._event(s, job, "region", {"points": list(region_points)})
            elif not points:
                self._event(s, job, "progress")
            return True

    def finish_job(self, job_id: int, owner: str, *, state: str, stop_reason: str | None = None,
                   failure_reason: str | None = None, final: dict | None = None) -> bool:
        with self._writing() as s:
            job = self._owned(s, job_id, owner)
            if job is None:
                return False
            job.state, job.stop_reason, job.failure_reason = state, stop_reason, failure_reason
            job.final, job.finished_at = final, utcnow()
            job.lease_owner = job.lease_expires_at = None
            job.cancel_requested = False
            self._event(s, job, "state")
            return True

    def release_job(self, job_id: int, owner: str) -> bool:
        """Give a job back to the queue (a runner shutting down cleanly)."""
        with self._writing() as s:
            job = self._owned(s, job_id, owner)
            if job is None:
                return False
            job.state, job.lease_owner, job.lease_expires_at = "queued", None, None
            self._event(s, job, "state")
            return True

    # --- internals

    def _locked(self, s: Session, job_id: int) -> Job:
        q = select(Job).where(Job.id == job_id)
        if self.dialect == "postgresql":
            q = q.with_for_update()
        job = s.execute(q).scalar()
        if job is None:
            raise NotFound(f"no job {job_id}")
        return job

    def _order_events(self, s: Session, job: Job) -> None:
        """On PostgreSQL, serialise the event writers of the job's stream until they commit.

        An event id comes from a sequence at INSERT and becomes visible at COMMIT, so two writers can
        commit out of id order, and a reader resuming after the highest id it saw would skip the
        smaller one. Before its first event insert, a transaction takes a transaction-level advisory
        lock keyed by its stream (the experiment, or the job when it has none) and holds it until it
        commits or rolls back. The next writer of the stream draws its id only after that, and
        PostgreSQL releases a transaction's locks after its commit is visible, so any snapshot that
        sees an id also sees every smaller committed id of its stream. Job streams are covered too: a
        job's events are a subset of its experiment's. Writers of other streams are not held up.
        Every caller has locked the job's row first (FOR UPDATE, or the row is new), and a transaction
        writes events of one stream only, so the lock order is always row, then stream.
        The per-point events of a step and its commit are inside the lock: measured cost in
        docs/measurements.md#event-order."""
        if self.dialect != "postgresql":
            return  # SQLite: BEGIN IMMEDIATE already admits one writer at a time
        key = (_STREAM_EXPERIMENT, job.experiment_id) if job.experiment_id is not None else (_STREAM_JOB, job.id)
        held = s.info.setdefault("event_streams", set())  # one session per transaction (_writing)
        if key not in held:
            s.execute(text("SELECT pg_advisory_xact_lock(:space, :key)"),
                      {"space": key[0], "key": key[1] % 2**31})  # int4 keys; a collision only waits
            held.add(key)

    def _event(self, s: Session, job: Job, type_: str, extra: dict | None = None) -> None:
        self._order_events(s, job)  # before the INSERT that draws the id (at the next flush)
        s.add(Event(job_id=job.id, experiment_id=job.experiment_id, type=type_,
                    data={"job": _job_summary(job), **(extra or {})}, created_at=utcnow()))
