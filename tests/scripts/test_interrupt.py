"""SIGINT / SIGTERM to real running commands: exit 130, one line, no traceback, the
finished runs written, and no worker process left behind. Also the task runner itself."""

from __future__ import annotations

import json
import os
import signal
import sys
import time

import pytest
from acslam_gym.scripts import _run
from acslam_gym.scripts.bench_interrupt import Running, alive, descendants

_children = descendants
_alive = alive


class Command(Running):
    """A running ``acslam`` command (:class:`acslam_gym.scripts.bench_interrupt.Running`)
    whose :meth:`stop` returns the seconds until it exited."""

    def stop(self, sig: int, group: bool) -> float:  # type: ignore[override]
        return super().stop(sig, group)["exit_s"]


def _no_orphans(pids: set[int]) -> None:
    t0 = time.monotonic()
    while any(_alive(p) for p in pids) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)]


def _check_clean_exit(cmd: Command, prog: str, sig: str) -> None:
    assert cmd.proc.returncode == 130, cmd.stderr
    assert "Traceback" not in cmd.stderr, cmd.stderr
    lines = [ln for ln in cmd.stderr.splitlines() if "interrupted by" in ln]
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: interrupted by {sig}"), cmd.stderr


def test_ctrl_c_on_table2_writes_the_finished_runs(tmp_path):
    out = tmp_path / "t2"
    cmd = Command("table2", "--seeds", "40", "--maps", "sparse", "--max-steps", "250",
                  "--out", str(out))
    cmd.wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 1)
    latency = cmd.stop(signal.SIGINT, group=True)
    _check_clean_exit(cmd, "table2", "SIGINT")
    report = json.loads((out / "table2.json").read_text())
    assert report["complete"] is False and report["interrupted"] == "SIGINT"
    finished = sorted((out / "runs").glob("*.json"))
    assert len(report["sparse"]["runs"]) == len(finished) < 40
    assert (out / "table2.md").read_text().count("Interrupted") == 1
    print(f"table2 stopped {latency:.2f} s after SIGINT")


def test_sigterm_on_the_benchmark_stops_its_workers(tmp_path):
    out = tmp_path / "bench"
    cmd = Command("benchmark-exploration", "--seeds", "30", "--maps", "small_room",
                  "--policies", "nearest,random", "--max-steps", "150", "--workers", "2",
                  "--out", str(out))
    cmd.wait_for(lambda: len(list((out / "runs").glob("*.json"))) >= 2)
    workers = _children(cmd.proc.pid)
    assert len(workers) >= 2
    latency = cmd.stop(signal.SIGTERM, group=False)
    _check_clean_exit(cmd, "benchmark-exploration", "SIGTERM")
    _no_orphans(workers)
    res = json.loads((out / "results.json").read_text())
    assert res["complete"] is False and res["interrupted"] == "SIGTERM"
    pairs = {(r["map"], r["seed"]) for r in res["runs"]}
    assert all(sum((r["map"], r["seed"]) == p for r in res["runs"]) == 2 for p in pairs)
    print(f"benchmark stopped {latency:.2f} s after SIGTERM ({len(workers)} children)")


def test_ctrl_c_on_the_demo_writes_the_summary_so_far(tmp_path):
    out = tmp_path / "demo"
    cmd = Command("demo", "--map", "office:0", "--max-steps", "20000", "--gif-every", "0",
                  "--out", str(out))
    cmd.wait_for(lambda: "exploring:" in cmd.stderr and "coverage=" in cmd.stderr)
    cmd.stop(signal.SIGINT, group=True)
    _check_clean_exit(cmd, "demo", "SIGINT")
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] == "SIGINT" and 0 < s["steps"] < 20000
    assert (out / "final.png").stat().st_size > 1000


@pytest.mark.slow
def test_sigterm_on_the_floor_plan_benchmark_keeps_the_finished_maps(tmp_path):
    out = tmp_path / "fp"
    cmd = Command("benchmark-floor-plans", "--maps", "office:0,office:1,office:2,office:3",
                  "--max-steps", "300", "--out", str(out))
    cmd.wait_for(lambda: (out / "floor_plans.json").exists())
    cmd.stop(signal.SIGTERM, group=False)
    _check_clean_exit(cmd, "benchmark-floor-plans", "SIGTERM")
    rep = json.loads((out / "floor_plans.json").read_text())
    assert rep["interrupted"] == "SIGTERM" and 1 <= len(rep["runs"]) < 4


@pytest.mark.slow
def test_ctrl_c_on_train_with_subprocess_envs_saves_the_model(tmp_path):
    pytest.importorskip("sb3_contrib")
    out = tmp_path / "train"
    cmd = Command("train", "--algo", "maskable-ppo", "--timesteps", "100000", "--n-steps", "16",
                  "--batch-size", "16", "--n-epochs", "1", "--n-envs", "2", "--vec", "subproc",
                  "--bc-episodes", "0", "--eval-freq", "0", "--checkpoint-freq", "32",
                  "--out", str(out))
    cmd.wait_for(lambda: any((out / "checkpoints").glob("*.zip")), timeout=400)
    workers = _children(cmd.proc.pid)
    assert len(workers) >= 2
    cmd.stop(signal.SIGINT, group=True)
    _check_clean_exit(cmd, "train", "SIGINT")
    _no_orphans(workers)
    s = json.loads((out / "train_summary.json").read_text())
    assert s["interrupted"] == "SIGINT" and s["complete"] is False
    assert (out / "model.zip").stat().st_size > 0


# ---------------------------------------------------------------------- the runner
def _square(x: int, delay: float = 0.0) -> int:
    time.sleep(delay)
    return x * x


def _fail(x: int) -> int:
    raise ValueError(f"bad task {x}")


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_run_tasks_returns_results_in_task_order(backend):
    tasks = [(_square, {"x": i, "delay": 0.05 * (5 - i)}) for i in range(6)]
    seen: list[int] = []
    res = _run.run_tasks(tasks, workers=2, backend=backend,
                         on_result=lambda i, r: seen.append(i))
    assert res == [i * i for i in range(6)]
    assert sorted(seen) == list(range(6))


def test_run_tasks_propagates_a_failing_task():
    with pytest.raises(ValueError, match="bad task 1"):
        _run.run_tasks([(_square, {"x": 0}), (_fail, {"x": 1})], workers=2)
    with pytest.raises(ValueError, match="backend"):
        _run.run_tasks([(_square, {"x": 0})], backend="cluster")
    with pytest.raises(ValueError, match="workers"):
        _run.run_tasks([(_square, {"x": 0})], workers=0)


def test_an_interrupt_keeps_the_finished_results():
    def on_result(i: int, r: int) -> None:
        if i == 2:
            raise KeyboardInterrupt("SIGTERM")

    with pytest.raises(_run.TasksInterrupted) as exc:
        _run.run_tasks([(_square, {"x": i}) for i in range(5)], on_result=on_result)
    assert exc.value.finished() == [0, 1, 4] and exc.value.args[0] == "SIGTERM"


def test_command_turns_sigterm_into_exit_130(tmp_path, capsys):
    def body() -> int:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
        return 0

    assert _run.command("x", body, tmp_path) == 130
    assert f"x: interrupted by SIGTERM; results so far in {tmp_path}" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_run_writer_writes_one_file_per_run(tmp_path):
    w = _run.RunWriter(tmp_path)
    w.add("sparse/seed 0", {"a": 1.0, "b": float("nan")})
    assert json.loads((tmp_path / "runs" / "sparse_seed_0.json").read_text()) == {
        "a": 1.0, "b": None}
    assert not list((tmp_path / "runs").glob(".*tmp"))


# ---------------------------------------------------------------------- the stop-time figures
def test_bench_interrupt_cases_are_the_parsers_choices():
    from acslam_gym.scripts import _parsers, bench_interrupt

    assert tuple(bench_interrupt.CASES) == _parsers.BENCH_INTERRUPT_CASES


@pytest.mark.slow
def test_bench_interrupt_measures_a_command_and_its_checks(tmp_path, capsys):
    from acslam_gym.scripts import bench_interrupt

    assert bench_interrupt.main(["--cases", "table2", "--signals", "sigterm",
                                 "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "interrupt.json").read_text())
    (row,) = rep["runs"]
    assert row["case"] == "table2" and row["signal"] == "sigterm"
    assert row["clean"] and row["returncode"] == 130 and row["exit_s"] > 0
    assert rep["complete"] and rep["summary"]["table2/sigterm"]["all_clean"]
    assert len(row["load_before"]) == 3 and rep["command"].startswith("acslam bench-interrupt")
    assert "table2/sigterm" in capsys.readouterr().out


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_whose_interrupt_a_finaliser_dropped_is_raised_by_the_next_check():
    class Finalised:
        def __del__(self):  # the handler's KeyboardInterrupt lands in here and is dropped
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.5)

    went_on: list[bool] = []

    def body() -> int:
        Finalised()  # collected at once: the interrupt is printed as ignored
        went_on.append(True)  # ... and the body goes on
        for _ in range(50):
            _run.check_interrupt()
            time.sleep(0.01)
        return 0

    assert _run.command("x", body) == 130
    assert went_on == [True]
    _run.check_interrupt()  # nothing pending after the command


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("check", [False, True])
def test_a_signal_inside_pymunks_callback_is_raised_after_the_step(capfd, check):
    import pymunk

    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    calls: list[int] = []

    def velocity_func(b, gravity, damping, dt):  # C calls this inside space.step
        if not calls:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler runs here, inside the callback
        calls.append(1)

    body.velocity_func = velocity_func
    space.add(body, pymunk.Circle(body, 0.1))
    stepped_on: list[int] = []
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with _run.signals_as_interrupt():
            space.step(0.01)
            stepped_on.append(len(calls))  # the step finished: nothing was dropped in C
            for _ in range(200):
                if check:
                    _run.check_interrupt()  # raises the pending signal at once
                time.sleep(0.005)  # else: delivered again a few ms later
    assert stepped_on == [1]
    err = capfd.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err, err
    _run.check_interrupt()  # nothing pending after the block


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_signals_deferred_holds_a_signal_until_the_block_is_done():
    finished, before = [], signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with _run.signals_as_interrupt():
            with _run.signals_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler runs here, between bytecodes
                finished.append("the file")
    assert finished == ["the file"]
    with _run.signals_deferred():  # nothing came: nothing raised
        finished.append("again")
    assert finished == ["the file", "again"]
    assert signal.getsignal(signal.SIGTERM) is before
