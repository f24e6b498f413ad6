# %% [markdown]
# # Take a skill home
#
# A walk-through in cells (open it in Jupyter, VS Code or any editor that runs `# %%` cells,
# or run it whole: `python docs/take-it-home.py`). It
#
# 1. downloads a job's solution path from a Stepstone server,
# 2. interpolates a controller at a γ on it (and asks the server for the same, to compare),
# 3. exports that controller and runs it **outside Stepstone**, in plain `mujoco` + `numpy`,
# 4. plots its footfalls,
# 5. renders a clip of it with MuJoCo's renderer.
#
# Set where to look with environment variables: `STEPSTONE_SERVER` (default
# http://127.0.0.1:8000; start one with `make run`), `STEPSTONE_JOB` (default: the newest
# finished HILL job), `STEPSTONE_GAMMA` (default: the path's last γ), `STEPSTONE_OUT` (where the
# files go; default `take-it-home/`). A server with an API token needs `STEPSTONE_API_TOKEN`.

# %%
import json
import os
import runpy
from pathlib import Path

from stepstone import export, render
from stepstone.client import Client
from stepstone.methods.path import Path as SolutionPath
from stepstone.tasks import get_task

server = os.environ.get("STEPSTONE_SERVER", "http://127.0.0.1:8000")
out = Path(os.environ.get("STEPSTONE_OUT", "take-it-home"))
out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. Download a path
# A path is a `stepstone.path/2` document: the task, the method, the run's spec, and the
# points (γ, θ by name, f, ...) the continuation accepted.

# %%
client = Client(server)
job_id = os.environ.get("STEPSTONE_JOB")
if job_id is None:
    finished = client.jobs(task="HILL", state="finished", limit=1)
    if not finished:
        raise SystemExit(f"{server} has no finished HILL job: submit one, or set STEPSTONE_JOB")
    job_id = finished[0]["id"]
job_id = int(job_id)
doc = client.path(job_id)
(out / "path.json").write_text(json.dumps(doc, indent=1))
path = SolutionPath.from_json(doc)
print(f"job {job_id}: {doc['task']} by {doc['method']}, {len(path.points)} points, "
      f"gamma {path.points[0].gamma:g} to {path.points[-1].gamma:g}")

# %% [markdown]
# ## 2. A controller at any γ on the path
# θ(γ) is linear between the neighbouring points. The server's `/controller` does the same.

# %%
gamma = float(os.environ.get("STEPSTONE_GAMMA", path.points[-1].gamma))
character = doc.get("character") or doc["spec"]["character"]
task = get_task(doc["task"], character)
theta = path.theta_at(gamma)
served = client.controller(job_id, gamma)["theta"]
worst = max(abs(served[p.name] - t) for p, t in zip(task.parameters, theta, strict=True))
print(f"theta at gamma {gamma:g}: {len(theta)} parameters; the server's differs by at most {worst:.2e}")

# %% [markdown]
# ## 3. Run it outside Stepstone
# `export_controller` writes the scene (`scene.mjb`, exact; `scene.xml`, editable), the
# controller as data (`controller.json`) and `run_controller.py`, which needs only `mujoco` and
# `numpy`. Here we load that script as a module; from a shell it is
# `cd take-it-home/controller && python run_controller.py --check`.

# %%
folder = out / "controller"
if folder.exists():
    for f in folder.iterdir():
        f.unlink()
export.export_controller(task, gamma, theta, folder, source={"server": server, "job": job_id})
runner = runpy.run_path(str(folder / "run_controller.py"))  # its functions, without running main()
controller = runner["load_controller"](folder / "controller.json")
model, scene = runner["load_scene"](controller, folder)
walk = runner["run"](model, controller, footfalls=len(controller["footfalls"]))
check = runner["compare"](walk.footfalls, controller["footfalls"], 0.001)
print(f"{len(walk.footfalls)} footfalls on {scene}; Stepstone's evaluator's at most "
      f"{1000 * check['max_distance_m']:.4f} mm away: {'the same walk' if check['ok'] else 'DIFFERENT'}")

# %% [markdown]
# ## 4. Its footfalls

# %%
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, (top, side) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
for foot, colour in (("right", "tab:red"), ("left", "tab:blue")):
    fs = [f for f in walk.footfalls if f["foot"] == foot]
    top.plot([f["x_m"] for f in fs], [f["t_s"] for f in fs], "o", color=colour, label=f"{foot} foot")
    side.plot([f["x_m"] for f in fs], [f["z_m"] for f in fs], "o", color=colour)
top.set_ylabel("time (s)")
top.legend()
side.set_xlabel("x (m)")
side.set_ylabel("height (m)")
fig.suptitle(f"{task.name} at gamma {gamma:g} ({doc['method']}, job {job_id}): footfalls outside Stepstone")
fig.tight_layout()
fig.savefig(out / "footfalls.png", dpi=100)
print(f"wrote {out / 'footfalls.png'}")

# %% [markdown]
# ## 5. A clip
# MuJoCo's offscreen renderer (EGL on a machine without a display), 30 fps, real time. From a
# shell: `stepstone render --task HILL --params take-it-home/path.json --at-gamma G --out clip.mp4`.

# %%
seconds = float(os.environ.get("STEPSTONE_SECONDS", "6"))
clip = render.Clip(task.name, gamma, tuple(theta), character, f"{doc['method']}, job {job_id}")
info = render.render_video([clip], out / "clip.mp4", size=(480, 270), max_seconds=seconds)
print(f"wrote {info.path}: {info.frames} frames, {info.seconds:.1f} s"
      + ("" if info.clips[0]["done"] else f" (not done: {info.clips[0]['reason']})"))
