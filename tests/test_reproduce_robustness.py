"""The reproduction's robustness step (`stepstone reproduce --robustness-only`): every stored
path's final controller and its interpolated controllers under the perturbation family, stored
in robustness.json; the report's "Robustness per kind" section from it, and without it."""

import json
import shutil
from pathlib import Path

import pytest

from stepstone import perturb
from stepstone_service.reproduce import common, report, robustness, run

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "docs" / "reproduction"


def _short_paths(tmp_path: Path, names=("hill-hybrid-seed0.json", "hill-stoc2-seed0.json"), points=3) -> Path:
    """A reproduction folder holding the first `points` points of some stored planar paths, and their summary."""
    root = tmp_path / "docs" / "reproduction"
    (root / "paths").mkdir(parents=True)
    for name in names:
        doc = json.loads((STORED / "paths" / name).read_text())
        doc["points"] = doc["points"][:points]
        doc["gamma_reached"] = doc["points"][-1]["gamma"]
        (root / "paths" / name).write_text(json.dumps(doc))
    common.write_summary(root, "planar", {"character": "planar", "command": "test", "wall_s": 1.0,
                                          "tasks": run.summarise(sorted((root / "paths").glob("*.json")))})
    return root


def test_the_step_measures_every_stored_path_per_kind_and_the_report_shows_it(tmp_path):
    root = _short_paths(tmp_path)
    doc = robustness.measure(root, characters=["planar"], runs=32, runs_per_midpoint=1, command="test step")
    assert json.loads((root / robustness.FILE).read_text()) == doc
    assert doc["settings"]["runs"] == 32 and doc["settings"]["runs_per_midpoint"] == 1 and doc["wall_s"] > 0
    assert doc["family"] == perturb.public() and doc["family_text"] == perturb.describe()
    assert {"stepstone", "mujoco", "numpy", "python"} <= set(doc["versions"])
    assert list(doc["entries"]) == ["planar/hill-hybrid-seed0.json", "planar/hill-stoc2-seed0.json"]
    for e in doc["entries"].values():
        path = json.loads((root / "paths" / e["file"]).read_text())
        assert e["gamma"] == path["gamma_reached"] and e["method"] == path["method"] and e["task"] == "HILL"
        r = e["robustness"]
        assert r["runs"] == 32 and set(r["by_kind"]) == set(perturb.KINDS) and "family" not in r
        for k in perturb.KINDS:  # every kind at both magnitudes
            assert r["by_kind"][k]["small"]["runs"] >= 3 and r["by_kind"][k]["large"]["runs"] >= 3
        assert r["survived"] == sum(r["by_kind"][k]["both"]["survived"] for k in perturb.KINDS)
        f = e["family"]
        assert f["midpoints"] == 2 and f["runs"] == 2 and len(f["points"]) == 2 and "failed" not in f
        assert robustness.current(e, root)

    summaries = common.load_summaries(root)
    text = "\n".join(report.robustness_section(summaries, doc, root=root))
    assert "## Robustness per kind" in text and perturb.describe() in text and "issue #14" in text
    assert "`test step`" in text
    e = doc["entries"]["planar/hill-hybrid-seed0.json"]
    row = next(line for line in text.splitlines() if line.startswith("| HILL | HYBRID | 0 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 4 + len(perturb.KINDS) + 4
    placement = e["robustness"]["by_kind"]["placement"]
    assert cells[4] == f"{100 * placement['small']['share']:.0f} / {100 * placement['large']['share']:.0f}"
    assert cells[9] == f"{100 * e['robustness']['share']:.0f}"
    assert cells[11] == f"{100 * e['family']['share']:.0f} (2)"

    # a path file that changes is no longer what was measured: its row says stale
    f = root / "paths" / "hill-hybrid-seed0.json"
    changed = json.loads(f.read_text())
    changed["points"][-1]["theta"] = {k: v + 0.01 for k, v in changed["points"][-1]["theta"].items()}
    f.write_text(json.dumps(changed))
    assert not robustness.current(e, root)
    text = "\n".join(report.robustness_section(summaries, doc, root=root))
    row = next(line for line in text.splitlines() if line.startswith("| HILL | HYBRID | 0 |"))
    assert "stale" in row and row.count("|") == 4 + len(perturb.KINDS) + 5
    assert next(line for line in text.splitlines() if line.startswith("| HILL | STOC2 | 0 |")) != row


def test_without_robustness_json_the_section_says_how_to_make_it(tmp_path):
    root = _short_paths(tmp_path, names=("hill-hybrid-seed0.json",))
    assert robustness.load(root) is None
    text = report.report(common.load_summaries(root), root=root, out=tmp_path / "REPRODUCTION.md")
    section = text.split("## Robustness per kind")[1].split("\n## ")[0]
    assert "Not measured yet" in section and "stepstone reproduce --robustness-only" in section


def test_several_seeds_get_a_mean_row(tmp_path):
    root = _short_paths(tmp_path, names=("stepup-stoc2-seed0.json", "stepup-stoc2-seed1.json"))
    entries = {}
    for seed, share in ((0, 0.5), (1, 1.0)):
        name = f"stepup-stoc2-seed{seed}.json"
        cell = {"runs": 4, "survived": int(4 * share), "share": share, "reasons": {}}
        entries[robustness.key("planar", name)] = {
            "character": "planar", "task": "STEPUP", "method": "STOC2", "seed": seed, "file": name,
            "digest": robustness.digest(json.loads((root / "paths" / name).read_text())),
            "robustness": {**cell, "runs": 40, "by_kind": {k: {"small": cell, "large": cell, "both": cell}
                                                           for k in perturb.KINDS}},
            "family": {**cell, "runs": 10}}
    doc = {"command": "hand", "settings": {"runs": 40, "runs_per_midpoint": 2, "seed": 0}, "wall_s": 60.0,
           "versions": {"stepstone": "x", "mujoco": "y"}, "family": perturb.public(),
           "family_text": perturb.describe(), "entries": entries}
    text = "\n".join(report.robustness_section(common.load_summaries(root), doc, root=root))
    mean = next(line for line in text.splitlines() if line.startswith("| STEPUP | STOC2 | mean of 0, 1 |"))
    assert "| 75 / 75 |" in mean
    assert "Below the goal now" in text and "STEPUP STOC2 75 %" in text
    doc["family"] = {"kinds": {}}
    assert "has changed since" in "\n".join(report.robustness_section(common.load_summaries(root), doc, root=root))


def test_the_command_takes_one_only_flag(run_cli, tmp_path):
    res = run_cli("reproduce", "--report-only", "--robustness-only", "--out-dir", str(tmp_path),
                  "--report", str(tmp_path / "R.md"))
    assert res.returncode == 2 and "pick one" in res.stderr


@pytest.mark.skipif(not robustness.file_path(STORED).exists(), reason="no stored robustness")
def test_the_stored_robustness_measures_every_stored_path():
    doc = robustness.load(STORED)
    assert doc["family"] == perturb.public(), "the family changed: stepstone reproduce --robustness-only"
    stored = {robustness.key(c, f.name) for c, f in robustness.stored_paths(STORED)}
    assert set(doc["entries"]) == stored
    for k, e in doc["entries"].items():
        assert robustness.current(e, STORED), f"{k} is stale: stepstone reproduce --robustness-only"
        assert e["robustness"]["runs"] >= 32


def test_a_copy_of_the_stored_folder_reports_the_same(tmp_path):
    """robustness.json is read relative to the folder it lies in."""
    if not robustness.file_path(STORED).exists():
        pytest.skip("no stored robustness")
    root = tmp_path / "r"
    shutil.copytree(STORED, root, ignore=shutil.ignore_patterns("figures", "videos", "*.db"))
    a = report.robustness_section(common.load_summaries(STORED), robustness.load(STORED), root=STORED)
    b = report.robustness_section(common.load_summaries(root), robustness.load(root), root=root)
    assert a == b and "stale" not in "\n".join(a)
