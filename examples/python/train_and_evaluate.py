"""Train a policy from Python and evaluate it on held-out episodes.

    python examples/python/train_and_evaluate.py            # the robust default (a few seconds)
    SIP_EXAMPLE_QUICK=1 python examples/python/train_and_evaluate.py   # the short version the tests run

The training episodes are never the evaluation: the policy is judged on fresh seeds, on the
nominal plant and under the rig's imperfections (`sip_py.rig_conditions()`).
"""

import os

import numpy as np

import sip_py

quick = bool(os.environ.get("SIP_EXAMPLE_QUICK"))
result = sip_py.train(seed=0, preset="nominal" if quick else "default")
policy = result["policy"]
print(f"trained ({result['algo']}): success={result['success']}, {result['trials']} trials, "
      f"{result['wall_seconds']:.2f} s")


def survival(env_kwargs, episodes, seed0):
    env = sip_py.SipEnv(max_steps=500, **env_kwargs)
    survived = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed0 + k)
        for _ in range(500):
            obs, _, terminated, truncated, _ = env.step(np.array([policy(obs)]))
            if terminated or truncated:
                break
        survived += int(not terminated)
    return survived / episodes


episodes = 5 if quick else 50
print(f"held-out nominal episodes survived: {survival({}, episodes, 10_000):.0%}")
print(f"held-out episodes under the rig's imperfections: {survival(sip_py.rig_conditions(), episodes, 20_000):.0%}")
# Saved beside the run directories `train` writes (not into the current directory), or where
# SIP_EXAMPLE_OUT says.
out = os.environ.get("SIP_EXAMPLE_OUT", os.path.join("runs", "python-example", "policy.json"))
os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
policy.save(out)
print(f"wrote {out}")
