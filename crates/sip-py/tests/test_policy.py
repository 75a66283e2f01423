"""Policies and training from Python: the Rust inference and trainer, files, bad input."""

import json
import pathlib

import numpy as np
import pytest

import sip_py
from sip_py import ConfigError, Policy, SipEnv, WeightFileError


@pytest.fixture(scope="module")
def trained():
    return sip_py.train(seed=0)


def test_train_matches_the_rust_trainer(trained, sip_cli, tmp_path):
    assert trained["success"] and trained["trials"] > 0 and trained["gate"]["passed"]
    assert trained["algo"] == "ars", "the robust default"
    assert trained["history"]["length"].shape == (trained["trials"],)
    assert trained["history"]["length"].max() == 500
    res = sip_cli("train", "--seed", "0", "--out", str(tmp_path / "run"), "--eval-episodes", "1", "--eval-seconds", "1")
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["trials"] == trained["trials"]
    rust = Policy.load(tmp_path / "run" / "policy.json")
    obs = np.random.default_rng(0).uniform(-0.05, 0.05, size=(100, 4))
    assert np.array_equal(rust.mean_action(obs), trained["policy"].mean_action(obs))


def test_trained_policy_balances_the_python_env(trained):
    p = trained["policy"]
    env = SipEnv()
    obs, _ = env.reset(seed=123)
    for _ in range(500):
        obs, r, term, trunc, _ = env.step(np.array([p.mean_action(obs)]))
        assert not term
    assert trunc


def test_policy_round_trip_and_batched_inference(trained, tmp_path):
    p = trained["policy"]
    path = tmp_path / "p.json"
    p.save(path)
    q = Policy.load(path)
    assert q.to_json() == p.to_json()
    assert q.hidden == 64 and q.scaling["mean_scale"] == 10.0
    assert q.metadata["training"]["success"] is True
    obs = np.random.default_rng(1).normal(size=(50, 4)) * 0.05
    batch_m, batch_s = q.distribution(obs)
    for i in range(50):
        m, s = q.distribution(obs[i])
        assert isinstance(m, float) and m == batch_m[i] and s == batch_s[i]
    assert np.array_equal(q.mean_action(obs.astype(np.float32)), q.mean_action(obs.astype(np.float32).astype(np.float64)))
    assert q.mean_action([0.0, 0.0, 0.0, 0.0]) == q(np.zeros(4))
    assert Policy.from_json(q.to_json()).to_json() == q.to_json()


@pytest.mark.parametrize(
    "obs, exc",
    [
        (np.zeros(3), ValueError),
        (np.zeros((2, 5)), ValueError),
        (np.zeros((2, 2, 4)), ValueError),
        (np.array([0.0, np.nan, 0.0, 0.0]), ValueError),
        (np.full((3, 4), np.inf), ValueError),
        (np.array(["a", "b", "c", "d"]), TypeError),
        ("abcd", ValueError),
    ],
)
def test_bad_observations(trained, obs, exc):
    with pytest.raises(exc):
        trained["policy"].mean_action(obs)


def test_bad_weight_files(tmp_path):
    with pytest.raises(WeightFileError, match="nonexistent") as e:
        Policy.load(tmp_path / "nonexistent.json")
    assert isinstance(e.value, OSError)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(WeightFileError):
        Policy.load(bad)
    good = json.loads(sip_py.train(seed=0, max_trials=1)["policy"].to_json())
    good["layers"][0]["b"] = good["layers"][0]["b"][:3]
    bad.write_text(json.dumps(good))
    with pytest.raises(WeightFileError, match=r"layers\[0\]") as e:
        Policy.load(bad)
    assert str(e.value).count(str(bad)) == 1, "the file is named once"
    with pytest.raises(WeightFileError):
        sip_py.train(seed=0, max_trials=1)["policy"].save(tmp_path / "no" / "such" / "dir" / "p.json")


def test_train_settings_errors_name_the_setting():
    with pytest.raises(ConfigError, match="colour"):
        sip_py.train(colour="red")
    with pytest.raises(ConfigError, match="lr"):
        sip_py.train(lr=-1.0)
    with pytest.raises(ConfigError, match="gamma"):
        sip_py.train(gamma="high")
    with pytest.raises(ConfigError, match="preset"):
        sip_py.train(preset="fastest")
    with pytest.raises(ConfigError):
        sip_py.train(lr=float("nan"))


def test_train_preset_and_integrator_names():
    out = sip_py.train(preset="paper", seed=3, max_trials=5, integrator="rk4")
    assert out["config"]["mean_scale"] == 1.0 and out["config"]["integrator"] == "rk4"
    assert out["trials"] == 5 and not out["success"]
    assert sip_py.policy.default_train_settings()["algo"]["name"] == "ars"


def test_train_any_algorithm_under_any_conditions_from_keywords():
    out = sip_py.train(algo="ppo", preset="nominal", seed=1, gate={"episodes": 5}, max_trials=30_000)
    assert out["success"] and out["gate"]["passed"] and out["algo"] == "ppo"
    out = sip_py.train(preset="nominal", algo={"name": "vpg", "batch_episodes": 2}, randomize={"lp": [0.95, 1.05]}, max_trials=50)
    assert out["config"]["algo"]["batch_episodes"] == 2 and out["config"]["randomize"]["lp"] == [0.95, 1.05]
    # The earlier form: a table named after the run's algorithm.
    out = sip_py.train(preset="nominal", algo="vpg", vpg={"batch_episodes": 3}, max_trials=5)
    assert out["config"]["algo"] == {**out["config"]["algo"], "name": "vpg", "batch_episodes": 3}
    # A table merges key by key: the robust preset's other ranges stay beside the one given.
    out = sip_py.train(algo="vpg", randomize={"lp": [0.95, 1.05]}, max_trials=3)
    assert out["config"]["randomize"]["lp"] == [0.95, 1.05] and out["config"]["randomize"]["m"] == [0.7, 1.3]
    with pytest.raises(ConfigError, match="algo.clip"):
        sip_py.train(algo={"name": "ppo", "clip": 2.0})
    with pytest.raises(ConfigError, match="algo.clip.*not a setting of vpg"):
        sip_py.train(preset="nominal", algo={"clip": 0.1})
    with pytest.raises(ConfigError, match="belongs to algo ppo"):
        sip_py.train(ppo={"epochs": 3})


def test_observations_beyond_f32_are_refused(trained):
    p = trained["policy"]
    with pytest.raises(ValueError, match="f32"):
        p.mean_action([0.0, 1e308, 0.0, 0.0])
    with pytest.raises(ValueError, match="f32"):
        p.distribution(np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1e39, 0.0]]))


def test_train_the_swing_up_returns_a_full_angle_policy_that_the_swing_up_env_runs():
    # A short run (it stops at its episode cap): the shape of the result, not the learning
    # (the Rust tests check that the default run learns, on held-out starts).
    out = sip_py.train(
        preset="swingup",
        seed=2,
        max_trials=8,
        ppo={"n_envs": 4, "rollout_steps": 200, "minibatches": 4},
        gate={"episodes": 2},
    )
    assert out["task"] == "swingup" and not out["success"] and out["outcome"] == "trial_cap"
    assert out["trials"] == 8 and len(out["history"]["return"]) == 8
    pol = out["policy"]
    assert pol.version == 2 and pol.widths == [5, 64, 64, 2] and pol.task == "swingup"
    env = sip_py.SipEnv(task="swingup")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action, _ = pol.predict(obs)
        obs, *_ = env.step(action)
    with pytest.raises(ConfigError, match="trained by ppo"):
        sip_py.train(task="swingup", algo="vpg")
    with pytest.raises(ConfigError, match="swingup.hidden"):
        sip_py.train(preset="swingup", swingup={"hidden": [0]})


def test_train_takes_the_swing_up_and_plant_files_as_the_cli_does(tmp_path):
    # Issue 26.12: `task="swingup"` alone takes the swing-up's preset (as `train --task
    # swingup` does; no complaint about an `algo` the user never set) ...
    out = sip_py.train(
        task="swingup", seed=2, max_trials=4, ppo={"n_envs": 4, "rollout_steps": 200, "minibatches": 4}, gate={"episodes": 2}
    )
    assert out["algo"] == "ppo" and out["task"] == "swingup"
    # ... and a balance setting is refused, as the CLI refuses `--hidden` for the swing-up.
    with pytest.raises(ConfigError, match="not a swing-up setting"):
        sip_py.train(preset="swingup", hidden=32)
    # Issue 27.4: a rig's plant file, as `train --plant`.
    plant = tmp_path / "plant.toml"
    plant.write_text('format = "sip-plant"\nversion = 1\n[params]\nlp = 0.1778\nmp = 0.127\nfc = 0.5\n')
    out = sip_py.train(plant=str(plant), max_trials=20)
    assert out["config"]["params"]["lp"] == 0.1778 and out["config"]["params"]["fc"] == 0.5
    with pytest.raises(ConfigError, match="plant"):
        sip_py.train(plant=str(tmp_path / "missing.toml"))


def test_the_learned_swing_up_policy_swings_up_the_gymnasium_environment():
    # The repository's fixture is `train --task swingup --seed 0`'s policy.json.
    import gymnasium as gym

    root = pathlib.Path(__file__).resolve().parents[3]
    pol = sip_py.Policy.load(root / "tests" / "fixtures" / "policy_swingup.json")
    assert pol.version == 2 and pol.task == "swingup"
    env = gym.make("sip_py/QuanserSIPSwingUp-v0")
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        assert abs(abs(obs[1]) - np.pi) < 0.1, "starts near hanging"
        angles, xs = [], []
        for _ in range(750):
            action, _ = pol.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            angles.append(obs[1])
            xs.append(obs[0])
            assert not terminated
            if truncated:
                break
        wrapped = (np.asarray(angles[-150:]) + np.pi) % (2 * np.pi) - np.pi
        assert np.max(np.abs(wrapped)) < np.radians(10), seed
        assert np.max(np.abs(xs)) < 0.35
