"""End to end: acslam_gym.scripts.train_ppo (both algorithms) and
acslam_gym.scripts.benchmark_exploration on a
tiny configuration."""

import json

import pytest

pytest.importorskip("sb3_contrib")
pytestmark = pytest.mark.slow  # trains two models end to end

from acslam_gym.scripts import benchmark_exploration, train_ppo  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    frontier = root / "frontier"
    assert train_ppo.main([
        "--algo", "maskable-ppo", "--timesteps", "32", "--n-steps", "32", "--batch-size", "32",
        "--n-epochs", "1", "--n-envs", "1", "--vec", "dummy", "--seed", "0",
        "--bc-episodes", "1", "--bc-epochs", "1",
        "--eval-freq", "32", "--eval-episodes", "1", "--checkpoint-freq", "32",
        "--no-progress", "--out", str(frontier),
    ]) == 0
    lowlevel = root / "lowlevel"
    assert train_ppo.main([
        "--algo", "ppo-lowlevel", "--timesteps", "64", "--n-steps", "64", "--batch-size", "64",
        "--n-epochs", "1", "--n-envs", "1", "--vec", "dummy", "--eval-freq", "0",
        "--checkpoint-freq", "0", "--no-progress", "--out", str(lowlevel),
    ]) == 0
    return frontier, lowlevel


def test_train_ppo_writes_models_evaluations_and_summary(trained):
    frontier, lowlevel = trained
    for name in ("model.zip", "best_model.zip", "evaluations.json", "train_summary.json",
                 "learning_curve.png", "checkpoints/model_32_steps.zip"):
        assert (frontier / name).exists(), name
    summary = json.loads((frontier / "train_summary.json").read_text())
    assert summary["timesteps_done"] >= 32 and summary["torch_threads"] == 1
    seeds = summary["map_seeds"]
    assert seeds["train"][1] <= seeds["validation"][0] < seeds["validation"][1] <= seeds["test"][0]
    assert (lowlevel / "model.zip").exists()
    assert (lowlevel / "model.vecnormalize.pkl").exists()
    with pytest.raises(SystemExit) as exc:
        train_ppo.main(["--n-envs", "0", "--out", str(frontier / "bad")])
    assert exc.value.code == 2 and not (frontier / "bad").exists()


def test_benchmark_runs_every_policy_and_writes_its_files(trained, tmp_path):
    frontier, lowlevel = trained
    out = tmp_path / "bench"
    assert benchmark_exploration.main([
        "--seeds", "2", "--maps", "small_room", "--max-steps", "150", "--workers", "1",
        "--policies", "frontier_explorer,nearest,random,greedy_gain,maskable_ppo,ppo_lowlevel",
        "--frontier-model", str(frontier / "model.zip"),
        "--lowlevel-model", str(lowlevel / "model.zip"), "--out", str(out),
    ]) == 0
    for name in ("results.json", "results.md", "coverage_vs_steps.png", "coverage_vs_path.png",
                 "steps_to_coverage.png", "performance_profile.png"):
        assert (out / name).exists(), name
    assert len(list((out / "runs").glob("*.json"))) == 12  # one per finished run
    res = json.loads((out / "results.json").read_text())
    assert set(res["policies"]) == {"frontier_explorer", "nearest", "random", "greedy_gain",
                                    "maskable_ppo", "ppo_lowlevel"}
    for name, p in res["policies"].items():
        for metric in ("coverage_final", "path_length_m", "steps_to_90", "steps_to_99"):
            assert len(p[metric]["per_seed"]) == 2, (name, metric)
        for v in p["steps_to_99"]["per_seed"]:
            assert v is None or 0 <= v <= 150
        assert all(r <= 150 for r in p["control_steps"]["per_seed"])
        assert len(p["per_map"]["small_room"]["curves"]["steps"]["mean"]) == 16
    # paired seeds: every policy ran the same (map, seed) pairs
    pairs = {name: list(zip(p["maps"], p["seeds"], strict=True))
             for name, p in res["policies"].items()}
    assert len({tuple(v) for v in pairs.values()}) == 1
    assert "cores" in res["machine"] and res["command"]
    assert "| nearest |" in (out / "results.md").read_text()
    rob = res["robust"]
    assert rob["seeds"] == [0, 1] and rob["tasks"] == ["small_room"]
    assert set(rob["probability_of_improvement"]) == set(res["policies"]) - {"frontier_explorer"}
    for entry in rob["iqm_coverage_final"].values():
        assert entry["ci95"][0] <= entry["estimate"] <= entry["ci95"][1]
    assert res["complete"] is True and res["command"].startswith("acslam benchmark-exploration")


def test_benchmark_speed_option_and_bad_arguments(tmp_path):
    assert benchmark_exploration.main(["--speed", "--speed-seconds", "0.3",
                                       "--out", str(tmp_path)]) == 0
    speed = json.loads((tmp_path / "speed.json").read_text())
    assert speed["frontier_choice"]["macro_steps_per_s"] > 0
    assert speed["lowlevel_acslam"]["steps_per_s"] > 0
    for bad in (["--policies", "oracle"], ["--seeds", "0"]):
        with pytest.raises(SystemExit) as exc:
            benchmark_exploration.main([*bad, "--out", str(tmp_path / "bad")])
        assert exc.value.code == 2 and not (tmp_path / "bad").exists()
