"""The double inverted pendulum on the IP02 for Gymnasium: `DipEnv` (one environment,
`gymnasium.make("sip_py/QuanserDIP-v0")`) and `DipVectorEnv` (n of them stepped together by the
Rust `DipBatchEnv`)."""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from .env import (
    _apply_randomize,
    _apply_shared,
    _apply_task,
    _check_options,
    _check_seed,
    _dtype,
    _finite_json,
    _sensing,
)
from .errors import ConfigError

__all__ = ["DipEnv", "DipVectorEnv", "dip_env_config", "DIP_PARAM_NAMES"]

# The native defaults, the one source of every default below.
_DEFAULTS: dict[str, Any] = json.loads(_native.default_dip_env_config())
#: The double pendulum's own parameters (the joint and the upper link); the IP02's and the lower
#: link's are `sip_py.PARAM_NAMES` (dry friction excepted: it must stay 0).
DIP_LINK_NAMES: Tuple[str, ...] = tuple(_DEFAULTS["params"]["upper"])
#: Every parameter `params=` takes.
DIP_PARAM_NAMES: Tuple[str, ...] = tuple(_DEFAULTS["params"]["ip02"]) + DIP_LINK_NAMES
#: The joint's and upper link's parameters `randomize=` draws (with the IP02's, `PARAM_NAMES`).
_RANDOM_LINKS: Tuple[str, ...] = tuple(_native.dip_link_names())


def dip_env_config(
    *,
    params: Optional[Mapping[str, float]] = None,
    integrator: Optional[str] = None,
    dt: Optional[float] = None,
    x_limit: Optional[float] = None,
    alpha_limit: Optional[float] = None,
    max_steps: Optional[int] = None,
    reset_low: Optional[Sequence[float]] = None,
    reset_high: Optional[Sequence[float]] = None,
    voltage_limit: Optional[float] = None,
    sensor_noise: Optional[Sequence[float]] = None,
    quantize: Optional[bool] = None,
    velocity_filter: Optional[float] = None,
    tap: Optional[Mapping[str, Any]] = None,
    play: Optional[float] = None,
    voltage_noise_std: Optional[float] = None,
    period_jitter: Optional[float] = None,
    action_delay: Optional[int] = None,
    random_taps: Optional[Mapping[str, float]] = None,
    randomize: Optional[Mapping[str, Tuple[float, float]]] = None,
    randomize_play: Optional[Tuple[float, float]] = None,
    task: Optional[str] = None,
) -> dict[str, Any]:
    """The configuration (the serde form of `sip_dynamics::dip_env::DipEnvConfig`) for the
    keywords of `DipEnv`; a keyword left out keeps the native default. The Rust side validates
    every value and names the bad one."""
    cfg = json.loads(json.dumps(_DEFAULTS))
    _apply_task(cfg, task)
    for k, v in dict(params or {}).items():
        if k in DIP_LINK_NAMES:
            cfg["params"]["upper"][k] = float(v)
        elif k in cfg["params"]["ip02"]:
            cfg["params"]["ip02"][k] = float(v)
        else:
            raise ConfigError(f"unknown parameter `{k}` (known: {', '.join(DIP_PARAM_NAMES)})")
    _apply_shared(
        cfg,
        6,
        integrator=integrator,
        dt=dt,
        x_limit=x_limit,
        alpha_limit=alpha_limit,
        voltage_limit=voltage_limit,
        max_steps=max_steps,
        reset_low=reset_low,
        reset_high=reset_high,
        sensor_noise=sensor_noise,
        quantize=quantize,
        velocity_filter=velocity_filter,
        tap=tap,
        play=play,
        voltage_noise_std=voltage_noise_std,
        period_jitter=period_jitter,
        action_delay=action_delay,
        random_taps=random_taps,
    )
    rnd = cfg["randomization"]
    _apply_randomize(rnd["ip02"], randomize, randomize_play, _RANDOM_LINKS, rnd["links"])
    return cfg


def _spaces(cfg: Mapping[str, Any], normalized: bool, dtype: Any) -> Tuple[spaces.Box, spaces.Box]:
    big = float(np.finfo(dtype).max)
    x2 = 2.0 * cfg["x_limit"]
    # Swing-up: the angles are not wrapped and have no limit.
    a2 = big if cfg.get("task") == "swingup" else min(2.0 * cfg["alpha_limit"], big)
    obs = spaces.Box(
        low=np.array([-x2, -a2, -a2, -big, -big, -big], dtype=dtype),
        high=np.array([x2, a2, a2, big, big, big], dtype=dtype),
        shape=(6,),
        dtype=dtype,
    )
    lim = 1.0 if normalized else cfg["voltage_limit"]
    return obs, spaces.Box(low=-lim, high=lim, shape=(1,), dtype=dtype)


class _DipCommon:
    """What `DipEnv` and `DipVectorEnv` share: the configuration, its action scale, spaces and
    seeding."""

    config: dict[str, Any]
    normalized_actions: bool
    _sensing: bool
    _seeded: bool

    def _configure(self, normalized_actions: bool, dtype: Any, dynamics: Mapping[str, Any]) -> Tuple[str, float]:
        self.config = dip_env_config(**dynamics)
        self.normalized_actions = bool(normalized_actions)
        self._dtype = _dtype(dtype)
        self._sensing = _sensing(self.config)
        self._seeded = False
        return _finite_json(self.config), (self.config["voltage_limit"] if self.normalized_actions else 1.0)

    def _native_seed(self, seed: Optional[int], np_random: np.random.Generator) -> Optional[int]:
        if seed is None and not self._seeded:
            seed = int(np_random.integers(0, 2**63))
        self._seeded = True
        return seed

    def _cast(self, obs: np.ndarray) -> np.ndarray:
        return obs if self._dtype is np.float64 else obs.astype(self._dtype)


class DipEnv(_DipCommon, gym.Env):
    """The double inverted pendulum on the Quanser IP02: keep both links upright (or, with
    `task="swingup"`, swing both up from hanging and keep them there).

    ## Description
    Two links in series on the IP02's cart: the lower is the paper's long pendulum (0.6413 m),
    the upper is free at a joint at its end (Quanser's medium pendulum by default, an
    assumption, as is the joint's mass: `docs/double.md`, which derives the equations of
    motion). The dynamics are the Rust crate `sip-dynamics`'s (`dip_env::DipEnv`), integrated
    by semi-implicit Euler at h = 1/50 s, with the single pendulum's motor electrodynamics.

    ## Action space
    `Box(-10, 10, (1,), float64)`: the motor voltage, V (clipped to `voltage_limit`); with
    `normalized_actions=True`, `Box(-1, 1, (1,))` scaled by `voltage_limit`.

    ## Observation space
    `Box(6,) float64`: `[x (m), alpha1 (rad), alpha2 (rad), x_dot (m/s), alpha1_dot (rad/s),
    alpha2_dot (rad/s)]`, each link's angle from upright (absolute, counter-clockwise positive).
    Bounds `+-2 x_limit`, `+-2 alpha_limit` (the swing-up: the largest float, the angles not
    wrapped) and the largest float for the rates. With sensor
    models on the observation is what the three encoders (cart, pivot, and the joint's, which
    reads `alpha2 - alpha1`) and the derivative filter report; `info["state"]` is the truth.

    ## Rewards
    +1 for every step that survives, 0 on the failing step. The swing-up:
    `((1 + cos alpha1) / 2 + (1 + cos alpha2) / 2) / 2` per step on the track (1 with both
    links upright, 0 hanging).

    ## Starting state
    All six states uniform in `[reset_low, reset_high]` (default U(-0.05, 0.05)); the
    swing-up's box is an offset from both links hanging (`alpha1 = alpha2 = pi`);
    `reset(options={"state": s})` starts from a given true state (shape (6,)).

    ## Episode end
    Terminated when `|x| > x_limit` (0.4 m) or either link is more than `alpha_limit` (12 deg)
    from upright (the balance; the swing-up's angles are free). Truncated after `max_steps`
    (500 = 10 s, the swing-up 750 = 15 s; 0 disables); `gymnasium.make("sip_py/QuanserDIP-v0")`
    adds Gymnasium's `TimeLimit` at 500 steps, `"sip_py/QuanserDIPSwingUp-v0"` at 750.

    ## Arguments
    Dynamics keywords (all optional): `params` (overrides by name, `sip_py.double.DIP_PARAM_NAMES`:
    the IP02's and the lower link's as the single pendulum's, and `joint_at`, `joint_mass`,
    `m2`, `l2`, `b2`), `integrator`, `dt` (s), `x_limit` (m), `alpha_limit` (rad), `max_steps`,
    `reset_low`/`reset_high` (6 values), `voltage_limit` (V), `sensor_noise` (6 standard
    deviations: the three encoders' readings, then the three rates), `quantize`,
    `velocity_filter` (rad/s), `tap` (a pendulum tap moves `alpha1_dot`), `play` (V),
    `voltage_noise_std` (V), `period_jitter`, `action_delay` (samples), `random_taps`,
    `randomize` (name -> (lo, hi) factors drawn at each reset: the IP02's names, `km_kt`, and
    `joint_mass`, `m2`, `l2`, `b2`), `randomize_play` ((lo, hi) V), `task` (`"balance"`, the
    default, or `"swingup"`); `normalized_actions`;
    `dtype` (`np.float64` or `np.float32`); `render_mode` (`None` or `"rgb_array"`). Under
    `randomize=` the reset's `info["params"]` holds the episode's drawn parameters (`{"ip02": {...},
    "upper": {...}}`, the serde form of `sip_dynamics::dip::DipParams`).

    ## Seeding
    `reset(seed=s)` seeds the native generator with `s` itself: an episode equals the Rust
    `DipEnv::new(config, s)` episode bit for bit. Pickling copies the whole simulation.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: Optional[str] = None,
        *,
        normalized_actions: bool = False,
        dtype: Any = np.float64,
        **dynamics: Any,
    ):
        if render_mode is not None and render_mode != "rgb_array":
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._volts = 0.0
        config_json, scale = self._configure(normalized_actions, dtype, dynamics)
        self._native = _native.NativeDipEnv(config_json, 0, scale)
        self.observation_space, self.action_space = _spaces(self.config, self.normalized_actions, self._dtype)

    @property
    def native(self) -> _native.NativeDipEnv:
        """The native environment."""
        return self._native

    @property
    def state(self) -> np.ndarray:
        """The true state (6,)."""
        return self._native.state

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        seed = _check_seed(seed)
        opts = _check_options(options, ("state",))
        super().reset(seed=seed)
        obs = self._native.reset(self._native_seed(seed, self.np_random))
        if opts.get("state") is not None:
            obs = self._native.reset_to(opts["state"])
        info: dict[str, Any] = {"state": self._native.state} if self._sensing else {}
        if self._native.randomized:
            # This episode's drawn plant (`randomize=`): the parameters it runs with.
            info["params"] = json.loads(self._native.episode_params_json())
        self._volts = 0.0
        return self._cast(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, volts = self._native.step(action)
        self._volts = volts
        info: dict[str, Any] = {"voltage": volts}
        if self._sensing:
            info["state"] = self._native.state
        return self._cast(obs), reward, terminated, truncated, info

    def render(self) -> Optional[np.ndarray]:
        """With `render_mode="rgb_array"`, a 400 x 600 x 3 uint8 frame drawn as `SipEnv`'s: the
        track and its limits, the cart, both links at their true angles (the upper as a rod of
        twice its centre-of-mass distance), an axle at the pivot and the joint, the voltage bar,
        and the time, both angles and the voltage in the top-left corner."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; create the env with render_mode='rgb_array'")
            return None
        return self._native.render_rgb(600, 400, self._volts)


class DipVectorEnv(_DipCommon, VectorEnv):
    """`num_envs` double-pendulum environments stepped together by the Rust `DipBatchEnv` (the
    GIL released while it steps), with `DipEnv`'s keywords.

    ## Autoreset
    `AutoresetMode.SAME_STEP` (the batch's own, declared in `metadata["autoreset_mode"]`): a
    sub-environment that ends is reset within the same `step`; the returned observation is the
    new episode's first, and `info["final_obs"]` (object array, set where `info["_final_obs"]`)
    and `info["final_info"]` hold the last ones, as `gymnasium.vector.SyncVectorEnv` of
    `DipEnv`s in that mode (tested). `reset(seed=s)` seeds sub-environment `i` with `s + i`.
    `max_episode_steps` (what `gymnasium.make_vec` passes) sets the truncation horizon. Its
    `info` carries no `params` (each sub-environment's drawn plant), as `SipVectorEnv`'s.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": [], "render_fps": 50}

    def __init__(
        self,
        num_envs: int,
        *,
        normalized_actions: bool = False,
        max_episode_steps: Optional[int] = None,
        dtype: Any = np.float64,
        **dynamics: Any,
    ):
        if max_episode_steps is not None:
            dynamics["max_steps"] = max_episode_steps
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.render_mode = None
        config_json, scale = self._configure(normalized_actions, dtype, dynamics)
        self._native = _native.NativeDipVectorEnv(config_json, self.num_envs, 0, scale)
        self.single_observation_space, self.single_action_space = _spaces(
            self.config, self.normalized_actions, self._dtype
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def native(self) -> _native.NativeDipVectorEnv:
        """The native batch."""
        return self._native

    @property
    def states(self) -> np.ndarray:
        """True states, shape (num_envs, 6)."""
        return self._native.states

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        if isinstance(seed, (list, tuple)):
            raise TypeError("DipVectorEnv.reset takes one int seed (sub-environment i gets seed + i)")
        seed = _check_seed(seed)
        _check_options(options, ())
        super().reset(seed=seed)
        obs = self._native.reset(self._native_seed(seed, self.np_random))
        info: dict[str, Any] = {}
        if self._sensing:
            info = {"state": self._native.states, "_state": np.ones(self.num_envs, dtype=np.bool_)}
        return self._cast(obs), info

    def step(self, actions: Any):
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions dtype must be real, got {a.dtype}")
        obs, rewards, terminated, truncated, volts, final_obs, final_states = self._native.step(a.astype(np.float64))
        done = terminated | truncated
        # As SyncVectorEnv in SAME_STEP mode: an ended lane's info is its reset info (no voltage).
        info: dict[str, Any] = {"voltage": np.where(done, 0.0, volts), "_voltage": ~done}
        if self._sensing:
            info["state"], info["_state"] = self._native.states, np.ones(self.num_envs, dtype=np.bool_)
        if done.any():
            finals = np.empty(self.num_envs, dtype=object)
            for i in range(self.num_envs):
                finals[i] = self._cast(final_obs[i].copy()) if done[i] else None
            final_info: dict[str, Any] = {"voltage": np.where(done, volts, 0.0), "_voltage": done}
            if self._sensing:
                final_info["state"] = np.where(done[:, None], final_states, 0.0)
                final_info["_state"] = done
            info["final_obs"], info["_final_obs"] = finals, done
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return self._cast(obs), rewards, terminated, truncated, info
