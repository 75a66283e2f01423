"""Stable-Baselines3's PPO on the native batch, then to the rig: the trained policy converted to
a sip weight file (version 2), checked against SB3's own actions, judged on sip eval's held-out
scenarios (`Policy.evaluate`, then `sip eval` beside the LQR) and exported for firmware.

    pip install stable-baselines3           # brings PyTorch
    python examples/python/sb3_to_rig.py    # `sip` on the PATH (cargo install --path .)

SIP_EXAMPLE_QUICK=1 trains fewer steps. Writes sb3_policy.json and export/ into
$SIP_EXAMPLE_OUT (default: the current directory).
"""

import os
import subprocess

import numpy as np
from stable_baselines3 import PPO

import sip_py
from sip_py.sb3 import SipVecEnv

out = os.environ.get("SIP_EXAMPLE_OUT", ".")
sip = os.environ.get("SIP", "sip")
steps = 30_000 if os.environ.get("SIP_EXAMPLE_QUICK") else 100_000

model = PPO("MlpPolicy", SipVecEnv(4), seed=0, verbose=0)   # SB3's defaults: 2 x 64 tanh
model.learn(steps)

policy = sip_py.Policy.from_sb3(model)
obs = np.random.default_rng(0).normal(0, 0.05, (100, 4)).astype(np.float32)
sb3, _ = model.predict(obs, deterministic=True)
ours = np.clip(policy.mean_action(obs.astype(np.float64)) / 10.0, -1, 1)
print(f"converted: widths {policy.widths}; largest difference from SB3's actions {np.abs(ours - sb3.ravel()).max():.1e}")
report = policy.evaluate(scenarios=["nominal", "rig"], episodes=10)   # sip eval's scenarios, in Python
print("held out:", {r["scenario"]: r["survival_rate"] for r in report["scenarios"]}, report["verdict"])
path = os.path.join(out, "sb3_policy.json")
policy.save(path)
subprocess.run([sip, "eval", "--weights", path, "--controller", "lqr", "--scenario", "nominal", "--scenario", "rig",
                "--episodes", "10"], check=True)
subprocess.run([sip, "export", "--weights", path, "--format", "all", "--out", os.path.join(out, "export")], check=True)
