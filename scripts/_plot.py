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


def preload() -> None:
    """Import matplotlib in a background thread now, so that a command that draws its
    figures when it ends (or is interrupted) does not start its clean-up with the import
    (about 0.6 s of CPU; several seconds on a loaded machine)."""
    import threading

    threading.Thread(target=pyplot, name="preload-matplotlib", daemon=True).start()


def save(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (folders created) and close it."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    pyplot().close(fig)
    return p
