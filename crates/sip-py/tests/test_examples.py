"""Every example in `examples/` runs (short settings: `SIP_EXAMPLE_QUICK=1`) and says what it
should."""

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
EXAMPLES = ROOT / "examples"


def run(cmd, tmp_path, **env):
    e = dict(os.environ, SIP_EXAMPLE_QUICK="1", **env)
    r = subprocess.run(cmd, cwd=tmp_path, env=e, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return r.stdout


def test_train_and_evaluate(tmp_path):
    out = run([sys.executable, EXAMPLES / "python" / "train_and_evaluate.py"], tmp_path)
    assert "success=True" in out and "held-out nominal episodes survived: 100%" in out, out
    # Issue 26.12: beside the run directories, not into the current directory.
    assert (tmp_path / "runs" / "python-example" / "policy.json").exists() and not (tmp_path / "policy.json").exists()


def test_compare_controllers(tmp_path):
    out = run([sys.executable, EXAMPLES / "python" / "compare_controllers.py"], tmp_path)
    rows = [line for line in out.splitlines() if line.startswith("| ") and "/" in line]
    assert [r.split("|")[1].strip() for r in rows] == ["lqr", "pid", "sdre", "policy"], out


def test_vector_and_pickle(tmp_path):
    out = run([sys.executable, EXAMPLES / "python" / "vector_and_pickle.py"], tmp_path)
    assert "NEXT_STEP" in out and "continued bit for bit: True" in out, out


def test_virtual_rig_session(tmp_path):
    sip = os.environ.get("SIP_BIN")
    if not sip:
        pytest.skip("SIP_BIN not set (the test command sets it)")
    out = run(["bash", EXAMPLES / "shell" / "virtual_rig_session.sh"], tmp_path, SIP=sip, SIP_EXAMPLE_OUT=str(tmp_path))
    lines = [line for line in out.splitlines() if line.startswith("{")]
    assert len(lines) == 2 and all('"outcome":"completed"' in line for line in lines), out
    assert (tmp_path / "monitor.svg").exists() and (tmp_path / "deploy.csv").exists()


def test_octave_uses_the_matlab_export(tmp_path):
    octave = shutil.which("octave-cli")
    sip = os.environ.get("SIP_BIN")
    if not (octave and sip):
        if os.environ.get("SIP_REQUIRE_OCTAVE"):
            pytest.fail("SIP_REQUIRE_OCTAVE is set but octave-cli or SIP_BIN is missing")
        pytest.skip("GNU Octave is not installed")
    run([sys.executable, EXAMPLES / "python" / "train_and_evaluate.py"], tmp_path)
    subprocess.run([sip, "export", "--weights", "runs/python-example/policy.json", "--format", "matlab", "--out", "export"],
                   cwd=tmp_path, check=True, capture_output=True)
    out = run([octave, "--no-gui", "-p", str(tmp_path / "export"), str(EXAMPLES / "octave" / "use_export.m")], tmp_path)
    assert "largest |alpha| over 10 s" in out, out
