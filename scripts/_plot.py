"""The one matplotlib set-up of the scripts: figures drawn off screen and written to files.

``plt = pyplot()`` gives ``matplotlib.pyplot`` on the Agg backend (no window, no display
needed, the same pixels on every machine); ``save(fig, path, dpi)`` writes a figure and
frees it. Importing this module imports nothing; matplotlib is imported on the first call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot`` with the non-interactive Agg backend."""
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _import_for_the_end() -> None:
    pyplot()
    import scipy.stats  # noqa: F401  (the summaries' intervals, acslam_gym.stats)


def preload() -> None:
    """Import matplotlib and scipy.stats in a background thread now, so that a command
    that draws its figures and intervals when it ends (or is interrupted) does not start
    its clean-up with the imports (``acslam bench-interrupt`` measures the stop)."""
    import threading

    threading.Thread(target=_import_for_the_end, name="preload", daemon=True).start()


def save(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (folders created) and close it."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    pyplot().close(fig)
    return p
