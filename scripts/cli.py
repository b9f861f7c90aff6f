"""The ``acslam`` command: one entry point for the project's command lines.

``acslam NAME [options]`` runs the script module of NAME (also runnable as ``python -m
acslam_gym.scripts.MODULE`` with the same options); ``acslam NAME --help`` lists its
options. Parsing imports no numpy, gymnasium or torch (:mod:`._parsers`), so help and
usage errors answer at once.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Sub-command -> (script module under acslam_gym.scripts, one-line summary). A new command
#: adds one line here (and its parser in acslam_gym.scripts._parsers.PARSERS).
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("demo", "the main exploration run: FrontierExplorer on ACSLAMExplore-v0"),
    "replay": ("replay", "SLAM filters over recorded .npz logs or MRCLAM robots: metrics, table"),
    "mrclam-sim": ("mrclam_sim", "write a simulated MRCLAM-like recording (camera-like noise)"),
    "real": ("real", "the explorer on the real Pioneer 3-DX + LMS100, or --emulate"),
    "table1": ("reproduce_table1", "reproduce Table 1 and Figs. 11-14 (the four filters)"),
    "table2": ("reproduce_table2", "reproduce Table 2 and Figs. 16-18 (Case II exploration)"),
    "train": ("train_ppo", "train MaskablePPO over frontier choice, or PPO on (v, omega)"),
    "benchmark-exploration": ("benchmark_exploration",
                              "scripted against learned exploration on held-out maps"),
    "bench-env": ("bench_env", "environment throughput (raw, rendering, with SLAM)"),
    "bench-slam": ("bench_slam", "per-step time of each filter, by map size"),
    "bench-lms-decode": ("bench_lms_decode", "LMS100 telegram decoding time"),
    "soak": ("soak", "a long random run: memory growth, NaN / non-SPD covariances"),
    "make-docs-figures": ("make_docs_figures", "the tutorials' pictures in docs/img"),
    "teleop": ("teleop", "drive the robot from the keyboard in a window, SLAM running"),
    "benchmark-floor-plans": ("benchmark_floor_plans",
                              "the scripted explorer on building-scale floor plans, by family"),
    "bench-scaling": ("bench_scaling", "the benchmark on Ray with 1 and 2 workers: speed-up"),
    "bench-interrupt": ("bench_interrupt", "seconds from SIGINT / SIGTERM to each command's exit"),
}


def _version() -> str:
    from acslam_gym import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: ``--version``, ``--help`` and the table of commands."""
    width = max(len(c) for c in COMMANDS)
    table = "\n".join(f"  {name:<{width}}  {summary}" for name, (_, summary) in COMMANDS.items())
    p = argparse.ArgumentParser(
        prog="acslam",
        usage="acslam [--version] [-h] COMMAND [options]",
        description="acslam-gym: ACSLAM (adaptive FastSLAM) with frontier / potential-field "
                    "exploration as Gymnasium environments.",
        epilog=f"commands:\n{table}\n\n'acslam COMMAND --help' lists the options of a "
               "command; each is also 'python -m acslam_gym.scripts.MODULE'.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"acslam-gym {_version()}")
    p.add_argument("command", metavar="COMMAND", choices=list(COMMANDS),
                   help="one of the commands below")
    return p


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``acslam COMMAND ...``; exit status 2 for a usage error (no command, an
    unknown command, a bad option), 130 after Ctrl-C / SIGTERM."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv:
        parser.print_usage(sys.stderr)
        print("acslam: error: a COMMAND is required; 'acslam --help' lists them",
              file=sys.stderr)
        return 2
    try:
        parser.parse_args(argv[:1])
    except SystemExit as e:
        return int(e.code or 0)
    name, rest = argv[0], argv[1:]
    module = f"acslam_gym.scripts.{COMMANDS[name][0]}"
    from acslam_gym.scripts import _common, _parsers

    _common.set_command(["acslam", name, *rest])
    if COMMANDS[name][0] in _parsers.PARSERS:
        try:  # help and usage errors before the command's (heavy) imports
            _parsers.parse_args(COMMANDS[name][0], rest)
        except SystemExit as e:
            return int(e.code or 0)
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module.startswith(exc.name):
            raise
        print(f"acslam {name}: needs {exc.name!r}, which is not installed ({exc})",
              file=sys.stderr)
        return 2
    try:
        return int(mod.main(rest) or 0)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)


if __name__ == "__main__":
    raise SystemExit(main())
