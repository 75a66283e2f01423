"""Gymnasium environments on the IP02 plant: `SipEnv` (one environment) and `SipVectorEnv`
(n environments stepped together by the Rust `BatchEnv`)."""

from __future__ import annotations

import json
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, TypedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from typing_extensions import Unpack

from . import _native
from .errors import ConfigError

__all__ = ["SipEnv", "SipVectorEnv", "Dynamics", "env_config", "rig_conditions"]

# The native defaults, the one source of every default below.
_DEFAULTS: dict[str, Any] = json.loads(_native.default_env_config())
PARAM_NAMES: Tuple[str, ...] = tuple(_native.param_names())
#: Steps of a swing-up episode (15 s at 50 Hz).
SWING_UP_STEPS = 750


class Dynamics(TypedDict, total=False):
    """The dynamics keywords of either pendulum's environments (`SipEnv`, `SipVectorEnv`,
    `DipEnv`, `DipVectorEnv`; those of `env_config` and `dip_env_config`), typed so that a
    misspelt keyword is a type error (mypy, pyright) as well as a `TypeError` at run time. The
    double pendulum's take six values where the single's take four."""

    params: Mapping[str, float]
    integrator: str
    dt: float
    x_limit: float
    alpha_limit: float
    max_steps: int
    reset_low: Sequence[float]
    reset_high: Sequence[float]
    voltage_limit: float
    sensor_noise: Sequence[float]
    quantize: bool
    velocity_filter: Optional[float]
    tap: Optional[Mapping[str, Any]]
    play: float
    voltage_noise_std: float
    period_jitter: float
    randomize: Mapping[str, Tuple[float, float]]
    randomize_play: Tuple[float, float]
    action_delay: int
    random_taps: Mapping[str, float]
    task: str


def _floats(name: str, value: Any, n: int) -> list[float]:
    try:
        out = [float(v) for v in value]
    except TypeError:
        raise ConfigError(f"`{name}` must be a sequence of {n} numbers") from None
    if len(out) != n:
        raise ConfigError(f"`{name}` must have {n} entries, got {len(out)}")
    return out


def _apply_task(cfg: dict[str, Any], task: Optional[str]) -> None:
    """Set `cfg`'s task (either pendulum's): the swing-up's episodes are 15 s long."""
    if task is None:
        return
    if task not in ("balance", "swingup"):
        raise ConfigError(f"task must be 'balance' or 'swingup', got {task!r}")
    cfg["task"] = task
    if task == "swingup":
        cfg["max_steps"] = SWING_UP_STEPS


def env_config(**dynamics: Unpack[Dynamics]) -> dict[str, Any]:
    """The environment configuration (the serde form of `sip_dynamics::EnvConfig`) for the
    dynamics keywords of `SipEnv` (`Dynamics`). A keyword left out (or None) keeps the native
    default, read from the Rust crate itself (`sip_py._native.default_env_config()`), so the two
    can never disagree; `velocity_filter=None` means true velocities and `tap=None` no tap. An
    unknown keyword is a `TypeError`; the Rust side validates every value and names the bad one."""

    def set_param(params: dict[str, Any], k: str, v: float) -> None:
        if k not in PARAM_NAMES:
            raise ConfigError(f"unknown parameter `{k}` (known: {', '.join(PARAM_NAMES)})")
        params[k] = v

    cfg = _build(_DEFAULTS, 4, dynamics, set_param)
    _apply_randomize(cfg["randomization"], dynamics.get("randomize"), dynamics.get("randomize_play"))
    return cfg


#: Every dynamics keyword, either pendulum's (`Dynamics`).
_KEYWORDS: Tuple[str, ...] = tuple(Dynamics.__annotations__)


def _build(
    defaults: Mapping[str, Any], n: int, dynamics: Mapping[str, Any], set_param: Callable[[dict[str, Any], str, float], None]
) -> dict[str, Any]:
    """A copy of `defaults` (the serde form of a plant's environment with `n` states) with the
    dynamics keywords every plant takes; `set_param(params, name, value)` sets one of `params=`
    (the plant's own names), and `randomize=` is the caller's."""
    unknown = [k for k in dynamics if k not in _KEYWORDS]
    if unknown:
        raise TypeError(f"unexpected keyword argument(s) {', '.join(map(repr, unknown))} (known: {', '.join(_KEYWORDS)})")
    kw: dict[str, Any] = {k: dynamics.get(k) for k in _KEYWORDS}
    cfg = json.loads(json.dumps(defaults))
    _apply_task(cfg, kw["task"])
    for k, v in dict(kw["params"] or {}).items():
        set_param(cfg["params"], k, float(v))
    if kw["integrator"] is not None:
        cfg["integrator"] = str(kw["integrator"])
    for key in ("dt", "x_limit", "alpha_limit", "voltage_limit"):
        if kw[key] is not None:
            cfg[key] = float(kw[key])
    max_steps = kw["max_steps"]
    if max_steps is not None:
        if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 0:
            raise ConfigError("`max_steps` must be a non-negative integer (0 = no time limit)")
        cfg["max_steps"] = int(max_steps)
    for key in ("reset_low", "reset_high"):
        if kw[key] is not None:
            cfg[key] = _floats(key, kw[key], n)
    if kw["sensor_noise"] is not None:
        cfg["sensor"]["noise_std"] = _floats("sensor_noise", kw["sensor_noise"], n)
    if kw["quantize"] is not None:
        cfg["sensor"]["quantize"] = bool(kw["quantize"])
    if kw["velocity_filter"] is not None:
        cfg["sensor"]["velocity"] = {"kind": "filtered", "cutoff_rad_s": float(kw["velocity_filter"])}
    if kw["tap"] is not None:
        cfg["disturbance"]["tap"] = dict(kw["tap"])
    for key in ("play", "voltage_noise_std", "period_jitter"):
        if kw[key] is not None:
            cfg["disturbance"][key] = float(kw[key])
    action_delay = kw["action_delay"]
    if action_delay is not None:
        if isinstance(action_delay, bool) or int(action_delay) != action_delay or action_delay < 0:
            raise ConfigError("`action_delay` must be a whole number of samples >= 0")
        cfg["action_delay"] = int(action_delay)
    if kw["random_taps"] is not None:
        t = dict(kw["random_taps"])
        extra = set(t) - {"rate_hz", "max_delta_alpha_dot"}
        if extra:
            raise ConfigError(f"random_taps: unknown key(s) {sorted(extra)} (known: rate_hz, max_delta_alpha_dot)")
        cfg["disturbance"]["random_taps"] = {k: float(v) for k, v in t.items()}
    return cfg


def _apply_randomize(
    rnd: dict[str, Any],
    randomize: Optional[Mapping[str, Tuple[float, float]]],
    randomize_play: Optional[Tuple[float, float]],
    link_names: Tuple[str, ...] = (),
    links: Optional[list[Any]] = None,
) -> None:
    """`randomize=` and `randomize_play=` into the serde form `rnd` of
    `sip_dynamics::Randomization`; the double pendulum's own parameters (`link_names`) into
    `links`, its list of factors."""
    factors = rnd["factors"]
    for k, r in dict(randomize or {}).items():
        lo, hi = _floats(f"randomize[{k!r}]", r, 2)
        if k == "km_kt":
            # One draw for the motor's torque and back-EMF constants together.
            factors[PARAM_NAMES.index("kt")] = [lo, hi]
            rnd["link_km_kt"] = True
        elif k in PARAM_NAMES:
            factors[PARAM_NAMES.index(k)] = [lo, hi]
        elif k in link_names and links is not None:
            links[link_names.index(k)] = [lo, hi]
        else:
            known = ", ".join(("km_kt",) + PARAM_NAMES + link_names)
            raise ConfigError(f"randomize: unknown parameter `{k}` (known: {known})")
    if randomize_play is not None:
        rnd["play_volts"] = _floats("randomize_play", randomize_play, 2)


def rig_conditions(uncertainty: float = 0.3) -> Dynamics:
    """The keywords of the robust default's training conditions, for `SipEnv(**...)` or
    `SipVectorEnv(n, **...)`: every uncertain parameter within `1 +- uncertainty`, encoder
    quantisation and the 50 rad/s velocity filter, one sample of actuation delay, motor play
    drawn per episode from U(0, 1) V, and random taps of up to 0.8 rad/s every 4 s on average."""
    r = (1.0 - uncertainty, 1.0 + uncertainty)
    return {
        "randomize": {name: r for name in ("bp", "beq", "jm", "lp", "m", "mp", "rm", "km_kt")},
        "quantize": True,
        "velocity_filter": 50.0,
        "action_delay": 1,
        "randomize_play": (0.0, 1.0),
        "random_taps": {"rate_hz": 0.25, "max_delta_alpha_dot": 0.8},
    }


def _finite_json(cfg: Mapping[str, Any]) -> str:
    try:
        return json.dumps(cfg, allow_nan=False)
    except ValueError:
        raise ConfigError("every setting must be finite (got NaN or infinity)") from None


def _check_seed(seed: Any) -> Optional[int]:
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or None, got {type(seed).__name__}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return int(seed)


def _check_options(options: Any, allowed: Tuple[str, ...]) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown} (known: {', '.join(allowed) or 'none'})")
    return dict(options)


def _dtype(dtype: Any) -> Any:
    try:
        d = np.dtype(dtype)
    except TypeError:
        raise ConfigError(f"dtype must be np.float64 or np.float32, got {dtype!r}") from None
    if d == np.float64:
        return np.float64
    if d == np.float32:
        return np.float32
    raise ConfigError(f"dtype must be np.float64 or np.float32, got {dtype!r}")


def _spaces(cfg: Mapping[str, Any], normalized: bool, dtype: Any, links: int = 1) -> Tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces of a plant with `links` links: the cart's position,
    the angles, then the rates."""
    big = float(np.finfo(dtype).max)
    x2 = 2.0 * cfg["x_limit"]
    # Swing-up: the angles are not wrapped and have no limit.
    a2 = big if cfg.get("task") == "swingup" else min(2.0 * cfg["alpha_limit"], big)
    high = np.array([x2] + [a2] * links + [big] * (links + 1), dtype=dtype)
    obs = spaces.Box(low=-high, high=high, shape=high.shape, dtype=dtype)
    lim = 1.0 if normalized else cfg["voltage_limit"]
    return obs, spaces.Box(low=-lim, high=lim, shape=(1,), dtype=dtype)


def _sensing(cfg: Mapping[str, Any]) -> bool:
    s = cfg["sensor"]
    return any(v != 0.0 for v in s["noise_std"]) or s["quantize"] or s["velocity"]["kind"] != "true"


class _Common:
    """What every environment of either pendulum shares, one or a batch: the configuration
    (`_config_of` of the dynamics keywords), its action scale and dtype, and how a Gymnasium
    seed becomes the native one."""

    config: dict[str, Any]
    normalized_actions: bool
    _sensing: bool
    _seeded: bool
    _dtype: Any
    #: The plant's links (its angles; the state has `2 (links + 1)` entries).
    _links: int = 1

    def _config_of(self, dynamics: Mapping[str, Any]) -> dict[str, Any]:
        """The plant's configuration for the dynamics keywords."""
        return env_config(**dynamics)

    def _configure(self, normalized_actions: bool, dtype: Any, dynamics: Mapping[str, Any]) -> Tuple[str, float]:
        """Validate the keywords; returns the configuration JSON and the action scale."""
        self._dtype = _dtype(dtype)
        self.config = self._config_of(dynamics)
        self.normalized_actions = bool(normalized_actions)
        self._sensing = _sensing(self.config)
        self._seeded = False
        scale = self.config["voltage_limit"] if self.normalized_actions else 1.0
        return _finite_json(self.config), scale

    def _spaces(self) -> Tuple[spaces.Box, spaces.Box]:
        return _spaces(self.config, self.normalized_actions, self._dtype, self._links)

    def _native_seed(self, seed: Optional[int], np_random: np.random.Generator) -> Optional[int]:
        """The native seed for a reset (after `super().reset(seed=seed)`): the Gymnasium seed
        itself; on the first unseeded reset one drawn from `np_random`; else None (continue)."""
        if seed is None and not self._seeded:
            seed = int(np_random.integers(0, 2**63))
        self._seeded = True
        return seed

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        """`obs` in the environment's dtype."""
        return obs if self._dtype is np.float64 else obs.astype(self._dtype)


class _Batch(_Common, VectorEnv):
    """A batch of either pendulum (`SipVectorEnv`, `sip_py.DipVectorEnv`) around its native one
    (`_native_type`): the keywords, the autoreset modes, the reset options, the info of a step
    as `SyncVectorEnv` builds it, and rendering."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 50}
    _native_type: Any = _native.NativeVectorEnv

    def __init__(
        self,
        num_envs: int,
        *,
        render_mode: Optional[str] = None,
        normalized_actions: bool = False,
        max_episode_steps: Optional[int] = None,
        autoreset_mode: Any = AutoresetMode.NEXT_STEP,
        dtype: Any = np.float64,
        **dynamics: Unpack[Dynamics],
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self._mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self._mode}
        if max_episode_steps is not None:
            # What `gymnasium.make_vec` passes (the registered time limit): the batch's own.
            dynamics = {**dynamics, "max_steps": max_episode_steps}
        config_json, scale = self._configure(normalized_actions, dtype, dynamics)
        if render_mode is not None and render_mode != "rgb_array":
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.single_observation_space, self.single_action_space = self._spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._native = self._native_type(config_json, self.num_envs, 0, scale)
        self._native.autoreset = _MODES[self._mode]
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._waiting = np.zeros(self.num_envs, dtype=np.bool_)

    @property
    def states(self) -> np.ndarray:
        """True states, shape (num_envs, states)."""
        return self._native.states

    def _batch_seed(self, seed: Any) -> Optional[int]:
        """A batch's reset seed: one int (sub-environment `i` gets `seed + i`) or None."""
        if isinstance(seed, (list, tuple)):
            raise TypeError(f"{type(self).__name__}.reset takes one int seed (sub-environment i gets seed + i)")
        seed = _check_seed(seed)
        if seed is not None and seed + self.num_envs - 1 >= 2**64:
            raise ValueError(
                f"seed must be at most 2**64 - num_envs = {2**64 - self.num_envs} (sub-environment i gets seed + i)"
            )
        return seed

    def render(self) -> Optional[Tuple[np.ndarray, ...]]:
        """With `render_mode="rgb_array"`, one 400 x 600 x 3 frame per sub-environment (as
        `SyncVectorEnv` returns them), drawn as the single environment's `render()`, with the
        lane's last voltage."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; create the env with render_mode='rgb_array'")
            return None
        return tuple(self._native.render_rgb(i, 600, 400) for i in range(self.num_envs))

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        seed = self._batch_seed(seed)
        opts = _check_options(options, ("reset_mask", "state"))
        mask = opts.get("reset_mask")
        if mask is not None:
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask).__name__}")
            if mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}")
            if mask.dtype != np.bool_:
                raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must be true somewhere")
        states = None
        if opts.get("state") is not None:
            # Checked before anything is reset: a bad option loses no episode.
            states = np.asarray(opts["state"], dtype=np.float64)
            width = 2 * (self._links + 1)
            if states.shape == (width,):
                states = np.broadcast_to(states, (self.num_envs, width))
            if states.shape != (self.num_envs, width):
                raise ValueError(
                    f"options['state'] must have shape ({width},) or ({self.num_envs}, {width}), got {states.shape}"
                )
            states = np.ascontiguousarray(states)
        super().reset(seed=seed)
        native_seed = self._native_seed(seed, self.np_random)
        if mask is None:
            obs = self._native.reset(native_seed)
            self._waiting[:] = False
            done = self._all
        else:
            obs = self._native.reset_lanes(mask, native_seed)
            self._waiting[mask] = False
            done = mask.copy()
        if states is not None:
            obs = self._native.set_states(states, np.ascontiguousarray(done))
        info: dict[str, Any] = {}
        if self._sensing:
            # As SyncVectorEnv: the info of the sub-environments reset now, zeros elsewhere.
            now = self._native.states
            info = {"state": np.where(done[:, None], now, 0.0), "_state": done.copy()}
        return self._obs(obs), info

    def step(self, actions: Any):
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions dtype must be real, got {a.dtype}")
        if a.dtype != np.float64:
            a = a.astype(np.float64)
        obs, rewards, terminated, truncated, volts, ended = self._native.step(a, self._sensing)
        info: dict[str, Any]
        if self._mode is AutoresetMode.NEXT_STEP:
            # A lane reset by this step has its reset info (no voltage), as in SyncVectorEnv.
            info = {"voltage": volts, "_voltage": ~self._waiting}
            self._waiting = terminated | truncated
        elif ended is None:
            info = {"voltage": volts, "_voltage": self._all.copy()}
        else:
            # As SyncVectorEnv in SAME_STEP mode: an ended lane's info is its reset info (no voltage).
            info = {"voltage": ended[3], "_voltage": ended[1]}
        if self._sensing:
            info["state"], info["_state"] = self._native.states, self._all.copy()
        if ended is None:
            return self._obs(obs), rewards, terminated, truncated, info
        done, _, final_obs, _, volts_final, final_states = ended
        final_info: dict[str, Any] = {"voltage": volts_final, "_voltage": done}
        if self._sensing:
            final_info["state"], final_info["_state"] = final_states, done
        if self._dtype is not np.float64:
            cast = np.empty(self.num_envs, dtype=object)
            for i, o in enumerate(final_obs):
                cast[i] = None if o is None else o.astype(self._dtype)
            final_obs = cast
        info["final_obs"], info["_final_obs"] = final_obs, done
        info["final_info"], info["_final_info"] = final_info, done.copy()
        return self._obs(obs), rewards, terminated, truncated, info


class _PlantEnv(_Common, gym.Env):
    """One environment of either pendulum (`SipEnv`, `sip_py.DipEnv`): the native one
    (`_native_type`), its reset options, info and rendering."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    _native_type: Any = _native.NativeEnv
    #: The human window's title.
    _caption = "sip: Quanser IP02 single inverted pendulum"

    def __init__(
        self,
        render_mode: Optional[str] = None,
        *,
        normalized_actions: bool = False,
        dtype: Any = np.float64,
        **dynamics: Unpack[Dynamics],
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._window: Any = None
        config_json, scale = self._configure(normalized_actions, dtype, dynamics)
        self._native = self._native_type(config_json, 0, scale)
        self.observation_space, self.action_space = self._spaces()
        self._volts = 0.0

    @property
    def state(self) -> np.ndarray:
        """The true state (`2 (links + 1)` values: the cart's position, the angles, the rates)."""
        return self._native.state

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        seed = _check_seed(seed)
        opts = _check_options(options, ("state",))
        super().reset(seed=seed)
        obs = self._native.reset(self._native_seed(seed, self.np_random))
        if opts.get("state") is not None:
            obs = self._native.reset_to(opts["state"])
        self._volts = 0.0
        info: dict[str, Any] = {"state": self._native.state} if self._sensing else {}
        if self._native.randomized:
            # This episode's drawn plant (`randomize=`): the physical parameters it runs with.
            info["params"] = json.loads(self._native.episode_params_json())
        if self.render_mode == "human":
            self.render()
        return self._obs(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, volts = self._native.step(action)
        self._volts = volts
        info: dict[str, Any] = {"voltage": volts}
        if self._sensing:
            info["state"] = self._native.state
        if self.render_mode == "human":
            self.render()
        return self._obs(obs), reward, terminated, truncated, info

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; create the env with render_mode='rgb_array'")
            return None
        frame = self._native.render_rgb(600, 400, self._volts)
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        """Human mode: the frame in a pygame window, at `metadata["render_fps"]` (the plant's
        real time)."""
        try:
            import pygame
        except ImportError:
            raise ImportError('render_mode="human" needs pygame: pip install "sip_py[render]"') from None
        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption(self._caption)
            self._window = (pygame.display.set_mode((frame.shape[1], frame.shape[0])), pygame.time.Clock())
        screen, clock = self._window
        pygame.event.pump()
        screen.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.display.flip()
        clock.tick(self.metadata["render_fps"])

    def close(self) -> None:
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        # A window does not travel: a restored copy opens its own on its first render.
        state = self.__dict__.copy()
        state["_window"] = None
        return state


class SipEnv(_PlantEnv):
    """The Quanser IP02 cart with the long single pendulum, balancing task of the paper.

    ## Description
    A cart on a 0.814 m track, driven by a DC motor through a gearbox and pinion, carries a
    0.64 m pendulum; the task is to keep the pendulum upright. The dynamics are the
    paper's Eq. (EOM) with motor electrodynamics and viscous damping, integrated by
    semi-implicit Euler at h = 1/50 s (the Rust crate `sip-dynamics`).

    ## Action space
    `Box(-10, 10, (1,), float64)`: the motor voltage in volts (clipped to `voltage_limit`). With
    `normalized_actions=True`, `Box(-1, 1, (1,), float64)`, scaled by `voltage_limit`.

    ## Observation space
    `Box(4,) float64`: `[x (m), alpha (rad), x_dot (m/s), alpha_dot (rad/s)]`, `alpha` from
    upright, counter-clockwise positive. Bounds: `+-2 x_limit`, `+-2 alpha_limit`, and the
    largest float64 for the velocities (as CartPole does). With sensor models on, the observation is what the sensors report and
    `info["state"]` carries the true state.

    With `task="swingup"` (`gymnasium.make("sip_py/QuanserSIPSwingUp-v0")`) `alpha` is not
    wrapped (it counts whole turns) and has no bound.

    ## Rewards
    +1 for every step that survives, 0 on the failing step (the paper's `r = 1` while surviving).
    Swing-up: `(1 + cos alpha) / 2` for every step that survives (1 upright, 0 hanging), 0 on
    the step that leaves the track.

    ## Starting state
    All four states uniform in `[reset_low, reset_high]` (default U(-0.05, 0.05)), as CartPole;
    swing-up: the same box around hanging (`alpha = pi` plus the box's `alpha`).
    `reset(options={"state": s})` starts from a given true state instead. Under `randomize=...`
    the reset's `info["params"]` holds the parameters drawn for the episode.

    ## Episode end
    Terminated when `|x| > x_limit` (0.4 m) or `|alpha| > alpha_limit` (12 deg). Truncated after
    `max_steps` steps (500 = 10 s; 0 disables). `gymnasium.make("sip_py/QuanserSIP-v0")` adds
    Gymnasium's `TimeLimit` at 500 steps as well (pass `max_episode_steps` to change it).
    Swing-up: terminated only when `|x| > x_limit`; truncated after 750 steps (15 s), and
    `sip_py/QuanserSIPSwingUp-v0` has a 750-step `TimeLimit`.

    ## Arguments
    `render_mode`: `None`, `"human"` or `"rgb_array"`. Dynamics keywords (all optional): `params` (dict of
    parameter overrides, see `sip_py.PARAM_NAMES`), `integrator` (`"semi-implicit"`,
    `"explicit"`, `"rk4"`), `dt` (s), `x_limit` (m), `alpha_limit` (rad), `max_steps`,
    `reset_low`/`reset_high` (4 values), `voltage_limit` (V), `sensor_noise` (4 standard
    deviations), `quantize` (encoder counts), `velocity_filter` (cutoff rad/s of a Tustin
    derivative filter, or None for true velocities), `tap` (e.g.
    `{"kind": "pendulum", "time": 10.0, "delta_alpha_dot": 0.5}` or
    `{"kind": "cart", "time": 5.0, "force": 2.0, "duration": 0.1}`), `play` (dead-band, V),
    `voltage_noise_std` (V), `period_jitter` (a fraction: each step lasts `dt (1 + j u)`, `u`
    uniform in [-1, 1], the agent assuming `dt`), `randomize` (dict name -> (lo, hi) factors drawn at each reset;
    `km_kt` draws the motor constants together), `randomize_play` ((lo, hi) V of motor play drawn
    at each reset), `action_delay` (whole samples), `random_taps`
    (`{"rate_hz": 0.25, "max_delta_alpha_dot": 0.8}`), `task` (`"balance"`, the default, or
    `"swingup"`, which also sets `max_steps` to 750 unless given), `normalized_actions`,
    `dtype` (`np.float64`, the default, or `np.float32`: the spaces and observations in single
    precision, as Stable-Baselines3 prefers; the simulation stays float64).
    `sip_py.rig_conditions()` gives the keywords of the robust default's training conditions.

    ## Rendering
    `render_mode="human"` shows each step in a pygame window at the plant's real time (50 fps;
    needs `pip install "sip_py[render]"`). `render_mode="rgb_array"`: `render()` returns a
    400 x 600 x 3 uint8 image drawn to scale, with the time, angle and voltage written in its
    top-left corner: the track (grey) with the
    failure limits (red marks), the cart (dark box), the pole as the equations of motion model
    it (a uniform rod of length 2 l_p = 0.66 m; the real rod is 0.6413 m) at its true angle
    (positive alpha leans left), and a bar at the bottom showing the applied voltage
    as a fraction of the limit (blue to the right, orange to the left). Swing-up draws the track
    through the middle so that the pole's whole circle fits.

    ## Seeding
    `reset(seed=s)` seeds the native generator with `s` itself, so a Python episode equals the
    Rust `Env::new(config, s)` episode bit for bit; `reset()` without a seed continues the
    stream (the first unseeded reset draws a native seed from `self.np_random`).

    ## Pickling
    `pickle`, `cloudpickle` and `copy.deepcopy` copy the whole simulation (state, generator,
    step count, delay line, the episode's drawn parameters): a restored copy continues bit for
    bit. A state pickled by another `sip_py` version is refused with a clear error.
    """

    @property
    def native(self) -> _native.NativeEnv:
        """The native environment (the raw fast path: `native.step_volts(v)`)."""
        return self._native


_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def _autoreset_mode(mode: Any) -> AutoresetMode:
    if isinstance(mode, str):
        try:
            mode = AutoresetMode(mode)
        except ValueError:
            pass
    if mode not in _MODES:
        raise ConfigError(
            f"autoreset_mode must be an AutoresetMode (NEXT_STEP, SAME_STEP, DISABLED), got {mode!r}"
        )
    return mode


class SipVectorEnv(_Batch):
    """`num_envs` IP02 environments stepped together by the Rust `BatchEnv` (the GIL released
    while it steps). Same keywords as `SipEnv` (rendering `rgb_array` only), plus `autoreset_mode`.

    ## Autoreset
    `autoreset_mode` (declared in `metadata["autoreset_mode"]`), each mode identical to
    `gymnasium.vector.SyncVectorEnv` of `SipEnv`s in that mode (tested):

    * `AutoresetMode.NEXT_STEP` (the default, as Gymnasium 1.x's): a sub-environment that
      terminates or truncates is reset by the next `step`, which returns its first observation,
      reward 0 and neither flag (and no `voltage` for it in `info`). Nothing is built per ended
      episode, so this is the fast mode.
    * `AutoresetMode.SAME_STEP`: reset within the same `step`; the returned observation is the
      new episode's first, and `info["final_obs"]` (object array, set where
      `info["_final_obs"]`) and `info["final_info"]` hold the last ones.
    * `AutoresetMode.DISABLED`: never; `reset(options={"reset_mask": mask})` resets the
      sub-environments where the bool array `mask` is true, and stepping while one has ended
      raises `EpisodeOverError`.

    `reset(options={"state": s})` starts every reset sub-environment at the true state `s`
    (shape (4,), or (num_envs, 4) for one each), as `SipEnv` does.
    `reset(seed=s)` seeds sub-environment `i` with `s + i`. `max_episode_steps` (what
    `gymnasium.make_vec` passes) sets the truncation horizon, like `max_steps`. `dtype`:
    `np.float64` (default) or `np.float32` for the spaces and observations.
    """

    _native_type = _native.NativeVectorEnv

    @property
    def native(self) -> _native.NativeVectorEnv:
        """The native batch (its `step` takes a float64 array and returns tuples)."""
        return self._native
