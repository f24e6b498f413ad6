"""Objective terms on cases worked by hand (SPEC §3)."""

import numpy as np
import pytest

from stepstone.characters import kernel as kn
from stepstone.characters.kernel import empty_records
from stepstone.evaluation import BatchedEvaluator, Candidate
from stepstone.tasks import TASKS


def _records(lengths, k0=1, heights=None, contact=None, slip=None):
    rec = empty_records(1)[0]
    rec[k0: k0 + len(lengths), kn.R_LEN] = lengths
    if heights is not None:
        rec[k0: k0 + len(heights), kn.R_H_EDGE] = heights
    if contact is not None:
        rec[k0: k0 + len(contact), kn.R_CONTACT] = contact
    if slip is not None:
        rec[k0: k0 + len(slip), kn.R_SLIP] = slip
    return rec


def test_stepup_terms_by_hand():
    rec = _records([0.5, 0.1, 0.3, 0.2, 0.2, 0.1], heights=[0.4, 0.3], contact=[0.02, 0.0])
    terms = TASKS["STEPUP"].style(rec, 1, 0.2)
    # (0.4-0.5)^2 + (0.1-0.1)^2; h-hat = 0.4: (0.4-0.4)^2 + (0.4-0.3)^2; 10*0.02; 0.1*(0.1^2 + 0.1^2)
    assert terms == pytest.approx({"step_length": 0.01, "swing_height": 0.01, "contact": 0.2,
                                   "later_steps": 0.002})


def test_push_hill_ice_terms_by_hand():
    lengths = [9, 9, 0.3, 0.2, 0.1, 0.2, 0.2, 0.25]  # the first two are not scored
    assert TASKS["PUSH"].style(_records(lengths), 1, 0.0)["step_length"] == pytest.approx(0.0225)
    # HILL scores the last four of eight: 0.1, 0.2, 0.2, 0.25
    assert TASKS["HILL"].style(_records(lengths), 1, 0.0)["step_length"] == pytest.approx(0.0125)
    ice = TASKS["ICE"].style(_records(lengths, slip=[5, 5, 0.1, 0, 0, 0, 0, 0.2]), 1, 0.1)
    assert ice == pytest.approx({"step_length": 0.0225, "slip": 0.05})


def test_delta_theta_term_is_w_theta_times_squared_distance():
    task = TASKS["HILL"]
    theta = task.theta0()
    theta[0] += 0.1
    theta[3] -= 0.2
    a, b = BatchedEvaluator().evaluate(task, [Candidate(0.0, tuple(task.theta0())),
                                              Candidate(0.0, tuple(theta))])
    assert a.terms["delta_theta"] == 0.0
    assert b.terms["delta_theta"] == pytest.approx(task.w_theta * (0.1**2 + 0.2**2))
    assert b.f == pytest.approx(sum(b.terms.values()))


def test_unwanted_swing_foot_contact_is_measured_on_a_sill():
    task = TASKS["STEPOVER"]
    clean, clipped = BatchedEvaluator().evaluate(
        task, [Candidate(0.0, tuple(task.theta0())), Candidate(0.03, tuple(task.theta0()))])
    assert clean.terms["contact"] == 0.0
    assert clipped.terms["contact"] > 0.0  # the nominal swing foot scuffs a 3 cm sill (at 5.5 cm it steps on it)


def test_swing_height_at_the_edge_is_measured():
    task = TASKS["STEPUP"]
    res = BatchedEvaluator().evaluate(task, [Candidate(0.0, tuple(task.theta0()))])[0]
    # h-hat = 0.2 m over flat ground; the nominal swing foot passes lower than that
    h_err = res.terms["swing_height"]
    assert 0.0 < h_err < 2 * 0.2**2
    assert np.isfinite(h_err)
