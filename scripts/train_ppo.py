"""Train a learned explorer on procedural maps: MaskablePPO over frontier choice, or PPO on
the low-level (v, omega) actions.

    acslam train --algo maskable-ppo --timesteps 8192 --n-envs 2 --seed 0 \\
        --out runs/train_frontier
    acslam train --algo ppo-lowlevel --timesteps 200000 --out runs/train_lowlevel

The frontier-choice agent is warm-started by behaviour cloning of a scripted rule
(``--bc-teacher``, default the greedy information-gain-per-distance rule; ``--bc-episodes``,
default 8 training episodes, 0 trains PPO from scratch), then trained with MaskablePPO.
``gamma`` is per decision; the default 0.999 makes the return
nearly the undiscounted total (area minus the cost of the path), since a per-decision
discount would reward long macro steps (more area per decision) over fast exploration.

Maps: training episodes draw procedural map seeds from ``TRAIN_MAP_SEEDS`` = [0, 1e6); the
periodic evaluation runs the same ``--eval-episodes`` maps of ``VALIDATION_MAP_SEEDS`` =
[1e6, 1e6 + 1000) every time (map seed 1e6 + i, reset seed i); the benchmark
(``acslam_gym.scripts.benchmark_exploration``) tests on ``TEST_MAP_SEEDS`` = [2e6, 2e6 + 1000)
and on the paper's Case II maps. The three ranges are disjoint: the policy is benchmarked on maps
it never saw.

Writes to ``--out``: ``model.zip`` (final), ``best_model.zip`` (best mean validation
return), ``checkpoints/``, ``evaluations.json``, ``train_summary.json`` (command, machine,
configuration, timings), ``learning_curve.png``; for ``ppo-lowlevel`` also the
observation normaliser ``<model>.vecnormalize.pkl`` next to each model.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
from acslam_gym.scripts._plot import pyplot
from acslam_gym.scripts._run import command, signals_deferred, signals_ignored, worker_init
from tqdm import tqdm

#: Learning rate of the behaviour-cloning warm start (Adam, the PPO optimizer).
BC_LEARNING_RATE = 3e-3

DEFAULTS: dict[str, dict[str, Any]] = {
    "maskable-ppo": {
        "timesteps": 8_192,
        "n_steps": 128,
        "batch_size": 64,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "gamma": 0.999,
        "gae_lambda": 0.95,
        "ent_coef": 0.01,
        "bc_episodes": 8,
        "bc_epochs": 30,
        "eval_freq": 2_048,
        "checkpoint_freq": 2_048,
    },
    "ppo-lowlevel": {
        "timesteps": 200_000,
        "n_steps": 1024,
        "batch_size": 256,
        "n_epochs": 5,
        "learning_rate": 3e-4,
        "gamma": 0.995,
        "gae_lambda": 0.95,
        "ent_coef": 0.0,
        "bc_episodes": 0,
        "bc_epochs": 0,
        "eval_freq": 50_000,
        "checkpoint_freq": 50_000,
    },
}


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("train_ppo")


def _resolve(args: argparse.Namespace) -> dict[str, Any]:
    cfg = dict(DEFAULTS[args.algo])
    for key in cfg:
        v = getattr(args, key, None)
        if v is not None:
            cfg[key] = v
    for key in ("timesteps", "n_steps", "batch_size", "n_epochs"):
        if int(cfg[key]) < 1:
            raise ValueError(f"--{key.replace('_', '-')} must be >= 1, got {cfg[key]!r}")
    cfg["bc_teacher"] = args.bc_teacher
    if args.algo == "ppo-lowlevel" and cfg["bc_episodes"]:
        raise ValueError("--bc-episodes is only available with --algo maskable-ppo")
    for key in ("eval_freq", "checkpoint_freq", "bc_episodes", "bc_epochs"):
        if int(cfg[key]) < 0:
            raise ValueError(f"--{key.replace('_', '-')} must be >= 0, got {cfg[key]!r}")
    if args.n_envs < 1:
        raise ValueError(f"--n-envs must be >= 1, got {args.n_envs!r}")
    if args.eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be >= 1, got {args.eval_episodes!r}")
    return cfg


def _make_env(algo: str, seed_range: tuple[int, int], worker: bool = False):
    """Top-level factory (picklable for SubprocVecEnv with spawn). In a worker process
    (``worker``) SIGINT is left to the parent and the worker dies with it."""
    from acslam_gym.agents.ppo import make_frontier_env, make_lowlevel_env

    if worker:
        worker_init()

    return (make_frontier_env if algo == "maskable-ppo" else make_lowlevel_env)(seed_range)


def evaluate(
    model: Any,
    algo: str,
    n_episodes: int,
    obs_normaliser: Any = None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """Run ``model`` on the first ``n_episodes`` validation maps (map seed V0 + i, reset
    seed i); return per-episode return, final coverage and control steps, and the means."""
    from acslam_gym.agents.explorer import run_episode
    from acslam_gym.agents.ppo import make_frontier_env, make_lowlevel_env
    from acslam_gym.envs.frontier_choice import VALIDATION_MAP_SEEDS

    if algo == "maskable-ppo":
        maker = make_frontier_env

        def act(obs: Any, info: dict[str, Any]) -> Any:
            mask = info["action_mask"].astype(bool)
            return model.predict(obs, action_masks=mask, deterministic=deterministic)[0]
    else:
        maker = make_lowlevel_env

        def act(obs: Any, info: dict[str, Any]) -> Any:
            o = obs_normaliser.normalize_obs(obs) if obs_normaliser is not None else obs
            return model.predict(o, deterministic=deterministic)[0]
    env = maker(VALIDATION_MAP_SEEDS, monitor=False)
    returns, coverage, steps = [], [], []
    for i in range(n_episodes):
        res = run_episode(env, model, seed=i, stop_on_terminated=True, act=act,
                          options={"map_seed": VALIDATION_MAP_SEEDS[0] + i})
        returns.append(res.episode_return)
        coverage.append(res.coverage)
        steps.append(int(res.info.get("total_control_steps", res.steps)))
    env.close()
    return {
        "returns": returns,
        "coverage": coverage,
        "control_steps": steps,
        "mean_return": float(np.mean(returns)),
        "mean_coverage": float(np.mean(coverage)),
        "mean_control_steps": float(np.mean(steps)),
    }


def behaviour_clone(model: Any, venv: Any, n_episodes: int, epochs: int, gamma: float,
                    batch_size: int, progress: bool = True,
                    teacher_name: str = "greedy_gain") -> dict[str, Any]:
    """Warm start: fit the policy to a scripted rule of ``acslam_gym.agents.baselines``
    (cross-entropy
    on its slot choices) and the value to the rule's discounted returns, on ``n_episodes``
    training episodes run in ``venv``. Returns the dataset size and the final losses."""
    import torch
    from acslam_gym.agents.baselines import make_baseline

    teacher = make_baseline(teacher_name)
    obs = venv.reset()
    n = venv.num_envs
    open_eps: list[list[tuple[dict, int, float]]] = [[] for _ in range(n)]
    data_obs: list[dict] = []
    data_act: list[int] = []
    data_ret: list[float] = []
    done_eps = 0
    bar = tqdm(total=n_episodes, desc="behaviour cloning: episodes", unit="ep",
               disable=not progress, file=sys.stderr,
               mininterval=0.5 if sys.stderr.isatty() else 30.0)
    while done_eps < n_episodes:
        actions = teacher.act(obs)
        new_obs, rewards, dones, _infos = venv.step(actions)
        for i in range(n):
            open_eps[i].append(({k: v[i] for k, v in obs.items()}, int(actions[i]),
                                float(rewards[i])))
            if dones[i]:
                g = 0.0
                rets = []
                for _o, _a, r in reversed(open_eps[i]):
                    g = r + gamma * g
                    rets.append(g)
                rets.reverse()
                for (o, a, _r), ret in zip(open_eps[i], rets, strict=True):
                    data_obs.append(o)
                    data_act.append(a)
                    data_ret.append(ret)
                open_eps[i] = []
                done_eps += 1
                bar.update(1)
        obs = new_obs
    bar.close()
    policy = model.policy
    keys = list(data_obs[0])
    stacked = {k: np.stack([o[k] for o in data_obs]) for k in keys}
    acts = torch.as_tensor(np.asarray(data_act), dtype=torch.long)
    rets = torch.as_tensor(np.asarray(data_ret), dtype=torch.float32)
    rng = np.random.default_rng(model.seed)
    m = len(data_act)
    ce = vf = float("nan")
    policy.set_training_mode(True)
    lrs = [g["lr"] for g in policy.optimizer.param_groups]
    for g in policy.optimizer.param_groups:
        g["lr"] = BC_LEARNING_RATE
    for _ in range(epochs):
        perm = rng.permutation(m)
        for start in range(0, m, batch_size):
            idx = perm[start:start + batch_size]
            obs_t, _ = policy.obs_to_tensor({k: v[idx] for k, v in stacked.items()})
            masks = stacked["frontier_mask"][idx].astype(bool)
            values, log_prob, _ent = policy.evaluate_actions(obs_t, acts[idx], action_masks=masks)
            loss_pi = -log_prob.mean()
            loss_v = torch.nn.functional.mse_loss(values.flatten(), rets[idx])
            loss = loss_pi + 0.5 * loss_v
            policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), model.max_grad_norm)
            policy.optimizer.step()
            ce, vf = float(loss_pi.detach()), float(loss_v.detach())
    policy.set_training_mode(False)
    for g, lr in zip(policy.optimizer.param_groups, lrs, strict=True):
        g["lr"] = lr
    return {"teacher": teacher_name, "samples": m, "episodes": done_eps,
            "final_cross_entropy": ce, "final_value_mse": vf}


def _callbacks(args, cfg, out: Path, n_envs: int, history: list, episodes: list):
    from acslam_gym.agents.ppo import vecnormalize_path
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """tqdm progress bar (sparse updates when stderr is not a terminal)."""

        def _on_training_start(self) -> None:
            tty = sys.stderr.isatty()
            self.bar = tqdm(
                total=cfg["timesteps"], desc=f"training {args.algo}", unit="step",
                mininterval=0.5 if tty else 30.0, disable=args.no_progress, file=sys.stderr,
            )

        def _on_step(self) -> bool:
            self.bar.update(n_envs)
            for info in self.locals.get("infos", []):
                ep = info.get("episode")
                if ep is not None:
                    episodes.append(
                        {"timesteps": int(self.num_timesteps), "return": float(ep["r"]),
                         "length": int(ep["l"]), "coverage": float(info.get("coverage", np.nan))}
                    )
            if episodes:
                recent = episodes[-20:]
                self.bar.set_postfix(
                    ret=f"{np.mean([e['return'] for e in recent]):.2f}",
                    cov=f"{np.nanmean([e['coverage'] for e in recent]):.1%}", refresh=False,
                )
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class Periodic(BaseCallback):
        """Validation runs, best model and checkpoints every ``*_freq`` env steps."""

        def __init__(self) -> None:
            super().__init__()
            self.best = -np.inf
            self.next_eval = cfg["eval_freq"] or None
            self.next_ckpt = cfg["checkpoint_freq"] or None

        def _save(self, path: Path) -> None:
            # a signal waits for the end of the files (then stops the training as usual)
            with signals_deferred():
                self.model.save(path)
                if args.algo == "ppo-lowlevel":
                    self.model.get_vec_normalize_env().save(str(vecnormalize_path(path)))

        def _on_step(self) -> bool:
            t = self.num_timesteps
            if self.next_ckpt is not None and t >= self.next_ckpt:
                self._save(out / "checkpoints" / f"model_{t}_steps.zip")
                self.next_ckpt += cfg["checkpoint_freq"]
            if self.next_eval is not None and t >= self.next_eval:
                self.next_eval += cfg["eval_freq"]
                self.run_eval()
            return True

        def run_eval(self) -> None:
            t0 = time.perf_counter()
            res = evaluate(self.model, args.algo, args.eval_episodes,
                           self.model.get_vec_normalize_env())
            res["timesteps"] = int(self.num_timesteps)
            res["wall_time_s"] = time.perf_counter() - t0
            history.append(res)
            write_json(out / "evaluations.json", {"evaluations": history})
            if res["mean_return"] > self.best:
                self.best = res["mean_return"]
                self._save(out / "best_model.zip")
            tqdm.write(
                f"[eval @ {res['timesteps']}] return {res['mean_return']:.2f}  coverage "
                f"{res['mean_coverage']:.1%}  control steps {res['mean_control_steps']:.0f}",
                file=sys.stderr,
            )

    return Progress(), Periodic()


def train(args: argparse.Namespace) -> dict[str, Any]:
    import torch
    from acslam_gym.agents.ppo import SlotScoringPolicy, vecnormalize_path
    from acslam_gym.envs.frontier_choice import (
        TEST_MAP_SEEDS,
        TRAIN_MAP_SEEDS,
        VALIDATION_MAP_SEEDS,
    )
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    torch.set_num_threads(1)
    cfg = _resolve(args)
    out = out_dir(args.out)
    fns = [functools.partial(_make_env, args.algo, TRAIN_MAP_SEEDS, args.vec == "subproc")
           for _ in range(args.n_envs)]
    if args.vec == "subproc":
        venv = SubprocVecEnv(fns, start_method="spawn")
    else:
        venv = DummyVecEnv(fns)
    venv.seed(args.seed)
    common = {
        "n_steps": cfg["n_steps"],
        "batch_size": cfg["batch_size"],
        "n_epochs": cfg["n_epochs"],
        "learning_rate": cfg["learning_rate"],
        "gamma": cfg["gamma"],
        "gae_lambda": cfg["gae_lambda"],
        "ent_coef": cfg["ent_coef"],
        "seed": args.seed,
        "device": "cpu",
        "verbose": 0,
    }
    bc = None
    if args.algo == "maskable-ppo":
        model = MaskablePPO(SlotScoringPolicy, venv, **common)
        if cfg["bc_episodes"]:
            bc = behaviour_clone(model, venv, cfg["bc_episodes"], cfg["bc_epochs"],
                                 cfg["gamma"], cfg["batch_size"], not args.no_progress,
                                 args.bc_teacher)
            tqdm.write(f"behaviour cloning: {bc['samples']} samples, cross-entropy "
                       f"{bc['final_cross_entropy']:.3f}", file=sys.stderr)
    else:
        float_keys = [k for k, s in venv.observation_space.spaces.items()
                      if np.issubdtype(s.dtype, np.floating)]
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, norm_obs_keys=float_keys)
        model = PPO("MultiInputPolicy", venv, policy_kwargs={"net_arch": [64, 64]}, **common)
    history: list[dict[str, Any]] = []
    episodes: list[dict[str, Any]] = []
    progress, periodic = _callbacks(args, cfg, out, args.n_envs, history, episodes)
    t0 = time.perf_counter()
    interrupted = None
    try:
        model.learn(total_timesteps=cfg["timesteps"], callback=[progress, periodic])
    except KeyboardInterrupt as exc:  # save the model as it is, then stop
        interrupted = str(exc.args[0]) if exc.args else "SIGINT"
        if getattr(progress, "bar", None) is not None:
            progress.bar.close()
    train_time = time.perf_counter() - t0
    with signals_ignored() if interrupted else contextlib.nullcontext():
        model.save(out / "model.zip")
        if args.algo == "ppo-lowlevel":
            venv.save(str(vecnormalize_path(out / "model.zip")))
    if cfg["eval_freq"] and not interrupted:
        periodic.run_eval()  # final evaluation
    if interrupted and args.vec == "subproc":
        _stop_workers(venv)
    venv.close()
    summary = {
        "algo": args.algo,
        "env_id": "ACSLAMFrontierChoice-v0" if args.algo == "maskable-ppo" else "ACSLAMExplore-v0",
        "seed": args.seed,
        "n_envs": args.n_envs,
        "vec": args.vec,
        "config": cfg,
        "map_seeds": {"train": TRAIN_MAP_SEEDS, "validation": VALIDATION_MAP_SEEDS,
                      "test": TEST_MAP_SEEDS},
        "behaviour_cloning": bc,
        "complete": interrupted is None,
        "interrupted": interrupted,
        "timesteps_done": int(model.num_timesteps),
        "train_wall_time_s": train_time,
        "steps_per_s": model.num_timesteps / train_time,
        "n_train_episodes": len(episodes),
        "final_evaluation": history[-1] if history else None,
        "best_mean_return": max((h["mean_return"] for h in history), default=None),
        "command": command_line(),
        "machine": machine_info(),
        "torch_threads": torch.get_num_threads(),
    }
    write_json(out / "train_summary.json", summary)
    write_json(out / "train_episodes.json", {"episodes": episodes})
    _plot(out / "learning_curve.png", episodes, history, args.algo)
    if interrupted:
        raise KeyboardInterrupt(interrupted)
    return summary


def _stop_workers(venv: Any) -> None:
    """After an interrupt: end the SubprocVecEnv's env workers at once. ``close()`` would
    first wait for the step they are in (a frontier-choice macro step can take seconds)
    and then ask each to close; their envs hold nothing to save."""
    base = venv.unwrapped
    for proc in getattr(base, "processes", []):
        proc.terminate()
    for proc in getattr(base, "processes", []):
        proc.join(timeout=5)
    for remote in getattr(base, "remotes", []):
        remote.close()
    base.waiting = False
    base.closed = True


def _plot(path: Path, episodes: list, history: list, algo: str) -> None:
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    if episodes:
        t = np.array([e["timesteps"] for e in episodes])
        r = np.array([e["return"] for e in episodes])
        c = np.array([e["coverage"] for e in episodes])
        axes[0].plot(t, r, ".", alpha=0.3, label="training episodes")
        axes[1].plot(t, c, ".", alpha=0.3, label="training episodes")
    if history:
        t = [h["timesteps"] for h in history]
        axes[0].plot(t, [h["mean_return"] for h in history], "o-", label="validation mean")
        axes[1].plot(t, [h["mean_coverage"] for h in history], "o-", label="validation mean")
    axes[0].set(xlabel="env steps", ylabel="episode return", title=f"{algo}: return")
    axes[1].set(xlabel="env steps", ylabel="final coverage", title=f"{algo}: coverage")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _sweep_main(args: argparse.Namespace) -> int:
    """``--sweep`` / ``--sweep-file`` / ``--backend ray``: the trials on Ray Tune."""
    from acslam_gym.scripts import _ray, _sweep

    try:
        space = _sweep.parse_cli_space(args.sweep)
        if args.sweep_file:
            extra = _sweep.parse_yaml_space(args.sweep_file)
            twice = sorted(set(space) & set(extra))
            if twice:
                raise ValueError(f"{twice} given both by --sweep and --sweep-file")
            space.update(extra)
        single = not space
        if single:  # one training run, as a trial on the cluster
            space = {"seed": {"grid": [args.seed]}}
        report = _sweep.sweep(args, space, args.num_samples, args.sweep_seed, args.storage,
                              single=single)
    except (ValueError, _ray.RayBackendError) as exc:
        print(f"train: error: {exc}", file=sys.stderr)
        return 2
    best = report["best"]
    print(f"\n{len(report['trials'])} trial(s) on Ray Tune, ranked by {_sweep.METRIC}")
    print((Path(args.out) / "sweep_results.md").read_text())
    if best is None:
        print("no trial reported a validation return", file=sys.stderr)
        return 1
    print(f"written to {Path(args.out).resolve()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("train_ppo", argv)
    if args.sweep or args.sweep_file or args.backend == "ray":
        return command("train", lambda: _sweep_main(args), args.out)
    return command("train", lambda: report(args), args.out, plots=True)


def report(args: argparse.Namespace) -> int:
    """Train and print the summary."""
    s = train(args)
    print(f"\nTrained {s['algo']} on {s['env_id']} (seed {s['seed']}, {s['n_envs']} envs, "
          f"{s['vec']})")
    print(f"  timesteps        {s['timesteps_done']}")
    print(f"  wall time        {s['train_wall_time_s']:.1f} s ({s['steps_per_s']:.1f} steps/s)")
    ev = s["final_evaluation"]
    if ev is not None:
        print(f"  validation       return {ev['mean_return']:.2f}, coverage "
              f"{ev['mean_coverage']:.1%}, control steps {ev['mean_control_steps']:.0f} "
              f"({len(ev['returns'])} maps)")
    print(f"  written to       {Path(args.out).resolve()}")
    print(json.dumps({"command": s["command"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
