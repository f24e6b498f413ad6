"""`stepstone bench --model-options` (#15 item 2): each change to the model's options measured
against the base in one run — its speed, the verdicts it changes, the nominal walk under it."""

import json

from stepstone.cli import main


def test_model_options_bench_says_what_each_change_costs_and_breaks(capsys):
    assert main(["bench", "--model-options", "--character", "3d", "--task", "ICE", "--batch", "2",
                 "--repeats", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {v["variant"]: v for v in result["variants"]}
    assert rows["base"]["tasks"]["ICE"]["speedup"] == 1.0
    assert rows["base"]["tasks"]["ICE"]["verdicts_changed"] == 0
    assert rows["base"]["walk"]["status"] == "done" and rows["base"]["walk"]["footfalls"] == 30
    # a 2 ms step is cheaper per simulated second, and the nominal walk no longer holds under it
    two_ms = rows["time step 2 ms, implicitfast"]
    assert two_ms["tasks"]["ICE"]["speedup"] > 1.3
    assert two_ms["walk"]["status"] != "done"
    assert two_ms["options"] == {"timestep": 0.002, "integrator": "mjINT_IMPLICITFAST"}
