from typing import Annotated

from fastapi import APIRouter, Query

from stepstone.errors import InvalidInput
from stepstone_service import catalogue, courses
from stepstone_service.api.convert import invalid
from stepstone_service.api.errors import responses
from stepstone_service.storage import NotFound

router = APIRouter(prefix="/api", tags=["catalogue"])


CharacterQuery = Annotated[str, Query(min_length=1, max_length=32,
                                       description="the walker whose parameter sets to list: planar or 3d")]


@router.get("/tasks", responses=responses(422))
def list_tasks(character: CharacterQuery = "planar") -> list[dict]:
    """The five tasks: gamma0, delta_gamma, gamma_target, units, parameter spaces and defaults."""
    try:
        return catalogue.tasks_public(character)
    except InvalidInput as err:
        raise invalid((("query", "character"), str(err))) from None


@router.get("/tasks/{name}", responses=responses(404, 422))
def get_task(name: str, character: CharacterQuery = "planar") -> dict:
    try:
        catalogue.check_character(character)
    except InvalidInput as err:
        raise invalid((("query", "character"), str(err))) from None
    try:
        return catalogue.task_public(name, character)
    except InvalidInput as err:
        raise NotFound(str(err)) from None


@router.get("/characters", responses=responses())
def list_characters() -> list[dict]:
    """The walkers a job can run: name and a one-line description."""
    return catalogue.characters_public()


@router.get("/methods", responses=responses())
def list_methods() -> list[dict]:
    return catalogue.methods_public()


@router.get("/courses", responses=responses())
def list_courses() -> list[dict]:
    """The built-in courses (stepstone.course/1 documents: name, task, title, footfalls, segments), each
    walkable by a finished job of its task with POST /api/jobs/{id}/course."""
    return courses.courses_public()
