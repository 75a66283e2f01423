"""Steps per second of `sip_py.sb3.SipVecEnv` (the native batch behind SB3's VecEnv API) against
SB3's `DummyVecEnv` of `SipEnv`s, measured in one run with random actions.

    python benches/sb3_vecenv.py            # needs stable-baselines3 and sip_py installed
"""

import time

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from sip_py import SipEnv
from sip_py.sb3 import SipVecEnv


def rate(env, n, seconds=2.0):
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (n, 1)).astype(np.float32) for _ in range(64)]
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(actions[steps % 64])
        steps += 1
    return steps * n / (time.perf_counter() - t0)


if __name__ == "__main__":
    print("| n_envs | SipVecEnv (steps/s) | DummyVecEnv of SipEnv (steps/s) | ratio |")
    print("|---:|---:|---:|---:|")
    for n in (1, 8, 64, 256):
        fast = rate(SipVecEnv(n), n)
        slow = rate(DummyVecEnv([lambda: SipEnv(normalized_actions=True, dtype=np.float32) for _ in range(n)]), n)
        print(f"| {n} | {fast:,.0f} | {slow:,.0f} | {fast / slow:.1f}x |")
