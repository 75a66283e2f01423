"""Policies, open-loop simulation and training."""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Mapping, Optional, Sequence, Union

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
    """A Gaussian MLP policy (the paper's 4-64-2 ReLU network, or any depth with declared
    activations and input layout; mean and softplus std), loaded from or saved to the
    `sip-policy` JSON weight file (version 2; version-1 files are converted on loading);
    inference is the Rust f32 no-alloc path that is deployed."""

    __slots__ = ("_p",)

    def __init__(self, native: _native.Policy):
        self._p = native

    @classmethod
    def load(cls, path: PathLike) -> "Policy":
        """Read a weight file; raises `WeightFileError` naming the problem."""
        return cls(_native.Policy.load(os.fspath(path)))

    @classmethod
    def from_json(cls, text: str) -> "Policy":
        """Parse weight-file JSON text (version 2, or a version-1 file of the 4-H-2 network)."""
        return cls(_native.Policy.from_json(text))

    @classmethod
    def from_sb3(cls, model: Any, *, voltage_limit: float = 10.0) -> "Policy":
        """A Stable-Baselines3 `MlpPolicy` (PPO, A2C: any depth, tanh or ReLU) as a sip policy:
        a weight file whose mean is SB3's deterministic action, so that `sip eval`,
        `sip deploy` and the firmware run it. The SB3 policy must see `SipEnv`'s observation
        `[x, alpha, x_dot, alpha_dot]` (a `FlattenExtractor`, no `VecNormalize`) and output one
        voltage action; with normalised actions (`Box(-1, 1)`) the mean is scaled by
        `voltage_limit` (10 V), with volts (`Box(-10, 10)`) it is taken as is. SB3's
        state-independent `log_std` becomes the std output's bias."""
        pol = getattr(model, "policy", model)
        extractor = type(getattr(pol, "features_extractor", None)).__name__
        if extractor != "FlattenExtractor":
            raise ConfigError(f"from_sb3: the features extractor must be FlattenExtractor, got {extractor}")
        if getattr(pol, "use_sde", False) or getattr(pol, "squash_output", False):
            raise ConfigError("from_sb3: gSDE and squashed outputs are not supported (a Gaussian MlpPolicy is)")

        def arr(t: Any) -> np.ndarray:
            if hasattr(t, "detach"):
                t = t.detach().cpu().numpy()
            return np.asarray(t, dtype=np.float64)

        layers: list[dict[str, Any]] = []
        pending: Optional[dict[str, Any]] = None
        for m in pol.mlp_extractor.policy_net:
            kind = type(m).__name__
            if kind == "Linear":
                if pending is not None:
                    layers.append({**pending, "activation": "identity"})
                pending = {"W": arr(m.weight).tolist(), "b": arr(m.bias).tolist()}
            elif kind in ("Tanh", "ReLU") and pending is not None:
                layers.append({**pending, "activation": kind.lower()})
                pending = None
            else:
                raise ConfigError(f"from_sb3: unsupported layer {kind} in the policy network (Linear, Tanh, ReLU are)")
        if pending is not None:
            layers.append({**pending, "activation": "identity"})
        head_w, head_b = arr(pol.action_net.weight), arr(pol.action_net.bias)
        if head_w.shape[0] != 1:
            raise ConfigError(f"from_sb3: the action must be one voltage, got {head_w.shape[0]} outputs")
        n_in = len(layers[-1]["b"]) if layers else head_w.shape[1]
        first_in = len(layers[0]["W"][0]) if layers else head_w.shape[1]
        if first_in != 4:
            raise ConfigError(f"from_sb3: the observation must be SipEnv's 4 numbers, got {first_in}")
        high = float(np.asarray(pol.action_space.high).reshape(-1)[0])
        if not (np.isfinite(high) and high > 0):
            raise ConfigError(f"from_sb3: the action space must be a bounded Box, got high={high}")
        mean_scale = float(voltage_limit) / high
        floor = 1e-3
        std_v = float(np.exp(arr(pol.log_std).reshape(-1)[0])) * mean_scale
        b_std = float(np.log(np.expm1(max(std_v - floor, 1e-6))))
        layers.append({"W": [head_w[0].tolist(), [0.0] * n_in], "b": [float(head_b[0]), b_std], "activation": "identity"})
        doc = {
            "format": "sip-policy", "version": 2, "inputs": "state", "layers": layers,
            "obs_scale": [1.0, 1.0, 1.0, 1.0], "mean_scale": mean_scale, "std_scale": 1.0, "std_floor": floor,
            "metadata": {"source": "stable-baselines3", "class": type(model).__name__, "sb3_action_high": high},
        }
        return cls.from_json(json.dumps(doc))

    @property
    def version(self) -> int:
        """The weight file's format version as this policy is written: 2 (a version-1 file is
        converted on loading)."""
        return self._p.version

    @property
    def widths(self) -> list[int]:
        """Layer widths, inputs first (the paper's network: `[4, 64, 2]`)."""
        return list(self._p.widths)

    @property
    def inputs(self) -> str:
        """The input layout: `"state"` (`[x, alpha, x_dot, alpha_dot]`) or `"sin_cos"`
        (`[x, sin alpha, cos alpha, x_dot, alpha_dot]`)."""
        return self._p.inputs

    @property
    def task(self) -> Optional[str]:
        """The task it was trained for (`"balance"`, `"swingup"`), or None when the file does
        not say."""
        return self._p.task

    @property
    def sample_period_s(self) -> Optional[float]:
        """The control period it was trained at, s, or None when the file does not say."""
        return self._p.sample_period_s

    def to_json(self) -> str:
        """The weight file as JSON text."""
        return self._p.to_json()

    def save(self, path: PathLike) -> None:
        """Write the weight file atomically."""
        self._p.save(os.fspath(path))

    @property
    def hidden(self) -> int:
        """Hidden units H (the first hidden layer's width)."""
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
        """The held-out scenarios of `sip eval` on this policy (its mean action, by the f32
        inference that is deployed), the GIL released: the same episodes, statistics and report
        as `sip eval --weights FILE --json` (or `sip eval --double` for a policy of the double
        pendulum's inputs), on the nominal plant with `params` overrides by name, at the
        period the policy was trained at.

        `task` is `"balance"` or `"swingup"` (default: the task the weight file records,
        else the balance); `scenarios` names some of the task's (default all of them);
        `episodes` per scenario (20), `seed` of the initial states and noise (0), `tap` the
        `tap` scenario's pendulum tap in rad/s (0.5). Returns the report: `controller`
        (`label`, default `"policy"`), `plant` (`"single"` or `"double"`), `task`, `seed`,
        `episodes`, `settings`, `scenarios` (one dict per scenario: `survival_rate`,
        `rms_volts`, ... as in `sip eval --json`), `complete`, `wall_seconds`, `verdict` (the single pendulum's
        verdict line; None for the double) and `gain` (None). Raises `ConfigError` naming a bad
        setting or a scenario the policy's task does not have; Ctrl-C raises `KeyboardInterrupt`.
        A Stable-Baselines3 policy goes through `Policy.from_sb3` first."""
        return _evaluate(self._p.evaluate, task, scenarios, episodes, seed, tap, params, label)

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

    Keywords are the `config.toml` settings of `train` (`seed`, `max_trials`, `hidden`, tables as
    dicts: `algo={"name": "ppo", "clip": 0.1}` (or only the name, `algo="ppo"`, which takes the
    preset's settings of that algorithm), `randomize={"lp": (0.8, 1.2)}`, `gate={"episodes": 30}`,
    ...; the forms of earlier files too: a table named after the run's algorithm, `ppo={...}`,
    and the flat VPG names `lr`, `gamma`, ...; see `default_train_settings()`), plus `preset` = "default" (the robust recipe, the default),
    "nominal" (VPG, the paper's one-trial criterion on the nominal plant), "paper" or "swingup"
    (the learned swing-up: `task="swingup"`, PPO on a full-angle version-2 network, the
    `swingup={...}` table), "family" or "double" (the double pendulum's balance,
    `pendulum="double"`: ARS on the six states; its policy takes rows of six). Returns the summary: `task`, `algo`, `success`, `trials`, `steps`,
    `restarts`, `best_length`, `wall_seconds`, `steps_per_second`, `isa`, `gate`, `config`, `history`
    (numpy arrays per trial, the episode `return` among them) and `policy` (a `Policy`).
    Ctrl-C raises `KeyboardInterrupt`.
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


def _evaluate(
    native: Callable[[str], str],
    task: Optional[str],
    scenarios: Optional[Sequence[str]],
    episodes: int,
    seed: int,
    tap: float,
    params: Optional[Mapping[str, float]],
    label: Optional[str],
) -> dict[str, Any]:
    """`Policy.evaluate` and `Controller.evaluate`: the settings to the native evaluation as
    JSON, its report back as a dict."""
    settings = {
        "task": task,
        "scenarios": list(scenarios) if scenarios is not None else [],
        "episodes": episodes,
        "seed": seed,
        "tap": tap,
        "params": dict(params) if params is not None else None,
        "label": label,
    }
    try:
        text = json.dumps(settings, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"evaluate: every setting must be a finite number, name or list of names ({e})") from None
    return json.loads(native(text))
