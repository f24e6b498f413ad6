"""Imports run one way: web -> service -> algorithms -> simulation."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(folder: str) -> dict[str, set[str]]:
    out = {}
    for path in (ROOT / folder).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def _offenders(folder: str, banned: tuple[str, ...]) -> list[str]:
    return [f"{f}: {n}" for f, names in _imports(folder).items() for n in names
            if any(n == b or n.startswith(b + ".") for b in banned)]


def test_web_layer_imports_neither_mujoco_nor_ray_nor_orm_rows():
    assert _offenders("backend/stepstone_service/api", ("mujoco", "ray", "numba", "stepstone_service.models",
                                                        "sqlalchemy")) == []


def test_algorithms_import_neither_sql_nor_http_nor_the_simulator():
    assert _offenders("workers/stepstone/methods", ("sqlalchemy", "fastapi", "httpx", "mujoco", "ray",
                                                    "stepstone_service", "stepstone.simulation")) == []


def test_simulation_imports_nothing_above_it():
    banned = ("stepstone.methods", "stepstone.continuation", "stepstone_service", "fastapi", "sqlalchemy", "ray")
    for folder in ("workers/stepstone/characters", "workers/stepstone/tasks"):
        assert _offenders(folder, banned) == []
    for name in ("gait.py", "simulation.py", "evaluation.py", "replay.py"):
        names = _imports("workers/stepstone").get(f"workers/stepstone/{name}", set())
        assert not [n for n in names if any(n == b or n.startswith(b + ".") for b in banned)], name
