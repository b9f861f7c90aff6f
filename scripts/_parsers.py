"""The command-line parsers of every script, and the option vocabulary they share.

Importing this module imports neither numpy nor gymnasium nor torch: ``acslam X --help``
and a usage error answer at once, before a command imports its heavy modules. A script's
``main(argv)`` parses with :func:`parse_args` first, then imports what it needs.

One vocabulary across the commands:

* ``--out DIR``: always a folder (created when the command starts, never for a bad
  option value); every result file in it records the command that reproduces it;
* ``--maps a,b``, ``--policies a,b``, ``--filters a,b``, ``--cases a,b``: comma lists;
* ``--map NAME``: a preset, ``procedural``, or an existing ``.png`` / ``.yaml`` file;
* ``--filter NAME``: one SLAM filter; ``--max-steps N``: the step cap in 0.1 s steps;
* ``--seeds N``: run seeds 0..N-1 (or ``--seed S`` .. ``S + N - 1``); ``--seed S``: one seed.

A bad value is a usage error: exit status 2 and a message naming the option, the value
and what was expected.

A new command adds a parser function here, a line to :data:`PARSERS` and a line to
``acslam_gym.scripts.cli.COMMANDS``.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: Mirrors of library constants (kept equal by tests/scripts/test_cli.py): the parsers
#: list them in ``--help`` without importing the library.
FILTER_NAMES = ("fastslam1", "fastslam2", "ceslam", "acslam")  # acslam_gym.slam.FILTERS
#: What ``acslam replay`` runs: the filters and the batch smoother (acslam_gym.slam.replay).
REPLAY_ESTIMATORS = (*FILTER_NAMES, "smoother", "smoother-joint")
NOISE_PRESETS = ("paper", "none")  # acslam_gym.envs.sensors_env.NOISE_PRESETS
DEFAULT_MAP = "case1"  # acslam_gym.maps.DEFAULT_MAP
TABLE2_MAPS = ("sparse", "compressed")  # acslam_gym.scripts.reproduce_table2.MAPS
#: acslam_gym.scripts.benchmark_exploration.ALL_POLICIES / DEFAULT_POLICIES / DEFAULT_MAPS
BENCHMARK_POLICIES = ("frontier_explorer", "nearest", "random", "greedy_gain", "maskable_ppo",
                      "ppo_lowlevel", "reactive")
BENCHMARK_DEFAULT_POLICIES = BENCHMARK_POLICIES[:-1]
BENCHMARK_DEFAULT_MAPS = ("procedural", "sparse", "compressed")
BENCH_ENV_CASES = ("sensors", "sensors_unwrapped", "sensors_render", "explore", "cartpole")
#: acslam_gym.scripts.bench_interrupt.CASES
BENCH_INTERRUPT_CASES = ("demo", "table1", "table2", "train", "train_subproc", "benchmark",
                         "soak", "floor_plans")


# ---------------------------------------------------------------------- value types
def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def int_at_least(low: int) -> Callable[[str], int]:
    """An integer >= ``low``."""

    def parse(text: str) -> int:
        v = _int(text)
        if v < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}")
        return v

    parse.__name__ = f"integer >= {low}"
    return parse


positive_int = int_at_least(1)
nonneg_int = int_at_least(0)


def int_between(low: int, high: int) -> Callable[[str], int]:
    """An integer in ``[low, high]``."""

    def parse(text: str) -> int:
        v = _int(text)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(
                f"expected an integer from {low} to {high}, got {text!r}")
        return v

    return parse


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = _float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    """A finite number >= 0."""
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """Any finite number."""
    return _float(text)


def fraction(text: str) -> float:
    """A number in (0, 1]."""
    v = _float(text)
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return v


def unit_interval(text: str) -> float:
    """A number in [0, 1]."""
    v = _float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return v


def map_arg(text: str) -> str:
    """A map: a preset name, ``procedural``, or an existing ``.png`` / ``.yaml`` file."""
    from acslam_gym.maps import map_names

    names = map_names()
    if text in names:
        return text
    family, sep, seed = text.partition(":")
    if sep and family in names and seed.isdigit():
        return text  # a seeded member of a map family, e.g. office:3
    p = Path(text)
    if p.suffix.lower() in (".png", ".yaml", ".yml"):
        if p.is_file():
            return text
        raise argparse.ArgumentTypeError(f"no such map file: {text!r}")
    raise argparse.ArgumentTypeError(
        f"unknown map {text!r}; expected one of {', '.join(names)} or a .png / .yaml file")


#: File types ``--video`` writes (through imageio's ffmpeg plugin).
VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi", ".webm")


def video_file(text: str) -> Path:
    """A video file to write: a name ending in one of :data:`VIDEO_SUFFIXES`."""
    path = Path(text)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise argparse.ArgumentTypeError(
            f"expected a file ending in one of {', '.join(VIDEO_SUFFIXES)}, got {text!r}")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"expected a file, {text!r} is a folder")
    return path


def frame_size(text: str) -> tuple[int, int]:
    """``WxH`` in pixels, each >= 200."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WxH in pixels, e.g. 960x640, got {text!r}") from None
    if w < 200 or h < 200:
        raise argparse.ArgumentTypeError(f"width and height must be >= 200 px, got {text!r}")
    return w, h


def out_folder(text: str) -> str:
    """An output folder: a path that is not an existing file."""
    if not text:
        raise argparse.ArgumentTypeError("expected a folder, got an empty path")
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"expected a folder, {text!r} is a file")
    return text


def existing_file(text: str) -> str:
    """A path to an existing file."""
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text!r}")
    return text


def existing_path(text: str) -> Path:
    """A path to an existing file or folder."""
    if not Path(text).exists():
        raise argparse.ArgumentTypeError(f"no such file or folder: {text!r}")
    return Path(text)


def existing_dir(text: str) -> Path:
    """A path to an existing folder."""
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"no such folder: {text!r}")
    return Path(text)


class CommaList(argparse.Action):
    """``--opt a,b``: a list, each item converted by ``item_type`` and checked against
    ``item_choices``; duplicates dropped, order kept; empty is an error."""

    def __init__(self, option_strings: Sequence[str], dest: str,
                 item_type: Callable[[str], Any] | None = None,
                 item_choices: Sequence[str] | None = None, **kw: Any) -> None:
        kw.setdefault("metavar", "A,B")
        super().__init__(option_strings, dest, **kw)
        self.item_type = item_type
        self.item_choices = None if item_choices is None else tuple(item_choices)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        values = [values] if isinstance(values, str) else values
        items = [x.strip() for v in values for x in str(v).split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentError(self, "expected a comma-separated list, got nothing")
        out: list[Any] = []
        for x in items:
            if self.item_choices is not None and x not in self.item_choices:
                raise argparse.ArgumentError(
                    self, f"unknown value {x!r}; expected some of {','.join(self.item_choices)}")
            if self.item_type is not None:
                try:
                    x = self.item_type(x)
                except argparse.ArgumentTypeError as e:
                    raise argparse.ArgumentError(self, str(e)) from None
            if x not in out:
                out.append(x)
        setattr(namespace, self.dest, out)


# ---------------------------------------------------------------------- help text
_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj):`~?([^`]+)`")


def plain(doc: str) -> str:
    """A module docstring as plain text for ``--help``: reStructuredText roles and
    literals unwrapped (``:class:`~a.B``` -> ``B``, double backquotes dropped)."""
    doc = _ROLE.sub(lambda m: m.group(1).split(".")[-1] if m.group(0).find("~") > 0
                    else m.group(1), doc)
    doc = doc.replace("``", "")
    doc = re.sub(r"(?<![\w`])`([^`\n]+)`(?![\w`])", r"\1", doc)
    doc = re.sub(r"::\n", ":\n", doc)
    doc = doc.replace("\\\\\n", "\\\n")
    return doc.strip()


def module_doc(module: str) -> str:
    """The docstring of ``module``, read from its source without importing it."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return ""
    source = Path(spec.origin).read_text(encoding="utf-8")
    return ast.get_docstring(ast.parse(source)) or ""


def _parser(name: str, prog: str | None) -> argparse.ArgumentParser:
    module = f"acslam_gym.scripts.{name}"
    return argparse.ArgumentParser(
        prog=prog or f"python -m {module}",
        description=plain(module_doc(module)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _out(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--out", type=out_folder, default=default, metavar="DIR",
                   help=f"output folder (default {default})")


def _filter(p: Any, default: str = "acslam") -> None:
    p.add_argument("--filter", choices=FILTER_NAMES, default=default,
                   help=f"SLAM filter (default {default})")


def _seed(p: Any, help: str = "seed") -> None:
    p.add_argument("--seed", type=nonneg_int, default=0, help=f"{help} (default 0)")


def _map(p: Any, help: str = "map") -> None:
    p.add_argument("--map", type=map_arg, default=DEFAULT_MAP,
                   help=f"{help}: a preset, 'procedural', or a .png / .yaml file "
                        f"(default {DEFAULT_MAP})")


def _alias(p: argparse.ArgumentParser, old: str, dest: str, type: Any,
           choices: Sequence[str] | None = None) -> None:
    """An older spelling of an option, accepted (commands recorded in earlier result files
    stay runnable) and left out of ``--help``."""
    p.add_argument(old, dest=dest, type=type, choices=choices, default=argparse.SUPPRESS,
                   help=argparse.SUPPRESS)


# ---------------------------------------------------------------------- parsers
def _cluster(p: argparse.ArgumentParser, workers_default: int | None,
             workers_help: str) -> None:
    """``--backend local|ray``, ``--ray-address`` and ``--workers`` (the task runner's)."""
    g = p.add_argument_group("parallel and cluster runs")
    g.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local: this machine's processes; ray: Ray tasks on a local Ray "
                        "instance or the cluster at --ray-address (the cluster extra)")
    g.add_argument("--ray-address", default=None, metavar="ADDRESS", type=ray_address,
                   help="with --backend ray: join the cluster at HOST:PORT, ray://HOST:PORT "
                        "or 'auto' (default: start a local instance sized to --workers)")
    g.add_argument("--workers", type=positive_int, default=workers_default,
                   help=workers_help)


def ray_address(text: str) -> str:
    """``HOST:PORT``, ``ray://HOST:PORT`` or ``auto`` (checked for form only; whether a
    cluster answers there is checked when the command starts)."""
    t = text.strip()
    if t == "auto":
        return t
    rest = t[len("ray://"):] if t.startswith("ray://") else t
    host, sep, port = rest.rpartition(":")
    if not sep or not host.strip("[]") or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(
            f"expected HOST:PORT, ray://HOST:PORT or 'auto', got {text!r}")
    return t


def _sweep(p: argparse.ArgumentParser) -> None:
    """The Ray Tune sweep options of ``train`` (acslam_gym.scripts._sweep)."""
    g = p.add_argument_group("sweeps on Ray Tune (the cluster extra)")
    g.add_argument("--sweep", action="append", default=[], metavar="NAME=SPEC",
                   help="search-space entry: NAME=v1,v2 (a grid) or NAME=loguniform(LO,HI), "
                        "uniform(LO,HI), randint(LO,HI); repeatable")
    g.add_argument("--sweep-file", type=existing_file, default=None, metavar="YAML",
                   help="search space from a YAML file (NAME: [v1, v2] or NAME: "
                        "{loguniform: [LO, HI]})")
    g.add_argument("--num-samples", type=positive_int, default=1,
                   help="trials per grid point (sampled parameters drawn afresh; default 1)")
    g.add_argument("--sweep-seed", type=nonneg_int, default=0,
                   help="seed of the sampled parameters (default 0)")
    g.add_argument("--storage", default=None, metavar="PATH_OR_URI",
                   help="Tune's experiment folder (default OUT/tune; a multi-node cluster "
                        "needs one every node can write)")


def demo(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("demo", prog)
    _map(p)
    _seed(p, "env seed (sensor noise, filter RNG)")
    _filter(p)
    p.add_argument("--noise", choices=NOISE_PRESETS, default="paper",
                   help="'paper': variance 1e-5 m^2 on ranges and odometry; 'none': exact")
    p.add_argument("--max-steps", type=positive_int, default=5000,
                   help="step cap (0.1 s per step; default 5000)")
    _out(p, "runs/demo")
    p.add_argument("--render", choices=["none", "human"], default="none",
                   help="'human' also shows the run in a window (10 frames/s)")
    p.add_argument("--gif-every", type=nonneg_int, default=10,
                   help="record every n-th step into run.gif (0: no animation; default 10)")
    p.add_argument("--video", type=video_file, default=None, metavar="FILE.mp4",
                   help="also write every step's frame to this video (30 frames/s; needs the "
                        "'video' extra)")
    return p


def teleop(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("teleop", prog)
    _map(p)
    _seed(p, "env seed (sensor noise, filter RNG)")
    _filter(p)
    p.add_argument("--noise", choices=NOISE_PRESETS, default="paper",
                   help="'paper': variance 1e-5 m^2 on ranges and odometry; 'none': exact")
    p.add_argument("--speed", type=fraction, default=0.6,
                   help="share of the robot's speed limits without Shift (default 0.6)")
    p.add_argument("--render-size", type=frame_size, default=None, metavar="WxH",
                   help="window size in pixels (default: from the map)")
    p.add_argument("--fps", type=positive_int, default=10,
                   help="frames (= 0.1 s steps) per second; 10 is real time (default)")
    _out(p, "runs/teleop")
    return p


def replay(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("replay", prog)
    p.add_argument("--format", choices=("mrclam", "npz"), required=True, help="log format")
    p.add_argument("--dataset-dir", required=True, type=existing_path, nargs="+",
                   metavar="DIR",
                   help="MRCLAM directories, or .npz logs / directories of RobotN.npz")
    robots = p.add_mutually_exclusive_group()
    robots.add_argument("--robot", type=int_between(1, 5), default=1,
                        help="robot number (default 1)")
    robots.add_argument("--robots", action=CommaList, item_type=int_between(1, 5),
                        default=None, help="several robots, e.g. 1,3,5")
    robots.add_argument("--all-robots", action="store_true",
                        help="every robot 1-5 whose files each dataset holds")
    p.add_argument("--filter", choices=REPLAY_ESTIMATORS, default=None,
                   help="SLAM filter, or smoother: batch least squares over the whole log, "
                        "or smoother-joint: over every robot of a dataset given at once, one map "
                        "(this or --filters is required)")
    _alias(p, "--algorithm", "filter", None, REPLAY_ESTIMATORS)
    p.add_argument("--filters", action=CommaList, item_choices=REPLAY_ESTIMATORS,
                   default=None, help="several, e.g. fastslam2,acslam,smoother")
    _out(p, "runs/replay")
    _seed(p, "first filter seed")
    p.add_argument("--seeds", type=positive_int, default=1,
                   help="filter seeds per log: --seed .. --seed + N - 1 (default 1)")
    p.add_argument("--particles", type=positive_int, default=None,
                   help="particles of the fixed-size filters (ACSLAM: initial population)")
    p.add_argument("--max-steps", type=positive_int, default=None, help="stop after N steps")
    p.add_argument("--dt", type=positive_float, default=None,
                   help="MRCLAM step length in s (default 0.02)")
    p.add_argument("--known-correspondence", action="store_true",
                   help="use the landmark ids of the log instead of ML association")
    p.add_argument("--measurement-noise", type=positive_float, nargs=2, default=None,
                   metavar=("RANGE_SD", "BEARING_SD"),
                   help="the filters' measurement noise sds (m, rad)")
    p.add_argument("--motion-noise", type=nonneg_float, nargs=3, default=None,
                   metavar=("SD_X", "SD_Y", "SD_THETA"),
                   help="odometry increment noise sds per step (m, m, rad)")
    p.add_argument("--turn-rate-noise", type=nonneg_float, nargs=2, default=None,
                   metavar=("SD", "TIME_CONSTANT"),
                   help="the smoother's Gauss-Markov turn-rate error of the odometry (rad/s, "
                        "s; 0 0: none)")
    p.add_argument("--estimate-noise", action="store_true",
                   help="fit both noise models to the logs' ground truth, print them, run no "
                        "filter")
    p.add_argument("--drop-unknown-barcodes", action="store_true",
                   help="MRCLAM: skip measurements whose barcode is not in Barcodes.dat "
                        "(default: an error naming the line)")
    p.add_argument("--rpe-delta", type=positive_float, default=1.0, metavar="M",
                   help="travel (m) between the pose pairs of the RPE (default 1)")
    p.add_argument("--population", type=positive_int, nargs=2, default=None,
                   metavar=("MIN", "MAX"), help="ACSLAM's population range (m_min, m_max)")
    p.add_argument("--summary-only", action="store_true",
                   help="write only results.json / results.md: no run documents, TUM files "
                        "or APE / RPE (evo); for many runs")
    return p


def mrclam_sim(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("mrclam_sim", prog)
    _out(p, "runs/mrclam-sim")
    p.add_argument("--duration", type=positive_float, default=600.0,
                   help="seconds of recording per robot (default 600)")
    p.add_argument("--robots", type=int_between(1, 5), default=5,
                   help="robots 1-5 (default 5)")
    p.add_argument("--outliers", type=unit_interval, default=0.01,
                   help="fraction of range outliers (default 0.01)")
    p.add_argument("--odometry-scale-sd", type=nonneg_float, nargs=2, default=None,
                   metavar=("V", "OMEGA"),
                   help="sd of each robot's scale error on speed and on turn rate "
                        "(default 0.02 0.04)")
    p.add_argument("--odometry-noise-time-constant", type=nonneg_float, default=None,
                   metavar="SECONDS",
                   help="time constant of the odometry noise, its sds rescaled to keep the "
                        "long-run drift (default 2; 0: white at the odometry rate)")
    _seed(p)
    return p


def real(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("real", prog)
    g = p.add_argument_group("devices")
    g.add_argument("--robot-port", default=None,
                   help="Pioneer serial device (e.g. /dev/ttyUSB0) or socket://host:port "
                        "(required unless --emulate)")
    g.add_argument("--baudrate", type=positive_int, default=9600,
                   help="serial speed (ARCOS: 9600)")
    g.add_argument("--laser-host", default=None,
                   help="LMS100 address (factory default 192.168.0.1; required unless --emulate)")
    g.add_argument("--laser-port", type=int_between(1, 65535), default=2111,
                   help="LMS100 TCP port")
    g.add_argument("--dialect", choices=["cola-a", "cola-b"], default="cola-a",
                   help="SOPAS dialect of the laser port")
    g.add_argument("--laser-pose", type=finite_float, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("X", "Y", "YAW"), help="laser pose in the robot frame (m, m, rad)")
    g.add_argument("--emulate", action="store_true",
                   help="run on a loopback fake robot and laser instead of the hardware")
    g.add_argument("--map", type=map_arg, default=DEFAULT_MAP,
                   help="--emulate: the emulated world (preset, 'procedural', .png, .yaml)")
    r = p.add_argument_group("run")
    _seed(r, "filter RNG (and emulator) seed")
    _filter(r)
    r.add_argument("--max-steps", type=positive_int, default=5000,
                   help="step cap (0.1 s per step)")
    r.add_argument("--seconds", type=positive_float, default=120.0,
                   help="wall-clock budget (s) of the exploration, after connecting")
    r.add_argument("--v-max", type=positive_float, default=0.4, help="speed cap (m/s)")
    r.add_argument("--omega-max", type=positive_float, default=1.5,
                   help="turn-rate cap (rad/s)")
    r.add_argument("--control-period", type=positive_float, default=0.1,
                   help="step period (s)")
    r.add_argument("--sensor-timeout", type=positive_float, default=1.0,
                   help="longest wait (s) for a fresh SIP / scan in a step")
    r.add_argument("--arena", type=positive_float, nargs=2, default=None, metavar=("W", "H"),
                   help="SLAM frame bounds (m); default 20 x 20 (--emulate: the map's size)")
    _out(r, "runs/real")
    r.add_argument("--log-level", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="logging level")
    return p


def reproduce_table1(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("reproduce_table1", prog)
    p.add_argument("--seeds", dest="runs", type=positive_int, default=10,
                   help="independent runs, env seeds --seed .. --seed + N - 1 (paper: 10)")
    _alias(p, "--runs", "runs", positive_int)
    p.add_argument("--steps", type=positive_int, default=1500,
                   help="steps of 0.1 s per run (about 720 per lap of the tour)")
    _seed(p, "base seed (run i uses seed + i)")
    _out(p, "runs/table1")
    p.add_argument("--heading-noise", type=nonneg_float, default=None, metavar="VAR",
                   help="rotational odometry noise variance, rad^2 per step, in the simulator "
                        "and the filters (default 1.2e-5; not given by the paper)")
    p.add_argument("--particle-scale", type=positive_int, default=1, metavar="S",
                   help="multiply the populations by S: fixed filters 16 S, ACSLAM in "
                        "[10 S, 20 S] (paper: 1)")
    p.add_argument("--against", type=existing_file, default=None, metavar="TABLE1_JSON",
                   help="table1.json of an earlier run with the same settings (another "
                        "commit): per-run paired error differences, written to against.json")
    _cluster(p, None, "parallel runs (local default 1: runtimes are compared with the "
                      "paper's; ray default: every core of the local instance)")
    return p


def reproduce_table2(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("reproduce_table2", prog)
    p.add_argument("--seeds", type=positive_int, default=10,
                   help="number of seeds per map (0..N-1; default 10)")
    _out(p, "runs/table2")
    _filter(p)
    p.add_argument("--max-steps", type=positive_int, default=6000,
                   help="step cap per run (0.1 s each; default 6000)")
    p.add_argument("--maps", action=CommaList, item_choices=TABLE2_MAPS,
                   default=list(TABLE2_MAPS), help="maps to run (default sparse,compressed)")
    p.add_argument("--snapshot-seed", type=nonneg_int, default=0,
                   help="seed of the Figs. 16-18 panels")
    p.add_argument("--snapshot-coverage", type=fraction, default=0.5,
                   help="coverage in (0, 1] at which the Figs. 16-18 snapshot is taken")
    p.add_argument("--frontier-directions", type=int_at_least(2), default=5, metavar="N",
                   help="frontier beams evenly spread over the scan (paper: 5, every 45 deg)")
    _cluster(p, None, "parallel runs (local default 1: wall times are compared with the "
                      "paper's; ray default: every core of the local instance)")
    return p


def train_ppo(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("train_ppo", prog)
    p.add_argument("--algo", choices=["maskable-ppo", "ppo-lowlevel"], default="maskable-ppo",
                   help="maskable-ppo: ACSLAMFrontierChoice-v0; ppo-lowlevel: ACSLAMExplore-v0")
    p.add_argument("--timesteps", type=positive_int, default=None,
                   help="env steps (macro steps for maskable-ppo); default per algo")
    p.add_argument("--n-envs", type=positive_int, default=2, help="parallel envs (default 2)")
    p.add_argument("--vec", choices=["subproc", "dummy"], default="subproc",
                   help="SubprocVecEnv (spawn, one process per env) or DummyVecEnv")
    _seed(p)
    _out(p, "runs/train_ppo")
    p.add_argument("--n-steps", type=positive_int, default=None, help="rollout length per env")
    p.add_argument("--batch-size", type=positive_int, default=None, help="minibatch size")
    p.add_argument("--n-epochs", type=positive_int, default=None, help="epochs per update")
    p.add_argument("--learning-rate", type=positive_float, default=None, help="Adam step")
    p.add_argument("--gamma", type=fraction, default=None, help="discount in (0, 1]")
    p.add_argument("--gae-lambda", type=unit_interval, default=None, help="GAE lambda in [0, 1]")
    p.add_argument("--ent-coef", type=nonneg_float, default=None, help="entropy coefficient")
    p.add_argument("--bc-episodes", type=nonneg_int, default=None,
                   help="maskable-ppo: warm start by behaviour cloning of the --bc-teacher "
                        "rule on this many training episodes (0: PPO from scratch)")
    p.add_argument("--bc-epochs", type=nonneg_int, default=None,
                   help="epochs of behaviour cloning")
    p.add_argument("--bc-teacher", choices=["greedy_gain", "nearest"], default="greedy_gain",
                   help="the scripted rule cloned by the warm start")
    p.add_argument("--eval-freq", type=nonneg_int, default=None,
                   help="evaluate every this many env steps (0: never)")
    p.add_argument("--eval-episodes", type=positive_int, default=4,
                   help="validation maps per evaluation (default 4)")
    p.add_argument("--checkpoint-freq", type=nonneg_int, default=None,
                   help="checkpoint every this many env steps (0: never)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _cluster(p, None, "CPUs of the local Ray instance (--backend ray or a sweep; default "
                      "every core)")
    _sweep(p)
    return p


def benchmark_exploration(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("benchmark_exploration", prog)
    p.add_argument("--seeds", type=positive_int, default=10,
                   help="paired seeds per map (default 10)")
    _out(p, "runs/benchmark_exploration")
    p.add_argument("--maps", action=CommaList, item_type=map_arg,
                   default=list(BENCHMARK_DEFAULT_MAPS),
                   help="'procedural' (held-out test maps), presets or map files "
                        f"(default {','.join(BENCHMARK_DEFAULT_MAPS)})")
    p.add_argument("--policies", action=CommaList, item_choices=BENCHMARK_POLICIES,
                   default=list(BENCHMARK_DEFAULT_POLICIES),
                   help=f"some of {','.join(BENCHMARK_POLICIES)} "
                        f"(default all but reactive)")
    p.add_argument("--max-steps", type=positive_int, default=5000,
                   help="budget per run in 0.1 s control steps (default 5000 = 500 s)")
    _alias(p, "--max-control-steps", "max_steps", positive_int)
    p.add_argument("--noise", choices=NOISE_PRESETS, default="paper",
                   help="sensor / odometry noise ('none' is the paper's Case II exactly)")
    p.add_argument("--frontier-model", type=existing_file, default=None,
                   help="MaskablePPO model (default: the shipped frontier_maskable_ppo.zip)")
    p.add_argument("--lowlevel-model", type=existing_file, default=None,
                   help="low-level PPO model (default: the shipped lowlevel_ppo.zip if any)")
    p.add_argument("--curve-every", type=positive_int, default=10,
                   help="store the coverage curve every this many control steps")
    p.add_argument("--path-bin", type=positive_float, default=0.25,
                   help="bin width (m) of the coverage-against-path-length curve")
    _cluster(p, None, "parallel runs (local default 2 spawned processes; ray default: every "
                      "core of the local instance); wall times are per run either way")
    p.add_argument("--speed", action="store_true",
                   help="measure env throughput instead (writes speed.json)")
    p.add_argument("--speed-seconds", type=positive_float, default=10.0,
                   help="duration of each --speed measurement (s)")
    return p


def bench_env(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("bench_env", prog)
    _out(p, "runs/bench")
    p.add_argument("--steps", type=positive_int, default=5000,
                   help="steps per run of the fast cases")
    p.add_argument("--slow-steps", type=positive_int, default=None,
                   help="steps per run of the render case (default: steps / 10)")
    _map(p, "map of every case")
    p.add_argument("--repeats", type=positive_int, default=5, help="timed runs per case")
    p.add_argument("--warmup", type=nonneg_int, default=300,
                   help="untimed steps before the runs")
    _seed(p, "env and action-space seed")
    p.add_argument("--cases", action=CommaList, item_choices=BENCH_ENV_CASES, default=None,
                   help=f"some of {','.join(BENCH_ENV_CASES)} (default all)")
    p.add_argument("--components", action="store_true",
                   help="also print the anatomy of a step (physics, cast, extraction, coverage, "
                   "obs/info build)")
    return p


def bench_slam(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("bench_slam", prog)
    _out(p, "runs/bench")
    p.add_argument("--particles", type=positive_int, default=20, help="particles (default 20)")
    p.add_argument("--steps", type=positive_int, default=300, help="steps per timed run")
    p.add_argument("--steps-large", type=positive_int, default=40,
                   help="steps per run of FastSLAM 1.0 / 2.0 at 1000+ landmarks")
    p.add_argument("--repeats", type=positive_int, default=3, help="timed runs (best kept)")
    p.add_argument("--map-sizes", action=CommaList, item_type=positive_int,
                   default=[100, 1000, 10000], metavar="N,M",
                   help="pre-populated map sizes (default 100,1000,10000)")
    p.add_argument("--filters", action=CommaList, item_choices=FILTER_NAMES,
                   default=list(FILTER_NAMES), help="filters to time (default all four)")
    p.add_argument("--reference-steps", type=positive_int, default=100,
                   help="steps of the compiled-vs-reference comparison (default 100)")
    p.add_argument("--reference-block", type=positive_int, default=20,
                   help="steps per block of the interleaved compiled-vs-reference timing: "
                        "the reference runs a block, then the compiled filter the same "
                        "steps (default 20)")
    p.add_argument("--gap-curve", action="store_true",
                   help="also time the compiled filter's step after an idle gap of 0 to 16 ms "
                        "(the cold-cache cost behind the per-step alternation figure)")
    p.add_argument("--compile-times", action="store_true",
                   help="also measure the cold start (empty numba cache) and the warm start, "
                        "each in a fresh process (minutes on a loaded machine)")
    _seed(p)
    return p


def bench_lms_decode(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("bench_lms_decode", prog)
    p.add_argument("--number", type=positive_int, default=2000, help="decodes per round")
    p.add_argument("--repeat", type=positive_int, default=7, help="rounds")
    p.add_argument("--fixtures", type=existing_dir, default=None,
                   help="fixture directory (default: the repository's tests fixtures)")
    _out(p, "runs/bench")
    return p


def soak(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("soak", prog)
    p.add_argument("--steps", type=positive_int, default=100_000, help="env steps in all")
    _out(p, "runs/soak")
    _seed(p, "seed of the env and the actions")
    _map(p)
    _filter(p)
    p.add_argument("--check-every", type=positive_int, default=500,
                   help="covariance check period (steps)")
    p.add_argument("--warmup", type=nonneg_int, default=2000,
                   help="steps before the first RSS reading")
    p.add_argument("--reset-every", type=positive_int, default=3000,
                   help="forced reset period (steps)")
    return p


def make_docs_figures(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("make_docs_figures", prog)
    _out(p, "docs/img")
    return p


def explore_override(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE``: one :class:`acslam_gym.explore.ExploreParams` field (a number,
    ``true`` / ``false`` or a word)."""
    from acslam_gym.explore import PARAM_GROUP

    key, sep, raw = text.partition("=")
    if not sep or key not in PARAM_GROUP:
        raise argparse.ArgumentTypeError(
            f"expected FIELD=VALUE with an ExploreParams field, got {text!r}")
    value: Any = raw
    if raw.lower() in ("true", "false"):
        value = raw.lower() == "true"
    else:
        try:
            value = int(raw)
        except ValueError:
            try:
                value = float(raw)
            except ValueError:
                value = raw
    return key, value


def benchmark_floor_plans(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("benchmark_floor_plans", prog)
    p.add_argument("--seeds", type=positive_int, default=2, help="seeds per family (default 2)")
    p.add_argument("--maps", action=CommaList, item_type=map_arg, default=None,
                   help="maps instead of the building families (comma-separated)")
    p.add_argument("--runs", type=positive_int, default=1,
                   help="runs per map, env seeds 0..N-1 (default 1)")
    p.add_argument("--laser-range", type=positive_float, default=20.0,
                   help="LRF range in m (default 20, the LMS100's)")
    p.add_argument("--noise", choices=("none", "paper"), default="none",
                   help="sensor and motion noise (default none)")
    p.add_argument("--explore", type=explore_override, action="append", default=[],
                   metavar="FIELD=VALUE",
                   help="override an ExploreParams field of the factory's (repeatable)")
    p.add_argument("--max-steps", type=positive_int, default=30000,
                   help="control steps per run (default 30000)")
    _filter(p)
    _out(p, "runs/floor_plans")
    return p


def bench_scaling(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("bench_scaling", prog)
    _out(p, "runs/scaling")
    p.add_argument("--repeats", type=positive_int, default=3,
                   help="interleaved rounds (1 then 2 workers)")
    p.add_argument("--seeds", type=positive_int, default=4, help="seeds per map and policy")
    p.add_argument("--maps", default="procedural", help="comma-separated maps")
    p.add_argument("--policies", default="nearest,frontier_explorer",
                   help="comma-separated benchmark policies (scripted: no model needed)")
    p.add_argument("--max-steps", type=positive_int, default=1000, dest="max_control_steps",
                   help="budget per run in 0.1 s control steps")
    _alias(p, "--max-control-steps", "max_control_steps", positive_int)
    p.add_argument("--overhead-tasks", type=positive_int, default=200,
                   help="empty tasks timed")
    p.add_argument("--driver", action="store_true",
                   help="measure the driver's cost per result instead (writes driver.json)")
    return p


def bench_interrupt(prog: str | None = None) -> argparse.ArgumentParser:
    p = _parser("bench_interrupt", prog)
    _out(p, "runs/interrupt")
    p.add_argument("--cases", action=CommaList, item_choices=BENCH_INTERRUPT_CASES,
                   default=None, help=f"some of {','.join(BENCH_INTERRUPT_CASES)} (default all)")
    p.add_argument("--signals", action=CommaList, item_choices=("sigint", "sigterm"),
                   default=None, help="some of sigint,sigterm (default both)")
    p.add_argument("--repeats", type=positive_int, default=1,
                   help="rounds over the cases (default 1)")
    return p


#: Script module name -> parser builder (a new command adds one line).
PARSERS: dict[str, Callable[[str | None], argparse.ArgumentParser]] = {
    "demo": demo,
    "replay": replay,
    "mrclam_sim": mrclam_sim,
    "real": real,
    "reproduce_table1": reproduce_table1,
    "reproduce_table2": reproduce_table2,
    "train_ppo": train_ppo,
    "benchmark_exploration": benchmark_exploration,
    "bench_env": bench_env,
    "bench_slam": bench_slam,
    "bench_lms_decode": bench_lms_decode,
    "soak": soak,
    "make_docs_figures": make_docs_figures,
    "teleop": teleop,
    "benchmark_floor_plans": benchmark_floor_plans,
    "bench_scaling": bench_scaling,
    "bench_interrupt": bench_interrupt,
}


def build_parser(name: str, prog: str | None = None) -> argparse.ArgumentParser:
    """The parser of the script module ``name`` (``"demo"``, ``"reproduce_table2"``, ...).
    ``prog`` defaults to the ``acslam`` form when the ``acslam`` command runs, else
    ``python -m acslam_gym.scripts.NAME``."""
    if prog is None:
        from acslam_gym.scripts import _common

        if _common._CURRENT is not None:
            prog = " ".join(_common._CURRENT[:2])
    return PARSERS[name](prog)


def parse_args(name: str, argv: Sequence[str] | None, prog: str | None = None
               ) -> argparse.Namespace:
    """Parse ``argv`` with the parser of script ``name``; a bad value exits with status 2
    (a usage message naming the option, the value and what was expected)."""
    import sys

    from acslam_gym.scripts import _common

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(name, prog)
    args = parser.parse_args(argv)
    for option, dest, instead in _REQUIRED.get(name, ()):
        if getattr(args, dest, None) is None and not any(getattr(args, d, None)
                                                         for d in instead):
            parser.error(f"the following arguments are required: {option}")
    if getattr(args, "ray_address", None) is not None and args.backend != "ray" and not (
            getattr(args, "sweep", None) or getattr(args, "sweep_file", None)):
        parser.error("--ray-address needs --backend ray")
    sub = _common.ACSLAM_COMMANDS.get(f"acslam_gym.scripts.{name}")
    _common.set_command(["acslam", sub, *argv] if sub else
                        ["python", "-m", f"acslam_gym.scripts.{name}", *argv])
    return args


#: Options required by a parser that also has a hidden alias for them: (option, dest, the
#: dests of options that make it unnecessary).
_REQUIRED = {"replay": [("--filter", "filter", ("filters", "estimate_noise"))]}
