"""The set-up is portable: the frontend tests are named as files (Node 21+ takes no directory
for `node --test`), and scripts/ensure-chromium.sh finds a browser by STEPSTONE_CHROMIUM or
on PATH, runs apt-get only where apt-get exists, and otherwise says what to install."""

from __future__ import annotations

import glob
import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "ensure-chromium.sh"


def test_make_names_the_frontend_test_files_not_their_folder():
    recipe = [line.strip() for line in (ROOT / "Makefile").read_text().splitlines() if "node --test" in line]
    assert recipe, "the Makefile runs no frontend tests"
    for line in recipe:
        args = shlex.split(line)[2:]
        assert args and all(not (ROOT / a).is_dir() for a in args), f"a directory given to node --test: {line}"
        files = sorted(f for a in args for f in glob.glob(str(ROOT / a)))
        expected = sorted(str(p) for p in (ROOT / "frontend" / "tests").glob("*.test.js"))
        assert files == expected, line


def _bin(tmp_path: Path, tools: dict[str, str]) -> Path:
    """A PATH of its own: `cat` and `id` from the system, and the given fakes."""
    where = tmp_path / "bin"
    where.mkdir()
    for name in ("cat", "id"):
        real = next(Path(d) / name for d in ("/bin", "/usr/bin") if (Path(d) / name).exists())
        (where / name).symlink_to(real)
    for name, body in tools.items():
        (where / name).write_text(f"#!/bin/sh\n{body}\n")
        (where / name).chmod(0o755)
    return where


def _ensure(path: Path, **env: str):
    environ = {"PATH": str(path), "HOME": os.environ.get("HOME", "/tmp"), **env}
    return subprocess.run(["/bin/sh", str(SCRIPT)], capture_output=True, text=True, timeout=30, env=environ)


def test_a_browser_on_path_is_found_and_nothing_is_installed(tmp_path):
    where = _bin(tmp_path, {"google-chrome": "exit 0", "apt-get": f"echo called > {tmp_path}/apt"})
    out = _ensure(where)
    assert out.returncode == 0 and out.stdout.strip() == str(where / "google-chrome")
    assert not (tmp_path / "apt").exists()


def test_stepstone_chromium_comes_first_and_must_be_executable(tmp_path):
    where = _bin(tmp_path, {"chromium": "exit 0", "my-browser": "exit 0"})
    out = _ensure(where, STEPSTONE_CHROMIUM=str(where / "my-browser"))
    assert out.returncode == 0 and out.stdout.strip() == str(where / "my-browser")
    out = _ensure(where, STEPSTONE_CHROMIUM=str(tmp_path / "nope"))
    assert out.returncode == 1 and "STEPSTONE_CHROMIUM" in out.stderr


def test_without_apt_get_nothing_is_run_and_the_message_says_what_to_install(tmp_path):
    out = _ensure(_bin(tmp_path, {"sudo": f"echo called > {tmp_path}/sudo"}))
    assert out.returncode == 1 and out.stdout == ""
    assert "no Chromium or Google Chrome found" in out.stderr and "apt-get install chromium" in out.stderr
    assert "STEPSTONE_CHROMIUM" in out.stderr and "brew install" in out.stderr
    assert not (tmp_path / "sudo").exists()


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root: only then does it run apt-get without sudo")
def test_with_apt_get_it_installs_chromium(tmp_path):
    log = tmp_path / "apt.log"
    where = tmp_path / "bin"
    fake_apt = (f'echo "$*" >> {log}\n'
                f'case "$*" in *install*) printf "#!/bin/sh\\nexit 0\\n" > {where}/chromium; '
                f'/bin/chmod +x {where}/chromium;; esac')
    _bin(tmp_path, {"apt-get": fake_apt})
    out = _ensure(where)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(where / "chromium")
    assert re.findall(r"^(update|install -y chromium)$", log.read_text(), re.M) == ["update", "install -y chromium"]
