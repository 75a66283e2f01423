#!/usr/bin/env python3
"""The double pendulum's identification study (docs/identification.md): `sip excite --double` and
`sip identify --double` on double pendulums the script draws and does not tell `sip`, each served
by `sip rig --pty --fast --double --task swingup --plant HIDDEN` (lock-step: the study is about
the fit, not the clock).

For each plant: the lower link's `lp`, `mp`, `bp` and the cart's Coulomb friction drawn, the upper
link's `joint_mass` (0 or 0.03-0.2 kg), `m2` 0.05-0.3 kg, `l2` 0.08-0.35 m, `b2` 0.5-5 mN m s/rad
and `tc2` (0 or 0.5-3 mN m), a pivot encoder offset and an amplifier bias. Then, by `--path`:

* `known`: the cart and the lower link are given to `sip identify --double` as they are (the
  rig's own file without `[upper]`): the fitted upper link against the truth, parameter by
  parameter;
* `whole` (the lab's path): step 1 on the single pendulum the rig is with its upper link off (the
  joint block left on the lower link: the rod of the same first moment and inertia), `sip excite`
  and `sip identify`; step 2 on the double pendulum, `sip excite --double` and `sip identify
  --double --prior` step 1's file. The fitted plant's parameters are not the truth's one by one
  (the single pendulum's fit realises its groups at the paper's translating mass, and the joint
  block is in its lower link), so the fit is judged on what the motions depend on: every
  coefficient of the double pendulum's equations of motion over its translating mass.

Usage: python3 benches/identify_double.py [--path known|whole] [--plants 12] [--seed 2] [--only N]
(after `cargo build --release`). Prints one row per plant (each quantity's relative error) and
the worst of each.
"""

import argparse
import os
import random
import subprocess
import sys
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIP = os.environ.get("SIP_BIN") or os.path.join(ROOT, "target", "release", "sip")

PAPER = dict(bp=0.0024, beq=5.4, g=9.8, jm=3.9e-7, kg=3.71, kt=0.00767, km=0.00767, lp=0.3302, m=0.94,
             mp=0.23, rm=2.6, r=0.00635, fc=0.0, tc=0.0)
UPPER = dict(joint_at=0.6413, joint_mass=0.12, m2=0.127, l2=0.1778, b2=0.0024, tc2=0.0)
HEAD = 'format = "sip-plant"\nversion = 1\n'


def coefficients(params, upper):
    """The double pendulum's coefficients (sip_dynamics::dip::DipParams::coefficients) over
    its translating mass: what every motion depends on."""
    p, u = {**PAPER, **params}, {**UPPER, **upper}
    carried = u["joint_mass"] + u["m2"]
    mt = p["m"] + p["mp"] + p["jm"] * p["kg"] ** 2 / p["r"] ** 2 + carried
    c = dict(
        h1=p["mp"] * p["lp"] + carried * u["joint_at"],
        h2=u["m2"] * u["l2"],
        i1=4 / 3 * p["mp"] * p["lp"] ** 2 + carried * u["joint_at"] ** 2,
        i2=4 / 3 * u["m2"] * u["l2"] ** 2,
        k12=u["m2"] * u["joint_at"] * u["l2"],
        fv=p["kg"] * p["kt"] / (p["rm"] * p["r"]),
        bx=p["beq"] + p["kg"] ** 2 * p["kt"] * p["km"] / (p["rm"] * p["r"] ** 2),
        b1=p["bp"],
        b2=u["b2"],
    )
    return {k: v / mt for k, v in c.items()}


def toml(d):
    return "".join(f"{k} = {v!r}\n" for k, v in d.items())


def excite(plant, double, log):
    """`sip excite` on a virtual rig of `plant`."""
    extra = ["--double"] if double else []
    rig = subprocess.Popen([SIP, "rig", "--pty", "--fast", "--task", "swingup", "--plant", plant, "--duration", "80"]
                           + extra, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        pty = rig.stdout.readline().split()[1]
        r = subprocess.run([SIP, "excite", "--port", pty, "--log", log] + extra, capture_output=True, text=True)
    finally:
        rig.kill()
        rig.wait()
    if r.returncode != 0:
        sys.exit(f"sip excite failed: {r.stderr}")


def identify(args):
    t = time.time()
    r = subprocess.run([SIP, "identify"] + args, capture_output=True, text=True)
    return r, time.time() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--path", choices=["known", "whole"], default="whole")
    ap.add_argument("--plants", type=int, default=12)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "identify_double"))
    ap.add_argument("--only", type=int, action="append", help="run only plant N of the draw (repeatable)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    f = lambda name: os.path.join(a.out, name)
    rng = random.Random(a.seed)
    worst = {}
    for i in range(a.plants):
        lower = dict(lp=rng.uniform(0.25, 0.36), mp=rng.uniform(0.18, 0.28),
                     fc=rng.choice([0.0, rng.uniform(0.1, 0.8)]), bp=rng.uniform(0.0015, 0.003))
        up = dict(joint_mass=rng.choice([0.0, rng.uniform(0.03, 0.2)]), m2=rng.uniform(0.05, 0.3),
                  l2=rng.uniform(0.08, 0.35), b2=rng.uniform(0.0005, 0.005),
                  tc2=rng.choice([0.0, rng.uniform(0.0005, 0.003)]))
        offsets = "[offsets]\n" + toml(dict(alpha_rad=rng.uniform(-0.02, 0.02), volts=rng.uniform(-0.2, 0.2)))
        if a.only and i not in a.only:
            continue
        with open(f("truth.toml"), "w") as fh:
            fh.write(HEAD + "[params]\n" + toml(lower) + "[upper]\n" + toml(up) + offsets)
        if a.path == "known":
            with open(f("lower.toml"), "w") as fh:
                fh.write(HEAD + "[params]\n" + toml(lower) + offsets)
        else:
            # The upper link off, the joint block (M_j at L_1) left on the lower link: the rod of
            # the same first moment and inertia, the cart's mass keeping the translating mass.
            L1 = UPPER["joint_at"]
            h = lower["mp"] * lower["lp"] + up["joint_mass"] * L1
            inertia = 4 / 3 * lower["mp"] * lower["lp"] ** 2 + up["joint_mass"] * L1 ** 2
            lp = 3 * inertia / (4 * h)
            single = {**lower, "lp": lp, "mp": h / lp, "m": PAPER["m"] + lower["mp"] + up["joint_mass"] - h / lp}
            with open(f("single.toml"), "w") as fh:
                fh.write(HEAD + "[params]\n" + toml(single) + offsets)
            excite(f("single.toml"), False, f("single.csv"))
            r, _ = identify(["--log", f("single.csv"), "--out", f("lower.toml")])
            if r.returncode != 0:
                print(i, "sip identify (the lower link) wrote no plant:", r.stderr.strip())
                continue
        excite(f("truth.toml"), True, f("double.csv"))
        r, seconds = identify(["--double", "--prior", f("lower.toml"), "--log", f("double.csv"), "--out", f("fit.toml")])
        if r.returncode != 0:
            print(i, "sip identify --double wrote no plant:", r.stderr.strip())
            continue
        with open(f("fit.toml"), "rb") as fh:
            fit = tomllib.load(fh)
        g = fit["upper"]
        if a.path == "known":
            errs = {k: abs(g[k] - up[k]) / up[k] for k in ["m2", "l2", "b2"]}
            carried = up["m2"] + up["joint_mass"]
            errs["carried"] = abs(g["m2"] + g["joint_mass"] - carried) / carried
            errs["joint_mass_kg"] = abs(g["joint_mass"] - up["joint_mass"])
        else:
            got, want = coefficients(fit["params"], g), coefficients(lower, up)
            errs = {k: abs(got[k] - want[k]) / abs(want[k]) for k in got}
            errs["joint_mass_kg"] = g["joint_mass"]
        errs["tc2_mNm"] = abs(g["tc2"] - up["tc2"]) * 1e3
        for k, v in errs.items():
            worst[k] = max(worst.get(k, 0.0), v)
        refit = "pivot refitted" if "bp" in fit["upper_fit"]["estimates"] else "pivot kept"
        print(i, f"{seconds:.1f} s", " ".join(f"{k} {v:.4f}" for k, v in errs.items()), refit,
              "undetermined", fit["upper_fit"]["undetermined"], flush=True)
    print("worst", " ".join(f"{k} {v:.4f}" for k, v in worst.items()))


if __name__ == "__main__":
    main()
