"""A real `stepstone serve` for tests that talk to it over HTTP (tests/test_client.py,
tests/test_readme.py): a free port, a fresh SQLite database, no example experiments, the
in-process evaluator and its embedded runner."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stepstone_env(work: Path, **extra: str) -> dict[str, str]:
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{work / 'stepstone.db'}", "STEPSTONE_EVALUATOR": "local",
           "STEPSTONE_EXAMPLES": "false", "STEPSTONE_POLL_S": "0.2", "STEPSTONE_RUNNER_JOBS": "2"}
    for name in ("STEPSTONE_API_TOKEN", "STEPSTONE_SERVER", "STEPSTONE_HOST", "STEPSTONE_PORT"):
        env.pop(name, None)
    env.update(extra)
    return env


@contextlib.contextmanager
def stepstone_server(work: Path, *, timeout_s: float = 120, **env: str):
    """Yields the server's base URL; stops it (and whatever it started) afterwards."""
    work.mkdir(parents=True, exist_ok=True)
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    log_path = work / "server.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "stepstone", "serve", "--port", str(port)], cwd=work,
                                env=stepstone_env(work, **env), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                try:
                    with urllib.request.urlopen(f"{base}/health", timeout=1) as r:
                        if json.loads(r.read()).get("status") == "ok":
                            break
                except OSError:
                    pass
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the server did not start: {log_path.read_text()[-2000:]}")
                time.sleep(0.2)
            yield base
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(10)
