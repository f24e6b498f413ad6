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
- Event ids only grow; SSE clients resume after the last id they saw.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from typing import Any

from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from stepstone.methods.path import PathPoint, point_fields
from stepstone.runspec import ExperimentSpec, RunSpec
from stepstone_service import db
from stepstone_service.models import Event, Experiment, Job, Point
from stepstone_service.records import ACTIVE_STATES, EventRecord, ExperimentRecord, JobRecord, PointRecord


class NotFound(LookupError):
    pass


class Conflict(RuntimeError):
    pass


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
        final=dict(j.final) if j.final else None)


_POINT_FIELDS = tuple(point_fields())


def _point_record(p: Point) -> PointRecord:
    return PointRecord(job_id=p.job_id, seq=p.seq, **{
        k: dict(v) if isinstance(v, dict) else v for k, v in ((k, getattr(p, k)) for k in _POINT_FIELDS)})


def _event_record(e: Event) -> EventRecord:
    return EventRecord(id=e.id, job_id=e.job_id, experiment_id=e.experiment_id, type=e.type,
                       data=dict(e.data), created_at=_aware(e.created_at))


def _job_summary(j: Job) -> dict[str, Any]:
    return {"id": j.id, "state": j.state, "method": j.method, "task": j.task,
            "gamma_reached": j.gamma_reached, "evaluations": j.evaluations, "best_f": j.best_f,
            "stop_reason": j.stop_reason, "failure_reason": j.failure_reason, "points_count": j.points_count}


class Storage:
    def __init__(self, url: str, *, migrate: bool = True):
        self.url = db.normalise_url(url)
        if migrate:
            db.upgrade(self.url)
        self._read_engine, self._write_engine = db.make_engines(self.url)
        self._read = sessionmaker(self._read_engine, expire_on_commit=False)
        self._write = sessionmaker(self._write_engine, expire_on_commit=False)
        self.dialect = self._write_engine.dialect.name

    def close(self) -> None:
        self._read_engine.dispose()
        self._write_engine.dispose()

    @contextmanager
    def _reading(self):
        with self._read() as s, s.begin():
            yield s

    @contextmanager
    def _writing(self):
        with self._write() as s, s.begin():
            yield s

    def ping(self) -> bool:
        with self._reading() as s:
            return s.execute(select(1)).scalar() == 1

    # --- creating

    def create_job(self, spec: RunSpec) -> JobRecord:
        """Queue a checked spec (`RunSpec.check()`: names canonical, defaults resolved)."""
        with self._writing() as s:
            return _job_record(self._new_job(s, spec, None))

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
        Each job dict has method, points (as stored), evaluations, simulations, stop_reason, final."""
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
                          cancel_requested=False, final=j.get("final"))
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
                  experiment_id: int | None = None, limit: int = 50, offset: int = 0) -> tuple[list[JobRecord], int]:
        conds = [c for c in (Job.state == state if state else None, Job.task == task if task else None,
                             Job.method == method if method else None,
                             Job.experiment_id == experiment_id if experiment_id is not None else None)
                 if c is not None]
        with self._reading() as s:
            where = and_(*conds) if conds else True
            total = s.execute(select(func.count()).select_from(Job).where(where)).scalar_one()
            rows = s.execute(select(Job).where(where).order_by(Job.id.desc()).limit(limit).offset(offset)).scalars()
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

    def list_experiments(self, *, limit: int = 50, offset: int = 0) -> tuple[list[ExperimentRecord], int]:
        with self._reading() as s:
            total = s.execute(select(func.count()).select_from(Experiment)).scalar_one()
            exps = list(s.execute(select(Experiment).order_by(Experiment.id.desc()).limit(limit)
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
            if job.state == "queued":
                job.state, job.stop_reason, job.finished_at = "cancelled", "cancelled", utcnow()
                job.lease_owner = job.lease_expires_at = None
                self._event(s, job, "state")
            elif job.state == "running":
                job.cancel_requested = True
            else:
                raise Conflict(f"job {job_id} is {job.state}; only queued or running jobs can be cancelled")
            return _job_record(job)

    def resume_job(self, job_id: int, *, budget: int | None = None) -> JobRecord:
        """Queue a cancelled, failed or finished job again; it carries on from its checkpoint.
        A larger budget lets a finished run that spent its budget go further."""
        with self._writing() as s:
            job = self._locked(s, job_id)
            if job.state in ACTIVE_STATES:
                raise Conflict(f"job {job_id} is {job.state}; only finished, failed or cancelled jobs resume")
            if budget is not None:
                if budget < job.evaluations:
                    raise Conflict(f"budget {budget} is below the {job.evaluations} evaluations already spent")
                job.budget = budget
            if job.state == "finished" and job.stop_reason != "budget spent" and budget is None:
                raise Conflict(f"job {job_id} finished ({job.stop_reason}); resuming would not change it")
            job.state, job.cancel_requested, job.failure_reason = "queued", False, None
            job.finished_at = None
            self._event(s, job, "state")
            return _job_record(job)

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
                    checkpoint: dict, lease_s: float) -> bool:
        """Append new path points (each with its seq), update progress and the checkpoint,
        all at once. False if this owner no longer holds the job."""
        with self._writing() as s:
            job = self._owned(s, job_id, owner)
            if job is None:
                return False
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
            if not points:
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

    def _event(self, s: Session, job: Job, type_: str, extra: dict | None = None) -> None:
        s.add(Event(job_id=job.id, experiment_id=job.experiment_id, type=type_,
                    data={"job": _job_summary(job), **(extra or {})}, created_at=utcnow()))
