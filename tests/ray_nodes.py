"""Ray nodes for the tests, started and stopped one by one: each `ray start ... --block` runs in a
session of its own, and stopping it signals that session's process group, never `ray stop`
(which stops every Ray process of the machine's user, other people's test runs included)."""

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY = str(Path(sys.executable).with_name("ray"))
_STARTED = re.compile(r"Ray runtime started|will now block", re.I)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(args: list[str], env: dict, log: Path, timeout: float = 120.0, cwd=None) -> subprocess.Popen:
    """`args` (a `ray start ... --block` command line) in a session of its own; returns once Ray
    says the node is up."""
    out = open(log, "w")
    proc = subprocess.Popen(args, env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    out.close()
    deadline = time.monotonic() + timeout
    while not _STARTED.search(log.read_text(errors="replace")):
        if proc.poll() is not None or time.monotonic() > deadline:
            stop(proc)
            raise RuntimeError(f"{' '.join(args)} did not start:\n{log.read_text(errors='replace')[-3000:]}")
        time.sleep(0.2)
    return proc


def stop(proc: subprocess.Popen | None, grace_s: float = 3.0) -> None:
    """SIGTERM the process's session, then SIGKILL what is left of it. A head's address is
    forgotten as `ray stop` would: a plain `ray.init()` reads the last head started on the machine
    from /tmp/ray/ray_current_cluster, and would try to join the dead one."""
    if proc is None:
        return
    _forget(proc)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + (grace_s if sig == signal.SIGTERM else 5)
        while _session_alive(proc.pid) and time.monotonic() < deadline:
            proc.poll()
            time.sleep(0.2)
        if not _session_alive(proc.pid):
            break
    proc.poll()


def _forget(proc: subprocess.Popen) -> None:
    args = proc.args if isinstance(proc.args, list) else [str(proc.args)]
    port = next((a.split("=", 1)[1] for a in args if str(a).startswith("--port=")), None)
    if "--head" not in args or port is None:
        return
    current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
    try:
        if current.read_text().strip().endswith(f":{port}"):
            current.unlink()
    except OSError:
        pass


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL the session at once: the node dies as a machine that lost power would."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.poll()


def _session_alive(sid: int) -> bool:
    """Whether a live (not zombie) process of the session is left."""
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if fields[0] != "Z" and int(fields[3]) == sid:
                return True
    return False


def processes_mentioning(pattern: str) -> list[tuple[int, str]]:
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if re.search(pattern, cmd):
                found.append((int(d.name), cmd[:120]))
    return found
