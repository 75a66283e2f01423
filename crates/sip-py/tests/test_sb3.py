"""`sip_py.sb3.SipVecEnv` and `DipVecEnv` against Stable-Baselines3 itself: the same transitions
as SB3's `DummyVecEnv` of `SipEnv`s (`DipEnv`s), bit for bit, and PPO learning on them. The test
command installs SB3 (it brings PyTorch) and sets `SIP_REQUIRE_SB3=1`, which makes its absence a
failure; elsewhere these tests skip without it. Without it, the import explains itself."""

import os
import subprocess
import sys

import numpy as np
import pytest


def _need_sb3():
    if os.environ.get("SIP_REQUIRE_SB3"):
        __import__("stable_baselines3")
    else:
        pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (it brings PyTorch)")


def test_without_sb3_the_import_says_how_to_install_it():
    r = subprocess.run([sys.executable, "-c", "import sys; sys.modules['stable_baselines3'] = None; import sip_py.sb3"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "pip install stable-baselines3" in r.stderr, r.stderr


def _same_transitions(fast, ref, *, seed, rng, steps=300):
    """Step `fast` and `ref` (SB3's DummyVecEnv) with the same random actions: the same
    observations, rewards, dones and infos, byte for byte, over episodes that ended both by a
    fall and by the time limit."""
    n = fast.num_envs
    fast.seed(seed)
    ref.seed(seed)
    assert fast.reset().tobytes() == ref.reset().tobytes()
    assert [set(d) for d in fast.reset_infos] == [set(d) for d in ref.reset_infos]
    rng = np.random.default_rng(rng)
    falls = limits = 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        o1, r1, d1, i1 = fast.step(a)
        o2, r2, d2, i2 = ref.step(a)
        assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes() and (d1 == d2).all()
        for x, y, d in zip(i1, i2, d2):
            assert set(x) == set(y), (x, y)
            for k in y:
                assert np.array_equal(x[k], y[k]), k
            if d:
                limits += bool(y["TimeLimit.truncated"])
                falls += not y["TimeLimit.truncated"]
    assert falls > 5 and limits > 0, (falls, limits)


@pytest.mark.parametrize("kw", [{"max_steps": 12}, {"max_steps": 20, "quantize": True, "velocity_filter": 50.0}])
def test_sipvecenv_equals_dummyvecenv_of_sipenvs(kw):
    _need_sb3()
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sip_py import SipEnv
    from sip_py.sb3 import SipVecEnv

    n = 5
    fast = SipVecEnv(n, **kw)
    ref = DummyVecEnv([lambda: SipEnv(normalized_actions=True, dtype=np.float32, **kw) for _ in range(n)])
    check_env(SipEnv(normalized_actions=True, dtype=np.float32), warn=True)
    assert fast.observation_space == ref.observation_space and fast.action_space == ref.action_space
    _same_transitions(fast, ref, seed=7, rng=0)


def test_ppo_learns_to_balance_on_the_native_batch(tmp_path):
    _need_sb3()
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    import sip_py
    from sip_py import SipEnv
    from sip_py.sb3 import SipVecEnv

    # SB3's defaults (n_steps 2048, batch 64, 10 epochs) on 4 native sub-environments.
    model = PPO("MlpPolicy", SipVecEnv(4), seed=0, verbose=0)
    model.learn(100_000)
    # Held out: fresh seeds, a single env, the deterministic policy.
    env = SipEnv(normalized_actions=True, dtype=np.float32)
    env.reset(seed=10_000)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=10, deterministic=True)
    assert mean == 500, mean
    # The trained SB3 policy as a sip weight file (version 2): SB3's deterministic action,
    # and it reaches `sip eval` (which the rig's `sip deploy` shares).
    p = sip_py.Policy.from_sb3(model)
    obs = np.random.default_rng(1).normal(0, 0.05, (256, 4)).astype(np.float32)
    sb3_actions, _ = model.predict(obs, deterministic=True)
    ours = np.clip(p.mean_action(obs.astype(np.float64)) / 10.0, -1, 1)
    assert np.allclose(ours, sb3_actions.reshape(-1), atol=1e-4), np.abs(ours - sb3_actions.reshape(-1)).max()
    sip = os.environ.get("SIP_BIN")
    if sip:
        path = str(tmp_path / "sb3_policy.json")
        p.save(path)
        r = subprocess.run([sip, "eval", "--weights", path, "--scenario", "nominal", "--episodes", "10"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0 and "| nominal | 10 | 100 %" in r.stdout, r.stdout + r.stderr
        # The same judgement from Python: `Policy.evaluate` runs sip eval's episodes.
        import json
        r = subprocess.run([sip, "eval", "--weights", path, "--scenario", "nominal", "--scenario", "rig",
                            "--episodes", "10", "--json", "-"], capture_output=True, text=True, timeout=300)
        cli = json.loads(r.stdout[r.stdout.index("{"):])
        ours = p.evaluate(scenarios=["nominal", "rig"], episodes=10)
        assert len(cli["scenarios"]) == len(ours["scenarios"]) == 2
        for a, b in zip(cli["scenarios"], ours["scenarios"]):
            assert (a["scenario"], a["survived"], a["rms_volts"]) == (b["scenario"], b["survived"], b["rms_volts"])


def test_the_sb3_example_runs(tmp_path):
    _need_sb3()
    sip = os.environ.get("SIP_BIN")
    if not sip:
        pytest.skip("SIP_BIN not set")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    env = dict(os.environ, SIP_EXAMPLE_QUICK="1", SIP_EXAMPLE_OUT=str(tmp_path), SIP=sip)
    r = subprocess.run([sys.executable, os.path.join(root, "examples", "python", "sb3_to_rig.py")],
                       capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "held out: {'nominal'" in r.stdout, r.stdout
    assert "widths [4, 64, 64, 2]" in r.stdout and "| controller | nominal: success / RMS x (mm) / RMS V / saturated | rig: success" in r.stdout, r.stdout
    assert (tmp_path / "export" / "sip_policy.onnx").exists()


@pytest.mark.parametrize("kw", [{"max_steps": 12}, {"max_steps": 20, "quantize": True, "velocity_filter": 50.0,
                                        "sensor_noise": [1e-4, 1e-3, 1e-3, 0.0, 0.0, 0.0]}])
def test_dipvecenv_equals_dummyvecenv_of_dipenvs(kw):
    _need_sb3()
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sip_py import DipEnv
    from sip_py.sb3 import DipVecEnv

    n = 5
    fast = DipVecEnv(n, **kw)
    ref = DummyVecEnv([lambda: DipEnv(normalized_actions=True, dtype=np.float32, **kw) for _ in range(n)])
    assert fast.observation_space == ref.observation_space and fast.action_space == ref.action_space
    assert fast.sensing == ("sensor_noise" in kw)
    _same_transitions(fast, ref, seed=11, rng=3)
    assert fast.get_attr("render_mode") == [None] * n and fast.get_images() == [None] * n


def test_the_double_pendulum_passes_sb3s_checker_and_trains_with_ppo():
    _need_sb3()
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env

    from sip_py import DipEnv
    from sip_py.sb3 import DipVecEnv

    check_env(DipEnv(normalized_actions=True, dtype=np.float32), warn=True)
    vec = DipVecEnv(2, max_steps=200)
    model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    obs = vec.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2, 1) and np.all(np.abs(action) <= 1.0)
