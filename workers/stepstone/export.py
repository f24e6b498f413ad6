"""Take a controller home: one controller, at one gamma, written out to run without Stepstone.

`export_controller(task, gamma, theta, out_dir)` writes into `out_dir`:

* `scene.mjb`: the task's scene at gamma exactly as Stepstone's evaluator compiles it
  (`evaluation.scene_model`, saved with `mujoco.mj_saveModel`; it loads in the same
  MuJoCo version only). The runner uses it by default.
* `scene.xml`: the same scene as MJCF (`MjSpec.to_xml`), to read and edit. MjSpec writes
  numbers with 6 significant digits, so a world geom at x = 1.4 m or a ramp's centre at
  15 m moves by up to 5e-5 m on reload, and the footfalls by up to 3 cm over a run
  (docs/measurements.md#export): the XML is the readable form, the binary the exact one.
* `controller.json` (`FORMAT`): the controller as data — the FSM fields, the nominal and
  the modified tables, theta by name, the switching rules, the gains and thresholds of the
  kernel (`kernel.CONTROLLER_CONSTANTS`), the start state, the timestep — and the
  footfalls Stepstone's evaluator produced for it, to check a run against.
* `run_controller.py`: a standalone script (the standard library, numpy and mujoco only),
  copied verbatim from `stepstone/standalone/run_controller.py`, which runs the controller
  as MuJoCo's control callback and prints (`--check`: compares) the footfalls.
* `README.md`: what these are and how to run them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

import stepstone
from stepstone import evaluation, gait, simulation
from stepstone.characters import get_character
from stepstone.characters import kernel as kn
from stepstone.errors import InvalidInput
from stepstone.tasks import Task

FORMAT = "stepstone.controller/1"
SCENE_XML, SCENE_MJB, CONTROLLER, RUNNER, README = (
    "scene.xml", "scene.mjb", "controller.json", "run_controller.py", "README.md")
FILES = (SCENE_MJB, SCENE_XML, CONTROLLER, RUNNER, README)


def runner_source() -> str:
    """The standalone runner's text, as shipped in the package."""
    return resources.files("stepstone").joinpath("standalone", RUNNER).read_text(encoding="utf-8")


def _out_dir(out_dir) -> Path:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInput(f"the export folder {out} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()):
        raise InvalidInput(f"the export folder {out} is not empty: give a new or an empty folder")
    return out


def _theta(task: Task, theta: Sequence[float]) -> tuple[float, ...]:
    values = tuple(float(t) for t in theta)
    if len(values) != len(task.parameters):
        raise InvalidInput(f"theta has {len(values)} values, {task.name} ({task.character}) has "
                           f"{len(task.parameters)} parameters")
    bad = [p.name for p, v in zip(task.parameters, values, strict=True) if not math.isfinite(v)]
    if bad:
        raise InvalidInput(f"theta is not finite for {', '.join(bad)}")
    return values


def scene_xml(task: Task, gamma: float) -> str:
    """The task's scene at gamma as MJCF (what `evaluation.scene_model` compiles)."""
    spec = evaluation.scene_spec(task.name, task.character, gamma)
    spec.compile()
    return spec.to_xml()


def controller_document(task: Task, gamma: float, theta: Sequence[float], *, source: dict | None = None) -> dict:
    """controller.json's content: the controller, its start, and the footfalls of
    Stepstone's evaluator for it (one run, `simulation.run_episodes`)."""
    gamma = task.check_gamma(gamma)
    theta = _theta(task, theta)
    character = get_character(task.character)
    cand = evaluation.Candidate(float(gamma), theta)
    inputs = evaluation.episode_inputs(task, [cand])
    episodes = simulation.run_episodes(inputs)
    result = evaluation.score(task, [cand], episodes)[0]
    model = inputs.models[0]
    params = inputs.params[0]

    steps = int(episodes.steps[0])
    rec = episodes.records[0, :steps]
    footfalls = [{"foot": "left" if int(r[kn.R_FOOT]) == kn.LEFT else "right", "x_m": float(r[kn.R_LAND_X]),
                  "z_m": float(r[kn.R_LAND_Z]), "t_s": float(r[kn.R_TIME])} for r in rec]

    start = gait.start_state(character.name)
    nc, nv = character.n_char_qpos, character.n_char_qvel
    qpos = model.qpos0.copy()  # what simulation._initial_state starts from
    qpos[:nc] = start.qpos
    qvel = np.zeros(model.nv)
    qvel[:nv] = start.qvel

    doc = {
        "format": FORMAT,
        "task": task.name, "character": character.name,
        "kind": "planar" if character.kind == kn.PLANAR else "3d",
        "gamma": float(gamma), "gamma_unit": task.gamma_unit,
        "theta": task.named(theta),
        "parameters": [{"name": p.name, "field": p.field, "states": list(p.states), "unit": p.unit}
                       for p in task.parameters],
        "fields": list(character.fields),
        "tables": {"nominal": inputs.nominal.tolist(), "modified": inputs.modified[0].tolist()},
        "switching": {"n_warm": int(task.n_warm), "n_active": int(task.n_active),
                      "invoke_on_hand": bool(task.invoke_on_hand)},
        # the state machine's clock advances by the model's time step (the kernel's U_DT)
        "constants": {**kn.CONTROLLER_CONSTANTS, "fsm_dt_s": float(model.opt.timestep)},
        "stop": {"t_max_s": float(params[kn.P_T_MAX]), "lose_contact_s": float(params[kn.P_LOSE_CONTACT_S])},
        "timestep": float(model.opt.timestep),
        "start": {"fsm_state": 0, "qpos": qpos.tolist(), "qvel": qvel.tolist(),
                  "n_character_qpos": int(nc), "n_character_qvel": int(nv)},
        "scene": {"exact": SCENE_MJB, "xml": SCENE_XML},
        "footfalls": footfalls,
        "evaluator": {"status": kn.Status(int(episodes.status[0])).name.lower(), "footfalls": steps,
                      "invoked_at": int(episodes.invoked[0]), "task_done": not result.failed,
                      "reason": result.reason, "f": None if result.failed else result.f},
        "versions": {"stepstone": stepstone.__version__, "mujoco": mujoco.__version__},
    }
    if source is not None:
        doc["source"] = source
    return doc


def export_controller(task: Task, gamma: float, theta: Sequence[float], out_dir, *,
                      source: dict | None = None) -> dict:
    """Write the controller (task at gamma, theta in the task's parameter order) into `out_dir`,
    a new or an empty folder, to run outside Stepstone: scene.mjb (exact), scene.xml
    (editable), controller.json, run_controller.py and README.md.

    `source` (JSON-serialisable: a path file, a job) is recorded as where it came from.
    Returns {"out_dir", "files", "controller": controller.json's content}."""
    out = _out_dir(out_dir)
    if source is not None and not isinstance(source, dict):
        raise InvalidInput(f"source must be a JSON object, got {type(source).__name__}")
    doc = controller_document(task, gamma, theta, source=source)
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"the controller does not write as JSON: {err}") from err
    runner = runner_source()
    out.mkdir(parents=True, exist_ok=True)
    mujoco.mj_saveModel(evaluation.scene_model(task.name, task.character, doc["gamma"]), str(out / SCENE_MJB))
    (out / SCENE_XML).write_text(scene_xml(task, doc["gamma"]), encoding="utf-8")
    (out / CONTROLLER).write_text(text + "\n", encoding="utf-8")
    (out / RUNNER).write_text(runner, encoding="utf-8")
    (out / README).write_text(_readme(doc), encoding="utf-8")
    return {"out_dir": str(out), "files": list(FILES), "controller": doc}


def _readme(doc: dict) -> str:
    ev = doc["evaluator"]
    verdict = "did the task" if ev["task_done"] else f"did not do the task ({ev['reason']})"
    return f"""# {doc['task']} ({doc['character']}) at gamma {doc['gamma']:g} {doc['gamma_unit']}: a SIMBICON controller

Exported from Stepstone {doc['versions']['stepstone']} (MuJoCo {doc['versions']['mujoco']}). Stepstone's evaluator
walked it {ev['footfalls']} footfalls (its run ended: {ev['status']}); it {verdict}.

## Run it

    pip install mujoco=={doc['versions']['mujoco']} numpy
    python run_controller.py --check

`--check` walks as many footfalls as Stepstone's run did and compares each footfall with
Stepstone's (exit status 1 if any lands more than `--tolerance` metres away, 1 mm by default,
or the feet or the count differ). `--footfalls N` walks N footfalls, `--json` prints JSON,
`--scene scene.xml` runs the editable scene.

## The files

* `scene.mjb`: the scene, exactly as Stepstone compiled it (MuJoCo's binary model; it loads
  only in MuJoCo {doc['versions']['mujoco']}). **This is the exact one**: the runner uses it by
  default, and falls back to scene.xml where it does not load.
* `scene.xml`: the same scene as MJCF, to read and edit. MuJoCo writes its numbers with 6
  significant digits, so world geoms move by up to ~5e-5 m on reload, and walking on contacts
  amplifies that: measured over whole runs, the footfalls moved by 0.001 to 30 mm. It need not
  pass `--check`.
* `controller.json`: the controller as data (below).
* `run_controller.py`: the controller, SIMBICON as MuJoCo's control callback, with the standard
  library, numpy and mujoco only. Its docstring explains how SIMBICON works.
* `README.md`: this file.

## controller.json (`{doc['format']}`)

* `task`, `character`, `kind` (`planar` or `3d`: which torques), `gamma`, `gamma_unit`.
* `theta`: the modified parameters by name; `parameters`: for each, the table field and the
  states it sets.
* `fields`: the names of a table row's columns. Angles are in rad (hip targets are the thigh's
  angle in the world frame, the others joint angles; hip flexion +, knee flexion −, ankle
  toe-up +, a positive torso angle leans back), `cd` in rad/m, `cv` in rad/(m/s), `dwell` in s.
* `tables.nominal`, `tables.modified`: 4 states × fields. States 0, 1: right stance; 2, 3:
  left. States 0 and 2 last `dwell`; 1 and 3 end `dwell` after the swing foot touches down.
* `switching`: the walk starts on the nominal table; after `n_warm` footfalls (or, with
  `invoke_on_hand`, when a hand first touches the scene) the modified table runs for
  `n_active` footfalls, then the nominal one again.
* `constants`: the kernel's PD gains (N·m/rad, N·m·s/rad), the touch threshold (N), the state
  machine's clock step (s), and the thresholds of the stop rules (fell, stalled, diverged).
* `stop`: the run's time limit (`t_max_s`) and, pushing, how long the hands may be off the
  box (`lose_contact_s`, 0: no such rule).
* `timestep`: the physics step (s). `start`: the state every run starts from (a footfall of
  the steady nominal walk, right foot at x = 0, state `fsm_state`): `qpos` (the character's
  `n_character_qpos` entries, then the scene's `qpos0`) and `qvel`.
* `scene`: the exact (`exact`) and the editable (`xml`) scene files.
* `footfalls`: Stepstone's evaluator's footfalls for this controller, in order: `foot`
  (right / left), `x_m` and `z_m` (the sole's centre at touch-down), `t_s`.
* `evaluator`: how that run ended (`status`, `footfalls`, `invoked_at`: the footfall from
  which the modified table counts) and whether it did the task (`task_done`, `reason`, `f`).
* `versions`; `source`: where the controller came from, where given.
"""
