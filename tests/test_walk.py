"""The nominal gait: it walks, it is deterministic, the same in batch and alone."""

import json

import numpy as np

from stepstone import simulation
from stepstone.characters import kernel as kn


def test_nominal_gait_walks_30_steps_on_flat_ground():
    ep = simulation.walk_flat(steps=30)
    assert ep.status[0] == kn.DONE
    assert ep.steps[0] == 30
    lengths = ep.records[0, :30, kn.R_LEN]
    assert np.all((lengths > 0.25) & (lengths < 0.7))
    speed = ep.distance_m[0] / ep.end_time_s[0]
    assert 0.5 < speed < 2.0


def test_same_inputs_give_a_bit_identical_trajectory():
    a = simulation.walk_flat(steps=10, record=True)
    b = simulation.walk_flat(steps=10, record=True)
    assert a.frames.shape == b.frames.shape and a.frames.shape[1] > 30 * 3
    assert np.array_equal(a.frames, b.frames)
    assert np.array_equal(a.records, b.records, equal_nan=True)


def test_walk_cli_reports_steps_and_speed(run_cli):
    out = run_cli("walk", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["steps"] >= 30 and report["failed"] is False and report["fell"] is False
    assert len(report["step_lengths_m"]) == report["steps"]
    assert report["speed_m_s"] > 0.5 and report["distance_m"] > 10
