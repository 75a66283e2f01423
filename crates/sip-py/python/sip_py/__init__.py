"""sip_py: the Quanser IP02 single inverted pendulum for Python.

* `SipEnv` — a `gymnasium.Env` with the paper's plant (also `gymnasium.make("sip_py/QuanserSIP-v0")`).
* `SipVectorEnv` — a `gymnasium.vector.VectorEnv` backed by the Rust `BatchEnv`.
* `DipEnv`, `DipVectorEnv` — the double inverted pendulum on the IP02
  (`gymnasium.make("sip_py/QuanserDIP-v0")`, its swing-up `"sip_py/QuanserDIPSwingUp-v0"`), backed
  by the Rust `DipEnv` and `DipBatchEnv`.
* `simulate` — open-loop rollouts, the same numbers as `sip simulate`.
* `Policy` — weight files (`sip-policy` JSON) with the f32 no-alloc inference.
* `train` — the Rust trainer (VPG, PPO, ARS; the `train` binary's settings and defaults).
* `Controller` — LQR, PID, SDRE and the energy swing-up, the double pendulum's LQR (the Rust
  `sip-control`), and `sip eval`'s scenarios on them (`Controller.evaluate`).
* `sip_py.sb3.SipVecEnv` — Stable-Baselines3's `VecEnv` over the native batch (needs SB3).
* `sweep` — `sip sweep`'s study on Ray Tune, locally or on a cluster (the `ray` extra).
* `errors` — `SipError` and its subclasses.
"""

from __future__ import annotations

import gymnasium

from . import errors
from ._native import __version__
from .control import Controller
from .double import DipEnv, DipVectorEnv, dip_env_config
from .env import PARAM_NAMES, Dynamics, SipEnv, SipVectorEnv, env_config, rig_conditions
from .errors import ConfigError, EpisodeOverError, SipError, TrainingError, WeightFileError
from .policy import Policy, simulate, train
from .sweep import sweep

__all__ = [
    "SipEnv",
    "SipVectorEnv",
    "DipEnv",
    "DipVectorEnv",
    "dip_env_config",
    "Policy",
    "Controller",
    "simulate",
    "train",
    "sweep",
    "Dynamics",
    "env_config",
    "rig_conditions",
    "PARAM_NAMES",
    "errors",
    "SipError",
    "ConfigError",
    "WeightFileError",
    "TrainingError",
    "EpisodeOverError",
    "__version__",
]

ENV_ID = "sip_py/QuanserSIP-v0"
SWING_UP_ENV_ID = "sip_py/QuanserSIPSwingUp-v0"
DIP_ENV_ID = "sip_py/QuanserDIP-v0"
DIP_SWING_UP_ENV_ID = "sip_py/QuanserDIPSwingUp-v0"

# The time limits are Gymnasium's TimeLimit (as CartPole's), so that `make(..., max_episode_steps=N)`
# lengthens episodes by itself.
for _id, _module, _env, _steps, _task in [
    (ENV_ID, "env", "SipEnv", 500, None),
    (SWING_UP_ENV_ID, "env", "SipEnv", 750, "swingup"),
    (DIP_ENV_ID, "double", "DipEnv", 500, None),
    (DIP_SWING_UP_ENV_ID, "double", "DipEnv", 750, "swingup"),
]:
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point=f"sip_py.{_module}:{_env}",
            vector_entry_point=f"sip_py.{_module}:{_env.replace('Env', 'VectorEnv')}",
            max_episode_steps=_steps,
            kwargs={"max_steps": 0} if _task is None else {"task": _task, "max_steps": 0},
        )
del _id, _module, _env, _steps, _task
