"""Sweeps on Ray Tune (issue 19): the same rows, policies and report as `sip sweep`/`train`, on a
local runtime and on a two-node cluster on this machine with a worker killed mid-sweep, and an
interrupted sweep resumed without running a finished run twice.

Ray is an optional extra; the test command installs it and sets SIP_REQUIRE_RAY=1, so these
tests fail rather than skip there when it is missing."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

try:
    import ray
except ImportError:  # pragma: no cover - the test command installs it
    if os.environ.get("SIP_REQUIRE_RAY") == "1":
        raise
    pytest.skip("ray is not installed (the test command installs it)", allow_module_level=True)

import sip_py
from sip_py import sweep

WEIGHTS = ("layers", "inputs", "obs_scale", "mean_scale", "std_scale", "std_floor", "task", "sample_period_s")


def rows_without_wall(text: str) -> list[dict]:
    rows = list(csv.DictReader(io.StringIO(text)))
    for r in rows:
        r.pop("wall_seconds")
    return rows


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_a_local_sweep_gives_sip_sweeps_rows_and_trains_policies_bit_for_bit(tmp_path, sip_cli, local_ray):
    out = tmp_path / "ray"
    # Three runs per Tune trial: 8 runs in trials of 3, 3 and 2.
    r = sweep(algos=["vpg", "ars"], lrs=[0.01, 0.03], gammas=[0.95], seeds=2, out=str(out), keep_policies=True,
              runs_per_trial=3)
    assert sorted(row["trial_runs"] for row in r["rows"]) == [2, 2, 3, 3, 3, 3, 3, 3]
    # VPG: 2 lrs x 1 gamma x 2 seeds; ARS: 2 step sizes (no gamma axis) x 2 seeds.
    assert not r["interrupted"] and len(r["rows"]) == 8
    native = tmp_path / "native"
    p = sip_cli("sweep", "--quiet", "--algos", "vpg,ars", "--lrs", "0.01,0.03", "--gammas", "0.95", "--seeds", "2", "--out", str(native))
    assert p.returncode == 0, p.stderr
    assert rows_without_wall((out / "sweep.csv").read_text()) == rows_without_wall((native / "sweep.csv").read_text())
    md_ray, md_native = (out / "sweep.md").read_text(), (native / "sweep.md").read_text()
    assert md_ray.split("\n| algo |")[0] == md_native.split("\n| algo |")[0]
    # Each run's policy is the one `train` makes with the same settings and seed.
    run = tmp_path / "train"
    p = sip_cli("train", "--quiet", "--preset", "nominal", "--lr", "0.03", "--seed", "1", "--out", str(run),
                "--eval-episodes", "1", "--eval-seconds", "1")
    assert p.returncode == 0, p.stderr
    want = json.loads((run / "policy.json").read_text())
    got = json.loads((out / "policies" / "vpg-lr0.03-gamma0.95-seed1.json").read_text())
    assert {k: got[k] for k in WEIGHTS} == {k: want[k] for k in WEIGHTS}


def test_a_searched_setting_is_a_column_and_bad_settings_are_refused_before_anything_runs(tmp_path, local_ray):
    out = tmp_path / "s"
    r = sweep(algos="vpg", lrs="own", gammas="own", seeds=2, out=str(out),
                        space={"algo.batch_episodes": [1, 2]})
    header, *body = (out / "sweep.csv").read_text().splitlines()
    assert header.endswith(",algo.batch_episodes") and len(body) == 4
    assert sorted(line.rsplit(",", 1)[1] for line in body) == ["1", "1", "2", "2"]
    assert "By the searched settings" in r["md"]
    with pytest.raises(sip_py.ConfigError, match="batch_episodes"):
        sweep(algos="vpg", seeds=1, out=str(tmp_path / "bad"), space={"vpg.batch_episodes": [0]})
    with pytest.raises(sip_py.ConfigError, match="algos"):
        sweep(algos=["vpg", "sgd"], seeds=1, out=str(tmp_path / "bad"))
    with pytest.raises(sip_py.ConfigError, match="axis of the grid"):
        sweep(algos="vpg", seeds=1, out=str(tmp_path / "bad"), space={"algo.lr": [0.1]})
    with pytest.raises(sip_py.ConfigError, match="search"):
        sweep(algos="vpg", seeds=1, out=str(tmp_path / "bad"), search="bayes")
    assert not (tmp_path / "bad").exists()
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(sip_py.ConfigError, match="not a sweep"):
        sweep(algos="vpg", seeds=1, out=str(tmp_path / "mine"))


@pytest.mark.parametrize("search", ["random", "optuna"])
def test_random_and_optuna_searches_run_every_seed_with_each_draw(tmp_path, local_ray, search):
    r = sweep(algos="ars", seeds=3, out=str(tmp_path / "r"), search=search, num_samples=2,
              space={"ars.noise": (0.2, 0.4), "ars.directions": [1, 2]})
    draws: dict = {}
    for row in r["rows"]:
        key = (row["space"]["ars.noise"], row["space"]["ars.directions"])
        assert 0.2 <= key[0] <= 0.4 and key[1] in (1, 2)
        draws.setdefault(key, []).append(row["seed"])
    assert sum(len(v) for v in draws.values()) == 6 and all(sorted(v) == [0, 1, 2] for v in draws.values())


SLOW = ["--preset", "nominal", "--set", "vpg.lr=1e-9", "--set", "vpg.restart_after=0", "--set", "max_trials=30000"]


def test_a_worker_killed_on_a_two_node_cluster_is_retried_and_every_run_is_there_once(tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, log_to_driver=False, configure_logging=False)
        journal = tmp_path / "journal.jsonl"
        killed: list[int] = []

        def kill_one():
            # Kill the worker of the first run that starts, mid-run.
            deadline = time.time() + 60
            while time.time() < deadline and not killed:
                if journal.exists():
                    for line in journal.read_text().splitlines():
                        e = json.loads(line)
                        if e["event"] == "started":
                            time.sleep(0.2)
                            os.kill(e["pid"], signal.SIGKILL)
                            killed.append(e["job"])
                            return
                time.sleep(0.05)

        t = threading.Thread(target=kill_one)
        t.start()
        # 300 000 trials (about 2 s a run): the kill, 0.2 s after the run starts, must land while
        # it runs (30 000 trials took 0.2 s on a fast core, and the run could end first).
        r = sweep(algos="vpg", lrs=[1e-9], gammas=[0.95], seeds=4, out=str(tmp_path / "c"),
                            settings={"vpg": {"restart_after": 0}, "max_trials": 300_000},
                            journal=str(journal), max_failures=2)
        t.join()
        assert killed, "a worker was killed mid-run"
        seeds = sorted(row["seed"] for row in r["rows"])
        assert seeds == [0, 1, 2, 3] and not r["interrupted"]
        assert len({row["node"] for row in r["rows"]}) == 2, "runs on both nodes"
        events = [json.loads(line) for line in journal.read_text().splitlines()]
        starts = [e["job"] for e in events if e["event"] == "started"]
        assert starts.count(killed[0]) == 2, "the killed run was retried"
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_an_interrupted_sweep_keeps_what_finished_and_resumes_without_rerunning_it(tmp_path):
    out, journal = tmp_path / "i", tmp_path / "journal.jsonl"
    cmd = [sys.executable, "-m", "sip_py.sweep", "--algos", "vpg", "--lrs", "1e-9", "--gammas", "0.95",
           "--seeds", "6", "--num-cpus", "1", "--out", str(out), *SLOW]
    cmd += ["--journal", str(journal)]
    env = dict(os.environ)
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120

    def events(kind: str) -> list[int]:
        lines = journal.read_text().splitlines() if journal.exists() else []
        return [json.loads(line)["job"] for line in lines if json.loads(line)["event"] == kind]

    while time.time() < deadline and len(events("finished")) < 2:
        time.sleep(0.1)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    first = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    # The driver may stop before the result of the run that just ended reaches it: what counts as
    # finished is what the report holds (at least the first run, fewer than all six).
    assert 1 <= len(first) < 6
    assert "Interrupted" in (out / "sweep.md").read_text()
    kept = {int(r["seed"]) for r in first}  # one algorithm, lr and gamma: the job is the seed
    # A run whose row was kept as it finished (`finished-runs/`) counts as finished too, even
    # when its result had not reached the driver's report when it stopped.
    saved = {int(f.name.split("-")[0]) for f in (tmp_path / "i-ray").glob("sweep/finished-runs/*/*.json")}
    assert kept <= saved, f"the report holds runs without a kept row: {sorted(kept - saved)}"
    before = len(events("started"))
    # A guard against a hang, not a timing claim: the four or five runs left, one CPU, run to their
    # trial cap one after another, and with every core busy they took more than 300 s.
    p = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=1500)
    assert p.returncode == 0, p.stderr[-2000:]
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert sorted(int(r["seed"]) for r in rows) == list(range(6))
    rerun = events("started")[before:]
    assert not saved & set(rerun), f"finished runs ran again: kept {sorted(saved)}, resumed {rerun}"
    assert set(rerun) == set(range(6)) - saved
    # The runs of the interrupted report are the same rows in the resumed one.
    by_seed = {int(r["seed"]): r for r in rows}
    timing = {"wall_seconds", "trial_seconds"}
    for r in first:
        assert {k: v for k, v in r.items() if k not in timing} == {
            k: v for k, v in by_seed[int(r["seed"])].items() if k not in timing}
    assert "Interrupted" not in (out / "sweep.md").read_text()


def test_without_ray_the_sweep_says_how_to_install_it(monkeypatch, tmp_path):
    # `import ray` fails when sys.modules maps it to None, as if it were not installed.
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r'pip install "sip_py\[ray\]"'):
        sweep(algos="vpg", seeds=1, out=str(tmp_path / "x"))
    assert not (tmp_path / "x").exists()
    r = subprocess.run([sys.executable, "-c", "import sys; sys.modules['ray'] = None; "
                        "from sip_py.sweep import main; sys.exit(main(['--seeds', '1']))"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "pip install" in r.stderr, r.stderr
