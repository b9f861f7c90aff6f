"""One import namespace: everything installs under ``acslam_gym``; a user's own top-level
``envs/``, ``agents/`` or ``scripts/`` never shadows ours, and every documented command form
works from any directory."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GENERIC = ("envs", "agents", "scripts")


def _run(args: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", MPLBACKEND="Agg")
    env.pop("PYTHONPATH", None)
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture()
def user_project(tmp_path: Path) -> Path:
    """A project of a user's with its own ``envs``, ``agents`` and ``scripts`` packages,
    each of which fails loudly if it is ever imported."""
    for name in GENERIC:
        pkg = tmp_path / name
        pkg.mkdir()
        (pkg / "__init__.py").write_text(f"raise ImportError('the user project\\'s {name}')\n")
        (pkg / "explore.py").write_text("raise ImportError('the user project\\'s explore')\n")
    return tmp_path


def test_gym_make_in_a_project_with_its_own_envs_package(user_project: Path):
    code = (
        "import sys, gymnasium as gym, acslam_gym\n"
        "for env_id in ('ACSLAMSensors-v0', 'ACSLAMExplore-v0', 'ACSLAMFrontierChoice-v0'):\n"
        "    env = gym.make(env_id); env.reset(seed=0); env.close()\n"
        "import acslam_gym.agents, acslam_gym.envs, acslam_gym.scripts\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {GENERIC!r}]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    proc = _run([sys.executable, "-c", code], cwd=user_project)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_public_classes_are_re_exported(user_project: Path):
    code = (
        "from acslam_gym.envs import ACSLAMSensorsEnv, ACSLAMFrontierChoiceEnv, SLAMObservation\n"
        "from acslam_gym.agents import FrontierExplorer, Policy\n"
        "import acslam_gym.envs as e, acslam_gym.agents as a\n"
        "assert set(e.__all__) >= {'ACSLAMSensorsEnv', 'make_explore_env'}, e.__all__\n"
        "assert set(a.__all__) >= {'FrontierExplorer', 'make_baseline'}, a.__all__\n"
    )
    proc = _run([sys.executable, "-c", code], cwd=user_project)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.parametrize("form", ["path", "module", "command"])
def test_command_forms_work_from_any_directory(user_project: Path, form: str):
    if form == "path":
        args = [sys.executable, str(ROOT / "scripts" / "reproduce_table2.py"), "--help"]
    elif form == "module":
        args = [sys.executable, "-m", "acslam_gym.scripts.reproduce_table2", "--help"]
    else:
        args = [sys.executable, "-m", "acslam_gym.scripts.cli", "table2", "--help"]
    proc = _run(args, cwd=user_project)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "usage:" in proc.stdout


@pytest.mark.slow
def test_every_script_runs_by_path():
    """``python scripts/NAME.py --help`` works for every command line (no relative imports)."""
    failures = []
    for script in sorted((ROOT / "scripts").glob("*.py")):
        if script.name.startswith("_"):
            continue
        text = script.read_text()
        assert "\nfrom ." not in text and "\n    from ." not in text, script.name
        if "__main__" not in text:
            continue
        proc = _run([sys.executable, str(script), "--help"], cwd=ROOT.parent)
        if proc.returncode != 0:
            failures.append(f"{script.name}: {proc.stderr.strip().splitlines()[-1:]}")
    assert not failures, failures


def test_wheel_installs_nothing_under_generic_top_level_names(tmp_path: Path):
    proc = _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps",
                 "--no-build-isolation", "-q", "-w", str(tmp_path)], cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    (wheel,) = tmp_path.glob("*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"acslam_gym", f"acslam_gym-{wheel.name.split('-')[1]}.dist-info"}, tops
    assert "acslam_gym/envs/sensors_env.py" in names
    assert "acslam_gym/agents/models/frontier_maskable_ppo.zip" in names
    assert "acslam_gym/scripts/cli.py" in names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    with zipfile.ZipFile(wheel) as zf:
        assert "acslam = acslam_gym.scripts.cli:main" in zf.read(entry).decode()
