"""The folders the service reads at run time that are not Python sources: the dashboard
(`frontend/`) and the example paths (`docs/reproduction/`).

A wheel carries copies as package data of `stepstone_service` (setup.py maps the
repository's folders in: `stepstone_service/frontend/`, `stepstone_service/reproduction/`);
a source tree or an editable install has no such folder beside the package and reads
the repository's own, so an edit to the dashboard shows without reinstalling.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]  # only meaningful in a source tree


def folder(packaged: str, in_repository: str) -> Path:
    """The packaged copy `stepstone_service/<packaged>` where one is installed, else
    `<repository>/<in_repository>` (which need not exist: a reader checks)."""
    copy = resources.files(__package__).joinpath(packaged)
    if copy.is_dir():
        return Path(str(copy))
    return REPOSITORY / in_repository
