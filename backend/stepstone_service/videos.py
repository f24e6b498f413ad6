"""Videos of a job's controller at a gamma, rendered by MuJoCo (`stepstone.render`) in a
worker process and cached on disk: `GET /api/jobs/{id}/video`.

A render costs tens of seconds of CPU (~70 ms a 640x360 frame with software GL, ~330
frames for a run and its walk-on footfalls), so it never runs on the API's event loop or
its request threads: it runs in a process pool (the "spawn" context: a fresh interpreter,
its own GL context; created at the first render, shut down with the app). Renders share
the /motion slots (STEPSTONE_MOTION_WORKERS): with every slot busy a request for a video
not in the cache is refused with `Busy` at once (the API's 503 with Retry-After); requests
for a video being rendered wait for that render (one render per key); cached videos are
always served.

The cache is a folder (STEPSTONE_VIDEO_DIR; unset, `stepstone-videos/` beside a SQLite
database's file, else a temporary folder of this process, removed with it) bounded by
STEPSTONE_VIDEO_CACHE_MB, least recently served out first. A file's name is its key: the
job, the task, the character, gamma and theta (so a changed controller never meets an
old video), the camera, the size and the renderer's own source (so a changed look never
does either). A render writes a temporary name and renames it, so a half-written file is
never served; a failed render leaves nothing behind.
"""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
import uuid
from collections import OrderedDict
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from stepstone import __version__, render
from stepstone_service import paths
from stepstone_service.motion import Busy
from stepstone_service.records import JobRecord, PointRecord

__all__ = ["Busy", "CAMERAS", "RenderFailed", "RenderUnavailable", "Video", "VideoRequest", "VideoStore"]

log = logging.getLogger("stepstone.videos")
CAMERAS = render.CAMERAS
RenderUnavailable = render.RenderUnavailable
MEDIA_TYPE = "video/mp4"
SUFFIX = ".mp4"
FOLDER_NAME = "stepstone-videos"
_TEMP_PREFIX = ".render-"
_STALE_TEMP_S = 3600.0  # a temporary file this old is a dead render's (another process's renders are younger)


class RenderFailed(RuntimeError):
    """A render failed for another reason than a missing OpenGL (a bug, a worker that died)."""


@functools.cache
def _renderer_digest() -> str:
    """What the renderer looks like: its source, so an edited render.py never serves old videos."""
    return hashlib.sha256(Path(render.__file__).read_bytes()).hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class VideoRequest:
    """One video: a job's controller at gamma (theta interpolated on its path), seen by a camera."""

    job_id: int
    task: str
    character: str
    method: str
    gamma: float
    theta: tuple[float, ...]
    camera: str
    size: tuple[int, int]
    # a region's point: its axis (name, value) and the Candidate fields that put the scene there
    axis: tuple[str, float] | None = None
    fields: tuple[tuple[str, float], ...] = ()

    @functools.cached_property
    def key(self) -> str:
        ident = {"job": self.job_id, "task": self.task, "character": self.character, "method": self.method,
                 "gamma": repr(float(self.gamma)), "theta": [repr(float(t)) for t in self.theta],
                 "camera": self.camera, "size": list(self.size), "format": SUFFIX,
                 "renderer": _renderer_digest(), "version": __version__}
        if self.axis is not None:
            ident["axis"] = [self.axis[0], repr(float(self.axis[1]))]
            ident["fields"] = [[k, repr(float(v))] for k, v in self.fields]
        return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()

    @property
    def name(self) -> str:
        """The cached file's name."""
        return f"job{self.job_id}-{self.key[:40]}{SUFFIX}"

    @property
    def filename(self) -> str:
        """The name a download suggests."""
        where = "" if self.axis is None else f"-{self.axis[0]}{self.axis[1]:g}"
        return f"stepstone-job{self.job_id}-{self.task.lower()}-g{self.gamma:g}{where}-{self.camera}{SUFFIX}"

    @property
    def label(self) -> str:
        where = "" if self.axis is None else f" \u00b7 {self.axis[0]} {self.axis[1]:.3g}"
        return f"job {self.job_id} \u00b7 {self.method}{where}"


@dataclasses.dataclass(frozen=True)
class Video:
    path: Path
    stat: os.stat_result
    cached: bool  # served from the cache (else rendered, or joined, for this request)
    render_s: float | None = None  # how long its render took, when it was rendered for this request


def request_for(job: JobRecord, points: list[PointRecord], gamma: float, camera: str,
                size: tuple[int, int]) -> VideoRequest:
    """The video of `job`'s controller at gamma; a ValueError when gamma is off its path."""
    render.check_camera(camera)
    theta = paths.job_path(job, points).theta_at(gamma)
    return VideoRequest(job_id=job.id, task=job.task, character=job.character, method=job.method,
                        gamma=float(gamma), theta=tuple(float(t) for t in theta), camera=camera,
                        size=render.check_size(*size))


def request_for_region(job: JobRecord, checkpoint: dict | None, gamma: float, value: float, camera: str,
                       size: tuple[int, int]) -> VideoRequest:
    """The video of a region job's theta(gamma, value), in the scene at that point of its box; an
    InvalidInput where the family does not reach it."""
    from stepstone_service import regions

    render.check_camera(camera)
    r, theta = regions.point(job, checkpoint, gamma, value)
    return VideoRequest(job_id=job.id, task=job.task, character=job.character, method=job.method,
                        gamma=float(gamma), theta=tuple(float(t) for t in theta), camera=camera,
                        size=render.check_size(*size), axis=(r.axis.name, float(value)),
                        fields=r.axis.field_items(value))


def default_folder(database_url: str | None) -> Path | None:
    """`stepstone-videos/` beside a SQLite database's file; None (a temporary folder) otherwise."""
    if not database_url or not database_url.startswith("sqlite"):
        return None
    from sqlalchemy.engine import make_url

    database = make_url(database_url).database
    if not database or database == ":memory:" or database.startswith("file:"):
        return None
    return Path(database).expanduser().resolve().parent / FOLDER_NAME


def _render_in_worker(task: str, character: str, gamma: float, theta: tuple[float, ...], label: str,
                      camera: str, size: tuple[int, int], out: str, fields: tuple = ()) -> dict:
    """Runs in a worker process: render one clip into `out` (render.write: a temporary name, renamed)."""
    started = time.perf_counter()
    try:
        render.check_available()
        info = render.render_video([render.Clip(task, gamma, theta, character, label, tuple(fields))], out,
                                   camera=camera, size=size)
    except RenderUnavailable:
        raise
    except Exception as err:  # noqa: BLE001 - whatever it was, as a plain error that pickles back
        raise RenderFailed(f"{type(err).__name__}: {err}") from None
    return {"frames": info.frames, "seconds": info.seconds, "bytes": info.bytes, "width": info.width,
            "height": info.height, "render_s": time.perf_counter() - started}


class VideoStore:
    """The video cache of one API process and the worker processes that fill it."""

    def __init__(self, folder: str | os.PathLike | None, *, max_bytes: float, size: tuple[int, int],
                 slots: threading.Semaphore, workers: int = 1):
        self.size = render.check_size(*size)
        self.max_bytes = max(0, int(max_bytes))
        self.slots = slots
        self.workers = max(1, int(workers))
        self.renders = 0  # renders finished (each a file written), for tests and logs
        self.failures = 0
        self.unavailable: str | None = None  # why this machine cannot render, once a worker found out
        self._wanted = Path(folder).expanduser() if folder else None
        self._folder: Path | None = None
        self._own_folder = False
        self._index: OrderedDict[str, int] = OrderedDict()  # file name -> bytes, least recently served first
        self._inflight: dict[str, cf.Future] = {}
        self._lock = threading.RLock()
        self._pool: cf.ProcessPoolExecutor | None = None
        self._closed = False

    # --- the folder and its index

    def folder(self) -> Path:
        with self._lock:
            if self._folder is None:
                if self._wanted is not None:
                    self._wanted.mkdir(parents=True, exist_ok=True)
                    self._folder = self._wanted
                else:
                    self._folder = Path(tempfile.mkdtemp(prefix="stepstone-videos-"))
                    self._own_folder = True
                self._scan()
            return self._folder

    def _scan(self) -> None:
        """Index the videos a previous run left (oldest first), drop dead renders' temporary files."""
        now = time.time()
        found = []
        for entry in os.scandir(self._folder):
            if not entry.is_file():
                continue
            if entry.name.startswith(_TEMP_PREFIX) or entry.name.startswith("." + _TEMP_PREFIX):
                if now - entry.stat().st_mtime > _STALE_TEMP_S:
                    Path(entry.path).unlink(missing_ok=True)
            elif entry.name.startswith("job") and entry.name.endswith(SUFFIX):
                st = entry.stat()
                found.append((st.st_mtime, entry.name, st.st_size))
        for _, name, size in sorted(found):
            self._index[name] = size
        self._evict(keep=None)

    def _evict(self, keep: str | None) -> None:
        total = sum(self._index.values())
        for name in list(self._index):
            if total <= self.max_bytes:
                break
            if name == keep:
                continue
            total -= self._index.pop(name)
            (self._folder / name).unlink(missing_ok=True)

    def cached(self, req: VideoRequest) -> Video | None:
        """The cached video, marked as just served; None when there is none."""
        folder = self.folder()
        path = folder / req.name
        with self._lock:
            try:
                st = path.stat()
            except FileNotFoundError:
                self._index.pop(req.name, None)
                return None
            self._index[req.name] = st.st_size  # also one another process sharing the folder made
            self._index.move_to_end(req.name)
        with contextlib.suppress(OSError):
            os.utime(path)  # least recently used survives a restart too
        return Video(path=path, stat=st, cached=True)

    @property
    def bytes(self) -> int:
        with self._lock:
            return sum(self._index.values())

    # --- renders

    async def render(self, req: VideoRequest) -> Video:
        """The video, rendered in a worker process (or a render of it already running, joined).
        Busy when every slot is taken; RenderUnavailable when this machine cannot render;
        RenderFailed when the render failed otherwise (nothing is cached then)."""
        if self.unavailable is not None:
            raise RenderUnavailable(self.unavailable)
        entry, started = self._start(req)
        if started is not None:  # (outside the lock: a render that already ended calls back at once)
            pool, job, tmp = started
            job.add_done_callback(functools.partial(self._finish, req, entry, pool, tmp))
        return await asyncio.wrap_future(entry)

    def _start(self, req: VideoRequest) -> tuple[cf.Future, tuple | None]:
        """The render of req under way (joined), or a new one: (its outcome, (pool, job, tmp) if new)."""
        with self._lock:
            entry = self._inflight.get(req.key)
            if entry is not None:
                return entry, None
            if self._closed:
                raise RenderFailed("the server is shutting down")
            if not self.slots.acquire(blocking=False):
                raise Busy("every motion slot is busy")
            try:
                tmp = self.folder() / f"{_TEMP_PREFIX}{uuid.uuid4().hex}{SUFFIX}"
                args = (req.task, req.character, req.gamma, req.theta, req.label, req.camera, req.size, str(tmp),
                        req.fields)
                pool, job = self._submit(args)
            except BaseException:
                self.slots.release()
                raise
            entry = cf.Future()
            entry.set_running_or_notify_cancel()  # a waiter that goes away cannot cancel it for the others
            self._inflight[req.key] = entry
            return entry, (pool, job, tmp)

    def _submit(self, args: tuple) -> tuple[cf.ProcessPoolExecutor, cf.Future]:
        for attempt in (1, 2):
            if self._pool is None:
                self._pool = cf.ProcessPoolExecutor(max_workers=self.workers,
                                                    mp_context=multiprocessing.get_context("spawn"))
            pool = self._pool
            try:
                return pool, pool.submit(_render_in_worker, *args)
            except (BrokenProcessPool, RuntimeError):
                self._drop_pool(pool)
                if attempt == 2:
                    raise RenderFailed("the render workers could not be started") from None
        raise AssertionError("unreachable")

    def _drop_pool(self, pool: cf.ProcessPoolExecutor) -> None:
        """Forget a broken pool (the next render starts a new one); a newer pool stays."""
        with self._lock:
            if self._pool is not pool:
                return
            self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def _finish(self, req: VideoRequest, entry: cf.Future, pool: cf.ProcessPoolExecutor, tmp: Path,
                job: cf.Future) -> None:
        """Runs when a render ends (on the pool's thread): the file into the cache, or nothing."""
        try:
            try:
                info = job.result()
            except RenderUnavailable as err:
                self.unavailable = str(err)
                raise
            except BrokenProcessPool as err:
                self._drop_pool(pool)
                raise RenderFailed(f"the render worker died ({err})") from None
            except RenderFailed:
                raise
            except BaseException as err:  # noqa: BLE001 - a cancelled render at shutdown, a pickling error
                raise RenderFailed(f"{type(err).__name__}: {err}") from None
            final = tmp.parent / req.name
            with self._lock:
                os.replace(tmp, final)
                st = final.stat()
                self._index[req.name] = st.st_size
                self._index.move_to_end(req.name)
                self.renders += 1
                self._evict(keep=req.name)
            log.info("rendered %s (%d frames, %.1f s of video) in %.1f s", req.name, info["frames"],
                     info["seconds"], info["render_s"])
            _settle(entry, Video(path=final, stat=st, cached=False, render_s=info["render_s"]))
        except BaseException as err:  # noqa: BLE001 - every failure goes to the waiters, none to the pool
            self.failures += not isinstance(err, RenderUnavailable)
            for junk in (tmp, *tmp.parent.glob(f".{tmp.name}.part*")):
                junk.unlink(missing_ok=True)
            if not isinstance(err, RenderUnavailable):
                log.warning("rendering %s failed: %s", req.name, err)
            _settle(entry, err)
        finally:
            with self._lock:
                self._inflight.pop(req.key, None)
            self.slots.release()

    def close(self) -> None:
        """Stop the workers (a render under way is abandoned) and remove a temporary folder."""
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is not None:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):  # else a render runs on
                with contextlib.suppress(Exception):
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
        if self._own_folder and self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)


def _settle(entry: cf.Future, outcome) -> None:
    with contextlib.suppress(cf.InvalidStateError):
        if isinstance(outcome, BaseException):
            entry.set_exception(outcome)
        else:
            entry.set_result(outcome)
