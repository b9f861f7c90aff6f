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
from acslam_gym.slam.reference import compose, predict_measurement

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


def write_mrclam(root: Path, robot: int = 1, duration: float = 12.0, seed: int = 0,
                 unknown_barcode: bool = True) -> dict:
    """A robot driving arcs among 15 landmarks; exact ground truth, noiseless measurements
    (with a row of an unknown barcode per epoch if ``unknown_barcode``)."""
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
        if unknown_barcode:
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
    data = load_mrclam(tmp_path, 1, unknown_barcodes="drop")
    n_rows = truth["meas"].shape[0]
    n_epochs = int((truth["meas"][:, 1] == 999).sum())
    assert data.dropped_robot_measurements == n_epochs
    assert data.dropped_unknown_barcodes == n_epochs
    assert data.measurements.shape == (n_rows - 2 * n_epochs, 4)
    assert set(data.measurements[:, 1].astype(int)) <= set(LANDMARK_IDS)


def test_odometry_integration_reproduces_the_ground_truth(tmp_path):
    truth = write_mrclam(tmp_path)
    log = load_mrclam_log(tmp_path, 1, dt=0.02, unknown_barcodes="drop")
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
    log = load_mrclam_log(tmp_path, 1, dt=0.02, unknown_barcodes="drop")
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


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def _data_line(path: Path, row: int) -> int:
    """1-based line number of data row ``row`` of a written file."""
    return [k for k, line in enumerate(_lines(path), 1) if not line.startswith("#")][row]


def _set_field(path: Path, row: int, column: int, value: str) -> int:
    """Overwrite one field of data row ``row``; returns its 1-based line number."""
    lines = _lines(path)
    k = _data_line(path, row)
    fields = lines[k - 1].split()
    fields[column] = value
    lines[k - 1] = " ".join(fields) + "\n"
    path.write_text("".join(lines))
    return k


FILES = ["Robot1_Odometry.dat", "Robot1_Measurement.dat", "Robot1_Groundtruth.dat"]


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize(("column", "value", "message"), [
    (2, "nan", "non-finite"),
    (0, "5.0", "time 5.0 s is earlier"),  # the tables start at 1000 s
])
def test_bad_value_is_an_error_naming_file_and_line(tmp_path, name, column, value, message):
    write_mrclam(tmp_path, unknown_barcode=False)
    k = _set_field(tmp_path / name, 7, column, value)
    with pytest.raises(ValueError, match=rf"{name}: line {k}: {message}") as info:
        load_mrclam(tmp_path, 1)
    assert "\n" not in str(info.value)


def test_unknown_barcode_is_an_error_unless_dropped(tmp_path):
    truth = write_mrclam(tmp_path)
    first = int(np.flatnonzero(truth["meas"][:, 1] == 999)[0])
    k = _data_line(tmp_path / "Robot1_Measurement.dat", first)
    with pytest.raises(ValueError, match=rf"Robot1_Measurement.dat: line {k}: barcode 999 "
                                         r"is not in .*Barcodes.dat"):
        load_mrclam(tmp_path, 1)
    assert load_mrclam(tmp_path, 1, unknown_barcodes="drop").dropped_unknown_barcodes > 0
    with pytest.raises(ValueError, match="unknown_barcodes"):
        load_mrclam(tmp_path, 1, unknown_barcodes="maybe")


def test_empty_and_malformed_files(tmp_path):
    write_mrclam(tmp_path, unknown_barcode=False)
    path = tmp_path / "Robot1_Measurement.dat"
    path.write_text(HEADER.format("Time [s]  Subject #  range [m]  bearing [rad]"))
    with pytest.raises(ValueError, match="Robot1_Measurement.dat: no data rows"):
        load_mrclam(tmp_path, 1)
    write_mrclam(tmp_path, unknown_barcode=False)
    lines = _lines(path)
    k = _data_line(path, 3)
    t, barcode, *_ = lines[k - 1].split()
    lines[k - 1] = f"{t} {barcode} abc 0.1\n"
    path.write_text("".join(lines))
    with pytest.raises(ValueError, match=rf"Robot1_Measurement.dat: line {k}: expected 4 "
                                         "numbers"):
        load_mrclam(tmp_path, 1)
    lines[k - 1] = f"{t} {barcode} -1.0 0.1\n"
    path.write_text("".join(lines))
    with pytest.raises(ValueError, match=rf"line {k}: range -1.0 m must be > 0"):
        load_mrclam(tmp_path, 1)


def test_replay_reports_a_bad_row_as_a_usage_error(tmp_path, capsys):
    write_mrclam(tmp_path / "d")
    status = replay_main(["--format", "mrclam", "--dataset-dir", str(tmp_path / "d"),
                          "--filter", "acslam", "--out", str(tmp_path / "o")])
    assert status == 2 and not (tmp_path / "o").exists()
    err = capsys.readouterr().err.strip()
    assert "Robot1_Measurement.dat: line" in err and "barcode 999" in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize("algorithm", ["fastslam1", "acslam"])
def test_replay_main_writes_the_trajectory(tmp_path, algorithm):
    write_mrclam(tmp_path / "data", unknown_barcode=False)
    out = tmp_path / "out"
    args = ["--format", "mrclam", "--dataset-dir", str(tmp_path / "data"), "--robot", "1",
            "--seed", "3", "--particles", "12", "--max-steps", "200"]
    assert replay_main([*args, "--filter", algorithm, "--out", str(out)]) == 0
    doc = json.loads((out / "replay.json").read_text())
    assert doc == {**json.loads((out / "runs" / f"data_robot1_{algorithm}_seed3.json")
                                .read_text()), "machine": doc["machine"]}
    traj = np.array(doc["trajectory"])
    assert traj.shape == (201, 4) and np.isfinite(traj).all()
    assert doc["filter"] == algorithm and doc["particles"] == 12
    assert doc["n_steps"] == 200 and doc["rmse_m"] is not None and doc["rmse_m"] < 0.5
    tum = np.loadtxt(out / "tum" / f"data_robot1_{algorithm}_seed3.tum")
    np.testing.assert_allclose(tum[:, :3], traj[:, :3], atol=1e-6)
    results = json.loads((out / "results.json").read_text())
    assert len(results["runs"]) == 1 and results["summary"][0]["filter"] == algorithm
    assert algorithm in (out / "results.md").read_text()
    again = tmp_path / "again"
    replay_main([*args, "--algorithm", algorithm, "--out", str(again)])
    again_doc = json.loads((again / "replay.json").read_text())
    assert again_doc["trajectory"] == doc["trajectory"]
    assert doc["command"].startswith("acslam replay ") and "--filter" in doc["command"]


def test_replay_npz_and_module_entry_point(tmp_path):
    write_mrclam(tmp_path / "data")
    load_mrclam_log(tmp_path / "data", 1, unknown_barcodes="drop").save(tmp_path / "Robot1.npz")
    out = tmp_path / "npz"
    proc = subprocess.run(
        [sys.executable, "-m", "acslam_gym.scripts.replay", "--format", "npz", "--dataset-dir",
         str(tmp_path), "--robot", "1", "--filter", "ceslam", "--out", str(out),
         "--max-steps", "50"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "replay.json").read_text())
    assert len(doc["trajectory"]) == 51 and doc["filter"] == "ceslam"
    # No ground truth: rmse_m is null.
    log = SLAMLog.load(tmp_path / "Robot1.npz")
    log.true_poses = None
    (tmp_path / "nogt").mkdir()
    log.save(tmp_path / "nogt" / "x.npz")
    assert replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "nogt"),
                        "--filter", "fastslam2", "--out", str(tmp_path / "n")]) == 0
    assert json.loads((tmp_path / "n" / "replay.json").read_text())["rmse_m"] is None


def test_replay_reports_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # a usage error: no such folder
        replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "nothing"),
                     "--filter", "acslam", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "nothing" in capsys.readouterr().err
    write_mrclam(tmp_path / "d")
    for bad in (["--filter", "nope"], ["--filter", "acslam", "--seeds", "0"],
                ["--filter", "acslam", "--measurement-noise", "0.1", "-1"],
                ["--filter", "acslam", "--robot", "7"], ["--filters", "acslam,ekf"], []):
        with pytest.raises(SystemExit) as info:
            replay_main(["--format", "mrclam", "--dataset-dir", str(tmp_path / "d"),
                         "--out", str(tmp_path / "o"), *bad])
        assert info.value.code == 2
    (tmp_path / "empty").mkdir()  # a folder without the robot's files: status 2, no output
    assert replay_main(["--format", "npz", "--dataset-dir", str(tmp_path / "empty"),
                        "--filter", "acslam", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()
