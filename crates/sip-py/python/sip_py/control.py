"""The classical controllers of the Rust crate `sip-control`, for comparing with a learned
policy in Python: the discrete LQR (Quanser's weights by default), the cascaded PID, SDRE and
the energy swing-up with the LQR's catch. The same objects `sip eval` and `sip deploy` run.

    import sip_py
    env = sip_py.SipEnv()
    lqr = sip_py.Controller("lqr")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step([lqr(obs)])
"""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from . import _native
from .env import env_config

__all__ = ["Controller", "CONTROLLERS"]

#: The controller names.
CONTROLLERS = ("lqr", "pid", "sdre", "swingup")

#: Quanser's LQR weights (Q diagonal on x, alpha, x_dot, alpha_dot; R on the voltage).
QUANSER_Q = (0.75, 4.0, 0.0, 0.0)
QUANSER_R = 3e-4


class Controller:
    """A classical controller `name` (`"lqr"`, `"pid"`, `"sdre"`, `"swingup"`) for the plant with
    parameter overrides `params` (as `SipEnv(params=...)`) sampled every `dt` seconds (0.02).
    `q` (4 values) and `r` weight the LQR (the discrete DARE at `dt`), the SDRE and the
    swing-up's catch; Quanser's by default. `controller(obs)` or `controller.control(obs)` gives
    the voltage for `[x, alpha, x_dot, alpha_dot]`; `reset()` before each episode (the PID
    integrates). Bad settings raise `ConfigError` naming them."""

    def __init__(
        self,
        name: str,
        *,
        params: Optional[Mapping[str, float]] = None,
        dt: float = 0.02,
        q: Sequence[float] = QUANSER_Q,
        r: float = QUANSER_R,
    ):
        p = env_config(params=params or {})["params"]
        qs = [float(v) for v in q]
        if len(qs) != 4:
            from .errors import ConfigError

            raise ConfigError(f"q must have 4 entries, got {len(qs)}")
        self._c = _native.NativeController(str(name), json.dumps(p), float(dt), qs, float(r))

    @property
    def name(self) -> str:
        """`lqr`, `pid`, `sdre` or `swingup`."""
        return self._c.name

    @property
    def gain(self) -> Optional[np.ndarray]:
        """The discrete LQR gain `K` (`u = -K s`) of `lqr` and of the swing-up's catch."""
        g = self._c.gain
        return None if g is None else np.asarray(g)

    def control(self, obs: Any) -> float:
        """The command, V."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.shape != (4,):
            raise ValueError(f"observation must have shape (4,), got {np.shape(obs)}")
        return self._c.control(o.tolist())

    __call__ = control

    def reset(self) -> None:
        """Forget integrator and filter state."""
        self._c.reset()

    def __repr__(self) -> str:
        return f"Controller({self.name!r})"
