"""The UTIAS MRCLAM loader, and replay through ``acslam replay``
(``acslam_gym.scripts.replay``), on small files written by the tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from acslam_gym.scripts.replay import main as replay_main

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import SLAMLog, load_mrclam, load_mrclam_log
from acslam_gym.slam.steps import compose, predict_measurement

REPO = Path(__file__).resolve().parents[3]
HEADER = "# synthetic MRCLAM-format file\n# written by the acslam tests\n#\n# {}\n"
LANDMARK_IDS = np.arange(6, 21)


def _barcode(subject: int) -> int:
    return 100 + 7 * subject


def _arc(pose: np.ndarray, v: float, w: float, tau: float) -> np.ndarray:
    if abs(w) < 1e-12:
        inc = np.array([v * tau, 0.0, 0.0])
    else:
        inc = np.array([v / w * np.sin(w * tau), v / w * (1 - np.cos(w * tau)), w * tau])
    return compose(pose[None], inc)[0]


def write_mrclam(root: Path, robot: int = 1, duration: float = 12.0, seed: int = 0) -> dict:
    """A robot driving arcs among 15 landmarks; exact ground truth, noiseless measurements."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    landmarks = np.column_stack([LANDMARK_IDS, rng.uniform(-3, 3, (15, 2)),
                                 np.full((15, 2), 0.01)])
    # Commands change at irregular times (not multiples of the step length).
    t_cmd = np.sort(np.concatenate([[0.0], rng.uniform(0, duration, 40)]))
    v_cmd = rng.uniform(0.05, 0.3, t_cmd.shape)
    w_cmd = rng.uniform(-0.4, 0.4, t_cmd.shape)
    odometry = np.column_stack([t_cmd + 1000.0, v_cmd, w_cmd])
    # Ground truth at 100 Hz with jitter, integrated exactly from the held commands.
    t_gt = np.sort(np.concatenate([np.arange(0.0, duration, 0.01) +
                                   rng.uniform(0, 0.004, int(np.ceil(duration / 0.01)))]))
    t_gt = t_gt[t_gt < duration]
    t_gt[0] = 0.0
    events = np.union1d(t_cmd, t_gt)
    pose = np.array([0.2, -0.1, 0.3])
    poses = {}
    for a, b in zip(events[:-1], events[1:], strict=True):
        poses.setdefault(a, pose)
        k = np.searchsorted(t_cmd, a, side="right") - 1
        pose = _arc(pose, v_cmd[k], w_cmd[k], b - a)
    poses.setdefault(events[-1], pose)
    gt = np.array([[t + 1000.0, *poses[t]] for t in t_gt])
    # Measurements: landmarks within 4 m and +-0.6 rad, plus rows the loader must drop.
    meas = []
    for i in range(5, len(gt), 7):
        t, pose = gt[i, 0], gt[i, 1:]
        z = predict_measurement(pose, landmarks[:, 1:3])
        for lid, (r, b) in zip(LANDMARK_IDS, z, strict=True):
            if r < 4.0 and abs(b) < 0.6:
                meas.append([t, _barcode(int(lid)), r, b])
        meas.append([t, _barcode(2), 1.5, 0.1])  # another robot: not a landmark
        meas.append([t, 999, 1.0, 0.0])  # unknown barcode
    meas = np.array(meas)

    def write(name: str, columns: str, rows: np.ndarray, fmt: str) -> None:
        with (root / name).open("w") as fh:
            fh.write(HEADER.format(columns))
            np.savetxt(fh, rows, fmt=fmt)

    write(f"Robot{robot}_Odometry.dat", "Time [s]  v [m/s]  w [rad/s]", odometry, "%.6f")
    write(f"Robot{robot}_Groundtruth.dat", "Time [s]  x [m]  y [m]  theta [rad]", gt,
          "%.9f")
    write(f"Robot{robot}_Measurement.dat", "Time [s]  Subject #  range [m]  bearing [rad]",
          meas, ["%.9f", "%d", "%.9f", "%.9f"])
    write("Landmark_Groundtruth.dat", "Subject #  x [m]  y [m]  x std-dev  y std-dev",
          landmarks, ["%d", "%.9f", "%.9f", "%.4f", "%.4f"])
    subjects = np.arange(1, 21)
    write("Barcodes.dat", "Subject #  Barcode #",
          np.column_stack([subjects, [_barcode(s) for s in subjects]]), "%d")
    return {"landmarks": landmarks, "gt": gt, "meas": meas, "odometry": odometry}


def test_loader_reads_tables_and_drops_non_landmarks(tmp_path):
    truth = write_mrclam(tmp_path)
    data = load_mrclam(tmp_path, 1)
    n_rows = truth["meas"].shape[0]
    n_epochs = int((truth["meas"][:, 1] == 999).sum())
    assert data.dropped_robot_measurements == n_epochs
    assert data.dropped_unknown_barcodes == n_epochs
    assert data.measurements.shape == (n_rows - 2 * n_epochs, 4)
    assert set(data.measurements[:, 1].astype(int)) <= set(LANDMARK_IDS)


def test_odometry_integration_reproduces_the_ground_truth(tmp_path):
    truth = write_mrclam(tmp_path)
    log = load_mrclam_log(tmp_path, 1, dt=0.02)
    t_end = min(truth["gt"][-1, 0], truth["odometry"][-1, 0])
    assert log.n_steps == int(np.floor((t_end - truth["gt"][0, 0]) / 0.02 + 1e-9))
    np.testing.assert_allclose(log.times[0], truth["gt"][0, 0])
    pose = log.true_poses[0][None]
    for t in range(log.n_steps):
        pose = compose(pose, log.odometry[t])
    # Exact integration of the held commands: dead reckoning ends on the ground truth
    # (up to the linear interpolation of the 100 Hz ground truth).
    np.testing.assert_allclose(pose[0, :2], log.true_poses[-1, :2], atol=2e-4)
    assert abs(wrap_angle(pose[0, 2] - log.true_poses[-1, 2])) < 2e-4


def test_measurements_land_in_their_steps(tmp_path):
    truth = write_mrclam(tmp_path)
    log = load_mrclam_log(tmp_path, 1, dt=0.02)
    lm = {int(i): xy for i, *xy in truth["landmarks"][:, :3]}
    assert log.n_observations > 20
    for t in np.unique(log.obs_step)[:20]:
        ranges, bearings, ids = log.observations(int(t))
        # The step ends at most dt after the measurement; the robot moves < 0.3 m/s.
        for r, b, i in zip(ranges, bearings, ids, strict=True):
            z = predict_measurement(log.true_poses[t + 1], np.array(lm[int(i)]))
            assert abs(z[0] - r) < 0.01
            assert abs(wrap_angle(z[1] - b)) < 0.01 + 0.4 * 0.02 + 0.3 * 0.02 / max(r, 0.1)
    np.testing.assert_array_equal(log.true_landmark_ids, LANDMARK_IDS)
    assert log.metadata["source"] == "mrclam" and log.metadata["robot"] == 1


def test_loader_errors_name_the_file(tmp_path):
    write_mrclam(tmp_path)
    (tmp_path / "Robot1_Odometry.dat").write_text("# h\n# h\n# h\n# h\n1.0 2.0\n")
    with pytest.raises(ValueError, match="Robot1_Odometry.dat"):
        load_mrclam(tmp_path, 1)
    with pytest.raises(FileNotFoundError, match="Robot3_Odometry.dat"):
        load_mrclam(tmp_path, 3)
    with pytest.raises(ValueError, match="robot"):
        load_mrclam(tmp_path, 7)


@pytest.mark.parametrize("algorithm", ["fastslam1", "acslam"])
def test_replay_main_writes_the_trajectory(tmp_path, algorithm):
    write_mrclam(tmp_path / "data")
    out = tmp_path / "out"
    status = replay_main(["--format", "mrclam", "--dataset-dir", str(tmp_path / "data"),
                          "--robot", "1", "--filter", algorithm, "--out", str(out),
                          "--seed", "3", "--particles", "12", "--max-steps", "200"])
    assert status == 0
    doc = json.loads((out / "replay.json").read_text())
    traj = np.array(doc["trajectory"])
    assert traj.shape == (201, 4) and np.isfinite(traj).all()
    assert doc["algorithm"] == algorithm and doc["particles"] == 12
    assert doc["n_steps"] == 200 and doc["rmse_m"] is not None and doc["rmse_m"] < 0.5
    again = tmp_path / "again"
    replay_main(["--format", "mrclam", "--dataset-dir", str(tmp_path / "data"),
                 "--robot", "1", "--algorithm", algorithm, "--out", str(again),
                 "--seed", "3", "--particles", "12", "--max-steps", "200"])
    again_doc = json.loads((again / "replay.json").read_text())
    assert again_doc["trajectory"] == doc["trajectory"]
    assert doc["command"].startswith("acslam replay ") and "--filter" in doc["command"]


def test_replay_npz_and_module_entry_point(tmp_path):
    write_mrclam(tmp_path / "data")
    load_mrclam_log(tmp_path / "data", 1).save(tmp_path / "Robot1.npz")
    out = tmp_path / "npz"
    proc = subprocess.run(
        [sys.executable, "-m", "acslam_gym.scripts.replay", "--format", "npz", "--dataset-dir",
         str(tmp_path), "--robot", "1", "--filter", "ceslam", "--out", str(out),
         "--max-steps", "50"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "replay.json").read_text())
    assert len(doc["trajectory"]) == 51 and doc["algorithm"] == "ceslam"
    # No ground truth: rmse_m is null.
    log = SLAMLog.load(tmp_path / "Robot1.npz")
    log.true_poses = None
    log.save(tmp_path / "nogt" / "x.npz") if (tmp_path / "nogt").mkdir() is None else None
    assert replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "nogt"),
                        "--filter", "fastslam2", "--out", str(tmp_path / "n")]) == 0
    assert json.loads((tmp_path / "n" / "replay.json").read_text())["rmse_m"] is None


def test_replay_reports_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # a usage error: no such folder
        replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "nothing"),
                     "--filter", "acslam", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "nothing" in capsys.readouterr().err
    write_mrclam(tmp_path / "d")
    with pytest.raises(SystemExit) as exc:
        replay_main(["--format", "mrclam", "--dataset-dir", str(tmp_path / "d"),
                     "--filter", "nope", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "nope" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()  # a folder without the robot's files: status 2, no output
    assert replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "empty"),
                        "--filter", "acslam", "--out", str(tmp_path / "o")]) == 2
    assert "Robot1.npz" in capsys.readouterr().err and not (tmp_path / "o").exists()
