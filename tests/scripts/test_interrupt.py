"""SIGINT / SIGTERM to real running commands: exit 130, one line, no traceback, the
finished runs written, and no worker process left behind. Also the task runner itself."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from acslam_gym.scripts import _run

ROOT = Path(__file__).resolve().parents[2]


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z":
            parents[int(d.name)] = int(fields[1])
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for c, pp in parents.items():
            if pp == p and c not in out:
                out.add(c)
                todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class Command:
    """A command started in its own process group; stderr collected by a thread."""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
        self.proc = subprocess.Popen([sys.executable, "-m", "acslam_gym.scripts.cli", *args],
                                     cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.err: list[str] = []
        self._t = threading.Thread(target=lambda: self.err.extend(self.proc.stderr), daemon=True)
        self._t.start()

    def wait_for(self, cond, timeout: float = 240.0) -> None:
        t0 = time.monotonic()
        while not cond():
            if self.proc.poll() is not None:
                raise AssertionError(f"ended early ({self.proc.returncode}): {self.stderr}")
            if time.monotonic() - t0 > timeout:
                self.proc.kill()
                raise AssertionError(f"timed out waiting: {self.stderr}")
            time.sleep(0.1)

    def stop(self, sig: int, group: bool) -> float:
        """Send ``sig`` (to the whole group, as a terminal's Ctrl-C does, or to the command
        alone, as ``kill`` does); return the seconds until it exited."""
        t0 = time.monotonic()
        if group:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            raise
        self._t.join(timeout=5)
        return time.monotonic() - t0

    @property
    def stderr(self) -> str:
        return "".join(self.err)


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
