"""Test-wide settings: headless SDL, a bounded hypothesis profile, and the test order that
lets ``pytest -n N --dist loadgroup --no-loadscope-reorder`` (``make test``) compile the
SLAM filters' numba kernels once instead of once per worker."""

import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", max_examples=60, deadline=None)
settings.load_profile("ci")

TESTS = Path(__file__).resolve().parent
#: The SLAM filter tests: the first of them compiles the filters' step and whole-log
#: kernels (on a cold numba cache the largest compilation of the suite, shared by every
#: test that runs a filter, an env or a command).
SLAM_TESTS = TESTS / "acslam_gym" / "slam"
#: Test files that run no SLAM filter (their own small kernels at most, or sockets and
#: timeouts): what the other workers do while the SLAM group's worker compiles.
NO_FILTER_TESTS = (
    "acslam_gym/explore", "acslam_gym/test_buildings.py", "acslam_gym/test_coverage.py",
    "acslam_gym/test_landmarks.py", "acslam_gym/test_lidar.py", "acslam_gym/test_maps.py",
    "acslam_gym/test_paths.py", "acslam_gym/test_ros_maps.py",
    "acslam_gym/test_sensor_kernels.py", "acslam_gym/test_stats.py",
    "acslam_gym/test_world.py", "envs/real/test_real_arcos_client.py",
    "envs/real/test_real_arcos_codec.py", "envs/real/test_real_lms100_client.py",
    "envs/real/test_real_lms100_codec.py", "docs/test_references.py",
)


def _rank(item: pytest.Item) -> int:
    path = Path(item.path)
    if SLAM_TESTS in path.parents:
        return 0
    rel = path.relative_to(TESTS).as_posix() if TESTS in path.parents else ""
    return 1 if any(rel == p or rel.startswith(p + "/") for p in NO_FILTER_TESTS) else 2


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The SLAM filter tests first, as one xdist group (one worker runs them all, so only
    that worker compiles their kernels on a cold cache), then the tests that run no filter
    (the other workers run them meanwhile), then the rest, each part in collection order.
    Every worker sorts the same collection the same way; a serial run only changes order."""
    for item in items:
        if _rank(item) == 0:
            item.add_marker(pytest.mark.xdist_group("slam"))
    items.sort(key=_rank)
