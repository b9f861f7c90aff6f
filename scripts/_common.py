"""Helpers shared by the scripts: machine description, JSON output, output folders."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np


def machine_info() -> dict[str, Any]:
    """CPU model, core count, Python and numpy versions: stated with every benchmark."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
    }


def command_line() -> str:
    """The command that is running, for reports."""
    return " ".join([Path(sys.executable).name, "-m", _module_name(), *sys.argv[1:]])


def _module_name() -> str:
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    if spec is not None and spec.name:
        return spec.name
    return sys.argv[0]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` as indented JSON (numpy types converted, NaN/inf as null)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    return p


def out_dir(path: str | Path) -> Path:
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
