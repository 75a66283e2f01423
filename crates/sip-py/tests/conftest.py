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


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_a_test_folder(tmp_path_factory):
    """Stable-Baselines3 makes an `SB3-<date>` folder in the system's temporary directory for
    every `learn` without a logger of its own; those of the suite (and of the example it runs)
    go into pytest's temporary folder instead, which pytest prunes."""
    mp = pytest.MonkeyPatch()
    mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
    yield
    mp.undo()
