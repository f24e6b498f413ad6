"""The README as a user meets it.

Every ```sh and ```python block of README.md is run, as written, in order, against a real
server this module starts (`stepstone serve` on a free port, a fresh SQLite database, the
in-process evaluator); the only change is the server's address. A shell block runs under
`set -e -o pipefail`, so each of its commands must exit 0, and curl's HTTP errors count
(curl runs with --fail-with-body). A block right after a line
`<!-- not run by tests/test_readme.py: why -->` is left out (`make run`, `docker compose`).

Besides: the README lists its prerequisites, names no fixed job id, quotes its URLs (zsh
globs an unquoted `?`), and it and the docs link only files inside the repository; every
server setting has its row in docs/settings.md.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from live_server import stepstone_server

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
ADDRESS = "http://127.0.0.1:8000"  # the README's server, replaced by the test's
SKIP = "<!-- not run by tests/test_readme.py:"
BLOCK = re.compile(r"^```(?P<lang>[\w-]*)\n(?P<body>.*?)^```", re.S | re.M)
SHELL_PRELUDE = """set -eE -o pipefail
trap 'echo "README command failed (exit $?): $BASH_COMMAND" >&2' ERR
curl() { command curl --fail-with-body "$@"; }
"""

pytestmark = pytest.mark.slow


def blocks(text: str) -> list[dict]:
    out = []
    for m in BLOCK.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        out.append({"lang": m.group("lang"), "body": m.group("body"), "line": text[: m.start()].count("\n") + 1,
                    "skipped": before.startswith(SKIP)})
    return out


BLOCKS = blocks(README.read_text())
RUN = [b for b in BLOCKS if b["lang"] in ("sh", "python") and not b["skipped"]]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with stepstone_server(tmp_path_factory.mktemp("readme-server")) as base:
        yield base


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("readme-user")


def _env() -> dict[str, str]:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "PYTHONUNBUFFERED": "1"}
    for name in ("STEPSTONE_API_TOKEN", "STEPSTONE_SERVER"):
        env.pop(name, None)
    return env


def test_the_readme_has_blocks_to_run():
    langs = [b["lang"] for b in RUN]
    assert langs.count("sh") >= 2 and "python" in langs
    assert all(ADDRESS in b["body"] for b in RUN), "each block names the server it talks to"
    assert all(b["skipped"] or b["lang"] in ("sh", "python", "") for b in BLOCKS)


@pytest.mark.parametrize("block", RUN, ids=[f"line{b['line']}-{b['lang']}" for b in RUN])
def test_a_readme_block_runs_as_written(block, server, workdir):
    body = block["body"].replace(ADDRESS, server)
    if block["lang"] == "sh":
        command = ["bash", "-c", SHELL_PRELUDE + body]
    else:
        script = workdir / f"readme_line{block['line']}.py"
        script.write_text(body)
        command = [sys.executable, str(script)]
    out = subprocess.run(command, cwd=workdir, env=_env(), capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, (f"README.md line {block['line']}: exit {out.returncode}\n"
                                 f"--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}")


# --- what the README says


def test_the_readme_lists_its_prerequisites():
    text = README.read_text()
    section = text[text.index("## Prerequisites"):]
    section = section[: section.index("\n## ", 4)]
    for needle in ("Python 3.11", "Node.js 18 to 22", "PostgreSQL", "Chromium", "Docker", "curl", "apt-get"):
        assert needle in section, needle


def test_the_readme_uses_the_ids_posts_return_and_quotes_its_urls():
    text = README.read_text()
    assert not re.search(r"/api/(jobs|experiments)/\d", text), "a fixed id: use the one the POST returned"
    for b in BLOCKS:
        if b["lang"] != "sh":
            continue
        for line in b["body"].splitlines():
            code = line.split(" #", 1)[0]
            for url in re.findall(r"\S*(?:https?://|\$SERVER)\S*", code):
                if "?" in url or "&" in url:
                    assert url[0] in "\"'", f"unquoted URL (zsh would glob it): {url}"


_LINK = re.compile(r"\]\((?P<target>[^)\s]+)\)")


def _markdown_files() -> list[Path]:
    return [README, ROOT / "frontend" / "README.md", ROOT / "REPRODUCTION.md", *sorted((ROOT / "docs").rglob("*.md"))]


def test_the_docs_link_only_files_inside_the_repository():
    bad = []
    for md in _markdown_files():
        if not md.exists():
            continue
        for m in _LINK.finditer(md.read_text()):
            target = m.group("target").split("#", 1)[0]
            if not target or re.match(r"^[a-z]+:", target):  # an anchor, or a web address
                continue
            path = (md.parent / target).resolve()
            if not path.is_relative_to(ROOT) or not path.exists():
                bad.append(f"{md.relative_to(ROOT)}: {m.group('target')}")
    assert bad == [], "links to files that are not in the repository"


def test_nothing_in_the_repository_points_outside_it():
    try:
        files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    bad = []
    for name in files:
        path = ROOT / name
        if path.suffix not in (".md", ".py", ".js", ".html", ".toml", ".sh", ".yml", ".yaml", ".cfg", ".txt", "") \
                or not path.is_file() or path == Path(__file__):
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        if "../shared/" in text:
            bad.append(name)
    assert bad == []


def _settings_rows() -> list[str]:
    """The variables of docs/settings.md's first table (the server's)."""
    text = (ROOT / "docs" / "settings.md").read_text()
    table = text[text.index("\n| variable"):]
    table = table[: table.index("\n\n")]
    return [row for row in table.splitlines()[2:]]


def _env_names(field: str, info) -> list[str]:
    alias = info.validation_alias
    if alias is not None:
        return [str(a) for a in getattr(alias, "choices", [alias])]
    return [f"STEPSTONE_{field.upper()}"]


def test_every_setting_has_its_row_in_docs_settings():
    from stepstone_service.settings import Settings

    rows = _settings_rows()
    documented = {name for row in rows for name in re.findall(r"`([A-Z][A-Z0-9_]+)`", row.split("|")[1])}
    missing = [field for field, info in Settings.model_fields.items()
               if not any(name in documented for name in _env_names(field, info))]
    assert missing == [], f"settings without a row in docs/settings.md: {missing}"
    known = {name for field, info in Settings.model_fields.items() for name in _env_names(field, info)}
    assert documented <= known, f"rows in docs/settings.md for no setting: {sorted(documented - known)}"
    assert (ROOT / "docs" / "settings.md").name in README.read_text()
