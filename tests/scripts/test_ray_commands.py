"""The commands on the Ray backend: the same result files as the local backend, Ctrl-C
cancels the tasks and stops the local instance, a bad address is a one-line usage error,
and the local backend never imports Ray."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # local instance: loopback
pytest.importorskip("ray")

from acslam_gym.scripts import benchmark_exploration  # noqa: E402

#: Values that differ between any two runs (timings, the machine, the command line).
VOLATILE = {"wall_time_s", "total_wall_time_s", "cpu_time_s", "command", "machine",
            "runtime_s", "ms_per_step", "policy_time_s", "comparison", "wall_ms_per_step",
            "cpu_ms_per_step", "sparse_wall_mean_s", "sparse_wall_max_s", "sparse_wall_ok",
            "load_average", "load_average_1min", "workers", "backend", "ray_address"}
SMALL = ["--seeds", "2", "--maps", "procedural", "--policies", "nearest,random",
         "--max-steps", "150"]


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _closed_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_benchmark_on_ray_writes_the_local_backends_json(tmp_path):
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert benchmark_exploration.main([*SMALL, "--workers", "1", "--out", str(local)]) == 0
    assert benchmark_exploration.main([*SMALL, "--backend", "ray", "--workers", "2",
                                       "--out", str(remote)]) == 0
    a = json.loads((local / "results.json").read_text())
    b = json.loads((remote / "results.json").read_text())
    assert b["config"]["backend"] == "ray" and a["config"].get("backend", "local") == "local"
    assert _strip(a) == _strip(b)  # per-seed values bit-identical (JSON floats round-trip)
    assert len(b["runs"]) == 4
    assert sorted(p.name for p in (remote / "runs").glob("*.json")) == sorted(
        p.name for p in (local / "runs").glob("*.json"))
    import ray

    assert not ray.is_initialized()  # the command's local instance is shut down


def test_bad_ray_address_is_a_one_line_usage_error(tmp_path):
    port = _closed_loopback_port()
    out = tmp_path / "o"
    res = subprocess.run(
        [sys.executable, "-m", "acslam_gym.scripts.benchmark_exploration", *SMALL,
         "--backend", "ray", "--ray-address", f"127.0.0.1:{port}", "--out", str(out)],
        capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert f"127.0.0.1:{port}" in lines[0] and "refused" in lines[0]
    assert "Traceback" not in res.stderr


def test_ray_address_needs_the_ray_backend(tmp_path):
    with pytest.raises(SystemExit) as exc:
        benchmark_exploration.main([*SMALL, "--ray-address", "127.0.0.1:6379",
                                    "--out", str(tmp_path / "o")])
    assert exc.value.code == 2


def test_the_local_backend_never_imports_ray(tmp_path):
    code = ("import sys; from acslam_gym.scripts import benchmark_exploration as b; "
            f"rc = b.main({[*SMALL[:-1], '20', '--workers', '1', '--out', str(tmp_path)]!r}); "
            "assert rc == 0; assert 'ray' not in sys.modules, 'ray imported'")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_cancels_the_tasks_and_stops_the_local_instance(tmp_path, sig):
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "acslam_gym.scripts.benchmark_exploration", "--seeds", "6",
         "--maps", "procedural", "--policies", "nearest", "--max-steps", "3000",
         "--backend", "ray", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not list((out / "runs").glob("*.json")):
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            time.sleep(0.2)
        assert list((out / "runs").glob("*.json")), "no run finished within 240 s"
        family = _descendants(proc.pid)  # raylet, GCS, the Ray workers
        assert family
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(_running(p) for p in family):
        time.sleep(0.2)
    assert not [p for p in family if _running(p)]
    assert len(list((out / "runs").glob("*.json"))) < 6  # interrupted, not finished


@pytest.mark.slow
@pytest.mark.parametrize("module, argv, result", [
    ("reproduce_table2", ["--seeds", "2", "--maps", "sparse", "--max-steps", "150"],
     "table2.json"),
], ids=["table2"])
def test_tables_on_ray_write_the_local_backends_json(tmp_path, module, argv, result):
    import importlib

    mod = importlib.import_module(f"acslam_gym.scripts.{module}")
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert mod.main([*argv, "--out", str(local)]) == 0
    assert mod.main([*argv, "--backend", "ray", "--workers", "2", "--out", str(remote)]) == 0
    a = json.loads((local / result).read_text())
    b = json.loads((remote / result).read_text())
    assert _strip(a) == _strip(b)
    # Runtimes differ between any two runs; the per-seed values do not.
    assert len(list((remote / "runs").glob("*.json"))) == 2
