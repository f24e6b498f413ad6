"""ORM rows (SQLAlchemy 2.0). Only storage.py uses them."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import JSON, BigInteger, Boolean, DateTime, Float, ForeignKey, Index, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from stepstone.methods.path import point_fields

# SQLite only auto-increments INTEGER PRIMARY KEY; PostgreSQL gets a BIGINT identity.
_ID = BigInteger().with_variant(Integer(), "sqlite")


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Experiment(Base):
    __tablename__ = "experiments"
    __table_args__ = (Index("ix_experiments_created_at_id", "created_at", "id"),)

    id: Mapped[int] = mapped_column(_ID, primary_key=True, autoincrement=True)
    task: Mapped[str] = mapped_column(String(32))
    methods: Mapped[list[Any]] = mapped_column(JSON)
    budget: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(BigInteger)
    character: Mapped[str] = mapped_column(String(32))
    options: Mapped[dict[str, Any]] = mapped_column(JSON)
    compare_gamma: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (Index("ix_jobs_state_id", "state", "id"), Index("ix_jobs_experiment", "experiment_id"),
                      Index("ix_jobs_created_at_id", "created_at", "id"))

    id: Mapped[int] = mapped_column(_ID, primary_key=True, autoincrement=True)
    experiment_id: Mapped[int | None] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"))
    task: Mapped[str] = mapped_column(String(32))
    method: Mapped[str] = mapped_column(String(16))
    character: Mapped[str] = mapped_column(String(32))
    budget: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(BigInteger)
    options: Mapped[dict[str, Any]] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    gamma_reached: Mapped[float | None] = mapped_column(Float)
    evaluations: Mapped[int] = mapped_column(Integer, default=0)
    simulations: Mapped[int] = mapped_column(Integer, default=0)
    best_f: Mapped[float | None] = mapped_column(Float)
    stop_reason: Mapped[str | None] = mapped_column(String(32))
    failure_reason: Mapped[str | None] = mapped_column(Text)
    wall_s: Mapped[float] = mapped_column(Float, default=0.0)
    points_count: Mapped[int] = mapped_column(Integer, default=0)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    lease_owner: Mapped[str | None] = mapped_column(Text)  # a runner's name, any length (hostname:pid:uuid)
    lease_expires_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    checkpoint: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    final: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    region: Mapped[dict[str, Any] | None] = mapped_column(JSON)  # a region job's RegionSpec; NULL: a 1-D job
    # what its controllers were tuned on besides θ (`tasks.model_stamp`), recorded by the runner that
    # first ran it; NULL: not recorded (a job stored before 0004, or never run)
    model: Mapped[dict[str, Any] | None] = mapped_column(JSON)


def _column_type(tp):
    """A point field's column type, from its Python type."""
    if tp is float:
        return Float()
    if tp is int:
        return Integer()
    if tp is str:
        return String(32)
    return JSON()


# A path point's columns follow stepstone.methods.path.PathPoint: its fields are the columns (a new
# field needs only a migration here).
Point = type("Point", (Base,), {
    "__doc__": "A stored path point: the job, its sequence number, and one column per PathPoint field.",
    "__tablename__": "points",
    "job_id": mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    "seq": mapped_column(Integer, primary_key=True),
    **{name: mapped_column(name, _column_type(tp), nullable=False) for name, tp in point_fields().items()},
})


class Event(Base):
    __tablename__ = "events"
    __table_args__ = (Index("ix_events_job_id", "job_id", "id"),
                      Index("ix_events_experiment_id", "experiment_id", "id"))

    id: Mapped[int] = mapped_column(_ID, primary_key=True, autoincrement=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"))
    experiment_id: Mapped[int | None] = mapped_column(BigInteger)
    type: Mapped[str] = mapped_column(String(16))
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
