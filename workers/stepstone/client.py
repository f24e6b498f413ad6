"""A small Python client of a Stepstone server, and what `stepstone submit`, `watch` and
`download` run on.

    from stepstone.client import Client
    from stepstone.runspec import RunSpec

    with Client("http://127.0.0.1:8000") as c:
        job = c.submit(RunSpec(task="HILL", method="STOC2", budget=300))
        job = c.watch(job["id"])                  # a progress bar until it ends
        c.download_path(job["id"], "path.json")   # the solution path (stepstone.path/2)
        c.controller(job["id"], gamma=12.0)       # the controller interpolated at a gamma

The server and the token default to STEPSTONE_SERVER (else http://127.0.0.1:8000) and
STEPSTONE_API_TOKEN. Every refusal of the API (a 422 naming the field, a 404, a 401) and an
unreachable server are an `ApiError`: one clear line, with `status` and `problems`
(field, reason) to look at. Runs layer: it speaks HTTP with httpx and knows the API only
by its URLs and JSON, never the service's code.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx

from stepstone.errors import InvalidInput

DEFAULT_SERVER = "http://127.0.0.1:8000"
FINAL_STATES = ("finished", "failed", "cancelled")
_RECONNECTS = 5  # tries to resume an event stream before watching by polling


class ApiError(InvalidInput):
    """The server refused a request, or could not be reached (`status` 0). `problems` holds
    (field, reason) for a 422, the field without its "body"/"query" prefix ("options.c0")."""

    def __init__(self, message: str, *, status: int = 0, problems: list[tuple[str, str]] | None = None):
        super().__init__(message)
        self.status = status
        self.problems = problems or []


def _problems(detail) -> list[tuple[str, str]]:
    """The API's error shape, {"detail": [{"loc": ["body", "options", "c0"], "msg": ...}]}, as
    (field, reason): the field without where it was ("body", "query", ...), "" for the request."""
    if isinstance(detail, str):
        return [("", detail)]
    if not isinstance(detail, list):
        return [("", str(detail))]
    out = []
    for item in detail:
        if not isinstance(item, dict):
            out.append(("", str(item)))
            continue
        loc = [str(x) for x in (item.get("loc") or []) if x is not None]
        if loc and loc[0] in ("body", "query", "path", "header"):
            loc = loc[1:] if len(loc) > 1 or loc[0] == "body" else []
        out.append((".".join(loc), str(item.get("msg", item))))
    return out


def _error(response: httpx.Response, what: str) -> ApiError:
    try:
        detail = response.json().get("detail")
    except (ValueError, AttributeError):
        detail = response.text.strip()[:200] or response.reason_phrase
    problems = _problems(detail)
    text = "; ".join(f"{field}: {msg}" if field else msg for field, msg in problems)
    if response.status_code == 401:
        text += " (give the server's token with --token or STEPSTONE_API_TOKEN)"
    return ApiError(f"{what}: {response.status_code} {text}", status=response.status_code,
                    problems=[(field, msg) for field, msg in problems if field])


def _body(spec) -> dict:
    """A RunSpec / ExperimentSpec (or any pydantic model) or a plain dict, as the request body."""
    if hasattr(spec, "model_dump"):
        return spec.model_dump(mode="json", exclude_unset=True)
    if isinstance(spec, dict):
        return dict(spec)
    raise TypeError(f"submit takes a RunSpec, an ExperimentSpec or a dict, not {type(spec).__name__}")


class Client:
    """One Stepstone server. A context manager; `close()` otherwise."""

    def __init__(self, server: str | None = None, token: str | None = None, *, timeout_s: float = 30.0,
                 poll_s: float = 1.0, transport: httpx.BaseTransport | None = None):
        self.server = (server or os.environ.get("STEPSTONE_SERVER") or DEFAULT_SERVER).rstrip("/")
        token = token if token is not None else os.environ.get("STEPSTONE_API_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.poll_s = poll_s
        self._http = httpx.Client(base_url=self.server, headers=headers, timeout=timeout_s, transport=transport)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # --- plain requests

    def request(self, method: str, url: str, **kwargs) -> httpx.Response:
        what = f"{method} {url}"
        if method == "POST" and "json" not in kwargs:  # the API takes a POST only as JSON, an empty one too
            kwargs["headers"] = {"Content-Type": "application/json", **kwargs.get("headers", {})}
        try:
            response = self._http.request(method, url, **kwargs)
        except httpx.TransportError as err:
            raise ApiError(f"cannot reach the Stepstone server at {self.server} ({err or type(err).__name__})") \
                from None
        if response.status_code >= 400:
            raise _error(response, what)
        return response

    def _json(self, method: str, url: str, **kwargs) -> Any:
        return self.request(method, url, **kwargs).json()

    def health(self) -> dict:
        return self._json("GET", "/health")

    def submit(self, spec) -> dict:
        """Queue a run (a RunSpec, or a dict of its fields), an experiment (an ExperimentSpec, or a
        dict with `methods`) or a region (a RegionSpec, or a dict with `axis`); the job or experiment
        as the server stored it, with its `id`."""
        body = _body(spec)
        url = "/api/regions" if "axis" in body else "/api/experiments" if "methods" in body else "/api/jobs"
        return self._json("POST", url, json=body)

    def job(self, job_id: int) -> dict:
        return self._json("GET", f"/api/jobs/{int(job_id)}")

    def experiment(self, experiment_id: int) -> dict:
        return self._json("GET", f"/api/experiments/{int(experiment_id)}")

    def jobs(self, **filters) -> list[dict]:
        """Newest first; filters as the API's (state, task, method, experiment_id, limit, offset)."""
        return self._json("GET", "/api/jobs", params={k: v for k, v in filters.items() if v is not None})["data"]

    def cancel(self, job_id: int) -> dict:
        return self._json("POST", f"/api/jobs/{int(job_id)}/cancel", json={})  # the API takes JSON only

    def resume(self, job_id: int, budget: int | None = None) -> dict:
        """Queue a cancelled or failed job again, or a finished one with a larger budget."""
        return self._json("POST", f"/api/jobs/{int(job_id)}/resume", json={} if budget is None else {"budget": budget})

    def points(self, job_id: int, after: int = -1) -> list[dict]:
        """The path points with seq > after."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/points", params={"after": after})["data"]

    def path(self, job_id: int) -> dict:
        """The job's solution path, a stepstone.path/2 document."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/path")

    def download_path(self, job_id: int, out: str | os.PathLike) -> Path:
        out = Path(out)
        out.write_text(json.dumps(self.path(job_id), indent=1) + "\n")
        return out

    def controller(self, job_id: int, gamma: float) -> dict:
        """The controller at gamma, interpolated on the job's path: {"theta": {name: value}, "units", ...}."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/controller", params={"gamma": gamma})

    def region(self, job_id: int) -> dict:
        """A region job's map so far: every controller (gamma, value, f), its sub-runs, its check."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/region")

    def region_document(self, job_id: int) -> dict:
        """A region job's family as a stepstone.region/1 document."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/region/document")

    def region_controller(self, job_id: int, gamma: float, value: float) -> dict:
        """theta(gamma, value) of a region job: {"theta": {name: value}, "units", ...}."""
        return self._json("GET", f"/api/jobs/{int(job_id)}/region/controller", params={"gamma": gamma, "value": value})

    # --- following a job or an experiment

    def events(self, *, job_id: int | None = None, experiment_id: int | None = None,
               after: int = 0, keepalive: bool = False) -> Iterator[tuple[str, dict]]:
        """(event, data) from the server-sent event stream until its `end`, resumed with
        Last-Event-ID when the connection drops; ApiError after repeated failures. With
        `keepalive`, the server's pings (every 15 s) come as ("keepalive", {})."""
        url = (f"/api/jobs/{int(job_id)}/events" if job_id is not None
               else f"/api/experiments/{int(experiment_id)}/events")
        last, failures = after, 0
        while True:
            try:
                with self._http.stream("GET", url, params={"after": last},
                                       headers={"Accept": "text/event-stream", "Last-Event-ID": str(last)},
                                       timeout=httpx.Timeout(10.0, read=60.0)) as response:
                    if response.status_code == 503 and failures < _RECONNECTS:  # too many streams open
                        failures += 1
                        time.sleep(min(float(response.headers.get("Retry-After") or 5), 30.0))
                        continue
                    if response.status_code >= 400:
                        response.read()
                        raise _error(response, f"GET {url}")
                    event: dict[str, str] = {}
                    for line in response.iter_lines():
                        if not line:
                            if "data" in event:
                                failures = 0
                                data = json.loads(event["data"])
                                last = int(event.get("id") or last)
                                yield event.get("event", "message"), data
                                if event.get("event") == "end":
                                    return
                            event = {}
                        elif line.startswith(":"):
                            if keepalive:
                                yield "keepalive", {}
                        else:
                            key, _, value = line.partition(":")
                            event[key] = value[1:] if value.startswith(" ") else value
            except httpx.TransportError as err:
                failures += 1
                if failures > _RECONNECTS:
                    raise ApiError(f"lost the event stream of {self.server}{url} ({err or type(err).__name__})") \
                        from None
                time.sleep(min(0.5 * 2 ** failures, 10.0))
                continue
            # the stream closed without its end event (a restarting server): resume it
            failures += 1
            if failures > _RECONNECTS:
                raise ApiError(f"the event stream of {self.server}{url} keeps closing")
            time.sleep(min(0.5 * 2 ** failures, 10.0))

    def watch(self, job_id: int, *, progress: bool = True, sse: bool = True, timeout_s: float | None = None,
              file=None) -> dict:
        """Wait for a job to end, with a progress bar (evaluations of the budget, the gamma
        reached) on stderr unless `progress` is false; the job as it ended. Follows the job's
        event stream, or polls (`sse=False`, or when the stream cannot be held)."""
        job = self.job(job_id)
        return self._follow({job["id"]: job}, lambda: {job_id: self.job(job_id)},
                            dict(job_id=job_id), f"job {job_id} {job['task']} {job['method']}", progress, sse,
                            timeout_s, file)[job_id]

    def wait(self, job_id: int, *, timeout_s: float | None = None) -> dict:
        """As `watch`, without the progress bar."""
        return self.watch(job_id, progress=False, timeout_s=timeout_s)

    def watch_experiment(self, experiment_id: int, *, progress: bool = True, sse: bool = True,
                         timeout_s: float | None = None, file=None) -> dict:
        """As `watch`, for every job of an experiment; the experiment as it ended."""
        exp = self.experiment(experiment_id)

        def fetch():
            return {j["id"]: j for j in self.experiment(experiment_id)["jobs"]}

        self._follow({j["id"]: j for j in exp["jobs"]}, fetch, dict(experiment_id=experiment_id),
                     f"experiment {experiment_id} {exp['task']}", progress, sse, timeout_s, file)
        return self.experiment(experiment_id)

    def _follow(self, jobs: dict[int, dict], fetch, stream: dict, desc: str, progress: bool, sse: bool,
                timeout_s: float | None, file) -> dict[int, dict]:
        from tqdm import tqdm

        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        total = sum(j["budget"] for j in jobs.values())
        with tqdm(total=total, unit="eval", desc=desc, disable=not progress, dynamic_ncols=True,
                  file=file) as bar:
            def show(summary: dict) -> None:
                jobs[summary["id"]] = {**jobs.get(summary["id"], {}), **summary}
                bar.update(sum(j.get("evaluations") or 0 for j in jobs.values()) - bar.n)
                reached = [f"{j['method']} {j['gamma_reached']:.4g}" for j in jobs.values()
                           if j.get("gamma_reached") is not None]
                states = sorted({j["state"] for j in jobs.values()})
                bar.set_postfix_str(", ".join(["/".join(states), *reached]))

            def over() -> bool:
                return all(j["state"] in FINAL_STATES for j in jobs.values())

            def check_time() -> None:
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"{desc} did not end within {timeout_s:g} s")

            for j in list(jobs.values()):
                show(j)
            if sse and not over():
                try:
                    for event, data in self.events(**stream, keepalive=True):
                        if "job" in data:
                            show(data["job"])
                        if event == "end":
                            break
                        check_time()
                except ApiError as err:
                    if err.status and err.status != 503:  # the server refused: no use polling
                        raise
            while True:  # polling: the fallback, and the final state either way
                for j in fetch().values():
                    show(j)
                if over():
                    return jobs
                check_time()
                time.sleep(self.poll_s)
