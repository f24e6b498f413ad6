"""An exported controller runs outside Stepstone and lands its feet where Stepstone's evaluator did.

Real controllers from the stored paths (docs/reproduction/) are exported, and the exported
`run_controller.py --check --json` runs in a fresh interpreter in which `stepstone` cannot be
imported at all (`sys.modules["stepstone"] = None` before the script runs), with nothing of
the repository on its path; its imports are also read from its source: the standard library,
numpy and mujoco only.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stepstone import export, gait
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.methods.path import Path as SolutionPath
from stepstone.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]
PATHS = {"planar": ROOT / "docs" / "reproduction" / "paths", "3d": ROOT / "docs" / "reproduction" / "3d" / "paths"}
TEMPLATE = ROOT / "workers" / "stepstone" / "standalone" / "run_controller.py"
MM = 1e-3

# (character, path file, which gamma on the path): "last" point, "middle" point, or "between"
# the last two points (theta interpolated)
CASES = {
    "planar-stepup": ("planar", "stepup-hybrid-seed0.json", "middle"),
    "planar-push": ("planar", "push-hybrid-seed0.json", "last"),  # invoked when a hand touches the box
    "planar-hill": ("planar", "hill-hybrid-seed0.json", "last"),  # a ramp centred 15 m out
    "3d-stepup": ("3d", "stepup-hybrid-seed0.json", "last"),
    "3d-push": ("3d", "push-hybrid-seed0.json", "between"),
}

# Run the exported script as `python run_controller.py ARGS` would, but with stepstone (and the
# service) unimportable, then report any module of ours or numba that got loaded anyway.
_POISONED = """
import runpy, sys
sys.modules["stepstone"] = None  # `import stepstone` (or any stepstone.x) now raises ImportError
sys.modules["stepstone_service"] = None
sys.argv = ["run_controller.py", *sys.argv[1:]]
try:
    runpy.run_path("run_controller.py", run_name="__main__")
    code = 0
except SystemExit as stop:
    code = stop.code
leaked = sorted(m for m in sys.modules if sys.modules[m] is not None
                and m.split(".")[0] in ("stepstone", "stepstone_service", "numba"))
if leaked:
    print("imported:", leaked, file=sys.stderr)
    code = 3
sys.exit(code)
"""


def _source(character: str, file: str, which: str):
    doc = json.loads((PATHS[character] / file).read_text())
    path = SolutionPath.from_json(doc)
    gammas = sorted(p.gamma for p in path.points)
    gamma = {"last": path.points[-1].gamma, "middle": path.points[len(path.points) // 2].gamma,
             "between": 0.5 * (gammas[-2] + gammas[-1])}[which]
    task = get_task(doc["task"], character)
    source = {"path": f"{PATHS[character].relative_to(ROOT)}/{file}", "job": doc.get("job"), "gamma": gamma}
    return task, gamma, path.theta_at(gamma), source


def _run_outside(folder: Path, *args: str) -> subprocess.CompletedProcess:
    # -I: no PYTHON* variables, no user site, neither the script's folder nor the cwd on sys.path
    return subprocess.run([sys.executable, "-I", "-c", _POISONED, *args], cwd=folder, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Each case exported once: name -> (folder, export_controller's answer, task, gamma, theta)."""
    done = {}

    def get(name):
        if name not in done:
            task, gamma, theta, source = _source(*CASES[name])
            folder = tmp_path_factory.mktemp(name)  # exists and is empty: allowed
            done[name] = (folder, export.export_controller(task, gamma, theta, folder, source=source),
                          task, gamma, theta)
        return done[name]

    return get


@pytest.mark.parametrize("name", list(CASES))
def test_the_exported_controller_lands_every_footfall_within_a_millimetre_without_stepstone(exported, name):
    folder, answer, _, _, _ = exported(name)
    want = answer["controller"]["footfalls"]
    assert len(want) >= 8, answer["controller"]["evaluator"]
    run = _run_outside(folder, "--check", "--json")
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    report = json.loads(run.stdout)
    assert report["scene"] == export.SCENE_MJB  # the exact scene, by default
    got = report["footfalls"]
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g["foot"] == w["foot"], i
        assert abs(g["x_m"] - w["x_m"]) <= MM and abs(g["z_m"] - w["z_m"]) <= MM, (i, g, w)
        assert abs(g["t_s"] - w["t_s"]) <= 0.0015, (i, g, w)
    check = report["check"]
    assert check["ok"] and check["footfalls"] == check["expected"] == len(want)
    assert check["max_distance_m"] <= MM
    assert report["invoked_at"] == answer["controller"]["evaluator"]["invoked_at"]


def test_the_runner_imports_only_the_standard_library_numpy_and_mujoco(exported):
    folder, _, _, _, _ = exported("planar-stepup")
    text = (folder / export.RUNNER).read_text()
    assert text == TEMPLATE.read_text() == export.runner_source()  # copied verbatim
    allowed = set(sys.stdlib_module_names) | {"numpy", "mujoco", "__future__"}
    found = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "a relative import"
            found.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) in (
                "__import__", "import_module"):
            pytest.fail("a dynamic import in the runner")
    assert found <= allowed, found - allowed
    assert {"numpy", "mujoco"} <= found


def test_controller_json_holds_the_controller_from_the_kernel_and_the_task(exported):
    folder, answer, task, gamma, theta = exported("planar-push")
    doc = json.loads((folder / export.CONTROLLER).read_text())
    assert doc == answer["controller"]
    character = get_character(task.character)
    assert doc["format"] == "stepstone.controller/1"
    assert (doc["task"], doc["character"], doc["kind"], doc["gamma"]) == ("PUSH", "planar", "planar", gamma)
    assert doc["theta"] == task.named(theta)
    assert doc["fields"] == list(character.fields)
    nominal = task.nominal_table(character)
    assert np.array_equal(doc["tables"]["nominal"], nominal)
    assert np.array_equal(doc["tables"]["modified"], task.table(nominal, np.asarray(theta)))
    assert doc["switching"] == {"n_warm": task.n_warm, "n_active": task.n_active, "invoke_on_hand": True}
    assert doc["constants"] == {**kn.CONTROLLER_CONSTANTS, "fsm_dt_s": doc["timestep"]}
    assert doc["constants"]["kp"] == kn._KP and doc["constants"]["blend_3d_s"] == kn.BLEND_3D_S
    start = gait.start_state("planar")
    assert doc["start"]["qpos"][:character.n_char_qpos] == start.qpos.tolist()
    assert doc["start"]["qvel"][:character.n_char_qvel] == start.qvel.tolist()
    assert doc["timestep"] == 0.001 and doc["stop"]["lose_contact_s"] > 0
    assert doc["evaluator"]["task_done"] and doc["evaluator"]["invoked_at"] >= 1
    assert doc["source"]["path"] == "docs/reproduction/paths/push-hybrid-seed0.json"
    assert sorted(p.name for p in folder.iterdir()) == sorted(export.FILES) == sorted(answer["files"])
    assert "scene.mjb" in (folder / export.README).read_text()


def test_scene_xml_is_the_same_scene_to_read_and_edit(exported):
    import mujoco

    folder, _, _, _, _ = exported("planar-hill")
    exact = mujoco.MjModel.from_binary_path(str(folder / export.SCENE_MJB))
    xml = mujoco.MjModel.from_xml_path(str(folder / export.SCENE_XML))
    for size in ("nq", "nv", "nu", "nbody", "ngeom", "nsensor", "nsensordata", "nuserdata"):
        assert getattr(xml, size) == getattr(exact, size), size
    assert np.allclose(xml.geom_pos, exact.geom_pos, atol=1e-4) and np.allclose(xml.geom_size, exact.geom_size)


def test_check_fails_when_the_footfalls_differ(exported, tmp_path):
    folder, _, _, _, _ = exported("planar-stepup")
    for f in folder.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    doc = json.loads((tmp_path / export.CONTROLLER).read_text())
    doc["footfalls"][3]["x_m"] += 2 * MM
    (tmp_path / export.CONTROLLER).write_text(json.dumps(doc))
    run = _run_outside(tmp_path, "--check", "--json")
    assert run.returncode == 1, run.stderr[-3000:]
    check = json.loads(run.stdout)["check"]
    assert not check["ok"] and 1.9 * MM < check["max_distance_m"] < 2.1 * MM


def test_the_export_folder_must_be_new_or_empty(tmp_path):
    task = get_task("STEPUP", "planar")
    full = tmp_path / "full"
    full.mkdir()
    (full / "mine.txt").write_text("keep me")
    with pytest.raises(InvalidInput, match="not empty"):
        export.export_controller(task, 0.1, task.theta0(), full)
    assert [p.name for p in full.iterdir()] == ["mine.txt"]
    (tmp_path / "a_file").write_text("")
    with pytest.raises(InvalidInput, match="is a file"):
        export.export_controller(task, 0.1, task.theta0(), tmp_path / "a_file")
    with pytest.raises(InvalidInput, match="parameters"):
        export.export_controller(task, 0.1, task.theta0()[:-1], tmp_path / "new")
    assert not (tmp_path / "new").exists()


def test_stepstone_export_writes_a_folder_that_runs(run_cli, tmp_path):
    out = tmp_path / "hill"
    path = PATHS["planar"] / "hill-stoc2-seed0.json"
    proc = run_cli("export", "--task", "hill", "--params", str(path), "--at-gamma", "21", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert sorted(p.name for p in out.iterdir()) == sorted(export.FILES)
    doc = answer["controller"]
    assert (doc["task"], doc["character"], doc["gamma"]) == ("HILL", "planar", 21.0)
    assert doc["source"]["method"] == "STOC2" and doc["source"]["params"].endswith("hill-stoc2-seed0.json")
    assert doc["evaluator"]["task_done"] is True
    run = _run_outside(out, "--check")
    assert run.returncode == 0 and "check: OK" in run.stdout, run.stdout[-2000:] + run.stderr[-2000:]
    again = run_cli("export", "--task", "hill", "--out", str(out))  # not empty now
    assert again.returncode == 2 and again.stderr.startswith("stepstone: error:") and "Traceback" not in again.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(export.FILES)  # nothing overwritten or lost
