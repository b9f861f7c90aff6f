"""The SLAM package needs no simulator: none of its modules imports gymnasium (or the env /
agent layers). Besides numpy it uses numba (the compiled filter kernels), scipy (the
one-to-one map matching) and, optionally, evo (the eval extra: APE / RPE in
:mod:`acslam_gym.slam.evaluation`)."""

from __future__ import annotations

import ast
from pathlib import Path

import acslam_gym.slam

PACKAGE = Path(acslam_gym.slam.__file__).parent
ALLOWED_ROOTS = {"__future__", "argparse", "collections", "dataclasses", "json", "logging",
                 "math", "os", "copy", "pathlib", "sys", "time", "types", "typing", "warnings",
                 "zipfile", "numpy", "numba", "scipy", "evo", "acslam_gym"}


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
