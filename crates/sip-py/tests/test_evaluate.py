"""`Policy.evaluate`: the held-out scenarios of `sip eval` from Python."""

import json
import pathlib

import numpy as np
import pytest

import sip_py
from sip_py import ConfigError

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
