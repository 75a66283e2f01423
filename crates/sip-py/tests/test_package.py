"""The package itself: stubs checked against the built module, the README example, errors."""

import pathlib
import re
import subprocess
import sys

import sip_py
from sip_py import errors

ROOT = pathlib.Path(__file__).resolve().parents[3]


def test_stubs_match_the_native_module():
    res = subprocess.run(
        # the package and its native module (sip_py.sb3 needs stable-baselines3 to import)
        [sys.executable, "-m", "mypy.stubtest", "sip_py", "--allowlist", str(pathlib.Path(__file__).parent / "stubtest_allowlist.txt"), "--ignore-unused-allowlist"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_package_type_checks():
    pkg = pathlib.Path(sip_py.__file__).parent
    assert (pkg / "py.typed").exists() and (pkg / "_native.pyi").exists()
    res = subprocess.run(
        [sys.executable, "-m", "mypy", "--ignore-missing-imports", "-p", "sip_py"], capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_readme_and_manual_python_examples_run():
    for page in ("README.md", "docs/python.md"):
        blocks = re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.S)
        assert blocks, f"{page} has a python example"
        for code in blocks:
            exec(compile(code, page, "exec"), {})


def test_exception_tree():
    assert issubclass(errors.ConfigError, errors.SipError) and issubclass(errors.ConfigError, ValueError)
    assert issubclass(errors.WeightFileError, OSError)
    assert issubclass(errors.TrainingError, RuntimeError) and issubclass(errors.EpisodeOverError, errors.SipError)
    assert sip_py.__version__ == "0.1.0"


def test_a_misspelt_dynamics_keyword_is_a_type_error_for_mypy(tmp_path):
    src = tmp_path / "user.py"
    src.write_text(
        "import sip_py\n"
        "ok = sip_py.SipEnv(quantize=True, velocity_filter=50.0, randomize={'lp': (0.8, 1.2)})\n"
        "rig = sip_py.SipVectorEnv(8, **sip_py.rig_conditions())\n"
        "bad = sip_py.SipEnv(quantise=True)\n"
        "dip = sip_py.DipVectorEnv(4, quantize=True, sensor_noise=[0.0] * 6)\n"
        "bad_dip = sip_py.DipEnv(velocity_filtre=50.0)\n"
    )
    res = subprocess.run([sys.executable, "-m", "mypy", str(src)], capture_output=True, text=True, timeout=600)
    errors = [line for line in res.stdout.splitlines() if ": error:" in line]
    assert len(errors) == 2, res.stdout
    assert "user.py:4" in errors[0] and '"quantise"' in errors[0], res.stdout
    assert "user.py:6" in errors[1] and '"velocity_filtre"' in errors[1], res.stdout
