"""Python-side throughput of sip_py beside Gymnasium's CartPole, in one run (issue 5).

    .venv/bin/python benches/python_env.py [--quick]

Prints a Markdown table: single-env `step` through `SipEnv`, through the raw native object,
and through Gymnasium's CartPole-v1; vector steps of `SipVectorEnv` and Gymnasium's numpy
`CartPoleVectorEnv` at 1024 and 4096 envs. Actions are fixed arrays (no sampling cost);
episodes autoreset as they end. Each figure is the best of several repeats.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv, CartPoleVectorEnv

import sip_py


def best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def single(env, action, steps: int) -> float:
    env.reset(seed=0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset()

    return best_of(run, 5) / steps


def native_single(env, steps: int) -> float:
    native = env.native
    env.reset(seed=0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = native.step_volts(0.0)
            if term or trunc:
                native.reset()

    return best_of(run, 5) / steps


def vector(envs, actions, steps: int) -> float:
    envs.reset(seed=0)

    def run():
        for _ in range(steps):
            envs.step(actions)

    return best_of(run, 5) / steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    n1 = 2_000 if args.quick else 100_000
    nv = 20 if args.quick else 300
    rows = []
    sip = sip_py.SipEnv()
    rows.append(("SipEnv.step (Python wrapper)", single(sip, np.array([0.0]), n1) * 1e6, "us/step", "<= 2 us"))
    rows.append(("NativeEnv.step_volts (raw native)", native_single(sip, n1) * 1e6, "us/step", "<= 0.5 us"))
    cp = CartPoleEnv()
    rows.append(("Gymnasium CartPole-v1 step", single(cp, 1, n1) * 1e6, "us/step", "(~5 us)"))
    from gymnasium.vector import AutoresetMode

    for n in (1024, 4096):
        for mode, target in ((AutoresetMode.NEXT_STEP, ">= 100M at 4096"), (AutoresetMode.SAME_STEP, "")):
            v = sip_py.SipVectorEnv(n, autoreset_mode=mode)
            t = vector(v, np.zeros((n, 1)), nv)
            rows.append((f"SipVectorEnv.step, {n} envs, {mode.name}", n / t / 1e6, "M env-steps/s", target if n == 4096 else ""))
        c = CartPoleVectorEnv(num_envs=n)
        t = vector(c, np.ones(n, dtype=np.int64), nv)
        rows.append((f"Gymnasium CartPoleVectorEnv.step, {n} envs", n / t / 1e6, "M env-steps/s", "(NEXT_STEP)" if n == 4096 else ""))
    print(f"sip_py {sip_py.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}")
    print("| what | measured | unit | target |")
    print("|---|---:|---|---|")
    for name, val, unit, target in rows:
        print(f"| {name} | {val:.3g} | {unit} | {target} |")


if __name__ == "__main__":
    main()
