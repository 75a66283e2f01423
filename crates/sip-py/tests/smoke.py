"""The installed wheel's smoke test (run by the test command in a fresh virtual environment with
no Rust toolchain on PATH): the package imports, an environment steps, a policy trains and
pickles, the native vector env runs, the controllers answer."""

import pickle

import gymnasium as gym
import numpy as np

import sip_py

env = gym.make("sip_py/QuanserSIP-v0")
obs, _ = env.reset(seed=0)
lqr = sip_py.Controller("lqr")
for _ in range(500):
    obs, _, terminated, truncated, _ = env.step(np.array([lqr(obs)]))
    assert not terminated
result = sip_py.train(preset="nominal", seed=0)
assert result["success"], result["trials"]
policy = pickle.loads(pickle.dumps(result["policy"]))
envs = sip_py.SipVectorEnv(64)
envs.reset(seed=0)
envs.step(np.zeros((64, 1)))
print(f"sip_py {sip_py.__version__}: smoke test passed ({result['trials']} trials)")
