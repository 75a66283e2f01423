"""The classical controllers of the Rust crate `sip-control`, for comparing with a learned
policy in Python: the discrete LQR (Quanser's weights by default), the cascaded PID, SDRE and
the energy swing-up with the LQR's catch, and the double pendulum's discrete LQR. The same
objects `sip eval` and `sip deploy` run, and `Controller.evaluate` runs `sip eval`'s held-out
scenarios on them.

    import sip_py
    env = sip_py.SipEnv()
    lqr = sip_py.Controller("lqr")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step([lqr(obs)])
"""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import _native
from .double import dip_env_config
from .env import env_config
from .errors import ConfigError
from .policy import _evaluate

__all__ = ["Controller", "CONTROLLERS"]

#: The controller names (the double pendulum's: `"lqr"`).
CONTROLLERS = ("lqr", "pid", "sdre", "swingup")

#: Quanser's LQR weights (Q diagonal on x, alpha, x_dot, alpha_dot; R on the voltage).
def _weights(pendulum: str) -> Tuple[Tuple[float, ...], float]:
    q, r = _native.default_lqr_weights(pendulum)
    return tuple(q), r


QUANSER_Q, QUANSER_R = _weights("single")
#: sip's LQR weights for the double pendulum (Q diagonal on x, alpha1, alpha2 and their rates).
DIP_Q, DIP_R = _weights("double")


class Controller:
    """A classical controller `name` (`"lqr"`, `"pid"`, `"sdre"`, `"swingup"`; with
    `pendulum="double"`, the double pendulum's `"lqr"`) designed for the plant with parameter
    overrides `params` (as `SipEnv(params=...)`, or `DipEnv(params=...)` for the double)
    sampled every `dt` seconds (0.02). `q` (4 values, 6 for the double) and `r` weight the LQR
    (the discrete DARE at `dt`), the SDRE and the swing-up's catch; Quanser's by default (sip's
    for the double). `controller(obs)` or `controller.control(obs)` gives the voltage for
    `[x, alpha, x_dot, alpha_dot]` (`[x, alpha1, alpha2, x_dot, alpha1_dot, alpha2_dot]`);
    `reset()` before each episode (the PID integrates). Bad settings raise `ConfigError`
    naming them."""

    def __init__(
        self,
        name: str,
        *,
        params: Optional[Mapping[str, float]] = None,
        dt: float = 0.02,
        q: Optional[Sequence[float]] = None,
        r: Optional[float] = None,
        pendulum: str = "single",
    ):
        if pendulum == "double":
            p = dip_env_config(params=params or {})["params"]
            q0, r0 = DIP_Q, DIP_R
        elif pendulum == "single":
            p = env_config(params=params or {})["params"]
            q0, r0 = QUANSER_Q, QUANSER_R
        else:
            raise ConfigError(f"pendulum must be 'single' or 'double', got {pendulum!r}")
        qs = [float(v) for v in (q0 if q is None else q)]
        if len(qs) != len(q0):
            raise ConfigError(f"q must have {len(q0)} entries, got {len(qs)}")
        rr = float(r0 if r is None else r)
        self._c = _native.NativeController(str(name), json.dumps(p), float(dt), qs, rr, pendulum)

    @property
    def name(self) -> str:
        """`lqr`, `pid`, `sdre` or `swingup`."""
        return self._c.name

    @property
    def pendulum(self) -> str:
        """`single` or `double`."""
        return self._c.pendulum

    @property
    def gain(self) -> Optional[np.ndarray]:
        """The discrete LQR gain `K` (`u = -K s`) of `lqr` and of the swing-up's catch."""
        g = self._c.gain
        return None if g is None else np.asarray(g)

    def control(self, obs: Any) -> float:
        """The command, V."""
        n = 6 if self.pendulum == "double" else 4
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.shape != (n,):
            raise ValueError(f"observation must have shape ({n},), got {np.shape(obs)}")
        return self._c.control(o.tolist())

    __call__ = control

    def reset(self) -> None:
        """Forget integrator and filter state."""
        self._c.reset()

    def evaluate(
        self,
        *,
        task: Optional[str] = None,
        scenarios: Optional[Sequence[str]] = None,
        episodes: int = 20,
        seed: int = 0,
        tap: float = 0.5,
        params: Optional[Mapping[str, float]] = None,
        label: Optional[str] = None,
    ) -> dict[str, Any]:
        """The held-out scenarios of `sip eval --controller NAME` (`sip eval --double
        --controller lqr` for the double pendulum) on a fresh controller of this design (this
        object's own state is left as it is), the GIL released: the same episodes, statistics
        and report, at this controller's `dt`. The plant is the one it was designed for, or,
        given `params`, the paper's plant with those overrides by name (as `sip eval --plant`
        beside `--design-plant`). The other settings are `Policy.evaluate`'s: `task` (default
        `"swingup"` for the swing-up controller, else `"balance"`), `scenarios`, `episodes`
        (20), `seed` (0), `tap` (0.5 rad/s), `label` (default `sip eval`'s: the name, with
        the weights where they are not the defaults). Returns the report as a dict, with
        `verdict` (the single pendulum's) and `gain` (the double pendulum's LQR's)."""
        return _evaluate(self._c.evaluate, task, scenarios, episodes, seed, tap, params, label)

    def __repr__(self) -> str:
        return f"Controller({self.name!r})"
