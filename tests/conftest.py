import subprocess
import sys

import pytest


@pytest.fixture
def run_cli():
    """Run the installed `stepstone` command; returns CompletedProcess."""

    def run(*args, timeout=300):
        return subprocess.run([sys.executable, "-m", "stepstone", *args], capture_output=True,
                              text=True, timeout=timeout)

    return run
