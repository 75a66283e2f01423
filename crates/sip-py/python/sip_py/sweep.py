"""Sweeps on Ray Tune: `sip sweep`'s grid (or any search over the training settings), run on a
local Ray runtime or a cluster, with the same rows, policies, `sweep.csv` and `sweep.md`.

    sip_py.sweep(algos=["vpg", "ars"], seeds=20, out="runs/sweep")          # Python
    python -m sip_py.sweep --algos vpg,ars --seeds 20 --out runs/sweep      # command line
    sip-sweep --address auto ...                                            # the console script

Ray is an optional extra: `pip install "sip_py[ray]"` (from this repository:
`pip install "./crates/sip-py[ray]"`); `optuna` too for `search="optuna"`.

Each trial calls the native trainer (the GIL released) on one run of the grid: the jobs and their
order are `sip sweep`'s, and so is every row (the same code builds them), so a run's policy is
bit-identical to the one `train` or `sip sweep` gives for the same settings and seed.

`space` adds settings to search, by their `config.toml` path (`"algo.batch_episodes"`,
`"randomize.lp"`, ...):

* `search="grid"`: each value a list; the study is the grid of the jobs times the lists, one trial
  per (job, assignment); `sweep.csv` gains one column per setting.
* `search="random"` (`num_samples` draws) and `search="optuna"` (Tune's Optuna searcher,
  minimising the median trials to success with failures counted at the cap): each value a list
  (a choice), `(lo, hi)` (uniform) or `("log", lo, hi)` (log-uniform); one trial per draw, which
  runs every job of the grid with it (so the seeds see the same settings).

Interrupted (SIGINT, SIGTERM or SIGHUP), the sweep writes what finished (`sweep.md` says so) and
exits with status 130 from the command line; `resume=True` (`--resume`) continues from Tune's
experiment directory (`<out>-ray/` unless `storage` says otherwise): the trials in the report are
not run again; a trial whose result had not reached the driver when it stopped runs again, to
the same bits (same seed, same settings). A trial whose worker died is retried up to
`max_failures` times.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import statistics
import sys
import tempfile
import time
import uuid
from typing import Any, Mapping, Optional, Sequence, Union

from . import _native
from .errors import ConfigError

Axis = Union[str, Sequence[float], None]

_INSTALL = 'Ray is not installed: pip install "sip_py[ray]" (from the repository: pip install "./crates/sip-py[ray]")'


def _ray():
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ImportError(_INSTALL) from None
    return ray, tune


def _plan(algos, lrs, gammas, seeds, settings) -> dict[str, Any]:
    plan: dict[str, Any] = {"seeds": seeds, "settings": dict(settings or {})}
    if algos is not None:
        plan["algos"] = [algos] if isinstance(algos, str) else list(algos)
    for key, v in (("lrs", lrs), ("gammas", gammas)):
        if v is not None:
            plan[key] = v if isinstance(v, str) else [float(x) for x in v]
    return plan


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """`{"algo.lr": 0.1}` -> `{"algo": {"lr": 0.1}}` (the form `TrainConfig` overrides take)."""
    out: dict[str, Any] = {}
    for path, value in overrides.items():
        parts = path.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"space: `{path}` conflicts with another setting")
        node[parts[-1]] = value
    return out


def _jsonable(v: Any) -> Any:
    if hasattr(v, "item"):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _run(plan_json: str, job: int, assignment: Mapping[str, Any], keep_policy: bool) -> dict[str, Any]:
    """One run on the worker: the row, the assignment, the node it ran on, and the policy if kept."""
    import ray

    row_json, policy = _native.sweep_run(plan_json, job, json.dumps(_nest(assignment)))
    row = json.loads(row_json)
    row["job"] = job
    row["space"] = dict(assignment)
    row["node"] = ray.get_runtime_context().get_node_id() if ray.is_initialized() else None
    if keep_policy:
        row["policy"] = policy.to_json()
    return row


def _assignment(config: Mapping[str, Any]) -> dict[str, Any]:
    """The searched settings of a trial's config, by their paths."""
    return {k[len("space:"):]: _jsonable(v) for k, v in config.items() if k.startswith("space:")}


def _grid_trial(config: Mapping[str, Any]) -> dict[str, Any]:
    assignment = _assignment(config)
    k = int(config["runs_per_trial"])
    first = int(config["chunk"]) * k
    rows = []
    for job in range(first, min(first + k, int(config["runs"]))):
        rows.append(_run_once(config, job, assignment))
    return {"rows_json": json.dumps(rows)}


def _sample_trial(config: Mapping[str, Any]) -> dict[str, Any]:
    assignment = _assignment(config)
    rows = []
    for job in range(int(config["runs"])):
        rows.append(_run_once(config, job, assignment))
    cap = int(config["cap"])
    trials = sorted(r["trials"] if r["success"] else cap for r in rows)
    return {"rows_json": json.dumps(rows), "objective": float(statistics.median(trials))}


def _run_once(config: Mapping[str, Any], job: int, assignment: Mapping[str, Any]) -> dict[str, Any]:
    """Run `job` with `assignment`, or return its row if it already finished: each finished
    run's row is kept in the experiment's `finished-runs/` (written atomically before the run
    counts as finished), so that a resumed sweep does not run again what finished before it
    stopped, whatever Tune's own snapshot of the experiment had time to record."""
    done = config.get("done_dir")
    key = hashlib.sha256(json.dumps(assignment, sort_keys=True, default=str).encode()).hexdigest()[:16]
    path = os.path.join(done, f"{job}-{key}.json") if done else None
    if path and os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    _mark(config, "started", job, assignment)
    row = _run(config["plan"], job, assignment, bool(config["keep_policies"]))
    if path:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        _write_atomic(path, json.dumps(row))
    _mark(config, "finished", job, assignment)
    return row


def _mark(config: Mapping[str, Any], event: str, job: int, assignment: Mapping[str, Any]) -> None:
    """Append `{"event", "job", "space", "pid", "time"}` to the journal file, when one is set."""
    path = config.get("journal")
    if path:
        line = json.dumps({"event": event, "job": job, "space": dict(assignment), "pid": os.getpid(), "time": time.time()})
        with open(path, "a") as f:
            f.write(line + "\n")


def _space(space: Mapping[str, Any], search: str, tune) -> dict[str, Any]:
    out = {}
    for path, v in space.items():
        key = f"space:{path}"
        if search == "grid":
            if not isinstance(v, (list, tuple)) or len(v) == 0 or (isinstance(v, tuple) and len(v) == 2):
                raise ConfigError(f"space[{path!r}]: a grid search takes a non-empty list of values")
            out[key] = tune.grid_search(list(v))
        elif isinstance(v, list):
            if not v:
                raise ConfigError(f"space[{path!r}]: an empty list")
            out[key] = tune.choice(v)
        elif isinstance(v, tuple) and len(v) == 2:
            out[key] = tune.uniform(float(v[0]), float(v[1]))
        elif isinstance(v, tuple) and len(v) == 3 and v[0] == "log":
            out[key] = tune.loguniform(float(v[1]), float(v[2]))
        else:
            raise ConfigError(f"space[{path!r}]: expected a list, (lo, hi) or ('log', lo, hi), got {v!r}")
    return out


def _write_atomic(path: str, text: str) -> None:
    d = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".sip-", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_out(out: str) -> None:
    if os.path.islink(out):
        raise ConfigError(f"out: {out} is a symbolic link")
    if os.path.exists(out):
        if not os.path.isdir(out):
            raise ConfigError(f"out: {out} exists and is not a directory")
        foreign = [n for n in os.listdir(out) if n not in ("sweep.csv", "sweep.md", "policies") and not n.startswith(".sip-")]
        if foreign:
            raise ConfigError(f"out: {out} holds files that are not a sweep's ({', '.join(sorted(foreign)[:3])}); not replaced")


def sweep(
    algos: Union[str, Sequence[str], None] = None,
    lrs: Axis = None,
    gammas: Axis = None,
    seeds: int = 20,
    settings: Optional[Mapping[str, Any]] = None,
    *,
    space: Optional[Mapping[str, Any]] = None,
    search: str = "grid",
    num_samples: int = 8,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    out: str = "runs/sweep",
    storage: Optional[str] = None,
    name: str = "sweep",
    resume: bool = False,
    max_failures: int = 3,
    keep_policies: bool = False,
    journal: Optional[str] = None,
    runs_per_trial: int = 1,
) -> dict[str, Any]:
    """Run a sweep on Ray Tune and write `sweep.csv` and `sweep.md` into `out`.

    `algos`, `lrs`, `gammas`, `seeds` and `settings` are `sip sweep`'s grid (`lrs`/`gammas`:
    `"paper"`, `"own"` or a list; absent, `sip sweep`'s default; `settings`: any `config.toml`
    keys, the seed included, laid over `preset`, default `"nominal"`). `address`: None starts a
    local Ray runtime (with `num_cpus`), `"auto"` or `"host:port"` joins a cluster.
    `keep_policies` writes every run's `policy.json` into `out/policies/`; `journal` (a file
    every node sees) gets a JSON line as each run starts and finishes. `runs_per_trial` (grid
    search) runs that many consecutive runs of the grid in one Tune trial: a Tune trial costs
    about 2 s of a CPU, so short runs (the paper's task trains in milliseconds) want many per
    trial; retries and resumption then work per trial. Returns
    `{"rows", "csv", "md", "interrupted", "experiment"}`.
    """
    ray, tune = _ray()
    if search not in ("grid", "random", "optuna"):
        raise ConfigError(f"search must be 'grid', 'random' or 'optuna', got {search!r}")
    if isinstance(max_failures, bool) or not isinstance(max_failures, int) or max_failures < 0:
        raise ConfigError(f"max_failures must be an integer >= 0, got {max_failures!r}")
    if isinstance(runs_per_trial, bool) or not isinstance(runs_per_trial, int) or runs_per_trial < 1:
        raise ConfigError(f"runs_per_trial must be an integer >= 1, got {runs_per_trial!r}")
    if isinstance(num_samples, bool) or not isinstance(num_samples, int) or num_samples < 1:
        raise ConfigError(f"num_samples must be an integer >= 1, got {num_samples!r}")
    space = dict(space or {})
    if search != "grid" and not space:
        raise ConfigError(f"search={search!r} needs a space of settings to draw")
    plan = _plan(algos, lrs, gammas, seeds, settings)
    plan_json = json.dumps(plan, default=_jsonable, allow_nan=False)
    axes = {"algo.lr", "algo.gamma", "algo.step", "vpg.lr", "vpg.gamma", "ppo.lr", "ppo.gamma", "ars.step", "lr", "gamma"}
    if axes & set(space):
        raise ConfigError(f"space: {sorted(axes & set(space))[0]} is an axis of the grid: give it as lrs= or gammas=")
    runs, cap = _native.sweep_runs(plan_json)
    # Every value of the space must be a valid setting before anything runs.
    for path, v in space.items():
        values = v if isinstance(v, list) else ([v[0], v[1]] if len(v) == 2 else [v[1], v[2]]) if isinstance(v, tuple) else [v]
        for value in values:
            _native.sweep_check(plan_json, json.dumps(_nest({path: _jsonable(value)})))
    out = os.path.abspath(out)
    _check_out(out)
    storage = os.path.abspath(storage or out + "-ray")
    experiment = os.path.join(storage, name)
    base = {"plan": plan_json, "keep_policies": keep_policies, "journal": journal, "runs": runs, "cap": cap}
    # Each finished run's row, for a resumption of this very sweep (`_run_once`): the directory
    # is this sweep's own (a new sweep of the same name reuses nothing), and a restored
    # experiment keeps it with the rest of its configuration.
    base["done_dir"] = os.path.join(experiment, "finished-runs", uuid.uuid4().hex)
    if search == "grid":
        chunks = list(range(-(-runs // runs_per_trial)))
        param_space = {**base, "runs_per_trial": runs_per_trial, "chunk": tune.grid_search(chunks), **_space(space, "grid", tune)}
        trainable = _grid_trial
        tune_config = tune.TuneConfig(num_samples=1)
    else:
        trainable, param_space = _sample_trial, {**base, **_space(space, search, tune)}
        searcher = None
        if search == "optuna":
            try:
                from ray.tune.search.optuna import OptunaSearch
            except ImportError:
                raise ImportError("search='optuna' needs optuna: pip install optuna") from None
            searcher = OptunaSearch(metric="objective", mode="min")
        tune_config = tune.TuneConfig(num_samples=num_samples, search_alg=searcher)
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    run_config = tune.RunConfig(
        storage_path=storage,
        name=name,
        verbose=0,
        failure_config=tune.FailureConfig(max_failures=max_failures),
    )
    previous = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    for s in previous:
        # Tune stops gracefully on SIGINT; the other stop signals take the same path.
        signal.signal(s, lambda *_: os.kill(os.getpid(), signal.SIGINT))
    try:
        if resume and tune.Tuner.can_restore(experiment):
            tuner = tune.Tuner.restore(experiment, trainable=trainable, resume_errored=True)
        else:
            tuner = tune.Tuner(trainable, param_space=param_space, tune_config=tune_config, run_config=run_config)
        grid = tuner.fit()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    rows: list[dict[str, Any]] = []
    for r in grid:
        if r.error is None and r.metrics and "rows_json" in r.metrics:
            trial_rows = json.loads(r.metrics["rows_json"])
            for row in trial_rows:
                # The time of the trial these runs were part of, as Tune measured it.
                row["trial_seconds"] = r.metrics.get("time_total_s")
                row["trial_runs"] = len(trial_rows)
            rows.extend(trial_rows)
    return _report(plan_json, plan, rows, runs, space, search, num_samples, out, experiment, keep_policies)


def _report(plan_json, plan, rows, runs, space, search, num_samples, out, experiment, keep_policies):
    planned = runs * (num_samples if search != "grid" else _grid_size(space))
    csv, md = _native.sweep_report(plan_json, json.dumps([r for r in rows]))
    if space:
        csv = _with_space_columns(plan_json, rows, space)
        md += _space_table(rows, space)
    interrupted = len(rows) < planned
    if interrupted and "Interrupted" not in md:
        md = md.replace("\n\n", f"\n\n**Interrupted: {len(rows)} of {planned} runs finished.**\n\n", 1)
    os.makedirs(out, exist_ok=True)
    _write_atomic(os.path.join(out, "sweep.csv"), csv)
    _write_atomic(os.path.join(out, "sweep.md"), md)
    if keep_policies:
        pdir = os.path.join(out, "policies")
        os.makedirs(pdir, exist_ok=True)
        for r in rows:
            tag = "-".join(f"{k}={v}" for k, v in sorted(r["space"].items()))
            fname = f"{r['algo']}-lr{r['lr']}-gamma{r['gamma']}-seed{r['seed']}{'-' + tag if tag else ''}.json"
            _write_atomic(os.path.join(pdir, fname.replace(os.sep, "_")), r["policy"])
    return {"rows": rows, "csv": csv, "md": md, "interrupted": interrupted, "experiment": experiment}


def _grid_size(space: Mapping[str, Any]) -> int:
    n = 1
    for v in space.values():
        n *= len(v)
    return n


def _with_space_columns(plan_json: str, rows, space) -> str:
    keys = list(space)
    order = sorted(rows, key=lambda r: (json.dumps([r["space"].get(k) for k in keys]), r["job"]))
    lines = []
    for i, chunk in enumerate(order):
        csv, _ = _native.sweep_report(plan_json, json.dumps([chunk]))
        head, body = csv.rstrip("\n").split("\n", 1)
        if i == 0:
            lines.append(head + "," + ",".join(keys))
        lines.append(body + "," + ",".join(json.dumps(chunk["space"].get(k)).replace(",", ";") for k in keys))
    return "\n".join(lines) + "\n"


def _space_table(rows, space) -> str:
    keys = list(space)
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(json.dumps([r["space"].get(k) for k in keys]), []).append(r)
    s = "\n## By the searched settings\n\n| " + " | ".join(keys) + " | runs | success | median trials |\n"
    s += "|" + "---|" * len(keys) + "---:|---:|---:|\n"
    for key, rs in sorted(groups.items()):
        ok = [r["trials"] for r in rs if r["success"]]
        med = f"{statistics.median(ok):.0f}" if ok else "-"
        vals = json.loads(key)
        s += "| " + " | ".join(str(v) for v in vals) + f" | {len(rs)} | {100 * len(ok) / len(rs):.0f} % | {med} |\n"
    return s


def _axis_arg(s: Optional[str]) -> Axis:
    if s is None or s in ("paper", "own"):
        return s
    try:
        return [float(x) for x in s.split(",")]
    except ValueError:
        raise SystemExit(f"error: expected paper, own or a comma-separated list of numbers, got {s!r}") from None


def _space_arg(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"error: --space: expected PATH=V1,V2,... got {item!r}")
        path, values = item.split("=", 1)
        parsed = []
        for v in values.split(","):
            try:
                parsed.append(json.loads(v))
            except json.JSONDecodeError:
                parsed.append(v)
        out[path.strip()] = parsed
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sip_py.sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--algos", help="comma-separated: vpg, ppo, ars (default: the settings' algorithm)")
    ap.add_argument("--lrs", help="paper, own or a comma-separated list (default: as sip sweep)")
    ap.add_argument("--gammas", help="paper, own or a comma-separated list (default: as sip sweep)")
    ap.add_argument("--seeds", type=int, default=20, help="seeds per cell (default 20)")
    ap.add_argument("--seed", type=int, help="the first seed (default the preset's, 0)")
    ap.add_argument("--preset", default="nominal", help="default, nominal (the default here) or paper")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", help="any setting, as for sip train")
    ap.add_argument("--space", action="append", default=[], metavar="PATH=V1,V2", help="a setting to search (grid: every value)")
    ap.add_argument("--search", default="grid", choices=["grid", "random", "optuna"])
    ap.add_argument("--num-samples", type=int, default=8)
    ap.add_argument("--address", help='join a Ray cluster ("auto" or host:port); default a local runtime')
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local runtime (default all)")
    ap.add_argument("--out", default="runs/sweep")
    ap.add_argument("--storage", help="Tune's storage directory (default OUT-ray)")
    ap.add_argument("--resume", action="store_true", help="continue the experiment in the storage directory")
    ap.add_argument("--max-failures", type=int, default=3)
    ap.add_argument("--runs-per-trial", type=int, default=1, help="consecutive runs in one Tune trial (grid search)")
    ap.add_argument("--keep-policies", action="store_true", help="write every run's policy into OUT/policies/")
    ap.add_argument("--journal", metavar="FILE", help="append a JSON line as each run starts and finishes (a file every node sees)")
    args = ap.parse_args(argv)
    settings: dict[str, Any] = {"preset": args.preset}
    if args.seed is not None:
        settings["seed"] = args.seed
    flat = {}
    for item in args.set:
        if "=" not in item:
            print(f"error: --set: expected PATH=VALUE, got {item!r}", file=sys.stderr)
            return 2
        path, value = item.split("=", 1)
        try:
            flat[path.strip()] = json.loads(value)
        except json.JSONDecodeError:
            flat[path.strip()] = value
    settings.update(_nest(flat))
    try:
        r = sweep(
            algos=args.algos.split(",") if args.algos else None,
            lrs=_axis_arg(args.lrs),
            gammas=_axis_arg(args.gammas),
            seeds=args.seeds,
            settings=settings,
            space=_space_arg(args.space),
            search=args.search,
            num_samples=args.num_samples,
            address=args.address,
            num_cpus=args.num_cpus,
            out=args.out,
            storage=args.storage,
            resume=args.resume,
            max_failures=args.max_failures,
            keep_policies=args.keep_policies,
            journal=os.path.abspath(args.journal) if args.journal else None,
            runs_per_trial=args.runs_per_trial,
        )
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    sys.stdout.write(r["md"])
    print(f"wrote {os.path.abspath(args.out)}")
    return 130 if r["interrupted"] else 0


if __name__ == "__main__":
    sys.exit(main())
