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
