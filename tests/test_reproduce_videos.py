"""The reproduction's videos: each task's best stored controller (the highest γ whose
controller, re-simulated, does the task), rendered and decoded; the report's links to
them; and the stored clips, which must be the stored paths' and small."""

import json
import re
import shutil
from pathlib import Path

import imageio.v2 as imageio
import pytest
from media import decode_video

from stepstone.tasks import get_task
from stepstone_service.reproduce import common, report, videos

ROOT = Path(__file__).resolve().parents[1]
STORED = ROOT / "docs" / "reproduction"
REPRODUCTION = ROOT / "REPRODUCTION.md"
MAX_CLIP_BYTES = 600 * 1024


def _copy_stored(dst: Path, pattern: str = "*.json") -> Path:
    root = dst / "docs" / "reproduction"
    (root / "paths").mkdir(parents=True)
    for f in (STORED / "paths").glob(pattern):
        shutil.copy(f, root / "paths" / f.name)
    return root


def test_the_best_controller_is_the_highest_gamma_that_does_the_task(tmp_path):
    """Ranked by γ then f; a point whose re-run fails is passed over and named (no simulation here)."""
    root = _copy_stored(tmp_path, "push-*.json")
    ranked = videos.candidates(root, "planar", "PUSH")
    top = [(rel, doc["points"][i]) for rel, doc, i in ranked[:4]]
    assert [p["gamma"] for _, p in top[:3]] == [28.0] * 3  # HYBRID, STOC2, STOC3 reached the target
    assert [p["f"] for _, p in top[:3]] == sorted(p["f"] for _, p in top[:3])
    calls = []

    def inspect(task, gamma, theta):
        calls.append(gamma)
        return {"done": len(calls) > 1, "reason": None if len(calls) > 1 else "fell"}

    choice = videos.best_controller(root, "planar", "PUSH", inspect=inspect)
    assert choice.path == top[1][0] and choice.gamma == 28.0 and choice.reached_target
    assert choice.rejected == ({"path": top[0][0], "gamma": 28.0, "reason": "fell"},)
    assert list(choice.theta) == list(get_task("PUSH").parameter_names)
    assert videos.best_controller(root, "planar", "PUSH", inspect=lambda *a: {"done": False, "reason": "x"},
                                  max_checks=3) is None


def test_the_videos_step_renders_decodable_clips_and_the_report_links_them(rendering, tmp_path):
    root = _copy_stored(tmp_path)
    shutil.copy(STORED / "summary.json", root / "summary.json")
    montage, still = videos.default_montage(root)
    doc = videos.render_videos(root, characters=["planar"], tasks=["HILL"], size=(160, 90), max_seconds=1,
                               montage=montage, still=still, montage_size=(128, 72), montage_seconds=0.5,
                               still_tile=(128, 72))
    clip = doc["clips"]["planar/HILL"]
    assert clip["done"] and clip["reached_target"] and clip["gamma"] == 30.0 and clip["method"]
    decoded = decode_video(root / clip["video"])[:2]
    assert decoded == (30, (160, 90)) == (clip["frames"], (clip["width"], clip["height"]))
    assert clip["run_seconds"] > clip["seconds"] == 1.0
    assert montage == tmp_path / "docs" / "montage.mp4" and decode_video(montage)[:2] == (15, (128, 72))
    assert imageio.imread(still).shape[:2] == (72, 3 * 128)  # the HILL frame and the note
    assert json.loads((root / "videos" / "videos.json").read_text()) == doc

    out = tmp_path / "REPRODUCTION.md"
    text = report.report(common.load_summaries(root), root=root, out=out)
    hill = text.split("\n## HILL")[1].split("\n## ")[0]
    line = next(s for s in hill.splitlines() if s.startswith("Video: "))
    assert "[planar-hill.mp4](docs/reproduction/videos/planar-hill.mp4)" in line
    assert f"{clip['method']} seed {clip['seed']}" in line and "the target" in line and "short" not in line
    assert "[The montage](docs/montage.mp4)" in text and "(docs/img/montage.png)" in text
    for target in re.findall(r"\]\(([^)]+\.(?:mp4|png))\)", text):
        assert (out.parent / target).exists(), target

    # the path file changes (a new run): the clip no longer shows a stored controller, and says so
    path = root / "paths" / Path(clip["path"]).name
    stored = json.loads(path.read_text())
    point = stored["points"][clip["point"]]
    point["theta"] = {k: v + 0.01 for k, v in point["theta"].items()}
    path.write_text(json.dumps(stored))
    assert not videos.current(clip, root)
    text = report.report(common.load_summaries(root), root=root, out=out)
    assert "Video: stale" in text.split("\n## HILL")[1] and "planar-hill.mp4" not in text
    assert "The montage is stale" in text


def _links(md: Path) -> list[str]:
    return re.findall(r"\]\(([^)\s]+)\)", md.read_text())


@pytest.mark.skipif(not videos.manifest_path(STORED).exists(), reason="no stored videos")
def test_the_stored_clips_exist_are_small_and_show_the_stored_paths():
    manifest = videos.load_manifest(STORED)
    for key, clip in manifest["clips"].items():
        assert clip["video"] and clip["done"], key
        assert videos.current(clip, STORED), f"{key}: the clip is stale: stepstone reproduce --videos-only"
    clips = [t for t in _links(REPRODUCTION) if t.endswith(".mp4")]
    assert {Path(c).name for c in clips} >= {Path(c["video"]).name for c in manifest["clips"].values()}
    assert "docs/montage.mp4" in clips
    for target in clips:
        f = ROOT / target
        assert f.exists() and f.stat().st_size < MAX_CLIP_BYTES, (target, f.stat().st_size if f.exists() else None)
    readme = (ROOT / "README.md").read_text()
    top = readme.split("\n## ", 1)[0]
    assert "[![" in top and "](docs/img/montage.png)](docs/montage.mp4)" in top
    assert (ROOT / "docs" / "img" / "montage.png").stat().st_size < MAX_CLIP_BYTES


@pytest.mark.skipif(not (STORED / "summary.json").exists(), reason="no stored reproduction")
def test_reproduction_md_is_what_the_report_makes_of_the_stored_runs(tmp_path):
    """REPRODUCTION.md is generated: `stepstone reproduce --report-only` (or --videos-only) writes it again."""
    docs = tmp_path / "docs"
    shutil.copytree(STORED, docs / "reproduction", ignore=shutil.ignore_patterns("figures", "*.db"))
    for name in ("montage.mp4", "img/montage.png", "bench/model-options-3d.json"):  # what the report reads beside it
        if (ROOT / "docs" / name).exists():
            (docs / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(ROOT / "docs" / name, docs / name)
    out = tmp_path / "REPRODUCTION.md"
    text = report.report(common.load_summaries(docs / "reproduction"), root=docs / "reproduction", out=out)
    assert text == REPRODUCTION.read_text(), "REPRODUCTION.md is stale: stepstone reproduce --report-only"
