"""Stable-Baselines3's `VecEnv` over the native batches: `SipVecEnv(n_envs=64)` (the single
pendulum) and `DipVecEnv(n_envs=64)` (the double) are what `PPO("MlpPolicy", ...)` wants,
stepping every sub-environment in one Rust call.

Needs stable-baselines3 (`pip install stable-baselines3`; it is not a dependency of sip_py):

    from stable_baselines3 import PPO
    from sip_py.sb3 import SipVecEnv

    model = PPO("MlpPolicy", SipVecEnv(n_envs=64), n_steps=64, batch_size=1024)
    model.learn(200_000)

Semantics are SB3's (as `DummyVecEnv` of `SipEnv`s or `DipEnv`s, which the tests compare bit
for bit): a
sub-environment that ends is reset within the same step; its last observation is
`infos[i]["terminal_observation"]`, `infos[i]["TimeLimit.truncated"]` says whether the time limit
ended it; every info carries the applied `voltage`. Rewards are float32 and observations float32
by default (`dtype=np.float64` to keep double precision); actions are normalised to [-1, 1]
(`normalized_actions=False` for volts), as SB3 recommends. `seed(s)` then `reset()` seeds
sub-environment `i` with `s + i`. Every other keyword is `SipEnv`'s (`DipEnv`'s for
`DipVecEnv`, which does not render).
"""

from __future__ import annotations

from typing import Any, Iterable, Optional, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode

from .double import DipVectorEnv
from .env import SipVectorEnv

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv  # type: ignore[import-not-found, unused-ignore]
except ImportError:  # pragma: no cover - exercised by the test without SB3
    # No `as` name: it would be a module attribute to the type checker, not at run time. The
    # original error stays attached as the context.
    raise ImportError("sip_py.sb3 needs stable-baselines3: pip install stable-baselines3 (it brings PyTorch)")

__all__ = ["SipVecEnv", "DipVecEnv"]

# The attributes `get_attr` answers, per sub-environment (they are the same for all).
_ATTRS = ("render_mode", "config", "normalized_actions", "observation_space", "action_space", "spec")


class _BatchVecEnv(VecEnv):
    """A native vector env (`_vector`, either pendulum's) in Gymnasium's `SAME_STEP` autoreset
    mode as an SB3 `VecEnv`."""

    venv: Any
    _vector: Any = SipVectorEnv

    def __init__(
        self,
        n_envs: int = 8,
        *,
        dtype: Any = np.float32,
        normalized_actions: bool = True,
        render_mode: Optional[str] = None,
        **dynamics: Any,
    ):
        venv = self._vector(
            n_envs,
            autoreset_mode=AutoresetMode.SAME_STEP,
            dtype=dtype,
            normalized_actions=normalized_actions,
            render_mode=render_mode,
            **dynamics,
        )
        self.venv = venv
        self.render_mode = render_mode
        self.spec = None
        self._actions: Optional[np.ndarray] = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    @property
    def sensing(self) -> bool:
        """The observation is what the sensors report (then every info carries the true `state`)."""
        return self.venv._sensing

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        seed = seeds[0]
        if seed is not None and any(s != seed + i for i, s in enumerate(seeds)):
            raise ValueError(f"{type(self).__name__} seeds sub-environment i with seed + i: call seed(s), not per-env seeds")
        if any(self._options):
            raise ValueError(f"{type(self).__name__}.reset takes no options")
        obs, info = self.venv.reset(seed=seed)
        if self.sensing:
            self.reset_infos = [{"state": info["state"][i]} for i in range(self.num_envs)]
        else:
            self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, 1)

    def step_wait(self) -> Any:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        limit = (truncated & ~terminated).tolist()
        infos: list[dict[str, Any]] = [
            {"voltage": v, "TimeLimit.truncated": t} for v, t in zip(info["voltage"].tolist(), limit)
        ]
        states = info.get("state")
        if states is not None:
            for i, d in enumerate(infos):
                d["state"] = states[i]
        if dones.any():
            final, final_info = info["final_obs"], info["final_info"]
            for i in np.flatnonzero(dones).tolist():
                infos[i]["voltage"] = float(final_info["voltage"][i])
                infos[i]["terminal_observation"] = final[i]
                if states is not None:
                    infos[i]["state"] = final_info["state"][i]
                # As DummyVecEnv: the reset info of the new episode is kept aside.
                self.reset_infos[i] = {"state": states[i]} if states is not None else {}
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name not in _ATTRS:
            raise AttributeError(f"{type(self).__name__}: sub-environments have no attribute {attr_name!r} (known: {_ATTRS})")
        if attr_name == "observation_space":
            value: Any = self.venv.single_observation_space
        elif attr_name == "action_space":
            value = self.venv.single_action_space
        else:
            value = getattr(self, attr_name, None) if attr_name in ("render_mode", "spec") else getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"{type(self).__name__}: sub-environment attributes are fixed (tried to set {attr_name!r})")

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "render":
            frames = self.get_images()
            return [frames[i] for i in self._get_indices(indices)]
        raise AttributeError(f"{type(self).__name__}: no per-environment method {method_name!r} (the batch steps them together)")

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return list(self.venv.render() or ())

    def _get_indices(self, indices: Any) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


class SipVecEnv(_BatchVecEnv):
    """`n_envs` IP02 environments as a Stable-Baselines3 `VecEnv` (see the module docs)."""

    _vector = SipVectorEnv


class DipVecEnv(_BatchVecEnv):
    """`n_envs` double-pendulum environments (`DipEnv`'s keywords) as a Stable-Baselines3
    `VecEnv`, stepped together by the Rust `DipBatchEnv` (see the module docs)."""

    _vector = DipVectorEnv
