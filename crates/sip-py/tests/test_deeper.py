"""Weight file version 2 from Python: a deeper network loads, infers as an independent numpy
forward pass, pickles, and reaches `sip eval`; `Policy.from_sb3` converts an SB3-shaped
MlpPolicy (here a torch-free stand-in with SB3's attribute names; `test_sb3.py` does it with
SB3 itself)."""

import json
import os
import subprocess
import types

import numpy as np
import pytest

import sip_py


class Linear:
    def __init__(self, w, b):
        self.weight, self.bias = np.asarray(w), np.asarray(b)


class Tanh:
    pass


class ReLU:
    pass


class FlattenExtractor:
    pass


def fake_sb3(rng, widths=(64, 64), act=Tanh, high=1.0):
    sizes = (4,) + tuple(widths)
    net = []
    for a, b in zip(sizes, sizes[1:]):
        net += [Linear(rng.normal(0, 0.5, (b, a)), rng.normal(0, 0.1, b)), act()]
    pol = types.SimpleNamespace(
        features_extractor=FlattenExtractor(),
        mlp_extractor=types.SimpleNamespace(policy_net=net),
        action_net=Linear(rng.normal(0, 0.5, (1, sizes[-1])), rng.normal(0, 0.1, 1)),
        log_std=np.array([-0.5]),
        action_space=types.SimpleNamespace(high=np.array([high])),
    )
    return types.SimpleNamespace(policy=pol)


def forward(model, obs):
    h = np.asarray(obs, dtype=np.float64)
    for m in model.policy.mlp_extractor.policy_net:
        if isinstance(m, Linear):
            h = m.weight @ h + m.bias
        else:
            h = np.tanh(h) if isinstance(m, Tanh) else np.maximum(h, 0.0)
    return float((model.policy.action_net.weight @ h + model.policy.action_net.bias)[0])


@pytest.mark.parametrize("act,high", [(Tanh, 1.0), (ReLU, 10.0)])
def test_from_sb3_gives_sb3s_deterministic_action_in_volts(act, high):
    rng = np.random.default_rng(0)
    model = fake_sb3(rng, act=act, high=high)
    p = sip_py.Policy.from_sb3(model)
    assert (p.version, p.widths) == (2, [4, 64, 64, 2])
    obs = rng.normal(0, 0.2, (64, 4))
    expect = np.array([forward(model, o) * 10.0 / high for o in obs])
    got = p.mean_action(obs)
    assert np.allclose(got, expect, rtol=1e-4, atol=1e-4), np.abs(got - expect).max()
    _, std = p.distribution(obs[0])
    assert abs(std - np.exp(-0.5) * 10.0 / high) < 1e-4, "SB3's log_std becomes the std"
    q = __import__("pickle").loads(__import__("pickle").dumps(p))
    assert np.array_equal(q.mean_action(obs), got)


def test_from_sb3_refuses_what_it_cannot_carry():
    rng = np.random.default_rng(1)
    m = fake_sb3(rng)
    m.policy.features_extractor = object()
    with pytest.raises(sip_py.ConfigError, match="FlattenExtractor"):
        sip_py.Policy.from_sb3(m)
    m = fake_sb3(rng)
    m.policy.mlp_extractor.policy_net.insert(1, object())
    with pytest.raises(sip_py.ConfigError, match="unsupported layer"):
        sip_py.Policy.from_sb3(m)
    m = fake_sb3(rng)
    m.policy.action_net = Linear(np.zeros((2, 64)), np.zeros(2))
    with pytest.raises(sip_py.ConfigError, match="one voltage"):
        sip_py.Policy.from_sb3(m)


def test_a_deeper_policy_reaches_sip_eval_and_a_bad_one_is_named(tmp_path):
    sip = os.environ.get("SIP_BIN")
    if not sip:
        pytest.skip("SIP_BIN not set (the test command sets it)")
    # A deeper network that balances: LQR's gain as a linear "network" (identity layers).
    k = sip_py.Controller("lqr").gain
    doc = {"format": "sip-policy", "version": 2, "inputs": "state",
           "layers": [{"W": [(-k).tolist(), [0.0, 0.0, 0.0, 0.0]], "b": [0.0, 0.0], "activation": "identity"}],
           "obs_scale": [1, 1, 1, 1], "mean_scale": 1.0, "std_scale": 1.0, "std_floor": 0.001}
    path = tmp_path / "deep.json"
    path.write_text(json.dumps(doc))
    p = sip_py.Policy.load(path)
    s = np.array([0.01, 0.03, -0.1, 0.2])
    assert abs(p.mean_action(s) - sip_py.Controller("lqr")(s)) < 1e-4
    r = subprocess.run([sip, "eval", "--weights", str(path), "--scenario", "nominal", "--episodes", "5"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "| nominal | 5 | 100 %" in r.stdout, r.stdout + r.stderr
    # Every exporter takes it (each format is checked against the inference in test_export.py
    # and tests/export.rs).
    r = subprocess.run([sip, "export", "--weights", str(path), "--format", "all", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert r.returncode == 0 and (tmp_path / "x" / "W1.csv").exists() and (tmp_path / "x" / "layers.csv").exists(), r.stderr
    doc["layers"][0]["activation"] = "swish"
    path.write_text(json.dumps(doc))
    with pytest.raises(sip_py.WeightFileError, match=r"layers\[0\].activation"):
        sip_py.Policy.load(path)
    r = subprocess.run([sip, "eval", "--weights", str(path), "--scenario", "nominal"], capture_output=True, text=True)
    assert r.returncode == 2 and "layers[0].activation" in r.stderr, r.stderr
