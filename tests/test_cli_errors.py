"""Bad input: a clear one-line error and exit status 2, never a traceback."""

import pytest

CASES = [
    ("unknown task", ["walk", "--task", "moonwalk"], "unknown task"),
    ("gamma outside range", ["walk", "--task", "stepup", "--gamma", "3"], "outside"),
    ("nan gamma", ["evaluate", "--task", "hill", "--gamma", "nan"], "finite"),
    ("gamma without task", ["walk", "--gamma", "0.1"], "--task"),
]


@pytest.mark.parametrize("label,args,needle", CASES, ids=[c[0] for c in CASES])
def test_bad_arguments(run_cli, label, args, needle):
    out = run_cli(*args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr


@pytest.mark.parametrize("content,needle", [
    ('{"s0_swing_hip": NaN}', "finite"),
    ('{"s0_swing_hip": 9.0}', "outside"),
    ('{"no_such_knob": 0.1}', "unknown parameter"),
    ('{"s0_swing_hip": "high"}', "number"),
    ('[1, 2]', "JSON object"),
    ('{not json', "not valid JSON"),
])
def test_bad_parameter_files(run_cli, tmp_path, content, needle):
    path = tmp_path / "params.json"
    path.write_text(content)
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "3", "--params", str(path))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr


def test_missing_parameter_file(run_cli, tmp_path):
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "3", "--params", str(tmp_path / "nope.json"))
    assert out.returncode == 2 and "no such file" in out.stderr


def test_missing_names_keep_theta0(run_cli, tmp_path):
    import json
    path = tmp_path / "params.json"
    path.write_text('{"s0_swing_hip": 0.45}')
    out = run_cli("evaluate", "--task", "hill", "--gamma", "3", "--params", str(path), "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["theta"]["s0_swing_hip"] == 0.45
    assert report["theta"]["s1_swing_hip"] == -0.7
    assert report["terms"]["delta_theta"] > 0


@pytest.mark.parametrize("command", ["serve", "runner", "reproduce"])
def test_service_commands_are_mounted_into_stepstone(run_cli, command):
    out = run_cli(command, "--help")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: stepstone {command}")


@pytest.mark.parametrize("args,needle", [
    (["reproduce", "--methods", "stoc2"], "needs HYBRID"),
    (["reproduce", "--task", "moonwalk"], "unknown task"),
    (["reproduce", "--robust-only", "--robust-setting", "lax"], "the settings are strict, tolerant"),
    (["runner", "--jobs", "0"], "at least 1"),
])
def test_service_commands_errors_are_one_line(run_cli, args, needle):
    out = run_cli(*args)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and needle in out.stderr


def test_algorithm_cli_does_not_know_the_service():
    from pathlib import Path

    source = (Path(__file__).resolve().parents[1] / "workers" / "stepstone" / "cli.py").read_text()
    assert "stepstone_service" not in source


# --- usage: the version, a bare call, the defaults in every help

def test_version_and_a_bare_call(run_cli):
    from stepstone import __version__

    out = run_cli("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"stepstone {__version__}"
    bare = run_cli()
    assert bare.returncode == 2 and "Traceback" not in bare.stderr
    assert bare.stderr.startswith("usage: stepstone")
    for command in ("tasks", "evaluate", "continue", "submit", "watch", "download", "serve", "reproduce"):
        assert f"    {command}" in bare.stderr, command


def test_every_help_shows_its_defaults():
    import argparse

    from stepstone.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        formatter = p._get_formatter()
        for action in p._actions:
            if action.option_strings and action.option_strings[0] != "-h":
                assert action.help, f"stepstone {name} {action.option_strings[0]} has no help"
                if action.default not in (None, False):
                    assert "(default: %(default)s)" in formatter._get_help_string(action), \
                        f"stepstone {name} {action.option_strings[0]}: its default is not shown"
    assert "--evaluator {ray,local}" in sub.choices["reproduce"].format_help()
    assert "(default: 1000)" in sub.choices["continue"].format_help()


# --- output paths are checked before any work

@pytest.mark.parametrize("out,needle", [
    (".", "is a directory"),
    ("no/such/dir/path.json", "no such directory"),
    ("/proc/stepstone-path.json", "cannot be written"),
])
def test_continue_checks_out_before_spending_the_budget(run_cli, tmp_path, out, needle):
    import time

    t0 = time.monotonic()
    res = run_cli("continue", "--task", "HILL", "--method", "STOC2", "--budget", "100000", "--out", out,
                  timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr, res.stderr
    assert time.monotonic() - t0 < 30  # 100000 evaluations would take hours


def test_reproduce_and_bench_check_their_outputs_first(run_cli, tmp_path):
    res = run_cli("reproduce", "--report", str(tmp_path), "--task", "HILL", "--evaluator", "local")
    assert res.returncode == 2 and "--report" in res.stderr and "is a directory" in res.stderr
    res = run_cli("bench", "--out", str(tmp_path))
    assert res.returncode == 2 and "is a directory" in res.stderr


# --- a path file carries its character

@pytest.fixture(scope="module")
def path_3d(tmp_path_factory):
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("path3d") / "hill3d.json"
    res = subprocess.run([sys.executable, "-m", "stepstone", "continue", "--character", "3d", "--task", "HILL",
                          "--method", "STOC2", "--budget", "6", "--batch-size", "4", "--no-robustness", "--quiet",
                          "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return out


def test_evaluate_and_inspect_take_the_character_from_a_path_file(run_cli, path_3d):
    import json

    doc = json.loads(path_3d.read_text())
    assert doc["character"] == "3d"
    implicit = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(path_3d), "--json")
    assert implicit.returncode == 0, implicit.stderr
    explicit = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(path_3d), "--character", "3d",
                       "--json")
    assert explicit.returncode == 0, explicit.stderr
    a, b = json.loads(implicit.stdout), json.loads(explicit.stdout)
    assert a["character"] == "3d" and a == b
    inspected = run_cli("inspect", "--task", "HILL", "--params", str(path_3d), "--walk-on", "0", "--json")
    assert inspected.returncode == 0, inspected.stderr
    assert json.loads(inspected.stdout)["character"] == "3d"


@pytest.mark.parametrize("command", ["evaluate", "inspect"])
def test_a_character_that_disagrees_with_the_path_file_is_an_error(run_cli, path_3d, command):
    args = ["--gamma", "1"] if command == "evaluate" else []
    out = run_cli(command, "--task", "HILL", *args, "--params", str(path_3d), "--character", "planar")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert "a path of the 3d character, not planar" in out.stderr


def test_a_path_names_its_model_and_is_refused_on_another(run_cli, path_3d, tmp_path):
    """A path's controllers were tuned on its task's model: the document says which (the 3D HILL's
    2 ms one with 1.5x torsional friction and legs that collide), and a document from another model
    (the 1 ms one, the 2 ms one whose feet had no torsional friction, or the one whose legs passed
    through each other) is refused with the reason, not replayed."""
    import json

    doc = json.loads(path_3d.read_text())
    assert doc["physics"] == {"timestep_s": 0.002, "foot_condim": None, "torsion_scale": 1.5, "leg_contacts": True}
    ghost = tmp_path / "hill3d-ghost-legs.json"
    ghost.write_text(json.dumps({**doc, "physics": {"timestep_s": 0.002, "foot_condim": None, "torsion_scale": 1.5}}))
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(ghost))
    assert out.returncode == 2 and "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "legs colliding with each other" in out.stderr and "run the job again" in out.stderr
    soft = tmp_path / "hill3d-soft-feet.json"
    soft.write_text(json.dumps({**doc, "physics": {"timestep_s": 0.002, "foot_condim": 3}}))
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(soft))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "a model with 2 ms steps, feet condim 3" in out.stderr and "torsional friction ×1.5" in out.stderr
    older = tmp_path / "hill3d-1ms.json"
    older.write_text(json.dumps({**doc, "physics": {"timestep_s": None, "foot_condim": None}}))
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(older))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert "adapted on the character's own model" in out.stderr and "2 ms steps" in out.stderr
    assert "run the job again" in out.stderr


def test_a_path_names_its_controller_and_is_refused_under_another(run_cli, path_3d, tmp_path):
    """A path's controllers were tuned under this version's control law: the document carries its
    revision and constants, and a document stamped with another controller (a changed gain, a new
    revision) is refused, naming what changed, instead of replayed as if it were this one's."""
    import json

    from stepstone.characters import kernel as kn

    doc = json.loads(path_3d.read_text())
    now = kn.controller_stamp(kn.BIPED3D)
    assert doc["controller"] == now and set(now["constants"]) == set(kn.CONTROLLER_CONSTANTS)
    # the planar controller's stamp has only what the planar torques read: a 3D-only change leaves it
    assert set(now["constants"]) - set(kn.controller_stamp(kn.PLANAR)["constants"]) == set(
        kn.CONTROLLER_CONSTANTS_3D_ONLY)
    other = {"revision": now["revision"] + 1, "constants": {**now["constants"], "kp": now["constants"]["kp"] + 50}}
    older = tmp_path / "hill3d-other-controller.json"
    older.write_text(json.dumps({**doc, "controller": other}))
    out = run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(older))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert "adapted under another controller" in out.stderr and "run the job again" in out.stderr
    assert f"revision {now['revision'] + 1} -> {now['revision']}" in out.stderr
    assert f"kp {other['constants']['kp']} -> {now['constants']['kp']}" in out.stderr
    unstamped = tmp_path / "hill3d-unstamped.json"  # written before documents carried it: read as before
    unstamped.write_text(json.dumps({k: v for k, v in doc.items() if k != "controller"}))
    assert run_cli("evaluate", "--task", "HILL", "--gamma", "1", "--params", str(unstamped)).returncode == 0
