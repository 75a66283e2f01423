"""Stable-Baselines3 PPO beside sip's PPO, in one run, on the same plant (issue 15).

    .venv/bin/python -m pip install stable-baselines3   # torch; only this script needs it
    .venv/bin/python benches/sb3_ppo.py [--seeds 5] [--max-steps 2000000] [--precision f32]

Both train PPO with the same hyperparameters (those of `sip train --preset nominal --algo ppo`:
16 environments x 128 steps, 4 epochs of 4 minibatches of 512, Adam at 1e-3, gamma 0.99,
GAE lambda 0.95, clip 0.2, no entropy bonus, gradient norm 0.5, normalised advantages, running
observation normalisation, a 64-unit ReLU policy and a separate 64-unit ReLU value network) on
the paper's plant (`sip_py/QuanserSIP-v0`: the same Rust `Env`, reached through Gymnasium for
SB3) until the paper's criterion: the first episode that lasts 500 steps. The wall time to that
episode is compared seed by seed; SB3 runs on one thread (`torch.set_num_threads(1)`), and sip
trains single-threaded too (`RAYON_NUM_THREADS=1`, set before `sip_py` is imported). sip's
networks train in f32 as SB3's do (`--precision f64`: sip's f64 networks, the bits of its runs
before f32 became the default).

Differences that remain (neither library offers the other's choice): SB3's Gaussian has a
state-independent log-std parameter and samples `tanh`-free unclipped actions clipped by the
env; sip's network has a state-dependent std output (softplus). SB3's observation
normalisation is `VecNormalize(norm_reward=False)`. Each side counts its own trials (episodes
ended, over all environments).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import sip_py  # noqa: E402

try:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize
except ImportError:  # pragma: no cover - a bench script, not a test
    sys.exit(
        "this bench needs stable-baselines3 (and torch): "
        ".venv/bin/python -m pip install stable-baselines3"
    )

# `sip train --preset nominal --algo ppo`'s settings ([ppo] of the nominal preset).
HYPER = dict(
    n_envs=16,
    n_steps=128,
    n_epochs=4,
    minibatches=4,
    learning_rate=1e-3,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
    max_grad_norm=0.5,
)
SUCCESS_STEPS = 500


class FirstLongEpisode(BaseCallback):
    """Stops training at the first episode of SUCCESS_STEPS steps; counts episodes."""

    def __init__(self) -> None:
        super().__init__()
        self.trials = 0
        self.success = False

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is None:
                continue
            self.trials += 1
            if ep["l"] >= SUCCESS_STEPS:
                self.success = True
                return False
        return True


def sb3_run(seed: int, max_steps: int) -> tuple[bool, int, int, float]:
    torch.set_num_threads(1)
    venv = make_vec_env("sip_py/QuanserSIP-v0", n_envs=HYPER["n_envs"], seed=seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False, gamma=HYPER["gamma"])
    batch = HYPER["n_envs"] * HYPER["n_steps"]
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=HYPER["n_steps"],
        batch_size=batch // HYPER["minibatches"],
        n_epochs=HYPER["n_epochs"],
        learning_rate=HYPER["learning_rate"],
        gamma=HYPER["gamma"],
        gae_lambda=HYPER["gae_lambda"],
        clip_range=HYPER["clip_range"],
        ent_coef=HYPER["ent_coef"],
        max_grad_norm=HYPER["max_grad_norm"],
        normalize_advantage=True,
        policy_kwargs=dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=torch.nn.ReLU),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    # No output, and no folder: without a logger of its own, every `learn` makes an empty
    # SB3-<date> folder in the temporary directory.
    model.set_logger(Logger(folder=None, output_formats=[]))
    cb = FirstLongEpisode()
    t = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=cb)
    wall = time.perf_counter() - t
    return cb.success, cb.trials, int(model.num_timesteps), wall


def sip_run(seed: int, precision: str) -> tuple[bool, int, int, float]:
    r = sip_py.train(
        preset="nominal", algo={"name": "ppo", "precision": precision}, seed=seed, max_trials=200_000
    )
    return bool(r["success"]), int(r["trials"]), int(r["steps"]), float(r["wall_seconds"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--max-steps", type=int, default=2_000_000, help="SB3's step budget per seed")
    ap.add_argument("--precision", choices=["f32", "f64"], default="f32", help="sip's networks' scalar")
    args = ap.parse_args()
    gym.make("sip_py/QuanserSIP-v0").close()  # registered by importing sip_py
    rows = []
    for seed in range(args.seeds):
        s = sip_run(seed, args.precision)
        b = sb3_run(seed, args.max_steps)
        rows.append((seed, s, b))
        print(f"seed {seed}: sip {s}  sb3 {b}", file=sys.stderr, flush=True)
    print("| seed | sip: success / trials / env-steps / wall (s) | SB3: success / trials / env-steps / wall (s) | SB3 / sip wall |")
    print("|---:|---|---|---:|")
    ratios = []
    for seed, s, b in rows:
        ratio = b[3] / s[3] if s[0] and b[0] else float("nan")
        if not np.isnan(ratio):
            ratios.append(ratio)
        print(
            f"| {seed} | {s[0]} / {s[1]} / {s[2]} / {s[3]:.3f} | {b[0]} / {b[1]} / {b[2]} / {b[3]:.1f} | "
            f"{ratio:.0f}x |"
        )
    sip_ok = [s[3] for _, s, _ in rows if s[0]]
    sb3_ok = [b[3] for _, _, b in rows if b[0]]
    print()
    print(
        f"median wall to success: sip {statistics.median(sip_ok) if sip_ok else float('nan'):.3f} s "
        f"({len(sip_ok)}/{len(rows)} seeds), SB3 {statistics.median(sb3_ok) if sb3_ok else float('nan'):.1f} s "
        f"({len(sb3_ok)}/{len(rows)} seeds); median per-seed ratio "
        f"{statistics.median(ratios) if ratios else float('nan'):.0f}x (target >= 100x)"
    )


if __name__ == "__main__":
    main()
