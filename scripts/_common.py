"""Helpers shared by the scripts: machine description, the command that ran, JSON output,
output folders, number formatting. Importing this module is cheap (numpy is imported
when a function needs it), so the command-line parsers can use it."""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
from pathlib import Path
from typing import Any

from acslam_gym.scripts.cli import COMMANDS


def machine_info(**extra: Any) -> dict[str, Any]:
    """CPU model, core count, OS, Python, numpy and the 1-minute load average: stated with
    every result file (``extra`` entries are added, e.g. library versions)."""
    import numpy as np

    cpu = platform.processor() or platform.machine() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load: list[float] | None = [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not on every OS
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "numpy": np.__version__,
        "load_average": load,
        **extra,
    }


#: ``acslam`` sub-command of each script module (the form recorded in result files), from
#: the command table of :mod:`acslam_gym.scripts.cli` (a light module: no heavy imports).
ACSLAM_COMMANDS = {f"acslam_gym.scripts.{module}": name
                   for name, (module, _summary) in COMMANDS.items()}

#: Set by :func:`set_command` (the ``acslam`` dispatcher): the command being run.
_CURRENT: list[str] | None = None


def set_command(argv: list[str]) -> None:
    """Record the command line being run (``["acslam", "table2", "--seeds", "3"]``); result
    files then record it instead of the interpreter's ``sys.argv``."""
    global _CURRENT
    _CURRENT = list(argv)


def command_line(module: str | None = None, argv: list[str] | None = None) -> str:
    """A runnable command that reproduces this run, for the result files: ``acslam NAME
    ARGS`` (quoted for a POSIX shell) when the module has an ``acslam`` sub-command, else
    ``python -m MODULE ARGS``."""
    if argv is None and _CURRENT is not None:
        return shlex.join(_CURRENT)
    module = module or _module_name()
    args = list(sys.argv[1:] if argv is None else argv)
    sub = ACSLAM_COMMANDS.get(module)
    if sub is not None:
        return shlex.join(["acslam", sub, *args])
    return shlex.join(["python", "-m", module, *args])


def _module_name() -> str:
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    if spec is not None and spec.name:
        return spec.name
    path = Path(sys.argv[0]).resolve()
    if path.parent.name == "scripts" and path.suffix == ".py":
        return f"acslam_gym.scripts.{path.stem}"
    return sys.argv[0]


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy arrays and scalars turned into lists and Python numbers, NaN /
    inf into None, tuples into lists and keys into strings."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    if type(obj).__module__ == "numpy":
        import numpy as np

        if isinstance(obj, np.ndarray):
            return jsonable(obj.tolist())
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return jsonable(float(obj))
        if isinstance(obj, np.bool_):
            return bool(obj)
    return obj


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` as indented JSON (numpy types converted, NaN/inf as null), through a
    temporary file and a rename (an interrupt never leaves half a file)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=2) + "\n")
    os.replace(tmp, p)
    return p


def out_dir(path: str | Path) -> Path:
    """The output folder, created if missing."""
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def fmt(x: Any, nd: int) -> str:
    """A number with ``nd`` decimals, ``-`` for None (tables of the reports)."""
    return "-" if x is None else f"{x:.{nd}f}"


def fmt_value(v: Any) -> str:
    """A console-report value: ``-`` for None, 3 decimals for a float, else ``str``."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def fmt_ci(s: dict[str, Any], nd: int) -> str:
    """``mean [ci95_low, ci95_high]`` of a summary dict, ``-`` when there is no mean."""
    if s["mean"] is None:
        return "-"
    if s["ci95_low"] is None:
        return fmt(s["mean"], nd)
    return f"{fmt(s['mean'], nd)} [{fmt(s['ci95_low'], nd)}, {fmt(s['ci95_high'], nd)}]"
