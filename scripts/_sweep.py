"""Hyper-parameter and seed sweeps of ``train`` through Ray Tune: one trial per configuration.

    acslam train --algo maskable-ppo --timesteps 8192 --sweep learning_rate=1e-4,3e-4 \\
        --sweep seed=0,1,2 --out runs/sweep
    acslam train --sweep-file sweep.yaml --num-samples 4 --ray-address HEAD:6379 --out runs/sweep

The search space names options of ``train`` (the keys of
``acslam_gym.scripts.train_ppo.DEFAULTS`` and ``seed``) with values:

* on the command line, ``--sweep NAME=SPEC`` (repeatable): ``SPEC`` is a comma list
  (``1e-4,3e-4``: a grid, every value tried), ``loguniform(LO,HI)``, ``uniform(LO,HI)``
  or ``randint(LO,HI)`` (sampled; ``randint``'s ``HI`` is exclusive);
* in a YAML file (``--sweep-file``), a mapping ``NAME: [v1, v2]`` (a grid) or
  ``NAME: {loguniform: [LO, HI]}`` (also ``uniform``, ``randint``, ``choice: [...]``).

Tune runs every grid point ``--num-samples`` times (default 1), each time with fresh draws
of the sampled parameters; the configurations are drawn from a seeded generator
(``--sweep-seed``), so the same command gives the same trials. Each trial trains with
:func:`acslam_gym.scripts.train_ppo.train` (everything else as the command line says) and
reports the best mean validation return (``best_mean_return``: the periodic evaluation's
maps, never the test maps) and the trained model. Trials run in parallel, one CPU each
(``--n-envs`` CPUs with ``--vec subproc``), on a local Ray instance or the cluster at
``--ray-address``.

Written to ``--out``: ``sweep_trials.json`` (rewritten as each trial finishes: its
configuration, metrics and status), ``sweep_results.json`` and ``sweep_results.md`` (the
table, ranked), ``best/`` (the best trial's ``model.zip``, ``best_model.zip``,
``train_summary.json``, learning curve) and ``tune/`` (Tune's experiment folder: every
trial's files; ``--storage`` puts it elsewhere, e.g. a shared file system or bucket that
every node of a multi-node cluster can write).
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

#: Sampled parameter forms: name -> number of arguments.
DISTRIBUTIONS = ("loguniform", "uniform", "randint", "choice")
#: Options whose values are integers.
INT_KEYS = {"timesteps", "n_steps", "batch_size", "n_epochs", "bc_episodes", "bc_epochs",
            "eval_freq", "checkpoint_freq", "seed", "n_envs", "eval_episodes"}
#: The metric that ranks the trials.
METRIC = "best_mean_return"


def sweepable() -> tuple[str, ...]:
    """The names a search space may use."""
    from acslam_gym.scripts.train_ppo import DEFAULTS

    return tuple(sorted({*DEFAULTS["maskable-ppo"], "seed"}))


def _number(text: str, key: str) -> int | float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"sweep {key}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"sweep {key}: expected a finite number, got {text!r}")
    if key in INT_KEYS:
        if v != int(v):
            raise ValueError(f"sweep {key}: expected an integer, got {text!r}")
        return int(v)
    return v


def _check_key(key: str) -> None:
    names = sweepable()
    if key not in names:
        raise ValueError(f"sweep: unknown parameter {key!r}; expected one of {list(names)}")


def _dist(key: str, kind: str, args: list[Any]) -> dict[str, Any]:
    if kind not in DISTRIBUTIONS:
        raise ValueError(f"sweep {key}: unknown distribution {kind!r}; expected a list or one "
                         f"of {list(DISTRIBUTIONS)}")
    if kind == "choice":
        if not args:
            raise ValueError(f"sweep {key}: choice needs at least one value")
        return {"choice": [_number(str(a), key) for a in args]}
    if len(args) != 2:
        raise ValueError(f"sweep {key}: {kind} takes two bounds (LO, HI), got {args!r}")
    lo, hi = (_number(str(a), key) for a in args)
    if not lo < hi or (kind == "loguniform" and lo <= 0):
        raise ValueError(f"sweep {key}: {kind}({lo}, {hi}) needs "
                         f"{'0 < ' if kind == 'loguniform' else ''}LO < HI")
    if kind == "randint" and key not in INT_KEYS:
        raise ValueError(f"sweep {key}: randint is for integer parameters")
    return {kind: [lo, hi]}


def parse_cli_space(items: list[str]) -> dict[str, Any]:
    """``["learning_rate=1e-4,3e-4", "ent_coef=uniform(0,0.02)"]`` -> the space (plain dict:
    name -> ``{"grid": [...]}`` or ``{"loguniform": [lo, hi]}`` ...)."""
    space: dict[str, Any] = {}
    for item in items:
        key, sep, spec = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key or not spec.strip():
            raise ValueError(f"--sweep expects NAME=VALUES, got {item!r}")
        _check_key(key)
        if key in space:
            raise ValueError(f"--sweep {key} is given twice")
        m = re.fullmatch(r"\s*(\w+)\((.*)\)\s*", spec)
        if m:
            space[key] = _dist(key, m.group(1), [a.strip() for a in m.group(2).split(",")
                                                 if a.strip()])
        else:
            values = [_number(v.strip(), key) for v in spec.split(",") if v.strip()]
            if not values:
                raise ValueError(f"--sweep {key}: no values in {spec!r}")
            space[key] = {"grid": values}
    return space


def parse_yaml_space(path: str | Path) -> dict[str, Any]:
    """The search space of a YAML file (see the module docstring)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"--sweep-file {str(path)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"--sweep-file {str(path)!r} is not valid YAML: "
                         f"{str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"--sweep-file {str(path)!r}: expected a mapping of parameter names "
                         "to value lists or distributions")
    space: dict[str, Any] = {}
    for key, spec in data.items():
        key = str(key).replace("-", "_")
        _check_key(key)
        if isinstance(spec, list):
            if not spec:
                raise ValueError(f"--sweep-file {key}: empty list")
            space[key] = {"grid": [_number(str(v), key) for v in spec]}
        elif isinstance(spec, dict) and len(spec) == 1:
            (kind, args), = spec.items()
            if kind == "grid":
                space[key] = {"grid": [_number(str(v), key) for v in (args or [])]}
                if not space[key]["grid"]:
                    raise ValueError(f"--sweep-file {key}: empty grid")
            else:
                space[key] = _dist(key, str(kind), list(args or []))
        else:
            space[key] = {"grid": [_number(str(spec), key)]}
    return space


def tune_space(space: dict[str, Any]) -> dict[str, Any]:
    """The space as Tune search primitives."""
    from ray import tune

    out: dict[str, Any] = {}
    for key, spec in space.items():
        (kind, args), = spec.items()
        if kind == "grid":
            out[key] = tune.grid_search(list(args))
        elif kind == "choice":
            out[key] = tune.choice(list(args))
        else:
            out[key] = getattr(tune, kind)(*args)
    return out


def n_trials(space: dict[str, Any], num_samples: int) -> int:
    """Number of trials: the grid's size times ``num_samples``."""
    size = 1
    for spec in space.values():
        if "grid" in spec:
            size *= len(spec["grid"])
    return size * num_samples


def _trial(config: dict[str, Any], base: dict[str, Any],
           command: list[str] | None = None) -> None:
    """One Tune trial: train with ``base`` options overridden by ``config``; report the
    validation metrics and the trained model (a checkpoint Tune stores). ``command``: the
    driver's command line, recorded in the trial's files (not the Ray worker's argv)."""
    from acslam_gym.scripts import _common, train_ppo
    from ray import tune

    if command:
        _common.set_command(command)
    out = Path(tempfile.mkdtemp(prefix="acslam_trial_"))
    try:
        args = argparse.Namespace(**{**base, **config, "out": str(out), "no_progress": True})
        s = train_ppo.train(args)
        ev = s["final_evaluation"] or {}
        metrics = {
            METRIC: s["best_mean_return"],
            "final_mean_return": ev.get("mean_return"),
            "final_mean_coverage": ev.get("mean_coverage"),
            "timesteps": s["timesteps_done"],
            "train_wall_time_s": s["train_wall_time_s"],
        }
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(out)))
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _row(result: Any, space: dict[str, Any]) -> dict[str, Any]:
    m = result.metrics or {}
    return {
        "trial_id": m.get("trial_id"),
        "config": {k: result.config.get(k) for k in space},
        "status": "error" if result.error is not None else "done",
        "error": None if result.error is None else str(result.error).strip().splitlines()[-1],
        **{k: m.get(k) for k in (METRIC, "final_mean_return", "final_mean_coverage",
                                 "timesteps", "train_wall_time_s")},
    }


def markdown(report: dict[str, Any]) -> str:
    keys = list(report["space"])
    lines = ["# Sweep of `train` (Ray Tune)", "", f"Command: `{report['command']}`  ",
             f"Trials: {len(report['trials'])}, ranked by `{METRIC}` (mean validation return, "
             "higher is better)", "",
             "| rank | " + " | ".join(keys) + f" | {METRIC} | final coverage | steps | "
             "wall s | status |",
             "|" + "---|" * (len(keys) + 6)]
    for rank, t in enumerate(report["trials"], 1):
        def f(v: Any, nd: int = 3) -> str:
            return "-" if v is None else (f"{v:.{nd}g}" if isinstance(v, float) else str(v))

        cov = t["final_mean_coverage"]
        lines.append(f"| {rank} | " + " | ".join(f(t["config"][k], 4) for k in keys)
                     + f" | {f(t[METRIC], 5)} | {'-' if cov is None else f'{cov:.1%}'} | "
                     f"{f(t['timesteps'])} | {f(t['train_wall_time_s'], 3)} | {t['status']} |")
    best = report["best"]
    if best is not None:
        where = "this folder" if report.get("single") else "`best/`"
        lines += ["", f"Best: {best['config']} -> {where} ({METRIC} {best[METRIC]:.4g})"]
    return "\n".join(lines) + "\n"


def sweep(args: argparse.Namespace, space: dict[str, Any], num_samples: int = 1,
          sweep_seed: int = 0, storage: str | None = None,
          single: bool = False) -> dict[str, Any]:
    """Run the sweep, write its files to ``args.out`` and return the report. ``single``:
    one training run on the cluster; its files go to ``args.out`` itself, not ``best/``."""
    from acslam_gym.scripts import _ray
    from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
    from acslam_gym.scripts.train_ppo import _resolve

    _resolve(args)  # the base options are valid before any trial starts
    if num_samples < 1:
        raise ValueError(f"--num-samples must be >= 1, got {num_samples!r}")
    eval_freq = getattr(args, "eval_freq", None)
    if eval_freq == 0 or ("eval_freq" in space and 0 in space["eval_freq"].get("grid", [])):
        raise ValueError(f"a sweep ranks trials by {METRIC} (the periodic evaluation): "
                         "--eval-freq must be > 0")
    out = out_dir(args.out).resolve()
    started = _ray.connect(getattr(args, "ray_address", None),
                           getattr(args, "workers", None))
    from ray import tune

    base = {k: v for k, v in vars(args).items()
            if k not in ("out", "sweep", "sweep_file", "num_samples", "sweep_seed", "storage",
                         "backend", "ray_address", "workers", "func")}
    cpus = base["n_envs"] if base.get("vec") == "subproc" else 1
    trials_file = out / "sweep_trials.json"
    rows: dict[str, dict[str, Any]] = {}

    class _Progress(tune.Callback):
        """Writes ``sweep_trials.json`` as each trial ends; prints one line per trial."""

        def _write(self, trial: Any, status: str) -> None:
            r = trial.last_result or {}
            rows[trial.trial_id] = {"trial_id": trial.trial_id,
                                    "config": {k: trial.config.get(k) for k in space},
                                    "status": status, METRIC: r.get(METRIC),
                                    "timesteps": r.get("timesteps")}
            write_json(trials_file, {"command": command_line(), "space": space,
                                     "trials": list(rows.values())})
            print(f"trial {trial.trial_id} {status}: {rows[trial.trial_id]['config']} "
                  f"{METRIC}={r.get(METRIC)}", file=sys.stderr)

        def on_trial_complete(self, iteration, trials, trial, **info):
            self._write(trial, "done")

        def on_trial_error(self, iteration, trials, trial, **info):
            self._write(trial, "error")

    import numpy as np

    searcher_seed = int(np.random.default_rng(sweep_seed).integers(2**31))
    from ray.tune.search import BasicVariantGenerator

    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(_trial, base=base,
                                                 command=shlex.split(command_line())),
                            {"cpu": cpus}),
        param_space=tune_space(space),
        tune_config=tune.TuneConfig(
            metric=METRIC, mode="max", num_samples=num_samples,
            search_alg=BasicVariantGenerator(random_state=searcher_seed)),
        run_config=tune.RunConfig(
            name="train_sweep", storage_path=storage or str(out / "tune"), verbose=0,
            callbacks=[_Progress()],
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1)),
    )
    try:
        grid = tuner.fit()
    finally:
        if started:
            _ray.shutdown()
    trials = [_row(r, space) for r in grid]
    trials.sort(key=lambda t: (t[METRIC] is None, -(t[METRIC] or 0.0)))
    best_row = next((t for t in trials if t[METRIC] is not None), None)
    if best_row is not None:
        best = grid.get_best_result(metric=METRIC, mode="max")
        dest = out if single else out / "best"
        if not single:
            shutil.rmtree(dest, ignore_errors=True)
        with best.checkpoint.as_directory() as d:
            shutil.copytree(d, dest, dirs_exist_ok=True)
    report = {
        "command": command_line(),
        "machine": machine_info(),
        "space": space,
        "num_samples": num_samples,
        "sweep_seed": sweep_seed,
        "base": base,
        "metric": METRIC,
        "mode": "max",
        "trials": trials,
        "best": best_row,
        "tune_folder": storage or str(out / "tune"),
        "single": single,
    }
    write_json(out / "sweep_results.json", report)
    (out / "sweep_results.md").write_text(markdown(report))
    return report
