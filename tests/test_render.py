"""`stepstone render`: videos of controllers rendered by MuJoCo, decoded and counted."""

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import pytest
from media import decode_video

from stepstone import render, replay
from stepstone.methods.path import Path as SolutionPath

ROOT = Path(__file__).resolve().parents[1]
HILL = ROOT / "docs" / "reproduction" / "paths" / "hill-stoc2-seed0.json"
STEPUP = ROOT / "docs" / "reproduction" / "paths" / "stepup-stoc2-seed0.json"
STEPUP3 = ROOT / "docs" / "reproduction" / "paths" / "stepup-stoc3-seed0.json"


def test_render_writes_a_playable_video_of_the_stated_length(rendering, run_cli, tmp_path):
    out = tmp_path / "hill.mp4"
    proc = run_cli("render", "--task", "hill", "--params", str(HILL), "--seconds", "2", "--size", "160x90",
                   "--out", str(out), "--quiet", "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["frames"] == 60 and info["seconds"] == pytest.approx(2.0)
    assert info["clips"][0]["done"] is True and info["clips"][0]["label"].startswith("STOC2")
    n, size, fps = decode_video(out)
    assert (n, size, fps) == (60, (160, 90), 30)


def test_a_whole_run_is_rendered_in_real_time(rendering, tmp_path):
    """Without a cut the video lasts as long as the run (the walk-on footfalls included), at 30 fps."""
    path = SolutionPath.from_json(json.loads(HILL.read_text()))
    gamma = path.points[-1].gamma
    clip = render.Clip("HILL", gamma, tuple(path.theta_at(gamma)), "planar", "STOC2")
    rec = replay.record("HILL", gamma, clip.theta)
    out = tmp_path / "whole.mp4"
    info = render.render_video([clip], out, size=(96, 64))
    n, size, _ = decode_video(out)
    assert n == info.frames == len(rec.qpos)
    assert info.seconds == pytest.approx(rec.seconds) and rec.seconds > 8  # the climb and the walk on
    assert size == (96, 64)


def test_controllers_side_by_side_share_one_clock(rendering, run_cli, tmp_path):
    out = tmp_path / "both.mp4"
    proc = run_cli("render", "--task", "stepup", "--params", str(STEPUP), "--params", str(STEPUP3),
                   "--at-gamma", "0.3", "--seconds", "1", "--size", "128x72", "--out", str(out), "--quiet",
                   "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert [c["gamma"] for c in info["clips"]] == [0.3, 0.3]
    assert [c["label"].split()[0] for c in info["clips"]] == ["STOC2", "STOC3"]
    assert decode_video(out)[:2] == (30, (256, 72))


def test_a_gif_and_a_still(rendering, run_cli, tmp_path):
    gif, png = tmp_path / "a.gif", tmp_path / "a.png"
    assert run_cli("render", "--task", "ice", "--seconds", "0.5", "--size", "96x64", "--out", str(gif),
                   "--quiet").returncode == 0
    assert decode_video(gif)[:2] == (15, (96, 64))
    assert run_cli("render", "--task", "ice", "--size", "96x64", "--out", str(png), "--quiet").returncode == 0
    assert imageio.imread(png).shape == (64, 96, 3)


@pytest.mark.parametrize("args, words", [
    (["--out", "x.avi"], "must end in .mp4, .gif, .png"),
    (["--size", "10x10", "--out", "x.mp4"], "outside 64x64"),
    (["--size", "big", "--out", "x.mp4"], "not WIDTHxHEIGHT"),
    (["--camera", "top", "--out", "x.mp4"], "invalid choice: 'top'"),
    (["--out", "no/such/dir/x.mp4"], "does not exist"),
])
def test_bad_input_is_one_clear_line(run_cli, tmp_path, args, words):
    proc = subprocess.run([sys.executable, "-m", "stepstone", "render", "--task", "hill", *args],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert words in proc.stderr and "Traceback" not in proc.stderr
    assert not list(tmp_path.iterdir())


def test_without_egl_rendering_fails_with_a_clear_message(tmp_path):
    """A machine without Mesa's EGL (here: glvnd finds no EGL vendor) gets what to install, not a crash."""
    env = {**os.environ, "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "none.json"), "MUJOCO_GL": "egl"}
    out = tmp_path / "x.mp4"
    proc = subprocess.run([sys.executable, "-m", "stepstone", "render", "--task", "hill", "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("stepstone: error: MuJoCo cannot render here")
    assert "apt-get install libegl1" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


REGION = ROOT / "docs" / "reproduction" / "regions" / "stepup-edge-refined.json"


def test_a_region_point_renders_in_the_scene_at_that_point(rendering, run_cli, tmp_path):
    """`stepstone render --region`: theta(gamma, value) of a stored region, simulated with the step moved
    by the axis value, so the video's verdict is the region's own dense check's at that random point."""
    spots = json.loads(REGION.read_text())["check"]["spot"]["cells"]
    done = next(c for c in spots if c["done"])
    # this point's controller walks on in the unshifted scene (measured): only the moved step fails it
    moved = next(c for c in spots if c["reason"] and c["reason"].startswith("stepped in place"))
    for cell in (done, moved):
        out = tmp_path / "point.mp4"
        proc = run_cli("render", "--task", "stepup", "--region", str(REGION), "--at-gamma", repr(cell["gamma"]),
                       "--value", repr(cell["value"]), "--seconds", "1", "--size", "96x64", "--out", str(out),
                       "--quiet", "--json")
        assert proc.returncode == 0, proc.stderr
        clip = json.loads(proc.stdout)["clips"][0]
        assert (clip["done"], clip["reason"]) == (cell["done"], cell["reason"])
        assert clip["label"].startswith("edge ") and decode_video(out)[:2] == (30, (96, 64))


@pytest.mark.parametrize(("args", "needle"), [
    (["--region", str(REGION), "--at-gamma", "0.1"], "--value"),
    (["--value", "0.01"], "--value goes with --region"),
    (["--region", str(REGION), "--at-gamma", "0.9", "--value", "0"], "outside"),
    (["--region", str(HILL), "--at-gamma", "0.1", "--value", "0"], "not a region file"),
])
def test_bad_region_render_input_is_one_line(run_cli, tmp_path, args, needle):
    proc = run_cli("render", "--task", "stepup", *args, "--out", str(tmp_path / "x.mp4"), "--quiet")
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_a_clips_fields_put_its_scene_and_its_run_at_that_point(rendering, tmp_path):
    """θ0 on ICE's starting ice walks bare and slips with 10 kg on its back: the clip's fields reach
    both the simulated run (its verdict) and the rendered scene (the backpack is drawn)."""
    from stepstone import evaluation
    from stepstone.tasks import get_task

    task = get_task("ICE")
    theta = tuple(task.theta0())
    bare = render.Clip("ICE", task.gamma0, theta, "planar", "bare")
    loaded = render.Clip("ICE", task.gamma0, theta, "planar", "backpack 10 kg", (("backpack_kg", 10.0),))
    info = render.render_video([bare, loaded], tmp_path / "both.png", size=(96, 64))
    assert [c["done"] for c in info.clips] == [True, False] and info.clips[1]["reason"].startswith("slipped")
    assert render._dressed_model(loaded).ngeom == render._dressed_model(bare).ngeom + 1
    model = render._dressed_model(loaded)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, evaluation.BACKPACK) >= 0
