"""Videos of controllers, rendered by MuJoCo.

A `Clip` is one controller at one gamma of one task. `render_video` simulates each
clip once (`replay.record`, 30 fps, the walk-on footfalls included) and renders the
recorded states with MuJoCo's own renderer (`mujoco.Renderer`): the task's scene as
the evaluator builds it, dressed for the eye (a checker floor, a sky, a light that
follows the walker and casts shadows; none of it touches the physics, and the
recorded qpos is replayed as it is), seen by a camera that follows the walker,
with a caption. Several clips render side by side, in a grid, all at one clock; a
clip that ends first holds its last frame. `sequence=True` plays them one after
another instead (the montage).

Rendering needs an OpenGL context. On Linux without a display MuJoCo uses EGL
(`MUJOCO_GL=egl`, set by `stepstone/__init__.py` when nothing else was asked for,
before MuJoCo is imported); `check_available` says plainly when there is none.
Videos are written by imageio: .mp4 (H.264 through imageio-ffmpeg's own ffmpeg),
.gif (Pillow) or .png (the first frame, a still).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import pathlib
from collections.abc import Callable, Iterator, Sequence

import mujoco
import numpy as np

from stepstone import evaluation, replay, simulation
from stepstone.errors import InvalidInput

CAMERAS = ("side", "front", "track")
FORMATS = (".mp4", ".gif", ".png")
FPS = simulation.RECORD_FPS
DEFAULT_SIZE = (640, 360)
MAX_PIXELS = 1920 * 1080  # a whole video's frame, tiles included
_MAX_COLUMNS = 3
# the camera: distance (m), azimuth and elevation (deg) per view; it follows the pelvis in x (and y for
# the 3D walker) and in height, smoothed
_VIEWS = {"side": (3.6, 90.0, -8.0), "front": (4.0, 180.0, -12.0), "track": (4.2, 135.0, -18.0)}
# the camera's lag (s): a first-order filter on the point it looks at; quicker in height, so a
# walker stepping up 0.65 m or climbing a hill keeps its head in the picture (below the caption)
_FOLLOW_S = 0.5
_FOLLOW_Z_S = 0.15
_LOOK_BELOW_PELVIS_M = 0.0  # the pelvis mid-picture: head and feet clear of the edges
_GAIN = 1.0 - np.exp(-1.0 / (FPS * np.array([_FOLLOW_S, _FOLLOW_S, _FOLLOW_Z_S])))  # per frame, in x, y, z


class RenderUnavailable(InvalidInput):
    """No OpenGL context for MuJoCo's renderer on this machine (or an encoder is missing)."""


@dataclasses.dataclass(frozen=True)
class Clip:
    """One controller to render: theta (the task's parameter order) at gamma; `fields`: further
    `Candidate` fields, as (name, value) pairs (a region's point: `Axis.candidate_fields`)."""

    task: str
    gamma: float
    theta: tuple[float, ...]
    character: str = "planar"
    label: str = ""  # what the caption adds (a method's name, a job's id, a region's axis value)
    fields: tuple[tuple[str, float], ...] = ()


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    path: str
    frames: int
    seconds: float
    width: int
    height: int
    bytes: int
    clips: list[dict]  # per clip: task, character, gamma, label, done, reason, seconds


def check_camera(camera: str) -> str:
    if camera not in CAMERAS:
        raise InvalidInput(f"camera {camera!r} is not one of {', '.join(CAMERAS)}")
    return camera


def check_size(width: int, height: int) -> tuple[int, int]:
    if not (64 <= width <= 1920 and 64 <= height <= 1080):
        raise InvalidInput(f"video size {width}x{height} is outside 64x64 to 1920x1080")
    return width - width % 2, height - height % 2  # H.264 wants even sides


def check_out(path: str | os.PathLike) -> pathlib.Path:
    out = pathlib.Path(path)
    if out.suffix.lower() not in FORMATS:
        raise InvalidInput(f"{out}: the video's name must end in {', '.join(FORMATS)}")
    if not out.parent.exists():
        raise InvalidInput(f"{out.parent} does not exist")
    return out


@functools.cache
def _probe() -> str | None:
    """None when an offscreen context can be made, else why not."""
    import gc
    import sys

    backend = os.environ.get("MUJOCO_GL", "")
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _: None  # a half-made GLContext's __del__ complains as it goes
    try:
        ctx = mujoco.GLContext(64, 64)
        ctx.make_current()
        ctx.free()
    except Exception as err:  # noqa: BLE001 - every way a GL backend fails to load or start
        gc.collect()
        how = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset"
        return (f"MuJoCo cannot render here ({how}: {type(err).__name__}: {err}). On Linux without a "
                "display, install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) "
                "and set MUJOCO_GL=egl before anything imports mujoco, or use MUJOCO_GL=osmesa")
    finally:
        sys.unraisablehook = hook
    return None


def check_available() -> None:
    """Raise RenderUnavailable, with what to install, if this machine cannot render."""
    why = _probe()
    if why is not None:
        raise RenderUnavailable(why)


def _record(clip: Clip) -> replay.Recording:
    """The clip's run, in its scene (its further Candidate fields included)."""
    return replay.record(clip.task, clip.gamma, clip.theta, character=clip.character, fields=dict(clip.fields))


def _dressed_model(clip: Clip) -> mujoco.MjModel:
    """The clip's scene as the evaluator builds it, with visuals added (materials, a sky, a
    light on the pelvis); the bodies, joints and qpos are the evaluator's."""
    cand = evaluation.Candidate(float(clip.gamma), tuple(clip.theta), **dict(clip.fields))
    return _dress(evaluation.candidate_spec(clip.task, clip.character, cand))


def _dress(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """A scene's spec with visuals added, compiled: bodies, joints and qpos unchanged."""
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.visual.quality.shadowsize = 1024
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.add_texture(name="stepstone_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.62, 0.74, 0.86],
                     rgb2=[0.95, 0.96, 0.98], width=256, height=256)
    spec.add_texture(name="stepstone_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.82, 0.82, 0.78],
                     rgb2=[0.70, 0.70, 0.66], width=256, height=256)
    grid = spec.add_material(name="stepstone_grid", texrepeat=[2, 2], texuniform=True, reflectance=0.0)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "stepstone_checker"
    spec.add_texture(name="stepstone_tiles", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[1, 1, 1], rgb2=[0.86, 0.86, 0.86],
                     width=256, height=256)
    block = spec.add_material(name="stepstone_block", texrepeat=[4, 4], texuniform=True)
    block.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "stepstone_tiles"
    scenery = list(spec.worldbody.geoms) + [g for b in spec.worldbody.bodies if b.mocap for g in b.geoms]
    for geom in scenery:  # the floor, and the task's world: a step, a sill, a ramp, ice (a course's steps)
        if geom.type == mujoco.mjtGeom.mjGEOM_PLANE:
            geom.material = "stepstone_grid"
            geom.rgba = [1, 1, 1, 1]
        elif geom.type == mujoco.mjtGeom.mjGEOM_BOX:
            geom.material = "stepstone_block"  # tinted by the geom's own colour: the squares show motion
    for light in list(spec.worldbody.lights):
        light.castshadow = False
    pelvis = spec.body("pelvis")
    pelvis.add_light(name="stepstone_sun", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[-1.0, -2.5, 4.0],
                     dir=[0.25, 0.6, -1.0], castshadow=True, diffuse=[0.7, 0.7, 0.7], cutoff=60,
                     attenuation=[1, 0, 0])
    return spec.compile()


class _Tile:
    """One recording's renderer and camera, drawing its recorded frames."""

    def __init__(self, model: mujoco.MjModel, qpos: np.ndarray, planar: bool, caption: list[str], camera: str,
                 width: int, height: int, mocap_pos: np.ndarray | None = None):
        self.model, self.qpos, self.planar, self.caption = model, qpos, planar, caption
        self.data = mujoco.MjData(self.model)
        if mocap_pos is not None and self.model.nmocap:
            self.data.mocap_pos[:] = mocap_pos
        self.renderer = mujoco.Renderer(self.model, height, width)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.distance, self.cam.azimuth, self.cam.elevation = _VIEWS[camera]
        self.opt = mujoco.MjvOption()
        self.pelvis = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
        self.look: np.ndarray | None = None

    @classmethod
    def of_clip(cls, clip: Clip, rec: replay.Recording, camera: str, width: int, height: int) -> _Tile:
        model = _dressed_model(clip)
        if model.nq != rec.model.nq:
            raise RuntimeError("the dressed scene's qpos differs from the evaluator's")
        return cls(model, rec.qpos, rec.planar, _caption(clip, rec), camera, width, height)

    def frame(self, k: int) -> np.ndarray:
        k = min(k, len(self.qpos) - 1)  # a clip that ended holds its last frame
        self.data.qpos[:] = self.qpos[k]
        mujoco.mj_forward(self.model, self.data)
        target = self.data.xpos[self.pelvis].copy()
        target[2] -= _LOOK_BELOW_PELVIS_M
        if self.planar:
            target[1] = 0.0
        if self.look is None:
            self.look = target
        else:
            self.look += (target - self.look) * _GAIN
        self.cam.lookat[:] = self.look
        self.renderer.update_scene(self.data, self.cam, self.opt)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


def _caption(clip: Clip, rec: replay.Recording) -> list[str]:
    task = rec.task
    unit = f" {task.gamma_unit}" if task.gamma_unit else ""
    first = f"{task.name} ({task.title}), {clip.character}, \u03b3 {clip.gamma:.3g}{unit} of {task.gamma_target:g}"
    second = clip.label or ""
    verdict = "task done" if not rec.result.failed else f"not done: {rec.result.reason}"
    return [first, f"{second}  \u00b7  {verdict}" if second else verdict]


@functools.cache
def _font(size: int):
    """DejaVu Sans, which matplotlib ships (it has the Greek letters); Pillow's own font else."""
    from PIL import ImageFont

    try:
        from matplotlib import font_manager

        return ImageFont.truetype(font_manager.findfont("DejaVu Sans", fallback_to_default=False), size)
    except (ImportError, ValueError, OSError):
        return ImageFont.load_default(size=size)


def _draw_caption(img: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw

    h = img.shape[0]
    size = max(11, h // 24)
    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil, "RGBA")
    pad = size // 2
    box_h = pad * 2 + len(lines) * (size + 3)
    width = max(draw.textlength(line, font=_font(size)) for line in lines)
    draw.rectangle([0, 0, int(width) + 2 * pad, box_h], fill=(255, 255, 255, 190))
    for i, line in enumerate(lines):
        draw.text((pad, pad + i * (size + 3)), line, fill=(20, 20, 20, 255), font=_font(size))
    return np.asarray(pil)


def _grid(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    h, w, _ = tiles[0].shape
    rows = -(-len(tiles) // columns)
    out = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, columns)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
    return out


def frames(clips: Sequence[Clip], *, camera: str = "side", size: tuple[int, int] = DEFAULT_SIZE,
           sequence: bool = False, max_seconds: float | None = None, caption: bool = True,
           recordings: Sequence[replay.Recording] | None = None) -> Iterator[np.ndarray]:
    """The video's frames (RGB uint8), at FPS. With several clips: a grid of tiles at one clock
    (each tile `size`), or, with `sequence`, one clip after another (each cut at max_seconds)."""
    check_camera(camera)
    if not clips:
        raise InvalidInput("nothing to render: no clips")
    width, height = check_size(*size)
    columns = 1 if sequence else min(len(clips), _MAX_COLUMNS)
    rows = 1 if sequence else -(-len(clips) // columns)
    if width * columns * height * rows > MAX_PIXELS:
        raise InvalidInput(f"{len(clips)} tiles of {width}x{height} exceed {MAX_PIXELS} pixels a frame")
    check_available()
    recs = list(recordings) if recordings is not None else [_record(c) for c in clips]
    limit = None if max_seconds is None else max(1, int(round(max_seconds * FPS)))
    if sequence:
        for clip, rec in zip(clips, recs, strict=True):
            tile = _Tile.of_clip(clip, rec, camera, width, height)
            try:
                n = len(rec.qpos) if limit is None else min(limit, len(rec.qpos))
                for k in range(n):
                    img = tile.frame(k)
                    yield _draw_caption(img, tile.caption) if caption else img
            finally:
                tile.close()
        return
    tiles = [_Tile.of_clip(c, r, camera, width, height) for c, r in zip(clips, recs, strict=True)]
    try:
        n = max(len(r.qpos) for r in recs)
        n = n if limit is None else min(n, limit)
        for k in range(n):
            imgs = [t.frame(k) for t in tiles]
            if caption:
                imgs = [_draw_caption(img, t.caption) for img, t in zip(imgs, tiles, strict=True)]
            yield imgs[0] if len(imgs) == 1 else _grid(imgs, columns)
    finally:
        for t in tiles:
            t.close()


def write(frames_: Iterator[np.ndarray], out: str | os.PathLike, *, fps: int = FPS,
          quality: float | None = None) -> tuple[int, tuple[int, int]]:
    """Encode frames into out (.mp4, .gif, or .png: the first frame); returns (frames, (w, h))."""
    import imageio.v2 as imageio

    out = check_out(out)
    suffix = out.suffix.lower()
    n, shape = 0, (0, 0)
    tmp = out.with_name(f".{out.name}.part{suffix}")
    try:
        if suffix == ".png":
            first = next(iter(frames_))
            imageio.imwrite(tmp, first)
            n, shape = 1, (first.shape[1], first.shape[0])
        else:
            kwargs = ({"fps": fps, "codec": "libx264", "pixelformat": "yuv420p", "macro_block_size": 2,
                       "output_params": ["-crf", str(int(quality if quality is not None else 26)),
                                         "-preset", "slow", "-movflags", "+faststart"]}
                      if suffix == ".mp4" else {"duration": 1000.0 / fps, "loop": 0})
            try:
                writer = imageio.get_writer(tmp, format="FFMPEG" if suffix == ".mp4" else "GIF", **kwargs)
            except (ImportError, RuntimeError) as err:
                raise RenderUnavailable(f"no {suffix} encoder: {err} (pip install imageio-ffmpeg)") from None
            with writer:
                for img in frames_:
                    writer.append_data(img)
                    n, shape = n + 1, (img.shape[1], img.shape[0])
        if n == 0:
            raise InvalidInput("nothing to render: no frames")
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return n, shape


def frame_count(recordings: Sequence[replay.Recording], *, sequence: bool = False,
                max_seconds: float | None = None) -> int:
    """How many frames `frames` yields for these recordings."""
    limit = None if max_seconds is None else max(1, int(round(max_seconds * FPS)))
    lengths = [len(r.qpos) if limit is None else min(limit, len(r.qpos)) for r in recordings]
    return sum(lengths) if sequence else max(lengths, default=0)


def render_video(clips: Sequence[Clip], out: str | os.PathLike, *, camera: str = "side",
                 size: tuple[int, int] = DEFAULT_SIZE, sequence: bool = False, max_seconds: float | None = None,
                 fps: int = FPS, quality: float | None = None,
                 on_frame: Callable[[int, int], None] | None = None) -> VideoInfo:
    """Simulate and render clips into the video `out` (see `frames`); real time at 30 fps
    (fps other than 30 plays faster or slower). `on_frame(k, n)` after each frame."""
    out = check_out(out)
    check_camera(camera)
    check_size(*size)
    check_available()
    recs = [_record(c) for c in clips]
    total = frame_count(recs, sequence=sequence, max_seconds=max_seconds)
    stream = frames(clips, camera=camera, size=size, sequence=sequence, max_seconds=max_seconds, recordings=recs)
    if on_frame is not None:
        stream = _counted(stream, total, on_frame)
    n, (w, h) = write(stream, out, fps=fps, quality=quality)
    return VideoInfo(path=str(out), frames=n, seconds=n / fps, width=w, height=h, bytes=out.stat().st_size,
                     clips=[{"task": c.task, "character": c.character, "gamma": c.gamma, "label": c.label,
                             "done": not r.result.failed, "reason": r.result.reason, "seconds": r.seconds}
                            for c, r in zip(clips, recs, strict=True)])


def _counted(stream: Iterator[np.ndarray], total: int, on_frame: Callable[[int, int], None]) -> Iterator[np.ndarray]:
    for k, img in enumerate(stream, 1):
        yield img
        on_frame(k, total)


def render_course(run, out: str | os.PathLike, *, camera: str = "side", size: tuple[int, int] = DEFAULT_SIZE,
                  max_seconds: float | None = None, fps: int = FPS,
                  on_frame: Callable[[int, int], None] | None = None) -> VideoInfo:
    """A recorded course walk (`course.run(..., record=True)`) rendered into the video `out`; the
    course's steps stand where their footfalls placed them."""
    from stepstone import course

    out = check_out(out)
    check_camera(camera)
    width, height = check_size(*size)
    check_available()
    if run.qpos is None:
        raise ValueError("the course run was not recorded (course.run(..., record=True))")
    model = _dress(course.scene_spec(run.course, run.character))
    verdict = "course done" if run.done else f"not done: {run.reason}"
    caption = [f"{run.course.task} course \u201c{run.course.name}\u201d, {run.character}: {run.course.title}",
               f"{run.footfalls} of {run.course.footfalls} footfalls  \u00b7  {verdict}"]
    tile = _Tile(model, run.qpos, run.character == "planar", caption, camera, width, height,
                 mocap_pos=run.mocap_pos)
    limit = len(run.qpos) if max_seconds is None else min(len(run.qpos), max(1, int(round(max_seconds * FPS))))

    def stream():
        try:
            for k in range(limit):
                yield _draw_caption(tile.frame(k), tile.caption)
        finally:
            tile.close()

    frames_ = stream() if on_frame is None else _counted(stream(), limit, on_frame)
    n, (w, h) = write(frames_, out, fps=fps)
    return VideoInfo(path=str(out), frames=n, seconds=n / fps, width=w, height=h, bytes=out.stat().st_size,
                     clips=[{"task": run.course.task, "character": run.character, "course": run.course.name,
                             "done": run.done, "reason": run.reason, "seconds": len(run.qpos) / FPS}])
