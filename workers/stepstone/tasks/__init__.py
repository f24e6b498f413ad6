"""The five tasks of the paper, by name (any case), for each character."""

from __future__ import annotations

import functools

from stepstone.tasks import hill, ice, obstacles, push
from stepstone.tasks.base import InvalidInput, Layout, Parameter, Task

_MAKERS = {"STEPUP": obstacles.stepup, "STEPOVER": obstacles.stepover, "PUSH": push.make,
           "HILL": hill.make, "ICE": ice.make}
TASK_NAMES: tuple[str, ...] = tuple(_MAKERS)


@functools.cache
def _task(name: str, character: str) -> Task:
    return _MAKERS[name](character)


def get_task(name: str, character: str = "planar") -> Task:
    """The task `name` with the parameter set of `character`'s controller."""
    from stepstone.characters import get_character

    key = str(name).upper()
    if key not in _MAKERS:
        raise InvalidInput(f"unknown task {name!r}; known: {', '.join(TASK_NAMES)}")
    return _task(key, get_character(character).name)


def tasks_for(character: str = "planar") -> dict[str, Task]:
    return {name: get_task(name, character) for name in TASK_NAMES}


def document_character(doc: dict) -> str | None:
    """The character a path document names (at its top, or in its spec); None if it names none."""
    return doc.get("character") or (doc.get("spec") or {}).get("character")


def model_stamp(task: str, character: str = "planar") -> dict:
    """What a path's controllers were tuned on besides θ, as it is now: the task's model settings
    (`Task.physics.public()`) and the character's controller (`Character.controller_stamp`). A path
    document carries both halves (`physics`, `controller`); a job records them when a runner first
    runs it (the service's `jobs.model`)."""
    from stepstone.characters import get_character

    return {"physics": get_task(task, character).physics.public(),
            "controller": get_character(character).controller_stamp}


def model_mismatch(stored: dict | None, task: str, character: str = "planar") -> str | None:
    """Why controllers tuned on `stored` (a `model_stamp`; None, or a half that is absent or None,
    was not recorded, as in documents and jobs from before it was, and passes) need not do `task`
    on this model and controller; None when they match. The one rule: `check_path_model` refuses
    a path document by it, the service a job's replay and resumption, a runner a job's run."""
    from stepstone.characters import get_character
    from stepstone.tasks.base import Physics

    if stored is None:
        return None
    physics, controller = stored.get("physics"), stored.get("controller")
    if physics is not None:
        try:
            then = Physics(**physics)
        except TypeError:
            raise InvalidInput(f"malformed path file: physics {physics!r} is not a model's settings") from None
        now = get_task(task, character).physics
        if then != now:
            def named(p: Physics) -> str:
                return "the character's own model" if p == Physics() else f"a model with {p}"
            return (f"this {task} path of the {character} character was adapted on {named(then)}, but the task "
                    f"now runs {named(now)}: its controllers were tuned for the other model and need not do the "
                    "task on this one; run the job again")
    if controller is not None:
        now_c = get_character(character).controller_stamp
        if not isinstance(controller, dict) or not isinstance(controller.get("constants", {}), dict):
            raise InvalidInput(f"malformed path file: controller {controller!r} is not a controller's stamp")
        if controller != now_c:
            then_k, now_k = controller.get("constants") or {}, now_c["constants"]
            changed = [f"{k} {then_k.get(k, 'absent')} -> {now_k.get(k, 'absent')}"
                       for k in sorted(set(then_k) | set(now_k)) if then_k.get(k) != now_k.get(k)]
            if controller.get("revision") != now_c["revision"]:
                changed.insert(0, f"revision {controller.get('revision')} -> {now_c['revision']}")
            return (f"this {task} path of the {character} character was adapted under another controller than "
                    f"the one this version runs ({', '.join(changed[:4])}{', ...' if len(changed) > 4 else ''}): "
                    "its controllers were tuned for the other and need not do the task under this one; "
                    "run the job again")
    return None


def check_path_model(doc: dict) -> None:
    """A path is only as good as the model and controller it was adapted on: a path document that
    names them (`physics`, written since the 3D tasks got their lighter model; `controller`, since
    the controller's revision and constants were stamped) is refused, with the reason
    (`model_mismatch`), for a task that now runs another. A document without them passes. (Read a
    document for use with `continuation.read_path`, which applies this.)"""
    reason = model_mismatch(doc, str(doc.get("task")), document_character(doc) or "planar")
    if reason is not None:
        raise InvalidInput(reason)


TASKS: dict[str, Task] = tasks_for("planar")  # the planar character's, the default


__all__ = ["TASKS", "TASK_NAMES", "check_path_model", "document_character", "get_task", "model_mismatch",
           "model_stamp", "tasks_for", "InvalidInput",
           "Layout", "Parameter", "Task"]
