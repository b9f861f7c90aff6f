"""The ``acslam`` command: one entry point for the project's command lines.

    acslam demo ...        the main exploration run (acslam_gym.scripts.demo)
    acslam replay ...      run a filter over a recorded log or an MRCLAM robot
    acslam mrclam-sim ...  write a simulated MRCLAM-like recording (acslam_gym.slam.mrclam_sim)
    acslam real ...        the scripted explorer on the real robot, or --emulate
    acslam table1 ...      reproduce Table 1 (acslam_gym.scripts.reproduce_table1)
    acslam table2 ...      reproduce Table 2 (acslam_gym.scripts.reproduce_table2)
    acslam bench-env ...   environment throughput (acslam_gym.scripts.bench_env)
    acslam bench-slam ...  filter step times (acslam_gym.scripts.bench_slam)

Each sub-command is also runnable as ``python -m <module>`` with the same options.
"""

from __future__ import annotations

import importlib
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("acslam_gym.scripts.demo", "main"),
    "replay": ("acslam_gym.slam.replay", "replay_main"),
    "mrclam-sim": ("acslam_gym.slam.mrclam_sim", "main"),
    "real": ("acslam_gym.scripts.real", "main"),
    "table1": ("acslam_gym.scripts.reproduce_table1", "main"),
    "table2": ("acslam_gym.scripts.reproduce_table2", "main"),
    "bench-env": ("acslam_gym.scripts.bench_env", "main"),
    "bench-slam": ("acslam_gym.scripts.bench_slam", "main"),
    "train": ("acslam_gym.scripts.train_ppo", "main"),
    "benchmark-exploration": ("acslam_gym.scripts.benchmark_exploration", "main"),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"acslam: unknown command {name!r}; expected one of {', '.join(COMMANDS)}",
              file=sys.stderr)
        return 2
    module, func = COMMANDS[name]
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        print(f"acslam: command {name!r} is not available ({exc})", file=sys.stderr)
        return 2
    result = getattr(mod, func)(rest)
    return int(result or 0)


if __name__ == "__main__":
    raise SystemExit(main())
