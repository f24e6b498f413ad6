"""The runner: claims jobs from storage and runs their continuation methods.

One runner runs up to `max_jobs` jobs at once, each in its own thread, all
sharing one evaluator (a `RayEvaluator` whose actors hold batched simulators,
or an in-process `BatchedEvaluator`). After every continuation step the job's
new points, progress and checkpoint are stored in one transaction; a
heartbeat thread renews the leases. A runner that dies leaves its leases to go
stale; another runner (or the same one restarted) claims the job and resumes
it from its last checkpoint, and because the methods are deterministic the
path is the one an uninterrupted run would have made. Cancelling takes effect
at the next continuation step.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import uuid

from stepstone import continuation, tasks
from stepstone.evaluation import Evaluator
from stepstone.methods import Method, StopReason
from stepstone.region import Region, dense_check
from stepstone_service.records import JobRecord
from stepstone_service.storage import Storage

log = logging.getLogger("stepstone.runner")

def make_evaluator(settings) -> Evaluator:
    if settings.evaluator == "local":
        from stepstone.evaluation import BatchedEvaluator

        return BatchedEvaluator()
    from stepstone.distributed import RayEvaluator

    # STEPSTONE_RAY_WORKERS: a fixed pool; unset, the pool follows the cluster as nodes join and leave
    return RayEvaluator(address=settings.ray_address, num_workers=settings.ray_workers,
                        max_workers=settings.ray_max_workers, no_workers_timeout_s=settings.ray_no_workers_timeout_s)


def point_rows(method: Method, start: int) -> list[dict]:
    """The method's points from `start` on, as storage takes them: seq and the point's fields."""
    return [{"seq": seq, **p.to_json()} for seq, p in enumerate(method.points[start:], start=start)]


class Runner:
    def __init__(self, storage: Storage, evaluator: Evaluator, *, owner: str | None = None, max_jobs: int = 2,
                 lease_s: float = 30.0, poll_s: float = 0.5):
        self.storage = storage
        self.evaluator = evaluator
        self.owner = owner or f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.max_jobs = max_jobs
        self.lease_s = lease_s
        self.poll_s = poll_s
        self._stopping = threading.Event()
        self._active: dict[int, threading.Thread] = {}
        self._lost: set[int] = set()
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []

    # --- lifecycle

    def start(self) -> Runner:
        for target in (self._claim_loop, self._heartbeat_loop):
            t = threading.Thread(target=target, name=f"runner-{target.__name__}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self, *, timeout: float = 60.0) -> None:
        """Stop claiming, stop running jobs at their next step and give them back to the queue."""
        self._stopping.set()
        for t in list(self._active.values()) + self._threads:
            t.join(timeout)

    def request_stop(self) -> None:
        self._stopping.set()

    def run_forever(self) -> None:
        self.start()
        try:
            while not self._stopping.wait(1.0):
                pass
        finally:
            self.stop()

    def is_alive(self) -> bool:
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    @property
    def active_jobs(self) -> list[int]:
        with self._lock:
            return list(self._active)

    # --- loops

    def _claim_loop(self) -> None:
        while not self._stopping.is_set():
            claimed = False
            try:
                with self._lock:
                    free = self.max_jobs - len(self._active)
                if free > 0:
                    got = self.storage.claim_job(self.owner, lease_s=self.lease_s)
                    if got is not None:
                        job, checkpoint = got
                        t = threading.Thread(target=self._run_job, args=(job, checkpoint),
                                             name=f"job-{job.id}", daemon=True)
                        with self._lock:
                            self._active[job.id] = t
                        t.start()
                        claimed = True
            except Exception:  # a database hiccup must not kill the runner
                log.exception("claiming a job failed")
            if not claimed:
                self._stopping.wait(self.poll_s)

    def _heartbeat_loop(self) -> None:
        while not self._stopping.wait(self.lease_s / 3):
            ids = self.active_jobs
            try:
                held = self.storage.renew_leases(self.owner, ids, lease_s=self.lease_s)
            except Exception:
                log.exception("renewing leases failed")
                continue
            with self._lock:
                self._lost.update(set(ids) - held)

    # --- one job

    def _run_job(self, job: JobRecord, checkpoint: dict | None) -> None:
        try:
            self._execute(job, checkpoint)
        except Exception as err:  # the job fails, the runner goes on
            log.exception("job %s failed", job.id)
            try:
                self.storage.finish_job(job.id, self.owner, state="failed",
                                        failure_reason=f"{type(err).__name__}: {err}")
            except Exception:
                log.exception("recording the failure of job %s failed", job.id)
        finally:
            with self._lock:
                self._active.pop(job.id, None)
                self._lost.discard(job.id)

    def _is_lost(self, job_id: int) -> bool:
        with self._lock:
            return job_id in self._lost

    def _should_stop(self, job_id: int) -> bool:
        """Shutting down, the lease lost, or a cancel asked for: stop at this step."""
        return self._stopping.is_set() or self._is_lost(job_id) or self.storage.is_cancel_requested(job_id)

    def _execute(self, job: JobRecord, checkpoint: dict | None) -> None:
        # what this runner simulates besides θ; a job begun on another model or controller (a runner
        # of another version) is not resumed here: its points would mix two controllers
        model = tasks.model_stamp(job.task, job.character)
        changed = tasks.model_mismatch(job.model, job.task, job.character)
        if changed is not None:
            log.warning("job %s: not resumed, %s", job.id, changed)
            self.storage.finish_job(job.id, self.owner, state="failed",
                                    failure_reason=f"not resumed by a runner of another model: {changed}")
            return
        if job.region is not None:
            self._execute_region(job, checkpoint, model)
            return
        spec = job.spec
        method = spec.method_for(self.evaluator, checkpoint=checkpoint)  # a resumed job's new budget applies
        stored = job.points_count

        def on_step(m: Method) -> None:
            nonlocal stored
            rows = point_rows(m, stored)
            ok = self.storage.record_step(job.id, self.owner, points=rows, checkpoint=m.checkpoint(),
                                          lease_s=self.lease_s, model=model, progress={
                                              "gamma_reached": m.state.gamma, "evaluations": m.evaluations,
                                              "simulations": m.state.simulations, "best_f": m.state.f,
                                              "wall_s": m.wall_s()})
            if not ok:
                with self._lock:
                    self._lost.add(job.id)
            stored += len(rows)

        if not method.done:
            if checkpoint is None:
                method.step()  # the start point, stored before anything else
                on_step(method)
            method.run(on_step=on_step, should_stop=lambda: self._should_stop(job.id))
        if self._is_lost(job.id):
            log.warning("job %s: lease lost, another runner has it", job.id)
            return
        if method.stop_reason == StopReason.CANCELLED:
            if self.storage.is_cancel_requested(job.id):
                self.storage.finish_job(job.id, self.owner, state="cancelled", stop_reason="cancelled")
            else:  # shutting down: back to the queue, to resume from the checkpoint
                self.storage.release_job(job.id, self.owner)
            return
        final = continuation.final_report(method.path(), spec, self.evaluator) if method.points else None
        self.storage.finish_job(job.id, self.owner, state="finished", stop_reason=str(method.stop_reason),
                                final=final)

    def _execute_region(self, job: JobRecord, checkpoint: dict | None, model: dict) -> None:
        """A region job: one continuation step of its running sub-run per store, as a 1-D job's steps
        are; each step's new or changed controllers on the map go out as one `region` event; at the
        end the dense check of theta(gamma, value) at the box's cell centres is its final report."""
        region = Region(job.region_spec, self.evaluator, checkpoint=checkpoint)
        shown = {(p["sub"], p["i"]): p for p in region.map_points()}
        while not region.done and not self._should_stop(job.id):
            region.step()
            now = region.map_points()
            fresh = [p for p in now if shown.get((p["sub"], p["i"])) != p]
            shown.update(((p["sub"], p["i"]), p) for p in fresh)
            ok = self.storage.record_step(job.id, self.owner, points=[], checkpoint=region.checkpoint(),
                                          lease_s=self.lease_s, region_points=fresh, model=model, progress={
                                              "gamma_reached": region.gamma_reached(),
                                              "evaluations": region.evaluations(),
                                              "simulations": region.simulations(), "budget": region.budget(),
                                              "wall_s": region.wall_s()})
            if not ok:
                with self._lock:
                    self._lost.add(job.id)
        if self._is_lost(job.id):
            log.warning("job %s: lease lost, another runner has it", job.id)
            return
        if not region.done:
            if self.storage.is_cancel_requested(job.id):
                self.storage.finish_job(job.id, self.owner, state="cancelled", stop_reason="cancelled")
            else:  # shutting down: back to the queue, to resume from the checkpoint
                self.storage.release_job(job.id, self.owner)
            return
        check = dense_check(region.family(), region.spec, self.evaluator)
        self.storage.finish_job(job.id, self.owner, state="finished", stop_reason=REGION_DONE,
                                final={"reached": region.family().reached_summary(), "check": check})


REGION_DONE = "every line ended"  # a region job's stop reason: each of its paths stopped (reached or not)
