"""Policies, open-loop simulation and training."""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Union

import numpy as np

from . import _native
from .errors import ConfigError

__all__ = ["Policy", "simulate", "train"]

PathLike = Union[str, "os.PathLike[str]"]


def simulate(
    initial: Any, voltages: Any, integrator: str = "semi-implicit", dt: float = 0.02, terminate: bool = False
) -> np.ndarray:
    """The (N+1, 4) float64 trajectory `[x, alpha, x_dot, alpha_dot]` from `initial` under the
    N `voltages` (V, clipped to +-10), with the default parameters: the same numbers as
    `sip simulate` (with `terminate=True` it stops at the step that fails)."""
    return _native.simulate(initial, voltages, integrator, dt, terminate)


class Policy:
    """A Gaussian MLP policy (4-H-2, ReLU; mean and softplus std), loaded from or saved to the
    `sip-policy` JSON weight file; inference is the Rust f32 no-alloc path."""

    __slots__ = ("_p",)

    def __init__(self, native: _native.Policy):
        self._p = native

    @classmethod
    def load(cls, path: PathLike) -> "Policy":
        """Read a weight file; raises `WeightFileError` naming the problem."""
        return cls(_native.Policy.load(os.fspath(path)))

    @classmethod
    def from_json(cls, text: str) -> "Policy":
        """Parse weight-file JSON text."""
        return cls(_native.Policy.from_json(text))

    def to_json(self) -> str:
        """The weight file as JSON text."""
        return self._p.to_json()

    def save(self, path: PathLike) -> None:
        """Write the weight file atomically."""
        self._p.save(os.fspath(path))

    @property
    def hidden(self) -> int:
        """Hidden units H."""
        return self._p.hidden

    @property
    def scaling(self) -> dict[str, Any]:
        """`obs_scale`, `mean_scale`, `std_scale` (V) and `std_floor` (V)."""
        return json.loads(self._p.scaling_json)

    @property
    def metadata(self) -> dict[str, Any]:
        """The weight file's free-form metadata."""
        return json.loads(self._p.metadata_json)

    def mean_action(self, obs: Any) -> Any:
        """The deterministic action (V): a float for shape (4,), an (N,) array for (N, 4)."""
        return self._p.mean_action(obs)

    def distribution(self, obs: Any) -> Any:
        """`(mean, std)` in volts: floats for shape (4,), (N,) arrays for (N, 4)."""
        return self._p.distribution(obs)

    def sample(self, obs: Any, rng: Optional[np.random.Generator] = None) -> Any:
        """A draw `mean + std * z`, `z ~ N(0, 1)` from `rng` (numpy's default generator when
        None), V: a float for shape (4,), an (N,) array for (N, 4). Not clipped."""
        mean, std = self._p.distribution(obs)
        g = rng if rng is not None else np.random.default_rng()
        z = g.standard_normal(np.shape(mean))
        return float(mean + std * z) if np.ndim(mean) == 0 else np.asarray(mean) + np.asarray(std) * z

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3's `predict`: actions of shape (1,) for an observation of shape (4,)
        or (N, 1) for (N, 4), in volts (the mean, or a draw with `deterministic=False`), and no
        recurrent state."""
        a = self.mean_action(observation) if deterministic else self.sample(observation)
        out = np.asarray(a, dtype=np.float64).reshape(-1, 1)
        return (out[0] if np.ndim(a) == 0 else out), None

    def __call__(self, obs: Any) -> Any:
        return self._p.mean_action(obs)

    def __repr__(self) -> str:
        return repr(self._p)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"setting of type {type(v).__name__} is not JSON-serialisable")


def train(**settings: Any) -> dict[str, Any]:
    """Train a policy with the Rust trainer, the GIL released.

    Keywords are the `config.toml` settings of `train` (`seed`, `algo` = "vpg", "ppo" or "ars",
    `max_trials`, `hidden`, tables as dicts: `vpg={"lr": 0.01}`, `randomize={"lp": (0.8, 1.2)}`,
    `gate={"episodes": 30}`, ...; the flat VPG names `lr`, `gamma`, ... of earlier files too;
    see `default_train_settings()`), plus `preset` = "default" (the robust recipe, the default),
    "nominal" (VPG, the paper's one-trial criterion on the nominal plant) or "paper". Returns the
    summary: `algo`, `success`, `trials`, `steps`, `restarts`, `best_length`, `wall_seconds`,
    `steps_per_second`, `gate`, `config`, `history` (numpy arrays per trial) and `policy` (a
    `Policy`). Ctrl-C raises `KeyboardInterrupt`.
    """
    try:
        text = json.dumps(settings, default=_jsonable, allow_nan=False)
    except ValueError:
        raise ConfigError("every setting must be finite (got NaN or infinity)") from None
    summary_json, native = _native.train(text)
    summary = json.loads(summary_json)
    summary["history"] = {k: np.asarray(v) for k, v in summary["history"].items()}
    summary["policy"] = Policy(native)
    return summary


def default_train_settings() -> dict[str, Any]:
    """The default training settings (the `train` binary's defaults)."""
    return json.loads(_native.default_train_config())
