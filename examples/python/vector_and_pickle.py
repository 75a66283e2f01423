"""The native vector environment in Gymnasium's three autoreset modes, and a copy that continues
bit for bit after pickling (as SubprocVecEnv, joblib or Ray would send it).

    python examples/python/vector_and_pickle.py
"""

import pickle

import numpy as np
from gymnasium.vector import AutoresetMode

import sip_py

for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
    envs = sip_py.SipVectorEnv(256, autoreset_mode=mode, dtype=np.float32)
    obs, _ = envs.reset(seed=0)
    ended = 0
    for _ in range(200):
        obs, rewards, terminated, truncated, info = envs.step(np.zeros((256, 1), np.float32))
        ended += int((terminated | truncated).sum())
    print(f"{mode.name}: {ended} episodes ended in 200 steps of 256 environments; obs dtype {obs.dtype}")

env = sip_py.SipEnv(**sip_py.rig_conditions())
lqr = sip_py.Controller("lqr")
obs, _ = env.reset(seed=1)
copy = pickle.loads(pickle.dumps(env))
a, b, o1, o2 = [], [], obs, obs
for _ in range(300):
    o1 = env.step(np.array([lqr(o1)]))[0]
    o2 = copy.step(np.array([lqr(o2)]))[0]
    a.append(o1)
    b.append(o2)
print("the pickled copy continued bit for bit:", all(x.tobytes() == y.tobytes() for x, y in zip(a, b)))
