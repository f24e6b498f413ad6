import os
import subprocess
import sys
from pathlib import Path

import pytest

import stepstone  # noqa: F401 - first: it picks MuJoCo's headless GL backend (EGL) before mujoco is imported


@pytest.fixture
def run_cli():
    """Run the installed `stepstone` command; returns CompletedProcess."""

    def run(*args, timeout=300):
        return subprocess.run([sys.executable, "-m", "stepstone", *args], capture_output=True,
                              text=True, timeout=timeout)

    return run


# --- databases: the storage suite runs unchanged on SQLite and on PostgreSQL

import uuid  # noqa: E402

PG_ADMIN_URL = os.environ.get("STEPSTONE_TEST_PG", "postgresql://root@127.0.0.1:5432/test")


def _pg_available() -> bool:
    try:
        import psycopg

        with psycopg.connect(PG_ADMIN_URL, connect_timeout=3):
            return True
    except Exception:
        return False


@pytest.fixture(scope="session")
def pg_database():
    """A fresh PostgreSQL database for this test session, dropped at the end."""
    if not _pg_available():
        if os.environ.get("CI"):
            pytest.fail(f"PostgreSQL is not reachable at {PG_ADMIN_URL}")
        pytest.skip(f"PostgreSQL is not reachable at {PG_ADMIN_URL}")
    import psycopg

    name = f"stepstone_test_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    base = PG_ADMIN_URL.rsplit("/", 1)[0]
    yield f"{base}/{name}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'stepstone.db'}"
    url = request.getfixturevalue("pg_database")
    from sqlalchemy import create_engine, text

    from stepstone_service.db import normalise_url, upgrade

    upgrade(url)
    engine = create_engine(normalise_url(url))
    with engine.begin() as conn:
        conn.execute(text("TRUNCATE events, points, jobs, experiments RESTART IDENTITY CASCADE"))
    engine.dispose()
    return url


@pytest.fixture
def storage(database_url):
    from stepstone_service.storage import Storage

    s = Storage(database_url)
    yield s
    s.close()


# --- rendering: MuJoCo's offscreen renderer (EGL here; scripts/ensure-egl.sh installs Mesa's)

@pytest.fixture(scope="session")
def rendering():
    """Skips a test that renders where MuJoCo cannot (with the reason); under CI that fails."""
    from stepstone import render

    try:
        render.check_available()
    except render.RenderUnavailable as err:
        if os.environ.get("CI"):
            pytest.fail(f"MuJoCo cannot render here: {err}")
        pytest.skip(f"rendering tests skipped: {err}")


# --- a real browser: Debian's Chromium (scripts/ensure-chromium.sh) driven by Playwright

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def _chromium() -> str:
    """The browser, as scripts/ensure-chromium.sh finds it (STEPSTONE_CHROMIUM, else chromium,
    chromium-browser, google-chrome on PATH; installed with apt-get only where apt-get exists).
    Otherwise skipped, with the script's message naming what to install (a failure under CI)."""
    script = Path(__file__).resolve().parents[1] / "scripts" / "ensure-chromium.sh"
    try:
        out = subprocess.run(["sh", str(script)], capture_output=True, text=True, timeout=900)
    except (subprocess.SubprocessError, OSError) as err:
        out = None
        why = f"{script.name} did not run ({err})"
    else:
        why = out.stderr.strip() or f"{script.name} exited {out.returncode}"
    if out is not None and out.returncode == 0 and out.stdout.strip():
        return out.stdout.strip().splitlines()[-1]
    if os.environ.get("CI"):
        pytest.fail(f"no browser for the dashboard tests: {why}")
    pytest.skip(f"browser tests skipped: {why}")


@pytest.fixture(scope="module")
def browser():
    """Chromium through Playwright (tests/test_dashboard.py, test_video.py)."""
    path = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        yield b
        b.close()
