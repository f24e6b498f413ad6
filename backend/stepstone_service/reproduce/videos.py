"""The reproduction's videos: each task's best stored controller, rendered by MuJoCo
(`stepstone.render`), and the paper-style montage of the planar walker.

* `best_controller`: of every point of every stored path of a task, the one with the
  highest γ (ties: the lower f) whose controller, re-simulated now
  (`evaluation.inspect`), does the task; a point whose re-run fails is passed over and
  named. γT itself where a run reached it with the task done.
* `render_videos`: that controller's clip, `<root>/videos/<character>-<task>.mp4`, cut to
  `CLIP_SECONDS`; the montage (planar: stepping up, over, uphill, ice, push, one after
  another) and a still of it (one frame of each task); and `videos.json`, which says what
  each clip shows (path file, method, seed, γ, θ, done) and what the re-runs found.
* `load_manifest` / `current`: what the report reads. The report runs nothing: it links a
  clip only while the path point it shows is still in its stored path file, and says the
  clip is stale otherwise (`stepstone reproduce --videos-only` renders them again).

Rendering needs an OpenGL context (EGL on a headless Linux); `stepstone.render` says what
to install where there is none. `stepstone.render` is imported only to render, so the
report loads no renderer.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from stepstone import continuation, evaluation
from stepstone.characters import character_names
from stepstone.tasks import get_task
from stepstone_service.reproduce.common import character_folder, ordered_tasks

FOLDER = "videos"  # under the reproduction folder, every character's clips together
MANIFEST = "videos.json"
SCHEMA = "stepstone.reproduction-videos/1"
CLIP_SIZE = (480, 270)
CLIP_CRF = 30  # H.264 quality (lower: better, bigger); 10 s at 480x270 is 100-200 KB
CLIP_SECONDS = 10.0  # the climb, the crossing, the push and some of the walk on
MONTAGE_TASKS = ("STEPUP", "STEPOVER", "HILL", "ICE", "PUSH")  # the paper's montage: up, over, uphill, ice, push
MONTAGE_CHARACTER = "planar"
MONTAGE_SIZE = (640, 360)
MONTAGE_CRF = 30
MONTAGE_SECONDS = 4.0  # each task's first seconds: the task is done (or under way, PUSH) by then
STILL_TILE = (426, 240)
STILL_COLUMNS = 3
# the moment of each task the still shows (s from the start): on the step, astride the sill,
# on the incline, on the ice, the box on the move
STILL_AT_S = {"STEPUP": 0.7, "STEPOVER": 0.8, "HILL": 2.0, "ICE": 2.0, "PUSH": 3.0}
STILL_NOTE = ("Stepstone, the planar walker:", "each task's best stored", "controller, at the γ it",
              "reached (of the target)")
MAX_CHECKS = 25  # re-simulated candidates per task before giving up


@dataclasses.dataclass(frozen=True)
class Choice:
    """The controller a task's clip shows, and the better-ranked ones whose re-run failed."""

    character: str
    task: str
    method: str
    seed: int
    path: str  # the path file, relative to the character's folder
    point: int  # its index in the path file's points
    gamma: float
    theta: dict[str, float]
    f: float | None
    gamma_target: float
    reached_target: bool
    rejected: tuple[dict, ...]  # {"path", "gamma", "reason"}: ranked higher, not done when re-simulated

    @property
    def vector(self) -> tuple[float, ...]:
        """θ in the task's parameter order."""
        return tuple(float(self.theta[n]) for n in get_task(self.task, self.character).parameter_names)

    @property
    def label(self) -> str:
        return f"best stored: {self.method} seed {self.seed}"


def default_montage(root: Path) -> tuple[Path, Path]:
    """Where the montage and its still go: beside the reproduction folder (docs/montage.mp4,
    docs/img/montage.png for docs/reproduction), where the README shows them."""
    return root.parent / "montage.mp4", root.parent / "img" / "montage.png"


def manifest_path(root: Path) -> Path:
    return root / FOLDER / MANIFEST


def clip_name(character: str, task: str) -> str:
    return f"{character}-{task.lower()}.mp4"


def _reached(task, gamma: float) -> bool:
    return task.advance(gamma) >= task.advance(task.gamma_target) - 1e-9


def candidates(root: Path, character: str, task_name: str) -> list[tuple[str, dict, int]]:
    """Every point of every stored path of the task, best first: the highest γ (towards
    the target), then the lower f, then the file's name and the point's index."""
    task = get_task(task_name, character)
    folder = character_folder(root, character) / "paths"
    ranked = []
    for f in sorted(folder.glob(f"{task_name.lower()}-*.json")):
        doc = json.loads(f.read_text())
        if doc.get("task") != task.name or doc.get("character", "planar") != character:
            continue
        for i, p in enumerate(doc["points"]):
            fval = p.get("f")
            fval = math.inf if fval is None or not math.isfinite(fval) else fval
            ranked.append((-round(task.advance(p["gamma"]), 9), fval, f.name, i, doc))
    ranked.sort(key=lambda r: r[:4])
    return [(f"paths/{name}", doc, i) for _, _, name, i, doc in ranked]


def best_controller(root: Path, character: str, task_name: str, *, max_checks: int = MAX_CHECKS,
                    inspect: Callable = evaluation.inspect) -> Choice | None:
    """The highest-γ stored controller of the task that, re-simulated, does it (see the module)."""
    task = get_task(task_name, character)
    rejected = []
    for rel, doc, i in candidates(root, character, task_name)[:max_checks]:
        path = continuation.read_path(doc)
        point = path.points[i]
        theta = point.vector(task.parameter_names)  # the task's order, which the evaluator reads
        report = inspect(task, point.gamma, theta)
        if not report["done"]:
            rejected.append({"path": rel, "gamma": point.gamma, "reason": report["reason"]})
            continue
        return Choice(character=character, task=task.name, method=doc["method"], seed=int(doc["seed"]), path=rel,
                      point=i, gamma=float(point.gamma),
                      theta={n: float(v) for n, v in zip(task.parameter_names, theta, strict=True)},
                      f=None if point.f is None else float(point.f), gamma_target=task.gamma_target,
                      reached_target=_reached(task, point.gamma), rejected=tuple(rejected))
    return None


def _choice(entry: dict) -> Choice:
    """A manifest entry's controller again."""
    return Choice(**{k: entry[k] for k in (f.name for f in dataclasses.fields(Choice))})


def _clip(choice: Choice):
    from stepstone import render

    return render.Clip(choice.task, choice.gamma, choice.vector, choice.character, choice.label)


def _entry(choice: Choice, info, *, video: Path, root: Path, crf: int) -> dict:
    shown = info.clips[0]
    if not shown["done"]:  # never claim a controller that does not do the task
        raise RuntimeError(f"{choice.character} {choice.task}: the rendered run of {choice.path} at γ "
                           f"{choice.gamma:g} failed ({shown['reason']}), though its inspection passed")
    return {**dataclasses.asdict(choice), "rejected": list(choice.rejected), "video": _relpath(video, root),
            "done": True, "frames": info.frames, "seconds": info.seconds, "run_seconds": shown["seconds"],
            "width": info.width, "height": info.height, "bytes": info.bytes, "crf": crf}


def _relpath(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path, start)).as_posix()


def load_manifest(root: Path) -> dict | None:
    f = manifest_path(root)
    return json.loads(f.read_text()) if f.exists() else None


def current(entry: dict, root: Path) -> bool:
    """Whether a clip still shows a stored controller: its video exists and its path file
    still holds the point (γ and θ) it was rendered from."""
    f = character_folder(root, entry["character"]) / entry["path"]
    if not (root / entry["video"]).exists() or not f.exists():
        return False
    points = json.loads(f.read_text())["points"]
    if not 0 <= entry["point"] < len(points):
        return False
    p = points[entry["point"]]
    return p["gamma"] == entry["gamma"] and p["theta"] == entry["theta"]


def _write_manifest(root: Path, doc: dict) -> Path:
    f = manifest_path(root)
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    return f


def _text_tile(lines: Sequence[str], size: tuple[int, int]) -> np.ndarray:
    from PIL import Image, ImageDraw, ImageFont

    w, h = size
    img = Image.new("RGB", (w, h), (246, 246, 242))
    draw = ImageDraw.Draw(img)
    px = max(12, h // 13)
    try:
        from matplotlib import font_manager

        font = ImageFont.truetype(font_manager.findfont("DejaVu Sans", fallback_to_default=False), px)
    except (ImportError, ValueError, OSError):
        font = ImageFont.load_default(size=px)
    y = (h - len(lines) * (px + 6)) // 2
    for line in lines:
        draw.text((px, y), line, fill=(30, 30, 30), font=font)
        y += px + 6
    return np.asarray(img)


def render_still(choices: Sequence[Choice], out: Path, *, tile: tuple[int, int] = STILL_TILE,
                 columns: int = STILL_COLUMNS, note: Sequence[str] = ()) -> dict:
    """One frame of each choice's run (at STILL_AT_S), captioned, in a grid; a last empty
    cell holds `note`. PNG, quantised to 256 colours to keep it small."""
    from PIL import Image

    from stepstone import render, replay

    tiles = []
    for c in choices:
        rec = replay.record(c.task, c.gamma, c.vector, character=c.character)
        k = min(len(rec.qpos) - 1, int(round(STILL_AT_S.get(c.task, 2.0) * render.FPS)))
        stream = render.frames([_clip(c)], size=tile, recordings=[rec])
        try:
            tiles.append(next(itertools.islice(stream, k, None)))
        finally:
            stream.close()
    rows = -(-len(tiles) // columns)
    h, w, _ = tiles[0].shape
    if note and len(tiles) < rows * columns:
        tiles.append(_text_tile(note, (w, h)))
    grid = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, col = divmod(i, columns)
        grid[r * h:(r + 1) * h, col * w:(col + 1) * w] = t
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(grid).quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    return {"width": grid.shape[1], "height": grid.shape[0], "bytes": out.stat().st_size}


def render_videos(root: Path, *, characters: Sequence[str] | None = None, tasks: Sequence[str] | None = None,
                  size: tuple[int, int] = CLIP_SIZE, crf: int = CLIP_CRF, max_seconds: float | None = CLIP_SECONDS,
                  montage: Path | None = None, still: Path | None = None,
                  montage_size: tuple[int, int] = MONTAGE_SIZE, montage_seconds: float = MONTAGE_SECONDS,
                  montage_crf: int = MONTAGE_CRF, still_tile: tuple[int, int] = STILL_TILE,
                  log: Callable[[str], None] = lambda _: None) -> dict:
    """Render each (character, task)'s best stored controller into `root/videos/`, and, when
    `montage` (and `still`) is given and the planar runs hold the montage's tasks, the montage
    and its still; write and return videos.json (entries of characters and tasks not rendered
    this time are kept from the last one)."""
    from stepstone import render

    render.check_available()
    folder = root / FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    old = load_manifest(root) or {}
    clips = dict(old.get("clips", {}))
    for character in characters or character_names():
        paths = character_folder(root, character) / "paths"
        stored = sorted({f.name.split("-", 1)[0].upper() for f in paths.glob("*.json")}) if paths.is_dir() else []
        for name in ordered_tasks(stored):
            if tasks is not None and name not in tasks:
                continue
            key = f"{character}/{name}"
            choice = best_controller(root, character, name)
            if choice is None:
                clips[key] = {"character": character, "task": name, "video": None,
                              "reason": "no stored controller does the task when re-simulated"}
                log(f"{key}: no stored controller does the task")
                continue
            video = folder / clip_name(character, name)
            info = render.render_video([_clip(choice)], video, size=size, max_seconds=max_seconds, quality=crf)
            clips[key] = _entry(choice, info, video=video, root=root, crf=crf)
            log(f"{key}: {choice.method} seed {choice.seed} at γ {choice.gamma:.4g} of {choice.gamma_target:g} "
                f"({len(choice.rejected)} passed over) -> {video} ({info.bytes / 1024:.0f} KiB, {info.frames} frames)")
    doc = {"schema": SCHEMA, "clips": clips, "montage": old.get("montage")}
    chosen = [_choice(clips[k]) for k in (f"{MONTAGE_CHARACTER}/{t}" for t in MONTAGE_TASKS)
              if clips.get(k, {}).get("video") and current(clips[k], root)]
    if montage is not None and chosen:
        info = render.render_video([_clip(c) for c in chosen], montage, size=montage_size, sequence=True,
                                   max_seconds=montage_seconds, quality=montage_crf)
        doc["montage"] = {"character": MONTAGE_CHARACTER, "video": _relpath(montage, root),
                          "tasks": [c.task for c in chosen], "seconds_each": montage_seconds,
                          "frames": info.frames, "seconds": info.seconds, "width": info.width,
                          "height": info.height, "bytes": info.bytes, "crf": montage_crf,
                          "clips": [f"{c.character}/{c.task}" for c in chosen]}
        log(f"montage: {montage} ({info.bytes / 1024:.0f} KiB, {info.frames} frames)")
        if still is not None:
            s = render_still(chosen, still, tile=still_tile, note=STILL_NOTE)
            doc["montage"]["still"] = {"image": _relpath(still, root), **s}
            log(f"still: {still} ({s['bytes'] / 1024:.0f} KiB)")
    _write_manifest(root, doc)
    return doc
