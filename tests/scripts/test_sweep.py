"""Sweeps of ``train`` on Ray Tune: the search-space syntax, and a two-trial sweep."""

import json
import os

import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # local instance: loopback
pytest.importorskip("ray.tune")
pytest.importorskip("sb3_contrib")

from acslam_gym.scripts import _sweep, train_ppo  # noqa: E402


def test_cli_space_grid_and_distributions():
    space = _sweep.parse_cli_space(["learning_rate=1e-4,3e-4", "seed=0,1,2",
                                    "ent_coef=uniform(0, 0.02)", "n-steps=randint(32,128)"])
    assert space == {"learning_rate": {"grid": [1e-4, 3e-4]}, "seed": {"grid": [0, 1, 2]},
                     "ent_coef": {"uniform": [0.0, 0.02]}, "n_steps": {"randint": [32, 128]}}
    assert _sweep.n_trials(space, 2) == 12
    assert isinstance(space["seed"]["grid"][0], int)


@pytest.mark.parametrize("item, match", [
    ("bogus=1,2", "unknown parameter 'bogus'"),
    ("seed=0.5", "expected an integer"),
    ("learning_rate=fast", "expected a number"),
    ("learning_rate", "NAME=VALUES"),
    ("learning_rate=loguniform(0,1)", "0 < LO < HI"),
    ("learning_rate=uniform(1)", "two bounds"),
    ("gamma=randint(0,1)", "randint is for integer"),
    ("gamma=normal(0,1)", "unknown distribution 'normal'"),
])
def test_cli_space_errors_name_the_bad_value(item, match):
    with pytest.raises(ValueError, match=match):
        _sweep.parse_cli_space([item])


def test_yaml_space(tmp_path):
    f = tmp_path / "sweep.yaml"
    f.write_text("learning_rate: {loguniform: [1.0e-5, 1.0e-3]}\nseed: [0, 1]\n"
                 "gamma: {choice: [0.99, 0.999]}\nn_epochs: 3\n")
    assert _sweep.parse_yaml_space(f) == {
        "learning_rate": {"loguniform": [1e-5, 1e-3]}, "seed": {"grid": [0, 1]},
        "gamma": {"choice": [0.99, 0.999]}, "n_epochs": {"grid": [3]}}
    (tmp_path / "bad.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="expected a mapping"):
        _sweep.parse_yaml_space(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="does not exist"):
        _sweep.parse_yaml_space(tmp_path / "missing.yaml")


def test_bad_sweep_is_a_one_line_usage_error(tmp_path, capsys):
    assert train_ppo.main(["--sweep", "bogus=1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown parameter 'bogus'" in err


@pytest.mark.slow
def test_two_trial_sweep_writes_the_table_and_the_best_model(tmp_path):
    out = tmp_path / "sweep"
    assert train_ppo.main([
        "--algo", "maskable-ppo", "--timesteps", "32", "--n-steps", "32", "--batch-size", "32",
        "--n-epochs", "1", "--n-envs", "1", "--vec", "dummy", "--bc-episodes", "0",
        "--eval-freq", "32", "--eval-episodes", "1", "--checkpoint-freq", "0",
        "--sweep", "learning_rate=1e-4,3e-4", "--workers", "2", "--out", str(out),
    ]) == 0
    report = json.loads((out / "sweep_results.json").read_text())
    assert len(report["trials"]) == 2
    assert sorted(t["config"]["learning_rate"] for t in report["trials"]) == [1e-4, 3e-4]
    assert all(t["status"] == "done" and t["timesteps"] >= 32 for t in report["trials"])
    ranked = [t[_sweep.METRIC] for t in report["trials"]]
    assert ranked == sorted(ranked, reverse=True)
    assert report["best"] == report["trials"][0]
    for name in ("model.zip", "best_model.zip", "train_summary.json"):
        assert (out / "best" / name).is_file(), name
    summary = json.loads((out / "best" / "train_summary.json").read_text())
    assert summary["config"]["learning_rate"] == report["best"]["config"]["learning_rate"]
    trials = json.loads((out / "sweep_trials.json").read_text())["trials"]
    assert len(trials) == 2 and "| rank |" in (out / "sweep_results.md").read_text()


#: Values of train's files that differ between any two runs.
TRAIN_VOLATILE = {"wall_time_s", "train_wall_time_s", "steps_per_s", "machine", "command"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TRAIN_VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


@pytest.mark.slow
def test_train_on_ray_writes_the_local_runs_files(tmp_path):
    """``train --backend ray`` without a search space: one trial on a local 2-CPU instance,
    whose files in --out hold the same values as the same training run locally."""
    tiny = ["--algo", "maskable-ppo", "--timesteps", "32", "--n-steps", "32", "--batch-size",
            "32", "--n-epochs", "1", "--n-envs", "1", "--vec", "dummy", "--bc-episodes", "0",
            "--eval-freq", "32", "--eval-episodes", "1", "--checkpoint-freq", "0",
            "--no-progress"]
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert train_ppo.main([*tiny, "--out", str(local)]) == 0
    assert train_ppo.main([*tiny, "--backend", "ray", "--workers", "2",
                           "--out", str(remote)]) == 0
    for name in ("model.zip", "best_model.zip", "train_summary.json", "evaluations.json",
                 "train_episodes.json", "sweep_results.json", "sweep_results.md"):
        assert (remote / name).is_file(), name
    for name in ("train_summary.json", "evaluations.json", "train_episodes.json"):
        a = json.loads((local / name).read_text())
        b = json.loads((remote / name).read_text())
        assert _strip(a) == _strip(b), name  # seeded: the same training, wherever it ran
    summary = json.loads((remote / "train_summary.json").read_text())
    # The trial records the driver's command, not the Ray worker's argv.
    assert summary["command"].startswith("acslam train ") and "--backend ray" in summary[
        "command"]
    report = json.loads((remote / "sweep_results.json").read_text())
    assert report["single"] and len(report["trials"]) == 1
    assert report["trials"][0]["status"] == "done"
    assert report["best"][_sweep.METRIC] == summary["best_mean_return"]
    import ray

    assert not ray.is_initialized()  # the command's local instance is shut down
