"""What pyproject.toml cannot say: which packages the wheel holds and where they live.

The code: `stepstone` (workers/) and `stepstone_service` (backend/). The files the
service reads at run time that live elsewhere in the repository ship as package data
of `stepstone_service`, each folder mapped in as a data-only package:

  frontend/                        -> stepstone_service/frontend/      (the dashboard)
  docs/reproduction/**/paths/      -> stepstone_service/reproduction/  (the example experiments, robust paths)
  backend/.../migrations/          -> stepstone_service/migrations/    (Alembic's env and revisions)

So a wheel (`pip install .`, the Docker image) carries copies, and a source tree or
an editable install reads the repository's folders themselves
(`stepstone_service.bundled`). `tests/test_packaging.py` installs the wheel and
serves from it.
"""

from pathlib import Path

from setuptools import find_namespace_packages, setup

CODE = {"stepstone": "workers", "stepstone_service": "backend"}
# package in the wheel: (folder in the repository, the files it ships, as globs inside the folder)
DATA = {
    "stepstone_service.frontend": ("frontend", ["index.html", "css/*.css", "js/*.js", "js/*/*.js",
                                                "vendor/three/*.js", "vendor/three/LICENSE"]),
    "stepstone_service.reproduction": ("docs/reproduction", ["paths/*.json", "*/paths/*.json",
                                                          "*/*/paths/*.json"]),
}



def data_packages(name: str, folder: str, files: list[str]) -> list[str]:
    """The data package and each sub-folder of it that holds shipped files and that Python could
    import (setuptools warns about an importable folder it is not told about)."""
    found = {name}
    for pattern in files:
        for f in Path(folder).glob(pattern):
            parts = f.parent.relative_to(folder).parts
            for i in range(1, len(parts) + 1):
                if not all(p.isidentifier() for p in parts[:i]):
                    break
                found.add(".".join((name, *parts[:i])))
    return sorted(found)


packages = [p for name, where in CODE.items()
            for p in find_namespace_packages(where=where, include=[name, f"{name}.*"], exclude=["*.__pycache__"])]
setup(
    packages=packages + [p for name, (folder, files) in DATA.items() for p in data_packages(name, folder, files)],
    package_dir={**{name: f"{where}/{name}" for name, where in CODE.items()},
                 **{name: folder for name, (folder, _) in DATA.items()}},
    package_data={"stepstone_service.migrations": ["script.py.mako"],
                  **{name: files for name, (_, files) in DATA.items()}},
)
