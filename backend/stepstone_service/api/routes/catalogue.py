from fastapi import APIRouter

from stepstone.errors import InvalidInput
from stepstone_service import catalogue
from stepstone_service.storage import NotFound

router = APIRouter(prefix="/api", tags=["catalogue"])


@router.get("/tasks")
def list_tasks() -> list[dict]:
    """The five tasks: gamma0, delta_gamma, gamma_target, units, parameter spaces and defaults."""
    return catalogue.tasks_public()


@router.get("/tasks/{name}")
def get_task(name: str) -> dict:
    try:
        return catalogue.task_public(name)
    except InvalidInput as err:
        raise NotFound(str(err)) from None


@router.get("/methods")
def list_methods() -> list[dict]:
    return catalogue.methods_public()
