"""A Ray-backed evaluator: the `Evaluator` protocol over a pool of worker actors.

`RayEvaluator` holds a pool of Ray actors, each with its own `BatchedEvaluator`, and
answers `evaluate(task, candidates)` exactly as a `BatchedEvaluator` would (a
candidate's result does not depend on the batch it ran in, so splitting a batch over
processes changes nothing, bit for bit).

The pool. With `num_workers` it is fixed: that many actors, all started before the
constructor returns. Without (the service's default) it follows the cluster: once a
second (`resize_interval_s`) the dispatcher looks at the cluster, starts an actor for
every `nthread_per_worker` CPUs that are free (up to `max_workers`), and retires the
actors of nodes that left. A node that joins later (`docker compose up --scale
ray-worker=4`) is used from its first free CPU on; a pool may be empty for a while
(a head with no CPUs, no worker yet), and calls then wait for a worker. Only free
CPUs are taken, so several drivers on one cluster do not queue actors behind each
other; the first to see free CPUs gets them (give each a `max_workers` to share).

How a call is served. The call's candidates join its own queue and the calling
thread waits. One dispatcher thread per evaluator owns all Ray traffic: it gives
every idle worker the next contiguous chunk of the next call, of
`min(max_batch, ceil(n / workers))` candidates for the workers there are when the
chunk is cut, keeps one chunk in flight per worker, and puts the answers back in
their places, so the caller gets one result per candidate, in order.

Fairness. `evaluate` is thread-safe, and concurrent calls (one per running job)
share the workers chunk by chunk: whenever a worker falls idle, it takes the
next chunk from the next call in a round-robin over the calls that have chunks
waiting. With J calls waiting each gets every J-th free worker, and a call that
arrives while a big one is running is served by the next worker to finish a
chunk; it does not wait for the big call to drain. The share is counted in
chunks, not CPU seconds: a call with bigger chunks (more candidates per worker)
gets more worker time per turn.

Fault tolerance, in two layers. (1) Ray's: the actors are created with
`max_restarts=-1` and `max_task_retries`, so a worker process that dies is
restarted and the chunk it was running is run again by Ray. (2) Ours: a chunk
that still fails with a system error (actor died or unavailable, worker
crashed, node died, object lost, out of memory) goes back to the front of its
call's queue and is resubmitted, at most `chunk_retries` times, to whichever
worker is free next; the worker that failed is probed (and replaced by a fresh
actor if Ray says it is dead for good) before it gets more work. A worker whose
node left is killed, and its chunk goes back the same way (not counted as a
retry). A chunk is resubmitted only after its previous attempt has resolved, and
each chunk fills its own slots of the answer, so a retry can neither lose nor
duplicate a result: the length and order of the answer never change. An error
raised by the evaluation itself (an unknown task, a bad candidate) is not retried;
it is raised in the calling thread.

Without an address (and without RAY_ADDRESS) a local Ray is started that listens on
the loopback interface only (`_start_local_ray`).

Tasks cross the process boundary by name (a `Task` holds functions); a `Task`
object must be one of the registered tasks. Candidates and results are frozen
dataclasses of plain values and pickle as they are. On a cluster every node
needs the `stepstone` package importable by Ray's workers (the same
environment as the driver).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import os
import socket
import threading
import time
from collections.abc import Sequence

import ray
import ray.exceptions as rex

from stepstone.errors import InvalidInput
from stepstone.evaluation import BatchedEvaluator, Candidate, Result
from stepstone.tasks import Task, get_task

# Errors of the machinery, not of the evaluation: the chunk is run again.
_RETRYABLE = (rex.RayActorError, rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError,
              rex.OutOfMemoryError, rex.ActorUnschedulableError)

_POLL_S = 0.02  # the dispatcher's wait for a finished chunk before it looks for new calls
_MAX_PROBE_FAILURES = 8  # consecutive failed probes (with back-off) before a worker slot is given up
log = logging.getLogger("stepstone.distributed")


class _Worker:
    """One worker process: a `BatchedEvaluator` that answers chunks by task name."""

    def __init__(self, character: str, max_batch: int, nthread: int):
        self._evaluator = BatchedEvaluator(character=character, max_batch=max_batch, nthread=nthread)

    def info(self) -> dict:
        return {"pid": os.getpid(), "host": socket.gethostname(),
                "node_id": ray.get_runtime_context().get_node_id()}

    def evaluate(self, task_name: str, candidates: list[Candidate], character: str = "planar"
                 ) -> tuple[int, list[Result]]:
        return os.getpid(), self._evaluator.evaluate(get_task(task_name, character), candidates)


_RemoteWorker = ray.remote(_Worker)


# --- a local Ray that evaluators started, shared between them, shut down by the last one
_OWNED_LOCK = threading.Lock()
_OWNED_USERS = 0


def _connect(address: str | None, num_cpus: int) -> bool:
    """Initialise Ray if needed; True when this call started a local Ray that we own."""
    global _OWNED_USERS
    with _OWNED_LOCK:
        if ray.is_initialized():
            if _OWNED_USERS:
                _OWNED_USERS += 1
                return True
            return False
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        address = address if address is not None else os.environ.get("RAY_ADDRESS") or None
        quiet = {"logging_level": logging.WARNING, "log_to_driver": False}
        if address:
            try:
                ray.init(address=address, **quiet)
            except ConnectionError as err:
                if _caused_by(err, rex.AuthenticationError):
                    raise ConnectionError(
                        f"{err}. The cluster at {address} uses token authentication: Ray does not send a "
                        "token to an explicit address unless RAY_AUTH_MODE=token is set, with the token in "
                        "RAY_AUTH_TOKEN, RAY_AUTH_TOKEN_PATH or ~/.ray/auth_token") from err
                raise
            return False
        _start_local_ray(num_cpus, quiet)
        _OWNED_USERS = 1
        return True


def _start_local_ray(num_cpus: int, quiet: dict) -> None:
    """A one-machine Ray whose servers (GCS, raylet, object manager, workers, agents) listen on
    127.0.0.1 only. Ray binds loopback only when the node's IP is a loopback address, and
    `ray.init(_node_ip_address="127.0.0.1")` alone is not enough: Ray turns a loopback address
    into the machine's reachable one unless clusters are off (`services.resolve_ip_for_localhost`
    and `ray_constants.ENABLE_RAY_CLUSTER`, the RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER switch, whose
    "off" is what Ray itself runs a local Ray with on macOS and Windows). The switch is off only
    while this Ray starts; joining a cluster is untouched. `tests/test_ray_evaluator.py` checks
    the ports."""
    from ray._private import ray_constants

    saved = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        # "local": a Ray of our own, never one that `ray start` left running on the machine
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, _node_ip_address="127.0.0.1",
                 **quiet)
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved


def _caused_by(err: BaseException | None, kind: type) -> bool:
    seen = 0
    while err is not None and seen < 10:
        if isinstance(err, kind):
            return True
        err, seen = err.__cause__ or err.__context__, seen + 1
    return False


def _release() -> None:
    global _OWNED_USERS
    with _OWNED_LOCK:
        _OWNED_USERS -= 1
        if _OWNED_USERS == 0 and ray.is_initialized():
            ray.shutdown()


@dataclasses.dataclass(eq=False)
class _Chunk:
    start: int
    end: int
    attempts: int = 0  # system failures so far


@dataclasses.dataclass(eq=False)
class _Job:
    task_name: str
    character: str
    candidates: list[Candidate]
    results: list[Result | None]
    cut: int = 0  # candidates before this are in chunks; the rest are cut as workers take them
    retry: collections.deque = dataclasses.field(default_factory=collections.deque)  # failed chunks, first
    left: int = 0  # candidates not yet answered
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    error: BaseException | None = None

    def waiting(self) -> bool:
        return bool(self.retry) or self.cut < len(self.candidates)


@dataclasses.dataclass(eq=False)
class _Slot:
    index: int
    actor: object
    pid: int | None = None
    host: str | None = None
    node_id: str | None = None
    # starting (a new actor, not answered yet) | idle | busy | probing | waiting (back-off)
    # | retiring (its node left: killed, its chunk in flight to be given back) | dead
    state: str = "probing"
    ref: object = None  # the chunk or probe in flight
    job: _Job | None = None
    chunk: _Chunk | None = None
    since: float = 0.0  # when `ref` was submitted, or when a back-off ends
    probe_failures: int = 0
    chunks: int = 0
    evaluations: int = 0
    failures: int = 0  # chunks that failed on this worker with a system error
    restarts: int = 0  # process changes seen (Ray restarted the actor)
    replacements: int = 0  # fresh actors we created for this slot


_SERVING = ("idle", "busy", "probing", "waiting")  # the states of a worker in the pool


class RayEvaluator:
    """Evaluate candidates on Ray worker actors; see the module docstring.

    `address`: a Ray cluster to join ("auto", "127.0.0.1:6379", "ray://..."); without one
    (and without RAY_ADDRESS) a local Ray is started, on 127.0.0.1 only, with max(CPUs,
    num_workers * nthread_per_worker) CPUs. If Ray is already initialised it is used as it is.
    A cluster with token authentication (Ray's default for `ray start --head` once
    ~/.ray/auth_token exists) needs RAY_AUTH_MODE=token and the token (RAY_AUTH_TOKEN or
    RAY_AUTH_TOKEN_PATH) in the environment when joined by an explicit address.
    `num_workers`: a fixed pool of that many actors, all started before the constructor returns;
    None (the default): a pool that follows the cluster, an actor for every `nthread_per_worker`
    free CPUs, at most `max_workers`, looked at every `resize_interval_s`. Each actor reserves
    `nthread_per_worker` CPUs and runs a `BatchedEvaluator(character, max_batch,
    nthread_per_worker)`. `max_task_retries`: Ray's own retries of a chunk whose actor died;
    `chunk_retries`: our resubmissions of a chunk that failed anyway. `ready_timeout_s`: how long
    the constructor waits for the first workers (a fixed pool fails past it; a following pool
    keeps waiting in the background, and gives up an actor that has not started in that time).
    `no_workers_timeout_s`: how long calls wait on a following pool that has no worker at all
    before they fail (so a job on a cluster without CPUs fails, and can be resumed, instead of
    hanging where a cancel cannot reach it).
    """

    def __init__(self, *, address: str | None = None, num_workers: int | None = None,
                 character: str = "planar", max_batch: int = 64, nthread_per_worker: int = 1,
                 max_task_retries: int = 3, chunk_retries: int = 3, ready_timeout_s: float = 120.0,
                 probe_timeout_s: float = 120.0, max_workers: int | None = None,
                 resize_interval_s: float = 1.0, no_workers_timeout_s: float = 600.0):
        if num_workers is not None and (int(num_workers) != num_workers or num_workers < 1):
            raise InvalidInput(f"num_workers must be a positive integer, got {num_workers!r}")
        if max_workers is not None and (int(max_workers) != max_workers or max_workers < 1):
            raise InvalidInput(f"max_workers must be a positive integer, got {max_workers!r}")
        if max_batch < 1 or nthread_per_worker < 1:
            raise InvalidInput("max_batch and nthread_per_worker must be at least 1")
        if max_task_retries < 0 or chunk_retries < 0:
            raise InvalidInput("max_task_retries and chunk_retries must not be negative")
        self.character = character
        self.max_batch = int(max_batch)
        self.nthread_per_worker = int(nthread_per_worker)
        self.max_task_retries = int(max_task_retries)
        self.chunk_retries = int(chunk_retries)
        self.probe_timeout_s = float(probe_timeout_s)
        self.ready_timeout_s = float(ready_timeout_s)
        self.elastic = num_workers is None
        self.max_workers = None if max_workers is None else int(max_workers)
        self.resize_interval_s = float(resize_interval_s)
        self.no_workers_timeout_s = float(no_workers_timeout_s)
        wanted = (num_workers or 0) * self.nthread_per_worker
        self._owns_ray = _connect(address, max(os.cpu_count() or 1, wanted))
        self._lock = threading.Condition()
        self._closed = False
        self._broken: BaseException | None = None
        self._jobs: collections.deque[_Job] = collections.deque()  # calls with chunks waiting, in turn
        self._counts = {"calls": 0, "chunks": 0, "evaluations": 0, "retries": 0,
                        "workers_added": 0, "workers_removed": 0, "reassigned": 0}
        self._slots: list[_Slot] = []
        self._next_index = 0
        self._next_resize = 0.0
        self._start_failures = 0  # consecutive actors that failed to start (growth backs off)
        self._grow_after = 0.0
        self._empty_since: float | None = None  # calls waiting on an empty pool, since (for the log)
        try:
            if self.elastic:
                self._resize()
                self._await_start([s for s in self._slots if s.state == "starting"], ready_timeout_s)
            else:
                for _ in range(int(num_workers)):
                    self._slots.append(self._new_slot())
                self._await_start(self._slots, ready_timeout_s)
        except BaseException:
            self._kill_actors()
            if self._owns_ray:
                _release()
            raise
        self._dispatcher = threading.Thread(target=self._run, name="ray-evaluator-dispatch", daemon=True)
        self._dispatcher.start()

    @property
    def num_workers(self) -> int:
        """The workers in the pool now (a following pool's changes as the cluster does)."""
        return sum(s.state in _SERVING for s in self._slots)

    # --- the Evaluator protocol
    def evaluate(self, task: Task | str, candidates: Sequence[Candidate]) -> list[Result]:
        task_name, character = _task_key(task, self.character)
        candidates = list(candidates)
        if not candidates:
            return []
        n = len(candidates)
        job = _Job(task_name=task_name, character=character, candidates=candidates, results=[None] * n, left=n)
        with self._lock:
            self._check_open()
            self._counts["calls"] += 1
            self._jobs.append(job)
            self._lock.notify_all()
        job.done.wait()
        if job.error is not None:
            raise job.error
        assert job.left == 0 and all(r is not None for r in job.results)
        return job.results

    # --- inspection and shutdown
    def worker_pids(self) -> list[int | None]:
        """The process id of each worker as last seen (a restart shows up with the next answer)."""
        with self._lock:
            return [s.pid for s in self._slots]

    def workers(self) -> list[dict]:
        with self._lock:
            return [{"index": s.index, "pid": s.pid, "host": s.host, "node_id": s.node_id, "state": s.state}
                    for s in self._slots]

    def stats(self) -> dict:
        with self._lock:
            return {
                "workers": self.num_workers, "elastic": self.elastic, **self._counts,
                "in_flight": sum(s.state == "busy" for s in self._slots),
                "pending_chunks": sum(len(j.retry) + (j.cut < len(j.candidates)) for j in self._jobs),
                "per_worker": [{"index": s.index, "pid": s.pid, "node_id": s.node_id, "state": s.state,
                                "chunks": s.chunks, "evaluations": s.evaluations, "failures": s.failures,
                                "restarts": s.restarts, "replacements": s.replacements}
                               for s in self._slots],
            }

    def close(self) -> None:
        """Kill the workers; calls still waiting raise RuntimeError. A local Ray we started is shut down."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify_all()
        self._dispatcher.join(timeout=30)
        with self._lock:
            self._fail_all(RuntimeError("RayEvaluator closed"))
        self._kill_actors()
        if self._owns_ray:
            self._owns_ray = False
            _release()

    def __enter__(self) -> RayEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- internals
    def _new_actor(self):
        return _RemoteWorker.options(
            num_cpus=self.nthread_per_worker, max_restarts=-1, max_task_retries=self.max_task_retries,
            scheduling_strategy="SPREAD",
        ).remote(self.character, self.max_batch, self.nthread_per_worker)

    def _new_slot(self) -> _Slot:
        """A fresh actor in a new slot, starting: its first answer (`info`) is in flight."""
        actor = self._new_actor()
        slot = _Slot(self._next_index, actor, state="starting", ref=actor.info.remote(), since=time.monotonic())
        self._next_index += 1
        return slot

    def _await_start(self, slots: list[_Slot], timeout_s: float) -> None:
        """Wait for the slots' first answers. An actor that fails to start raises here; one that
        is not up in time fails a fixed pool and stays starting in a following one."""
        if not slots:
            return
        refs = [s.ref for s in slots]
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=timeout_s)
        if len(ready) < len(refs) and not self.elastic:
            raise RuntimeError(
                f"{len(slots)} Ray workers of {self.nthread_per_worker} CPU(s) did not start in "
                f"{timeout_s:g} s; the cluster has {ray.cluster_resources().get('CPU', 0):g} CPUs")
        ready = set(ready)
        for slot in slots:
            if slot.ref in ready:
                info = ray.get(slot.ref)  # an actor whose constructor raised raises here
                slot.ref = None
                slot.pid, slot.host, slot.node_id, slot.state = info["pid"], info["host"], info["node_id"], "idle"
                if self.elastic:
                    self._counts["workers_added"] += 1

    def _kill_actors(self) -> None:
        for slot in self._slots:
            _kill(slot.actor)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("RayEvaluator is closed")
        if self._broken is not None:
            raise RuntimeError(f"RayEvaluator is broken: {self._broken!r}") from self._broken

    def _finish(self, job: _Job, error: BaseException | None = None) -> None:
        if job.done.is_set():
            return
        job.error = error
        job.retry.clear()
        job.cut = len(job.candidates)
        if job in self._jobs:
            self._jobs.remove(job)
        job.done.set()

    def _fail_all(self, error: BaseException) -> None:
        for job in list(self._jobs):
            self._finish(job, error)
        for slot in self._slots:
            if slot.job is not None:
                self._finish(slot.job, error)

    def _run(self) -> None:
        try:
            while True:
                if self.elastic and time.monotonic() >= self._next_resize:
                    self._resize()  # asks the cluster outside the lock
                    self._next_resize = time.monotonic() + self.resize_interval_s
                with self._lock:
                    if self._closed:
                        return
                    self._dispatch()
                    refs = [s.ref for s in self._slots if s.ref is not None]
                    if not refs:
                        if not self.elastic and all(s.state == "dead" for s in self._slots):
                            self._broken = RuntimeError("every Ray worker has failed")
                            self._fail_all(self._broken)
                        # nothing in flight: sleep until a call arrives (or a back-off ends)
                        self._lock.wait(timeout=0.5 if not self._jobs else _POLL_S)
                        continue
                ready, _ = ray.wait(refs, num_returns=1, timeout=_POLL_S)
                if ready:
                    ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
                answers = {}
                for ref in ready:
                    try:
                        answers[ref] = (True, ray.get(ref))
                    except BaseException as err:  # noqa: BLE001 - sorted out below
                        answers[ref] = (False, err)
                with self._lock:
                    for slot in list(self._slots):
                        if slot.ref is not None and slot.ref in answers:
                            self._handle(slot, *answers[slot.ref])
                    self._check_probes()
        except BaseException as err:  # the dispatcher must never die silently
            with self._lock:
                self._broken = err
                self._fail_all(RuntimeError(f"RayEvaluator dispatcher failed: {err!r}"))

    def _resize(self) -> None:
        """A following pool meets the cluster: the workers of nodes that left are retired, and a
        new actor is started for every `nthread_per_worker` free CPUs (while none is starting, so
        that CPUs our own new actors are about to take are not counted twice)."""
        try:
            alive = {n["NodeID"] for n in ray.nodes() if n.get("Alive")}
            free = float(ray.available_resources().get("CPU", 0.0))
        except Exception as err:  # the GCS is away for a moment: look again next time
            if not self._closed and ray.is_initialized():  # closing, Ray shut down: nothing to say
                log.warning("Ray evaluator: could not read the cluster (%r); the pool stays as it is", err)
            return
        now = time.monotonic()
        with self._lock:
            if self._closed:
                return
            for slot in list(self._slots):
                if slot.node_id is not None and slot.node_id not in alive and slot.state != "retiring":
                    self._retire(slot, "its node left the cluster")
                elif slot.state == "starting" and now - slot.since > self.ready_timeout_s:
                    self._retire(slot, f"it did not start in {self.ready_timeout_s:g} s")
            if any(s.state == "starting" for s in self._slots) or now < self._grow_after:
                return
            room = int(free // self.nthread_per_worker)
            if self.max_workers is not None:
                room = min(room, self.max_workers - sum(s.state != "retiring" for s in self._slots))
            for _ in range(max(0, room)):
                self._slots.append(self._new_slot())
            if self._jobs and self.num_workers == 0:
                if self._empty_since is None:
                    self._empty_since = now
                    log.warning("Ray evaluator: no workers (%g CPUs free in the cluster); calls wait for a "
                                "node with CPUs to join", free)
                elif now - self._empty_since > self.no_workers_timeout_s:
                    error = RuntimeError(f"no Ray worker joined in {self.no_workers_timeout_s:g} s (the cluster "
                                         f"has {free:g} free CPUs); start a worker node and resume the job")
                    for job in list(self._jobs):  # nothing is in flight: there are no workers
                        self._finish(job, error)
                    self._empty_since = None
            else:
                self._empty_since = None

    def _retire(self, slot: _Slot, why: str) -> None:
        """Take a worker out of the pool and kill its actor. A chunk in flight goes back to its
        call once its attempt has resolved (the kill makes it fail, or it finished first)."""
        log.info("Ray evaluator: retiring worker %d on node %s: %s", slot.index, slot.node_id, why)
        _kill(slot.actor)
        self._counts["workers_removed"] += slot.state in _SERVING
        if slot.state == "busy":
            slot.state = "retiring"  # removed when its chunk resolves (_handle)
        else:
            self._slots.remove(slot)

    def _dispatch(self) -> None:
        """Give each idle worker the next chunk of the next call in turn (round-robin over calls)."""
        now = time.monotonic()
        for slot in self._slots:
            if slot.state == "waiting" and now >= slot.since:
                self._probe(slot)
        workers = max(1, self.num_workers)
        for slot in self._slots:
            if slot.state != "idle":
                continue
            while self._jobs and not self._jobs[0].waiting():
                self._jobs.popleft()
            if not self._jobs:
                return
            job = self._jobs.popleft()
            if job.retry:
                chunk = job.retry.popleft()
            else:  # cut the next chunk for the workers there are now
                n = len(job.candidates)
                size = max(1, min(self.max_batch, math.ceil(n / workers)))
                chunk = _Chunk(job.cut, min(n, job.cut + size))
                job.cut = chunk.end
            if job.waiting():
                self._jobs.append(job)  # back of the line: the others get the next workers
            slot.state, slot.job, slot.chunk, slot.since = "busy", job, chunk, time.monotonic()
            slot.ref = slot.actor.evaluate.remote(job.task_name, job.candidates[chunk.start:chunk.end],
                                                  job.character)

    def _give_back(self, job: _Job, chunk: _Chunk) -> None:
        """A chunk that failed goes first in its call's queue, its call at the front of the line."""
        job.retry.appendleft(chunk)
        if job in self._jobs:
            self._jobs.remove(job)
        self._jobs.appendleft(job)

    def _accept(self, slot: _Slot, job: _Job, chunk: _Chunk, value) -> None:
        pid, results = value
        self._seen(slot, pid)
        slot.chunks += 1
        slot.evaluations += len(results)
        if job.done.is_set():
            return
        if len(results) != chunk.end - chunk.start:
            self._finish(job, RuntimeError(f"a worker answered {len(results)} results for "
                                           f"{chunk.end - chunk.start} candidates"))
            return
        self._counts["chunks"] += 1
        self._counts["evaluations"] += len(results)
        job.results[chunk.start:chunk.end] = results
        job.left -= len(results)
        if job.left == 0:
            self._finish(job)

    def _handle(self, slot: _Slot, ok: bool, value) -> None:
        slot.ref = None
        if slot.state == "retiring":
            job, chunk = slot.job, slot.chunk
            slot.job, slot.chunk = None, None
            self._slots.remove(slot)
            if job is not None:
                if ok:
                    self._accept(slot, job, chunk, value)
                elif not job.done.is_set():
                    self._counts["reassigned"] += 1
                    self._give_back(job, chunk)  # not the chunk's fault: not counted as a retry
            return
        if slot.state == "starting":
            if ok:
                self._start_failures = 0
                self._counts["workers_added"] += 1
                log.info("Ray evaluator: worker %d started on node %s", slot.index, value["node_id"])
            else:  # a following pool drops it; the next resize may start another, after a back-off
                self._start_failures += 1
                self._grow_after = time.monotonic() + min(30.0, 2.0 ** self._start_failures)
                log.warning("Ray evaluator: a new worker failed to start: %r", value)
                _kill(slot.actor)
                self._slots.remove(slot)
                return
        if slot.state in ("starting", "probing"):
            if ok:
                self._seen(slot, value["pid"])
                slot.host, slot.node_id = value["host"], value["node_id"]
                slot.state, slot.probe_failures = "idle", 0
            else:
                self._probe_failed(slot, value)
            return
        job, chunk = slot.job, slot.chunk
        slot.job, slot.chunk = None, None
        if ok:
            slot.state = "idle"
            self._accept(slot, job, chunk, value)
            return
        if isinstance(value, _RETRYABLE):
            slot.failures += 1
            self._probe(slot)  # the worker proves it is alive before it gets more work
            if job.done.is_set():
                return
            chunk.attempts += 1
            if chunk.attempts > self.chunk_retries:
                self._finish(job, value)
                return
            self._counts["retries"] += 1
            self._give_back(job, chunk)
            return
        # the evaluation itself raised: the worker is fine, the call fails
        slot.state = "idle"
        if isinstance(value, rex.RayTaskError):
            value = value.as_instanceof_cause()
        self._finish(job, value)

    def _seen(self, slot: _Slot, pid: int) -> None:
        if slot.pid is not None and pid != slot.pid:
            slot.restarts += 1
        slot.pid = pid

    def _probe(self, slot: _Slot) -> None:
        slot.state, slot.since = "probing", time.monotonic()
        slot.ref = slot.actor.info.remote()

    def _probe_failed(self, slot: _Slot, err: BaseException) -> None:
        slot.probe_failures += 1
        if slot.probe_failures > _MAX_PROBE_FAILURES:
            _kill(slot.actor)
            if self.elastic:  # a following pool drops it; the next resize starts another where there is room
                self._counts["workers_removed"] += 1
                self._slots.remove(slot)
            else:
                slot.state = "dead"
            return
        if isinstance(err, rex.ActorDiedError) or slot.probe_failures % 3 == 0:
            # dead for good (or not coming back): a fresh actor takes the slot
            _kill(slot.actor)
            slot.actor = self._new_actor()
            slot.replacements += 1
            self._probe(slot)
            return
        slot.state, slot.since = "waiting", time.monotonic() + min(2.0, 0.25 * 2 ** slot.probe_failures)

    def _check_probes(self) -> None:
        now = time.monotonic()
        for slot in list(self._slots):
            if slot.state == "probing" and now - slot.since > self.probe_timeout_s:
                slot.ref = None
                self._probe_failed(slot, TimeoutError("worker probe timed out"))


def _kill(actor) -> None:
    try:
        ray.kill(actor, no_restart=True)
    except Exception:  # already gone, or Ray is down
        pass


def _task_key(task: Task | str, character: str) -> tuple[str, str]:
    """(task name, character): how a task travels to the workers."""
    if isinstance(task, str):
        return get_task(task, character).name, character
    try:
        registered = get_task(getattr(task, "name", ""), getattr(task, "character", character))
    except InvalidInput:
        registered = None
    if registered is None or registered != task:
        raise InvalidInput(f"RayEvaluator sends tasks by name; {getattr(task, 'name', task)!r} is not a "
                           "registered task")
    return registered.name, registered.character

