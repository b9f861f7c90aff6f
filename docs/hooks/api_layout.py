"""MkDocs hook: give the API reference the package layout users import.

``envs/``, ``agents/`` and ``scripts/`` install as ``acslam_gym.envs``, ``acslam_gym.agents``
and ``acslam_gym.scripts`` (the ``package-dir`` table of ``pyproject.toml``). mkdocstrings
reads source files statically and cannot follow that mapping, so before the build this hook
lays out ``build/api-layout/acslam_gym/`` as the installed package looks (symlinks into the
repo), and the ``python`` handler's ``paths`` point there.
"""

from __future__ import annotations

import shutil

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "build" / "api-layout"


def _package_dirs() -> dict[str, str]:
    with open(ROOT / "pyproject.toml", "rb") as fh:
        table = tomllib.load(fh)["tool"]["setuptools"]["package-dir"]
    return {name: folder for name, folder in table.items()}


def on_startup(command: str, dirty: bool) -> None:
    """Lay out the tree before the handlers read their ``paths`` (MkDocs startup event)."""
    if LAYOUT.exists():
        shutil.rmtree(LAYOUT)
    for name, folder in sorted(_package_dirs().items()):
        target = LAYOUT.joinpath(*name.split("."))
        source = ROOT / folder
        if name.count(".") == 0:
            target.mkdir(parents=True)
            for entry in source.iterdir():
                if entry.name != "__pycache__":
                    (target / entry.name).symlink_to(entry)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.symlink_to(source, target_is_directory=True)
