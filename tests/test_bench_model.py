"""`stepstone bench --model-options` (#15 item 2): each change to the model's options measured
against the base in one run — its speed, the verdicts it changes, the nominal walk under it."""

import json

import pytest

from stepstone.cli import main


def test_model_options_bench_says_what_each_change_costs_and_breaks(capsys):
    assert main(["bench", "--model-options", "--character", "3d", "--task", "ICE", "--batch", "2",
                 "--repeats", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {v["variant"]: v for v in result["variants"]}
    assert rows["base"]["tasks"]["ICE"]["speedup"] == 1.0
    assert rows["base"]["tasks"]["ICE"]["verdicts_changed"] == 0
    assert rows["base"]["walk"]["status"] == "done" and rows["base"]["walk"]["footfalls"] == 60
    # a 2 ms step is the same controller in simulated time (the kernel's clocks follow the model's
    # time step): the nominal walk still walks, its steps within a tenth of the base's. How much
    # cheaper it is, is the benchmark's to say (docs/bench/model-options-3d.md), not a test's: a
    # timing from a batch of 2 on a busy machine says nothing (it read 1.00x once under load); the
    # test checks that the speed-up is the base's time over the variant's, as the table says
    two_ms = rows["time step 2 ms"]
    base_us = rows["base"]["tasks"]["ICE"]["us_per_sim_ms"]
    assert base_us > 0 and two_ms["tasks"]["ICE"]["us_per_sim_ms"] > 0
    assert two_ms["tasks"]["ICE"]["speedup"] == pytest.approx(base_us / two_ms["tasks"]["ICE"]["us_per_sim_ms"])
    assert two_ms["options"] == {"timestep": 0.002}
    assert two_ms["walk"]["status"] == "done" and two_ms["walk"]["footfalls"] == 60
    assert abs(two_ms["walk"]["step_m"] / rows["base"]["walk"]["step_m"] - 1) < 0.1
    assert two_ms["walk"]["heading_error_rad"] < 0.05
    # ... but ICE is no longer a continuation problem under it: θ0 slips at γ0, as it does not at 1 ms
    assert rows["base"]["tasks"]["ICE"]["theta0_at_gamma0"] == "done"
    assert rows["base"]["tasks"]["ICE"]["theta0_at_target"] != "done"
    assert two_ms["tasks"]["ICE"]["theta0_at_gamma0"].startswith("slipped")
    # 3 ms is past what the gait survives
    assert rows["time step 3 ms, implicitfast"]["walk"]["status"] != "done"
    # the feet's contact dimensionality is a variant too
    assert rows["feet without torsional friction"]["options"] == {"foot_condim": 3}
    # what a planted foot does under each: on the character's own model it stays put (a few
    # degrees of turn per stance); the earlier lighter model (2 ms, feet without torsional
    # friction, tasks.base.LIGHT_SOFT_FEET) lets it swivel several times that; at 2 ms with the
    # torsional friction 1.5x as large (tasks.base.LIGHT) and with stiff elliptic friction it holds
    own, soft = rows["base"]["walk"], rows["feet without torsional friction, time step 2 ms"]["walk"]
    held = rows["time step 2 ms, torsional friction ×1.5"]
    stiff = rows["elliptic cones, impratio 100, time step 2 ms"]["walk"]
    assert own["foot_turn_max_deg"] < 5 and stiff["foot_turn_max_deg"] < 5 and held["walk"]["foot_turn_max_deg"] < 5
    assert soft["foot_turn_median_deg"] > 3 * own["foot_turn_median_deg"]
    assert held["options"] == {"timestep": 0.002, "torsion_scale": 1.5}
    # legs that collide with each other (the nine pairs built into the scene): the nominal walk's
    # legs never touch, so it walks exactly as without them, on either model
    legs, light = rows["legs collide"], rows["time step 2 ms, torsional friction ×1.5, legs collide"]
    assert legs["options"] == {"leg_contacts": True}
    assert light["options"] == {"timestep": 0.002, "torsion_scale": 1.5, "leg_contacts": True}
    assert legs["walk"] == rows["base"]["walk"]
    assert light["walk"] == held["walk"]
