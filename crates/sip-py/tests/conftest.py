import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def sip_cli():
    """Run the Rust `sip` command line (built by cargo, as the test command does first)."""

    def run(*args: str) -> subprocess.CompletedProcess:
        exe = os.environ.get("SIP_BIN")
        cmd = [exe] if exe else ["cargo", "run", "--quiet", "--locked", "--bin", "sip", "--"]
        return subprocess.run(cmd + list(args), cwd=ROOT, capture_output=True, text=True, timeout=600)

    return run
