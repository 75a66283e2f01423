"""`Policy.evaluate` and `Controller.evaluate`: the held-out scenarios of `sip eval` from Python."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import sip_py
from sip_py import ConfigError, Controller

FIXTURES = pathlib.Path(__file__).resolve().parents[3] / "tests" / "fixtures"
KEYS = {"controller", "plant", "gain", "task", "seed", "episodes", "settings", "scenarios", "complete",
        "wall_seconds", "verdict"}


def zeroed(pol: sip_py.Policy) -> sip_py.Policy:
    """The same network with its output layer zeroed: a mean action of 0 V everywhere."""
    w = json.loads(pol.to_json())
    last = w["layers"][-1]
    last["W"] = np.zeros_like(np.asarray(last["W"])).tolist()
    last["b"] = np.zeros_like(np.asarray(last["b"])).tolist()
    return sip_py.Policy.from_json(json.dumps(w))


def test_the_swing_up_fixture_gives_the_figures_sip_eval_prints():
    # `sip eval --task swingup --weights tests/fixtures/policy_swingup.json` (20 episodes, seed
    # 0) prints nominal 100 % (2.80 / 2.92 s to upright) and plants 95 %: the same evaluation.
    pol = sip_py.Policy.load(FIXTURES / "policy_swingup.json")
    r = pol.evaluate(scenarios=["nominal", "plants"])
    assert set(r) == KEYS
    assert (r["plant"], r["task"], r["episodes"], r["seed"], r["complete"]) == ("single", "swingup", 20, 0, True)
    nominal, plants = r["scenarios"]
    assert (nominal["scenario"], nominal["swingup"]["succeeded"], plants["swingup"]["succeeded"]) == ("nominal", 20, 19)
    assert nominal["swingup"]["median_time_to_upright_s"] == pytest.approx(2.80)
    assert nominal["swingup"]["max_time_to_upright_s"] == pytest.approx(2.92)
    assert r["verdict"].startswith("verdict: meets the swing-up target")
    # Without its output layer the same scenarios swing nothing up: the count can fail.
    z = zeroed(pol).evaluate(scenarios=["nominal"])
    assert z["scenarios"][0]["swingup"]["succeeded"] == 0


def test_every_scenario_of_the_task_runs_by_default_and_the_report_is_deterministic():
    pol = sip_py.Policy.load(FIXTURES / "policy_swingup.json")
    a = pol.evaluate(episodes=3, seed=7)
    b = pol.evaluate(episodes=3, seed=7)
    assert [s["scenario"] for s in a["scenarios"]] == ["nominal", "noise", "delay", "plants", "play"]
    a.pop("wall_seconds"), b.pop("wall_seconds")
    assert a == b
    assert a["settings"]["seed"] == 7 and all(s["episodes"] == 3 for s in a["scenarios"])


def test_a_double_pendulum_policy_runs_the_double_pendulums_scenarios_on_the_plant_given():
    pol = sip_py.Policy.load(FIXTURES / "policy_dip_swingup_learned.json")
    r = pol.evaluate(scenarios=["nominal"])
    assert (r["plant"], r["task"], r["verdict"]) == ("double", "swingup", None)
    up = r["scenarios"][0]["swingup"]["success_rate"]
    assert up >= 0.9, up  # docs/double.md: 97-98 % of 200 starts
    # Dry friction on its three bearings, by name: another plant, other figures.
    f = pol.evaluate(scenarios=["nominal"], params={"fc": 0.6, "tc2": 0.001})
    assert f["scenarios"][0]["rms_volts"] != r["scenarios"][0]["rms_volts"]
    assert [s["scenario"] for s in pol.evaluate(episodes=1)["scenarios"]] == [
        "nominal", "tap", "noise", "delay", "play", "mismatch", "plants", "sensing", "rig"]


def test_bad_settings_are_refused_by_name():
    swing = sip_py.Policy.load(FIXTURES / "policy_swingup.json")
    double = sip_py.Policy.load(FIXTURES / "policy_dip_swingup_learned.json")
    with pytest.raises(ConfigError, match="long is not a scenario of the double pendulum's swing-up"):
        double.evaluate(scenarios=["long"])
    with pytest.raises(ConfigError, match="nosuch is not a scenario of the single pendulum's swing-up"):
        swing.evaluate(scenarios=["nosuch"])
    with pytest.raises(ConfigError, match="trained for the swing-up"):
        swing.evaluate(task="balance")
    with pytest.raises(ConfigError, match="balance or swingup"):
        swing.evaluate(task="hover")
    with pytest.raises(ConfigError, match="episodes"):
        swing.evaluate(episodes=0)
    with pytest.raises(ConfigError, match="unknown parameter `lp2`"):
        swing.evaluate(params={"lp2": 1.0})
    with pytest.raises(ConfigError, match="`m2`"):
        swing.evaluate(params={"m2": 0.1})
    with pytest.raises(ConfigError, match="tc2"):
        double.evaluate(params={"tc2": -1.0})
    with pytest.raises(ConfigError, match="finite"):
        swing.evaluate(tap=float("nan"))


def sip_eval(*args):
    """`sip eval ... --json -`'s report (the `SIP_BIN` the test command builds), wall time aside."""
    sip = os.environ.get("SIP_BIN")
    if not sip:
        pytest.skip("SIP_BIN not set (the test command sets it)")
    out = subprocess.run([sip, "eval", *args, "--json", "-"], capture_output=True, text=True, check=True).stdout
    doc = json.loads(out[out.index("{"):])
    doc.pop("wall_seconds")
    return doc


@pytest.mark.parametrize(
    "make, flags",
    [
        (lambda: Controller("lqr"), ["--controller", "lqr"]),
        (lambda: Controller("pid"), ["--controller", "pid"]),
        (lambda: Controller("sdre"), ["--controller", "sdre"]),
        (lambda: Controller("lqr", q=(10, 40, 0, 0), r=1e-3), ["--controller", "lqr", "--q", "10,40,0,0", "--r", "1e-3"]),
        (lambda: Controller("swingup"), ["--controller", "swingup", "--task", "swingup"]),
        (lambda: Controller("lqr", pendulum="double"), ["--double", "--controller", "lqr"]),
    ],
)
def test_a_controllers_evaluation_is_sip_evals(make, flags):
    # The same episodes, figures, label and verdict (or, for the double pendulum's LQR, gain)
    # as `sip eval --controller NAME --json`.
    r = make().evaluate(episodes=4, seed=3)
    r.pop("wall_seconds")
    assert r == sip_eval(*flags, "--episodes", "4", "--seed", "3")


def test_a_controller_is_evaluated_on_its_design_plant_or_the_plant_given(tmp_path):
    plant = tmp_path / "plant.toml"
    plant.write_text('format = "sip-plant"\nversion = 1\n[params]\nlp = 0.36\nfc = 0.4\n')
    on_its_plant = Controller("lqr", params={"lp": 0.36, "fc": 0.4}).evaluate(scenarios=["nominal", "rig"], episodes=4)
    on_its_plant.pop("wall_seconds")
    assert on_its_plant == sip_eval("--controller", "lqr", "--plant", str(plant), "--scenario", "nominal",
                                    "--scenario", "rig", "--episodes", "4")
    # Designed for the paper's plant, run on the file's: `--design-plant` of the paper's plant.
    paper = tmp_path / "paper.toml"
    paper.write_text('format = "sip-plant"\nversion = 1\n[params]\n')
    mismatch = Controller("lqr").evaluate(scenarios=["nominal", "rig"], episodes=4, params={"lp": 0.36, "fc": 0.4})
    mismatch.pop("wall_seconds")
    assert mismatch == sip_eval("--controller", "lqr", "--plant", str(plant), "--design-plant", str(paper),
                                "--scenario", "nominal", "--scenario", "rig", "--episodes", "4")
    assert mismatch["scenarios"] != on_its_plant["scenarios"]


def test_a_controllers_evaluation_judges_it_and_leaves_the_object_as_it_was():
    lqr = Controller("lqr").evaluate(scenarios=["nominal", "tap"], episodes=5)
    assert [s["survival_rate"] for s in lqr["scenarios"]] == [1.0, 1.0]
    assert lqr["verdict"].startswith("verdict: ") and lqr["controller"] == "lqr"
    # The swing-up's scenarios from hanging: the energy law swings up, the LQR cannot.
    up = Controller("swingup").evaluate(scenarios=["nominal"], episodes=5)
    assert up["task"] == "swingup" and up["scenarios"][0]["swingup"]["succeeded"] == 5
    down = Controller("lqr").evaluate(task="swingup", scenarios=["nominal"], episodes=5)
    assert down["scenarios"][0]["swingup"]["succeeded"] == 0
    # The PID integrates: an evaluation between two calls does not move its state.
    a, b = Controller("pid"), Controller("pid")
    obs = [0.01, 0.02, 0.0, 0.0]
    a(obs), b(obs)
    a.evaluate(scenarios=["nominal"], episodes=2)
    assert a(obs) == b(obs)
    dip = Controller("lqr", pendulum="double", params={"tc2": 0.001}).evaluate(scenarios=["nominal"], episodes=3)
    assert dip["plant"] == "double" and len(dip["gain"]) == 6
    assert dip["gain"] == Controller("lqr", pendulum="double", params={"tc2": 0.001}).gain.tolist()


def test_bad_controller_settings_are_refused_by_name():
    with pytest.raises(ConfigError, match="'lqr'.*single-pendulum designs"):
        Controller("pid", pendulum="double")
    with pytest.raises(ConfigError, match="pendulum must be 'single' or 'double'"):
        Controller("lqr", pendulum="triple")
    with pytest.raises(ConfigError, match="q must have 6 entries"):
        Controller("lqr", pendulum="double", q=(1, 1, 0, 0))
    with pytest.raises(ConfigError, match="unknown parameter `m2`"):
        Controller("lqr", params={"m2": 0.1})
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        Controller("lqr", pendulum="double")([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="LQR is a balance design"):
        Controller("lqr", pendulum="double").evaluate(task="swingup")
    lqr = Controller("lqr")
    with pytest.raises(ConfigError, match="region is not a scenario of the single pendulum's swing-up"):
        lqr.evaluate(task="swingup", scenarios=["region"])
    with pytest.raises(ConfigError, match="hover is not a scenario of the single pendulum's balance"):
        lqr.evaluate(scenarios=["hover"])
    with pytest.raises(ConfigError, match="unknown parameter `lp2`"):
        lqr.evaluate(params={"lp2": 1.0})
    with pytest.raises(ConfigError, match="episodes"):
        lqr.evaluate(episodes=0)
