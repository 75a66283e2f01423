#!/usr/bin/env python3
"""Bad-input audit of the `sip` and `train` binaries (the reliability table of docs/benchmarks.md).

Every numeric and path flag of every subcommand is given hostile values (NaN, infinities, huge
and negative numbers, the largest u64, text, empty strings, devices, directories, FIFOs,
endless streams); each run must end by itself within the time limit with exit status 0, 1 or 2
(never a panic, exit 101, or a signal), and a run that fails must say why on stderr. Exit 2
is a refusal of bad input (nothing was done), exit 1 a run that went ahead and failed (e.g. the
trial cap of a deliberately short training run). Prints one line per class of input and the totals.

    cargo build --release && python3 benches/reliability.py [--bin target/release]
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
import tempfile
import time

HOSTILE = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "18446744073709551615", "abc", "", "1e-320"]


def cases(tmp: str) -> list[tuple[str, list[str]]]:
    policy = os.path.join(tmp, "p.json")
    fifo = os.path.join(tmp, "fifo")
    out: list[tuple[str, list[str]]] = []
    numeric = {
        "simulate": (["simulate", "--initial", "0,0.05,0,0", "--steps", "20"], ["--dt", "--steps"]),
        "train": (["train", "--quiet", "--max-trials", "3", "--eval-episodes", "1", "--eval-seconds", "0.1", "--out", os.path.join(tmp, "run")],
                  ["--lr", "--gamma", "--entropy-coef", "--norm-eps", "--failure-reward", "--hidden", "--mean-scale",
                   "--std-scale", "--std-floor", "--restart-after", "--polish-trials", "--polish-lr", "--eval-episodes",
                   "--eval-seconds", "--tap-alpha-dot", "--seed", "--max-trials", "--success-steps"]),
        "train conditions": (["train", "--quiet", "--max-trials", "3", "--eval-episodes", "1", "--eval-seconds", "0.1", "--out", os.path.join(tmp, "run")],
                  ["--dt", "--curriculum-trials", "--velocity-filter", "--delay", "--voltage-noise", "--tap-rate", "--tap-max",
                   "--reward-alive", "--reward-x", "--reward-x-dot", "--reward-alpha", "--reward-alpha-dot", "--reward-volts",
                   "--gate-episodes", "--gate-seconds", "--gate-min-survival", "--gate-every", "--gate-max-rms-x",
                   "--batch-episodes", "--directions", "--top", "--noise"]),
        "train ppo": (["train", "--quiet", "--algo", "ppo", "--max-trials", "3", "--eval-episodes", "1", "--eval-seconds", "0.1", "--out", os.path.join(tmp, "run")],
                  ["--lr", "--gamma", "--clip", "--gae-lambda", "--epochs", "--minibatches", "--n-envs", "--rollout-steps"]),
        "sweep": (["sweep", "--quiet", "--lrs", "0.01", "--gammas", "0.95", "--seeds", "1", "--max-trials", "3", "--out", os.path.join(tmp, "sweep")],
                  ["--seeds", "--threads", "--lrs", "--gammas"]),
        "eval": (["eval", "--controller", "lqr", "--scenario", "nominal", "--episodes", "1"], ["--episodes", "--seed", "--tap", "--r", "--q"]),
        "lqr": (["lqr"], ["--r", "--q", "--dt"]),
        "policy": (["policy", "--weights", policy, "--obs", "0,0,0,0"], ["--obs"]),
        "deploy": (["deploy", "--port", "/nonexistent/tty", "--controller", "lqr"],
                   ["--rate", "--duration", "--max-volts", "--slew", "--cart-limit", "--pendulum-limit",
                    "--sensor-timeout-ms", "--cutoff", "--baud", "--rt-priority", "--cpu", "--q", "--r"]),
        "monitor": (["monitor", "--port", "/nonexistent/tty"], ["--rate", "--duration", "--sensor-timeout-ms", "--baud"]),
        "rig": (["rig", "--pty", "--connect-timeout", "0.2", "--duration", "0.5"],
                ["--rate", "--duration", "--watchdog-ms", "--tap", "--tap-time", "--play", "--seed", "--drop-every",
                 "--corrupt-every", "--delay-every", "--delay-ms", "--silent-after", "--hangup-after",
                 "--connect-timeout", "--device-cart-limit", "--device-angle-limit"]),
        "rig standalone": (["rig", "--pty", "--standalone", "lqr", "--connect-timeout", "0.2", "--duration", "0.5"],
                           ["--rate", "--device-cart-limit", "--device-angle-limit", "--watchdog-ms"]),
    }
    for name, (base, flags) in numeric.items():
        for flag, value in itertools.product(flags, HOSTILE):
            if flag == "--lqr" and name == "lqr":
                continue
            if name == "lqr" and flag == "--dt":
                out.append((f"{name} numbers", base + ["--discrete", flag, value]))
            else:
                out.append((f"{name} numbers", base + [flag, value]))
    # Vectors with the wrong length or hostile entries.
    for value in ["1,2", "1,2,3,4,5", "nan,0,0,0", "1e308,0,0,0", "0,0,0,", ",,,"]:
        out.append(("state vectors", ["simulate", "--initial", value, "--steps", "3"]))
        out.append(("state vectors", ["policy", "--weights", policy, "--obs", value]))
        out.append(("state vectors", ["rig", "--pty", "--connect-timeout", "0.2", "--initial", value]))
        out.append(("state vectors", ["lqr", "--q", value]))
    # Files: missing, directories, devices, endless streams, FIFOs without a writer, garbage.
    garbage = os.path.join(tmp, "garbage.json")
    with open(garbage, "w") as f:
        f.write('{"format": "sip-policy", "version": 1, "hidden": 64, "W1": "x"}')
    big = os.path.join(tmp, "big.json")
    with open(big, "w") as f:
        f.write("[" * 100000)
    for path in ["/nonexistent/p.json", tmp, "/dev/zero", "/dev/null", garbage, big]:
        out.append(("weight files", ["policy", "--weights", path, "--obs", "0,0,0,0"]))
        out.append(("weight files", ["eval", "--weights", path, "--episodes", "1", "--scenario", "nominal"]))
        out.append(("weight files", ["export", "--weights", path, "--format", "all", "--out", os.path.join(tmp, "x")]))
        out.append(("weight files", ["deploy", "--weights", path, "--port", "/nonexistent"]))
        out.append(("weight files", ["rig", "--pty", "--standalone-weights", path, "--connect-timeout", "0.2"]))
        out.append(("logs", ["plot", "--log", path, "--out", os.path.join(tmp, "plot.svg")]))
        out.append(("config files", ["train", "--config", path, "--out", os.path.join(tmp, "c")]))
        out.append(("voltage files", ["simulate", "--initial", "0,0,0,0", "--voltages", path]))
    for path in [tmp, "/proc/self/nope/x", os.path.join(garbage, "sub"), "/dev/full"]:
        out.append(("destinations", ["eval", "--controller", "lqr", "--episodes", "1", "--scenario", "nominal", "--json", path]))
        out.append(("destinations", ["policy", "--weights", path, "--init", "1"]))
        out.append(("destinations", ["train", "--quiet", "--out", path]))
        out.append(("destinations", ["deploy", "--port", "/nonexistent", "--controller", "lqr", "--log", path]))
        out.append(("destinations", ["export", "--weights", policy, "--format", "c", "--out", path]))
        out.append(("destinations", ["monitor", "--port", "/nonexistent", "--log", path]))
    # FIFOs without a writer or reader, given for real to every input and output (issue 26.4).
    for argv in [
        ["policy", "--weights", fifo, "--obs", "0,0,0,0"],
        ["eval", "--weights", fifo, "--episodes", "1", "--scenario", "nominal"],
        ["eval", "--controller", "lqr", "--episodes", "1", "--scenario", "nominal", "--json", fifo],
        ["train", "--config", fifo, "--out", os.path.join(tmp, "f")],
        ["train", "--plant", fifo, "--out", os.path.join(tmp, "f")],
        ["simulate", "--initial", "0,0,0,0", "--voltages", fifo],
        ["deploy", "--port", "/nonexistent", "--controller", "lqr", "--log", fifo],
        ["rig", "--pty", "--plant", fifo, "--connect-timeout", "0.2"],
        ["identify", "--log", fifo, "--out", os.path.join(tmp, "plant.toml")],
        ["export", "--weights", fifo, "--format", "c", "--out", os.path.join(tmp, "x")],
    ]:
        out.append(("FIFOs", argv))
    # Weight files that would change what reaches the motor without a word (issue 26.5).
    good = open(policy).read()
    for name, text in [
        ("dup", good.replace('"mean_scale":', '"mean_scale": 10.0, "mean_scale":', 1)),
        ("v1-fields", good.replace('"format"', '"hidden": 64, "format"', 1)),
        ("overflow", good.replace('"mean_scale": 1.0', '"mean_scale": 3e38', 1)),
        ("foreign", good.replace('"format"', '"gain": 2.0, "format"', 1)),
    ]:
        path = os.path.join(tmp, f"{name}.json")
        with open(path, "w") as f:
            f.write(text)
        out.append(("tampered weights", ["policy", "--weights", path, "--obs", "0,0,0,0"]))
        out.append(("tampered weights", ["eval", "--weights", path, "--episodes", "1", "--scenario", "nominal"]))
    # Plant files and logs of the identification (issue 27).
    plants = {
        "negative": '[params]\nlp = -1.0\n',
        "unknown": '[params]\nlq = 1.0\n',
        "offset": '[offsets]\nvolts = 5.0\n',
        "noformat": '',
    }
    for name, body in plants.items():
        path = os.path.join(tmp, f"{name}.toml")
        with open(path, "w") as f:
            f.write(('format = "sip-plant"\nversion = 1\n' if name != "noformat" else "") + body)
        out.append(("plant files", ["train", "--plant", path, "--max-trials", "3", "--out", os.path.join(tmp, "pl")]))
        out.append(("plant files", ["eval", "--plant", path, "--controller", "lqr", "--episodes", "1", "--scenario", "nominal"]))
        out.append(("plant files", ["rig", "--pty", "--plant", path, "--connect-timeout", "0.2"]))
    header = "t_s,seq,device_time_us,cart_counts,pendulum_counts,x,alpha,x_dot,alpha_dot,requested_v,command_v,status,latency_us\n"
    logs = {
        "short": header + "".join(f"0,{k},{k * 20000},0,0,0,3.14,0,0,0,0,1,1\n" for k in range(10)),
        "gap": header + "".join(f"0,{k if k < 100 else k + 1},{k * 20000},0,0,0,3.14,0,0,0,1,1,1\n" for k in range(200)),
        "saturated": header + "".join(f"0,{k},{k * 20000},0,0,0,3.14,0,0,0,10,1,1\n" for k in range(200)),
        "columns": "t_s,seq,x\n0,0,0\n",
        "nan": header + "".join(f"0,{k},{k * 20000},0,0,nan,3.14,0,0,0,1,1,1\n" for k in range(200)),
        "still": header + "".join(f"0,{k},{k * 20000},0,0,0,3.14,0,0,0,0,1,1\n" for k in range(300)),
    }
    for name, body in logs.items():
        path = os.path.join(tmp, f"{name}.csv")
        with open(path, "w") as f:
            f.write(body)
        out.append(("identification logs", ["identify", "--log", path, "--out", os.path.join(tmp, "fit.toml")]))
    for flag in ["--amplitude", "--cart-seconds", "--swing-seconds", "--box-m", "--swing-deg", "--band"]:
        for value in ["nan", "-1", "1e308", "abc"]:
            out.append(("excite numbers", ["excite", "--port", "/nonexistent", "--log", os.path.join(tmp, "e.csv"), flag, value]))
    # Names.
    for bad in ["", "LQR", "mpc", "../../etc/passwd", "nominal\n"]:
        out.append(("names", ["eval", "--controller", bad]))
        out.append(("names", ["eval", "--controller", "lqr", "--scenario", bad]))
        out.append(("names", ["export", "--weights", policy, "--format", bad, "--out", tmp]))
        out.append(("names", ["simulate", "--initial", "0,0,0,0", "--steps", "1", "--integrator", bad]))
        out.append(("names", ["train", "--preset", bad]))
        out.append(("names", ["train", "--algo", bad]))
        out.append(("names", ["sweep", "--algos", f"vpg,{bad}", "--seeds", "1", "--max-trials", "3", "--out", os.path.join(tmp, "r2")]))
        out.append(("names", ["train", "--set", f"{bad}=1", "--max-trials", "3", "--out", os.path.join(tmp, "r2")]))
        out.append(("names", ["train", "--randomize", f"{bad}=0.9,1.1", "--max-trials", "3", "--out", os.path.join(tmp, "r2")]))
    # Ranges and NAME=VALUE lists.
    for value in ["1.2,0.8", "-1,1", "nan,1", "1", "1,2,3", "0.5,inf", ""]:
        out.append(("ranges", ["train", "--quiet", "--max-trials", "3", "--randomize", f"lp={value}", "--out", os.path.join(tmp, "r2")]))
        out.append(("ranges", ["train", "--quiet", "--max-trials", "3", "--play", value, "--out", os.path.join(tmp, "r2")]))
        out.append(("ranges", ["train", "--quiet", "--max-trials", "3", "--sensor-noise", value, "--out", os.path.join(tmp, "r2")]))
        out.append(("ranges", ["train", "--quiet", "--max-trials", "3", "--param", f"lp={value}", "--out", os.path.join(tmp, "r2")]))
        out.append(("ranges", ["train", "--quiet", "--max-trials", "3", "--set", f"ars.step={value}", "--out", os.path.join(tmp, "r2")]))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release")
    ap.add_argument("--timeout", type=float, default=20.0)
    args = ap.parse_args()
    sip = os.path.join(args.bin, "sip")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sip, "policy", "--weights", os.path.join(tmp, "p.json"), "--init", "1"], check=True)
        os.mkfifo(os.path.join(tmp, "fifo"))
        results: dict[str, dict[str, int]] = {}
        bad: list[str] = []
        started = time.time()
        for group, argv in cases(tmp):
            r = results.setdefault(group, {"tried": 0, "ok": 0, "failed": 0, "error": 0, "panic": 0, "hang": 0})
            r["tried"] += 1
            try:
                p = subprocess.run([sip, *argv], capture_output=True, timeout=args.timeout, stdin=subprocess.DEVNULL)
            except subprocess.TimeoutExpired:
                r["hang"] += 1
                bad.append(f"hang: {argv}")
                continue
            err = p.stderr.decode(errors="replace")
            if p.returncode == 101 or "panicked" in err or p.returncode < 0:
                r["panic"] += 1
                bad.append(f"panic ({p.returncode}): {argv}\n{err}")
            elif p.returncode == 0:
                r["ok"] += 1
            else:
                r["error" if p.returncode == 2 else "failed"] += 1
                if not err.strip():
                    bad.append(f"silent failure ({p.returncode}): {argv}")
    keys = ["tried", "ok", "failed", "error", "panic", "hang"]
    total = {k: sum(r[k] for r in results.values()) for k in keys}
    print("| inputs | tried | ran (exit 0) | ran and failed (exit 1) | refused (exit 2) | panics | hangs |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for group, r in list(results.items()) + [("**all**", total)]:
        print(f"| {group} | " + " | ".join(str(r[k]) for k in keys) + " |")
    print(f"\n{time.time() - started:.1f} s")
    for b in bad:
        print(b, file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
