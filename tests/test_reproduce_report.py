"""The reproduction report from stored runs: it reads each task's facts from the registries,
so a task the paper table does not know is reported (its paper cells "—"), never a KeyError."""

import shutil
from pathlib import Path

import pytest

from stepstone.tasks import get_task
from stepstone_service.reproduce import common, paper, report

STORED = Path(__file__).resolve().parents[1] / "docs" / "reproduction"


@pytest.mark.skipif(not (STORED / "summary.json").exists(), reason="no stored reproduction")
def test_a_task_unknown_to_the_paper_table_is_reported(tmp_path, monkeypatch):
    root = tmp_path / "docs" / "reproduction"
    root.mkdir(parents=True)
    shutil.copy(STORED / "summary.json", root / "summary.json")
    shutil.copytree(STORED / "paths", root / "paths")
    monkeypatch.setattr(paper, "PAPER", {k: v for k, v in paper.PAPER.items() if k != "HILL"})
    text = report.report(common.load_summaries(root), root=root, out=tmp_path / "REPRODUCTION.md")
    hill = text.split("\n## HILL")[1].split("\n## ")[0]
    assert f"evals to {get_task('HILL').gamma_target:g} | task done" in hill
    for method in ("HYBRID", "STOC2"):
        row = next(line for line in hill.splitlines() if line.startswith(f"| {method} |"))
        assert row.split("|")[2].strip() == "—"
    assert (root / "figures" / "hill.png").exists()
