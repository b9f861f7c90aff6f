"""The SLAM package needs numpy and numba only: none of its modules imports gymnasium (or
the env / agent layers)."""

from __future__ import annotations

import ast
from pathlib import Path

import acslam_gym.slam

PACKAGE = Path(acslam_gym.slam.__file__).parent
ALLOWED_ROOTS = {"__future__", "argparse", "collections", "dataclasses", "json", "logging",
                 "math", "os", "copy", "pathlib", "sys", "time", "typing", "zipfile", "numpy",
                 "numba", "acslam_gym"}


def _imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_slam_modules_import_only_numpy_numba_and_the_standard_library():
    files = sorted(PACKAGE.glob("*.py"))
    assert len(files) >= 8
    for path in files:
        extra = _imported_roots(path) - ALLOWED_ROOTS
        assert not extra, f"{path.name} imports {sorted(extra)}"
