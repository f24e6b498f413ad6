"""A non-editable install serves the dashboard and the example experiments.

The wheel is built from a copy of this tree (what `pip install .` and the Docker image
build), installed into a folder of its own, and `stepstone serve` runs from there with
none of the repository importable: the dashboard, the example paths and the migrations
must all come out of the wheel.
"""

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
# what the wheel is built from: the files the Dockerfile copies into the image before `pip install .`
SOURCES = ("pyproject.toml", "setup.py", "README.md", "workers", "backend", "frontend", "docs/reproduction")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _example_groups() -> int:
    """How many example experiments the repository's paths make: one per (character, task, seed)."""
    groups = set()
    for f in (ROOT / "docs" / "reproduction").glob("**/paths/*.json"):
        doc = json.loads(f.read_text())
        if doc.get("schema") == "stepstone.path/2":
            groups.add((doc.get("character", "planar"), doc["task"], doc["seed"]))
    return len(groups)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The wheel, and a folder it is installed into (`pip install --target`, no dependencies:
    those are this interpreter's)."""
    tmp = tmp_path_factory.mktemp("packaging")
    src = tmp / "src"
    for name in SOURCES:
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.db*", "*.migrate-lock"))
        else:
            shutil.copy2(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "-w", str(tmp / "dist"), str(src)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    wheel = next((tmp / "dist").glob("stepstone-*.whl"))
    site = tmp / "site"
    done = subprocess.run([*pip, "install", "--no-deps", "--no-compile", "--target", str(site), str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return wheel, site


def _env(site: Path, tmp: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("STEPSTONE_", "RAY_"))}
    env.update(PYTHONPATH=str(site), PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1",
               DATABASE_URL=f"sqlite:///{tmp / 'stepstone.db'}", STEPSTONE_EVALUATOR="local")
    return env


def test_the_wheel_holds_every_module_the_dashboard_the_examples_and_the_migrations(installed):
    import zipfile

    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    want = {f"{pkg}/{f.relative_to(ROOT / where / pkg)}" for where, pkg in (("workers", "stepstone"),
                                                                         ("backend", "stepstone_service"))
            for f in (ROOT / where / pkg).rglob("*.py") if "__pycache__" not in f.parts}
    want |= {f"stepstone_service/frontend/{f.relative_to(ROOT / 'frontend')}"
             for f in (ROOT / "frontend").rglob("*") if f.suffix in (".html", ".js", ".css") and "tests" not in f.parts}
    want |= {f"stepstone_service/reproduction/{f.relative_to(ROOT / 'docs' / 'reproduction')}"
             for f in (ROOT / "docs" / "reproduction").glob("**/paths/*.json")}
    want.add("stepstone_service/migrations/script.py.mako")
    assert not want - names, f"missing from the wheel (setup.py): {sorted(want - names)[:10]}"
    assert not [n for n in names if "/tests/" in n or n.endswith((".db", ".pyc"))]


def test_stepstone_serve_from_the_wheel_serves_the_dashboard_and_the_examples(installed, tmp_path):
    _, site = installed
    run = tmp_path / "run"  # the working directory: nothing of the repository in it
    run.mkdir()
    env = _env(site, run)
    where = subprocess.run(
        [sys.executable, "-c", "import json, stepstone, stepstone_service\n"
         "from stepstone_service.api.app import FRONTEND\nfrom stepstone_service.examples import example_folders\n"
         "print(json.dumps([stepstone.__file__, stepstone_service.__file__, str(FRONTEND), "
         "*map(str, example_folders())]))"],
        cwd=run, env=env, capture_output=True, text=True, timeout=120)
    assert where.returncode == 0, where.stderr[-3000:]
    paths = json.loads(where.stdout)
    assert all(Path(p).resolve().is_relative_to(site.resolve()) for p in paths), (
        f"imported or read from outside the installed wheel: {paths}")

    port = _free_port()
    log = open(run / "serve.log", "w")
    proc = subprocess.Popen([sys.executable, str(site / "bin" / "stepstone"), "serve", "--no-runner",
                             "--port", str(port)], cwd=run, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            assert proc.poll() is None, (run / "serve.log").read_text()[-3000:]
            try:
                if httpx.get(f"{base}/ready", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, (run / "serve.log").read_text()[-3000:]
            time.sleep(0.3)
        page = httpx.get(f"{base}/", timeout=10)
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert page.content == (ROOT / "frontend" / "index.html").read_bytes()
        assert httpx.get(f"{base}/js/main.js", timeout=10).status_code == 200
        assert httpx.get(f"{base}/vendor/plotly.min.js", timeout=10).status_code == 200
        for f in ("three.module.min.js", "three.core.min.js"):  # the 3D replay's three.js, from the wheel
            assert httpx.get(f"{base}/vendor/three/{f}", timeout=10).content == (
                ROOT / "frontend" / "vendor" / "three" / f).read_bytes()
        listing = httpx.get(f"{base}/api/experiments", params={"limit": 200}, timeout=30).json()
        assert listing["count"] == _example_groups() > 0
        assert {e["character"] for e in listing["data"]} >= {"planar", "3d"}
    finally:
        os.killpg(proc.pid, 15)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
        log.close()

    # the migrations ran from the wheel: the schema is at the newest revision the repository has
    import sqlite3

    from alembic.config import Config
    from alembic.script import ScriptDirectory

    cfg = Config()
    cfg.set_main_option("script_location", str(ROOT / "backend" / "stepstone_service" / "migrations"))
    heads = set(ScriptDirectory.from_config(cfg).get_heads())
    with sqlite3.connect(run / "stepstone.db") as db:
        assert {r[0] for r in db.execute("SELECT version_num FROM alembic_version")} == heads
