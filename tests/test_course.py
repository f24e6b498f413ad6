"""Courses (#14 item 4): a path's controllers used online over several obstacles in one run.

Every course here is simulated for real (MuJoCo, the kernel's honest-body checks); a course run
is ~0.5 s of CPU."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from stepstone import completion, continuation, course, simulation
from stepstone.cli import main
from stepstone.errors import InvalidInput
from stepstone.methods import Path
from stepstone.tasks import get_task

ROOT = pathlib.Path(__file__).resolve().parents[1]
PATHS = ROOT / "docs" / "reproduction" / "paths"


def _path(name: str) -> Path:
    return Path.from_json(json.loads((PATHS / name).read_text()))


def test_bad_course_documents_name_each_field():
    with pytest.raises(course.InvalidCourse) as err:
        course.parse({"task": "STEPUP", "segments": [{"gamma": 2.0, "footfalls": 10}, {"gamma": 0.1},
                                                     {"gamma": 0.1, "footfalls": 2, "slope": 3}],
                      "jitter_m": -1, "colour": "red"})
    problems = err.value.problems
    assert any(p.startswith("segments[0].gamma:") and "outside" in p for p in problems), problems
    assert any(p.startswith("segments[1].footfalls:") for p in problems), problems
    assert any(p.startswith("segments[2].footfalls:") for p in problems), problems
    assert "segments[2].slope: unknown field for a STEPUP course" in problems
    assert any(p.startswith("jitter_m:") for p in problems)
    assert "colour: unknown field" in problems
    with pytest.raises(course.InvalidCourse, match="task: must be one of STEPUP, PUSH, HILL, ICE"):
        course.parse({"task": "STEPOVER", "segments": []})
    with pytest.raises(course.InvalidCourse) as err:
        course.parse({"task": "PUSH", "segments": [{"footfalls": 12}, {"gamma": 6, "footfalls": 10}]})
    assert err.value.problems == ["segments[0].gamma: required (the box's density, kg/m^3)",
                                  "segments[1].footfalls: 10 is outside [11, 60]"]
    with pytest.raises(course.InvalidCourse, match="segments: must be a non-empty list"):
        course.parse({"task": "HILL", "footfalls": 40, "segments": []})
    with pytest.raises(course.InvalidCourse, match="footfalls: must be an integer"):
        course.parse({"task": "HILL", "segments": [{"gamma": 5, "length_m": 3}]})
    with pytest.raises(course.InvalidCourse, match=r"segments: 70 footfalls in all"):
        course.parse({"task": "STEPUP", "segments": [{"gamma": 0.1, "footfalls": 30}] * 2 + [{"gamma": 0.1,
                                                                                               "footfalls": 7}]})
    with pytest.raises(InvalidInput, match="unknown course 'stairs'; the courses are staircase"):
        course.named("stairs")


def test_every_built_in_course_is_at_least_40_footfalls():
    for name in course.COURSES:
        c = course.named(name)
        assert c.footfalls >= 40, name
        assert course.parse(c.public()) == c  # its public form reads back as itself


def test_a_course_asks_only_for_what_the_path_reached():
    path = _path("stepup-stoc2-seed0.json")  # reached 0.575 m
    with pytest.raises(InvalidInput, match=r"needs STEPUP at γ 0.6 m, beyond what the path reached \(0.5745"):
        continuation.walk_course(path, course.named("staircase"))
    with pytest.raises(InvalidInput, match="is a HILL course, and this is a STEPUP path"):
        continuation.walk_course(path, course.named("changing-slope"))


def test_the_walker_climbs_the_staircase_it_is_given_and_the_nominal_one_does_not():
    """STOC2 seed 1 (0.625 m) on the low staircase: steps of 0.1 to 0.4 m placed at its
    footfalls; every footfall between two steps lands on the top of the one below."""
    path = _path("stepup-stoc2-seed1.json")
    c = course.named("low-staircase")
    run = continuation.walk_course(path, c)
    flat_z = simulation.nominal_walk("planar").land_z_m
    passed = [o["passed"] for o in run.obstacles]
    assert passed[:3] == [True, True, True], run.obstacles
    z = np.array(run.footfall_z)
    invoke = [c.lead_footfalls + sum(s.footfalls for s in c.segments[:i]) for i in range(len(c.segments))]
    level = 0.0
    for i in range(3):
        level += c.segments[i].gamma
        on_top = z[invoke[i] + 1:invoke[i + 1]]
        assert np.all(np.abs(on_top - (flat_z + level)) <= completion.Z_TOL_M), (i, on_top)
    # each step was placed just ahead of its footfall, where the task adapted its controllers for
    for i in range(4):
        edge = run.obstacles[i]["edge_x"]
        assert 0.18 <= edge - run.footfall_x[invoke[i] - 1] <= 0.22
    # the controllers in turn: θ(γ of the step) for the task's two footfalls, then nominal
    task = get_task("STEPUP")
    switches = [(s["footfall"], s["gamma"]) for s in run.controllers]
    assert switches[:4] == [(invoke[0], 0.1), (invoke[0] + task.n_active, None), (invoke[1], 0.2),
                            (invoke[1] + task.n_active, None)]
    # the same course with the nominal controller everywhere fails at the first step
    nominal = course.run(c, lambda gamma: task.theta0())
    assert not nominal.done and not nominal.obstacles[0]["passed"]


def test_a_course_run_is_deterministic():
    path = _path("ice-stoc2-seed0.json")
    a = continuation.walk_course(path, course.named("ice-patches"))
    b = continuation.walk_course(path, course.named("ice-patches"))
    assert a.public() == b.public()
    # θ(µ) on each patch, the nominal controller on the dry floor between them (γ None)
    assert [s["gamma"] for s in a.controllers] == [0.15, None, 0.11, None, 0.08, None, 0.1, None]


def test_the_changing_slope_course_with_the_stored_hill_path():
    """HILL STOC2 (reached 30 deg) walks 5, 15 and 25 degrees in one run, every footfall on an
    incline higher than the last."""
    run = continuation.walk_course(_path("hill-stoc2-seed0.json"), course.named("changing-slope"))
    assert run.done, run.reason
    assert run.footfalls == 44
    assert [o["passed"] for o in run.obstacles] == [True, True, True]
    assert all(o["footfalls"] >= 8 for o in run.obstacles), run.obstacles  # at least 8 on each slope
    assert run.footfall_z[-1] > 1.5  # metres climbed
    # the controller changed as the ground ahead did: nominal, then 5, 15 and 25 degrees
    assert [s["gamma"] for s in run.controllers] == [None, 5.0, 15.0, 25.0]


def test_the_boxes_course_pushes_every_box_with_the_hands():
    """STOC2 (reached 28 kg/m^3) pushes four boxes of 3 to 9 kg/m^3 one after another: each box
    placed 0.3 m ahead of its footfall, moved at least 1.5 m by the hands, let go of two
    footfalls before the next; the nominal controller everywhere does not."""
    c = course.named("light-boxes")
    run = continuation.walk_course(_path("push-stoc2-seed0.json"), c)
    assert run.done, run.reason
    assert run.footfalls == c.footfalls == 51
    task = get_task("PUSH")
    assert [o["gamma"] for o in run.obstacles] == [3.0, 6.0, 9.0, 6.0]
    assert all(o["passed"] and o["travel_m"] >= task.goal.prop_travel_m for o in run.obstacles), run.obstacles
    masses = [o["mass_kg"] for o in run.obstacles]
    assert masses[0] < masses[1] < masses[2] and masses[3] == masses[1]  # each box its own density
    # θ(γ) for each box from its footfall (the hands invoke it), nominal from letting go
    invoke = [c.lead_footfalls + sum(s.footfalls for s in c.segments[:i]) for i in range(4)]
    gap = course.BOX_GAP_FOOTFALLS
    expected = [(invoke[0], 3.0)] + [x for i in range(1, 4) for x in ((invoke[i] - gap, None),
                                                                      (invoke[i], c.segments[i].gamma))]
    assert [(s["footfall"], s["gamma"]) for s in run.controllers][:7] == expected
    nominal = course.run(c, lambda gamma: task.theta0())
    assert not nominal.done


def test_cli_course(tmp_path, capsys):
    hill = str(PATHS / "hill-stoc2-seed0.json")
    assert main(["course", "--path", hill]) == 0  # the task's course by default
    out = capsys.readouterr().out
    assert "changing-slope (HILL, planar): 44 of 44 footfalls" in out and "done" in out
    assert main(["course", "--list", "--json"]) == 0
    assert {r["name"] for r in json.loads(capsys.readouterr().out)} == set(course.COURSES)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"task": "HILL", "footfalls": 40, "segments": [{"gamma": 90, "length_m": 3}]}))
    assert main(["course", "--path", hill, "--course-file", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "segments[0].gamma: 90 is outside [0, 40]" in err
    assert main(["course", "--path", hill, "--course", "staircase"]) == 2
    assert "is a STEPUP course, and this is a HILL path" in capsys.readouterr().err
    assert main(["course"]) == 2
    assert "--path PATH.json is required" in capsys.readouterr().err
    failing = str(PATHS / "stepup-stoc2-seed1.json")
    assert main(["course", "--path", failing, "--course", "staircase", "--json"]) == 1  # not done: exit 1
    report = json.loads(capsys.readouterr().out)
    assert report["done"] is False and report["obstacles"][3]["passed"] is False


ROBUST_PATHS = ROOT / "docs" / "reproduction" / "robust" / "paths"


def test_the_stored_robust_hill_path_walks_the_changing_slope():
    """The robust HILL STOC2 path (`stepstone reproduce --robust-only`, 30 deg) walks the changing
    slope; its video is docs/reproduction/videos/course-changing-slope.mp4."""
    path = Path.from_json(json.loads((ROBUST_PATHS / "hill-stoc2-seed0.json").read_text()))
    assert path.meta["spec"]["options"]["robust"]["scenarios"] == 8
    run = continuation.walk_course(path, course.named("changing-slope"))
    assert run.done, run.reason
    assert [o["passed"] for o in run.obstacles] == [True, True, True]


def test_the_stored_robust_stepup_path_walks_the_low_staircase():
    """The robust STEPUP STOC2 path (`stepstone reproduce --robust-only`, 0.591 m) climbs the four
    rising steps of 0.1-0.4 m; its video is docs/reproduction/videos/course-low-staircase.mp4. The
    0.6 m staircase is beyond what it reached, and says so."""
    path = Path.from_json(json.loads((ROBUST_PATHS / "stepup-stoc2-seed0.json").read_text()))
    assert path.meta["spec"]["options"]["robust"]["max_fail_share"] == 0.0
    run = continuation.walk_course(path, course.named("low-staircase"))
    assert run.done, run.reason
    assert [o["passed"] for o in run.obstacles] == [True] * 4
    assert run.footfalls >= 40 and max(run.footfall_z) >= 0.99  # on top of the fourth step: 0.1 + ... + 0.4 m
    with pytest.raises(InvalidInput, match="beyond what the path reached"):
        continuation.walk_course(path, course.named("staircase"))


def test_the_stored_tolerant_robust_ice_path_walks_the_ice_patches():
    """The robust ICE HYBRID path of the tolerant setting (one failed scenario of 8 allowed; 0.08)
    walks all four patches, 0.15 to 0.08, with dry floor between, where the strict STOC2 path and
    every non-robust path slip on the 0.08 patch; its video is course-ice-patches.mp4."""
    path = Path.from_json(json.loads((ROBUST_PATHS / "ice-hybrid-seed0-tolerant.json").read_text()))
    assert path.meta["spec"]["options"]["robust"]["max_fail_share"] == 0.125
    run = continuation.walk_course(path, course.named("ice-patches"))
    assert run.done, run.reason
    assert all(o["passed"] for o in run.obstacles) and run.footfalls == 44
