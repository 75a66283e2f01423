"""The double inverted pendulum on the IP02 for Gymnasium: `DipEnv` (one environment,
`gymnasium.make("sip_py/QuanserDIP-v0")`) and `DipVectorEnv` (n of them stepped together by the
Rust `DipBatchEnv`)."""

from __future__ import annotations

import json
from typing import Any, Mapping, Tuple

from typing_extensions import Unpack

from . import _native
from .env import (
    Dynamics,
    _apply_randomize,
    _build,
    _Batch,
    _PlantEnv,
)
from .errors import ConfigError

__all__ = ["DipEnv", "DipVectorEnv", "dip_env_config", "DIP_PARAM_NAMES"]

# The native defaults, the one source of every default below.
_DEFAULTS: dict[str, Any] = json.loads(_native.default_dip_env_config())
#: The double pendulum's own parameters (the joint and the upper link); the IP02's and the lower
#: link's are `sip_py.PARAM_NAMES`.
DIP_LINK_NAMES: Tuple[str, ...] = tuple(_DEFAULTS["params"]["upper"])
#: Every parameter `params=` takes.
DIP_PARAM_NAMES: Tuple[str, ...] = tuple(_DEFAULTS["params"]["ip02"]) + DIP_LINK_NAMES
#: The joint's and upper link's parameters `randomize=` draws (with the IP02's, `PARAM_NAMES`).
_RANDOM_LINKS: Tuple[str, ...] = tuple(_native.dip_link_names())


def dip_env_config(**dynamics: Unpack[Dynamics]) -> dict[str, Any]:
    """The configuration (the serde form of `sip_dynamics::dip_env::DipEnvConfig`) for the
    dynamics keywords of `DipEnv` (`sip_py.Dynamics`, the single pendulum's, with six values
    where those take four and `DIP_PARAM_NAMES` for `params=`); a keyword left out keeps the
    native default. An unknown keyword is a `TypeError`; the Rust side validates every value
    and names the bad one."""

    def set_param(params: dict[str, Any], k: str, v: float) -> None:
        if k in DIP_LINK_NAMES:
            params["upper"][k] = v
        elif k in params["ip02"]:
            params["ip02"][k] = v
        else:
            raise ConfigError(f"unknown parameter `{k}` (known: {', '.join(DIP_PARAM_NAMES)})")

    cfg = _build(_DEFAULTS, 6, dynamics, set_param)
    rnd = cfg["randomization"]
    _apply_randomize(
        rnd["ip02"], dynamics.get("randomize"), dynamics.get("randomize_play"), _RANDOM_LINKS, rnd["links"]
    )
    return cfg


class _Dip:
    """The double pendulum's side of `_Common`: its configuration and its two links."""

    _links = 2

    def _config_of(self, dynamics: Mapping[str, Any]) -> dict[str, Any]:
        return dip_env_config(**dynamics)


class DipEnv(_Dip, _PlantEnv):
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
    `m2`, `l2`, `b2`, `tc2`), `integrator`, `dt` (s), `x_limit` (m), `alpha_limit` (rad), `max_steps`,
    `reset_low`/`reset_high` (6 values), `voltage_limit` (V), `sensor_noise` (6 standard
    deviations: the three encoders' readings, then the three rates), `quantize`,
    `velocity_filter` (rad/s), `tap` (a pendulum tap moves `alpha1_dot`), `play` (V),
    `voltage_noise_std` (V), `period_jitter`, `action_delay` (samples), `random_taps`,
    `randomize` (name -> (lo, hi) factors drawn at each reset: the IP02's names, `km_kt`, and
    `joint_mass`, `m2`, `l2`, `b2`), `randomize_play` ((lo, hi) V), `task` (`"balance"`, the
    default, or `"swingup"`); `normalized_actions`;
    `dtype` (`np.float64` or `np.float32`); `render_mode` (`None`, `"human"` or `"rgb_array"`).
    Under `randomize=` the reset's `info["params"]` holds the episode's drawn parameters
    (`{"ip02": {...}, "upper": {...}}`, the serde form of `sip_dynamics::dip::DipParams`).

    ## Rendering
    As `SipEnv`'s: `"rgb_array"` makes `render()` return a 400 x 600 x 3 uint8 frame (the track
    and its limits, the cart, both links at their true angles, the upper as a rod of twice its
    centre-of-mass distance, an axle at the pivot and the joint, the voltage bar, and the time,
    both angles and the voltage in the top-left corner); `"human"` shows each step in a pygame
    window at the plant's real time (`pip install "sip_py[render]"`).

    ## Seeding
    `reset(seed=s)` seeds the native generator with `s` itself: an episode equals the Rust
    `DipEnv::new(config, s)` episode bit for bit. Pickling copies the whole simulation.
    """

    _native_type = _native.NativeDipEnv
    _caption = "sip: Quanser IP02 double inverted pendulum"

    @property
    def native(self) -> _native.NativeDipEnv:
        """The native environment."""
        return self._native


class DipVectorEnv(_Dip, _Batch):
    """`num_envs` double-pendulum environments stepped together by the Rust `DipBatchEnv` (the
    GIL released while it steps), with `DipEnv`'s keywords (rendering `rgb_array` only), plus
    `autoreset_mode`: `SipVectorEnv`'s class underneath, with the same modes and options.

    ## Autoreset
    `autoreset_mode` (declared in `metadata["autoreset_mode"]`), each mode identical to
    `gymnasium.vector.SyncVectorEnv` of `DipEnv`s in that mode (tested):
    `AutoresetMode.NEXT_STEP` (the default, as Gymnasium 1.x's), `SAME_STEP` (with
    `info["final_obs"]` and `info["final_info"]`) and `DISABLED` (with
    `reset(options={"reset_mask": mask})`), as `SipVectorEnv` describes them.
    `reset(options={"state": s})` starts every reset sub-environment at the true state `s`
    (shape (6,), or (num_envs, 6)). `reset(seed=s)` seeds sub-environment `i` with `s + i`.
    `max_episode_steps` (what `gymnasium.make_vec` passes) sets the truncation horizon. Its
    `info` carries no `params` (each sub-environment's drawn plant), as `SipVectorEnv`'s.

    ## Rendering
    `render_mode="rgb_array"`: `render()` returns one frame per sub-environment, each drawn as
    `DipEnv.render()` draws it (`gymnasium.make_vec(..., render_mode="rgb_array")` works).
    """

    _native_type = _native.NativeDipVectorEnv

    @property
    def native(self) -> _native.NativeDipVectorEnv:
        """The native batch."""
        return self._native
