"""The classical controllers from Python: the LQR's gain is `sip lqr`'s, each balances (or swings
up) the plant it was designed for in `SipEnv`, and bad settings are named."""

import json
import os
import subprocess

import numpy as np
import pytest

import sip_py
from sip_py import ConfigError, Controller, SipEnv


def run(ctrl, env, seed, steps):
    obs, _ = env.reset(seed=seed)
    ctrl.reset()
    worst, n = 0.0, 0
    for n in range(1, steps + 1):
        obs, _, term, trunc, _ = env.step(np.array([ctrl(obs)]))
        worst = max(worst, abs(env.state[1]))
        if term or trunc:
            break
    return n, term, worst


def test_the_lqr_gain_is_sip_lqrs():
    sip = os.environ.get("SIP_BIN")
    if not sip:
        pytest.skip("SIP_BIN not set")
    out = subprocess.run([sip, "lqr", "--discrete", "--dt", "0.02"], capture_output=True, text=True, check=True)
    k = json.loads(out.stdout.strip().splitlines()[-1])["K"]
    assert Controller("lqr").gain.tolist() == k


@pytest.mark.parametrize("name", ["lqr", "pid", "sdre"])
def test_each_balancing_controller_balances_10_s_on_held_out_starts(name):
    env = SipEnv(max_steps=500)
    c = Controller(name)
    for seed in range(100, 105):
        n, term, worst = run(c, env, seed, 500)
        assert (n, term) == (500, False) and worst < 0.1, (name, seed, worst)


def test_the_swing_up_brings_the_pendulum_up_from_hanging():
    env = SipEnv(task="swingup")
    c = Controller("swingup")
    obs, _ = env.reset(seed=3)
    upright = 0
    for _ in range(750):
        obs, _, term, trunc, _ = env.step(np.array([c(obs)]))
        assert not term
        upright = upright + 1 if np.cos(env.state[1]) > np.cos(np.radians(10)) else 0
    assert upright >= 150, "within 10 deg of upright for the last 3 s"


def test_custom_weights_change_the_gain_and_bad_settings_are_named():
    a, b = Controller("lqr").gain, Controller("lqr", q=(10, 40, 0, 0), r=1e-3).gain
    assert not np.allclose(a, b)
    assert np.array_equal(Controller("lqr", params={"lp": 0.3}).gain, Controller("lqr", params={"lp": 0.3}).gain)
    for kw, needle in [({"name": "mpc"}, "controller"), ({"name": "lqr", "r": 0.0}, "r must"),
                       ({"name": "lqr", "dt": -1.0}, "dt"), ({"name": "lqr", "q": (1, 2, 3)}, "q must"),
                       ({"name": "lqr", "params": {"lp": -1.0}}, "lp")]:
        with pytest.raises(ConfigError, match=needle):
            Controller(kw.pop("name"), **kw)
    with pytest.raises(ValueError):
        Controller("lqr")([0.0, np.nan, 0.0, 0.0])
    assert Controller("pid").gain is None and repr(Controller("sdre")) == "Controller('sdre')"


def test_policy_sample_and_predict():
    p = sip_py.train(preset="nominal", seed=0, max_trials=3)["policy"]
    obs = np.array([0.01, 0.02, 0.0, 0.0])
    a, state = p.predict(obs)
    assert a.shape == (1,) and state is None and a[0] == p.mean_action(obs)
    batch = np.tile(obs, (5, 1))
    assert p.predict(batch)[0].shape == (5, 1)
    draws = np.array([p.sample(obs, np.random.default_rng(i)) for i in range(400)])
    mean, std = p.distribution(obs)
    assert abs(draws.mean() - mean) < 4 * std / np.sqrt(400) and 0.8 * std < draws.std() < 1.2 * std
    assert p.sample(batch, np.random.default_rng(0)).shape == (5,)


def test_make_max_episode_steps_lengthens_episodes_as_for_cartpole():
    import gymnasium as gym

    env = gym.make("sip_py/QuanserSIP-v0", max_episode_steps=800)
    lqr = Controller("lqr")
    obs, _ = env.reset(seed=0)
    for n in range(1, 1000):
        obs, _, term, trunc, _ = env.step(np.array([lqr(obs)]))
        if term or trunc:
            break
    assert (n, trunc) == (800, True)
    assert gym.make("sip_py/QuanserSIP-v0").spec.max_episode_steps == 500


def test_the_double_pendulums_lqr_balances_dip_env_and_its_gain_is_dip_lqrs():
    from sip_py import DipEnv, _native

    # The defaults the docs state (Quanser's for the single pendulum, sip's for the double).
    assert (sip_py.control.QUANSER_Q, sip_py.control.QUANSER_R) == ((0.75, 4.0, 0.0, 0.0), 3e-4)
    assert (sip_py.control.DIP_Q, sip_py.control.DIP_R) == ((10.0, 100.0, 100.0, 1.0, 1.0, 1.0), 0.1)
    c = Controller("lqr", pendulum="double")
    assert c.pendulum == "double" and c.gain.shape == (6,)
    np.testing.assert_array_equal(c.gain, _native.dip_lqr(list(sip_py.control.DIP_Q), sip_py.control.DIP_R, 0.02))
    env = DipEnv()
    for seed in range(100, 105):
        obs, _ = env.reset(seed=seed)
        for n in range(500):
            obs, _, term, trunc, _ = env.step(np.array([c(obs)]))
            assert not term, (seed, n)
            if trunc:
                break
    # A design for a heavier upper link is another gain.
    assert not np.allclose(Controller("lqr", pendulum="double", params={"m2": 0.2}).gain, c.gain)
