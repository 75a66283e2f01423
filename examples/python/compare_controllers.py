"""LQR, PID and SDRE beside a learned policy on the same held-out episodes, in one table.

    python examples/python/compare_controllers.py [policy.json]

Without a weight file, a policy is trained first (the robust default; `SIP_EXAMPLE_QUICK=1`
trains the nominal preset instead). Each controller runs the same seeded starts with every
imperfection of the default *training* at once (`sip_py.rig_conditions()`: encoder counts and
the velocity filter, one sample of delay, plants within +-30 %, motor play drawn up to 1 V, random
taps of up to 0.8 rad/s). That is harsher than `sip eval`'s `rig` scenario (plants within +-20 %,
0.5 V of play, taps up to 0.5 rad/s) and close to its `full` scenario, so every controller loses
a few episodes here that it keeps there: the table compares controllers under the worst the
training covers, not the rig a policy is deployed on.
"""

import os
import sys

import numpy as np

import sip_py

quick = bool(os.environ.get("SIP_EXAMPLE_QUICK"))
if len(sys.argv) > 1:
    policy = sip_py.Policy.load(sys.argv[1])
else:
    policy = sip_py.train(seed=0, preset="nominal" if quick else "default")["policy"]

controllers = {name: sip_py.Controller(name) for name in ("lqr", "pid", "sdre")}
controllers["policy"] = policy
episodes, steps = (3, 250) if quick else (30, 1500)
env = sip_py.SipEnv(max_steps=steps, **sip_py.rig_conditions())

print(f"| controller | survived ({episodes} episodes of {steps * 0.02:.0f} s) | RMS x (mm) | RMS V |")
print("|---|---:|---:|---:|")
for name, ctrl in controllers.items():
    survived, xs, vs = 0, [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=50_000 + k)
        if hasattr(ctrl, "reset"):
            ctrl.reset()
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(np.array([ctrl(obs)]))
            xs.append(info["state"][0])
            vs.append(info["voltage"])
            if terminated or truncated:
                break
        survived += int(not terminated)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    print(f"| {name} | {survived}/{episodes} | {rms(xs) * 1e3:.1f} | {rms(vs):.2f} |")
