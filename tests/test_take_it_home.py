"""docs/take-it-home.py, the walk-through, run whole against a real server (its example
experiments: the reproduction's paths): it downloads a path, interpolates a controller, runs it
outside Stepstone, plots its footfalls and renders a clip."""

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
from live_server import stepstone_server

from stepstone.client import Client

ROOT = Path(__file__).resolve().parents[1]


def test_the_walk_through_runs_against_a_server(rendering, tmp_path):
    with stepstone_server(tmp_path / "server", STEPSTONE_EXAMPLES="true", STEPSTONE_EMBEDDED_RUNNER="false") as base:
        job = Client(base).jobs(task="HILL", method="STOC2", state="finished", limit=1)[0]
        out = tmp_path / "home"
        env = {**os.environ, "STEPSTONE_SERVER": base, "STEPSTONE_JOB": str(job["id"]), "STEPSTONE_GAMMA": "24",
               "STEPSTONE_OUT": str(out), "STEPSTONE_SECONDS": "2"}
        proc = subprocess.run([sys.executable, str(ROOT / "docs" / "take-it-home.py")], capture_output=True,
                              text=True, env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "the same walk" in proc.stdout and "differs by at most 0.00e+00" in proc.stdout, proc.stdout
    doc = json.loads((out / "path.json").read_text())
    assert doc["task"] == "HILL" and doc["method"] == "STOC2"
    controller = json.loads((out / "controller" / "controller.json").read_text())
    assert controller["gamma"] == 24.0 and controller["source"]["job"] == job["id"]
    assert controller["evaluator"]["task_done"] is True
    assert imageio.imread(out / "footfalls.png").shape[2] in (3, 4)
    assert sum(1 for _ in imageio.get_reader(out / "clip.mp4")) == 60
