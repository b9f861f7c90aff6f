"""The Ray backend of the task runner on a local 2-CPU Ray instance (loopback only)."""

import os
import signal
import socket
import sys
import time

import pytest

# A local Ray instance binds the loopback interface only (read when Ray is imported).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
ray = pytest.importorskip("ray")

from acslam_gym.scripts import _ray  # noqa: E402


def _square(x: int, delay: float) -> dict:
    time.sleep(delay)
    return {"x": x, "square": x * x, "pid": os.getpid()}


def _mark_and_sleep(folder: str, name: str, seconds: float) -> str:
    """Write ``<name>.started`` (with this worker's pid), sleep, write ``<name>.done``."""
    with open(os.path.join(folder, f"{name}.started"), "w") as f:
        f.write(str(os.getpid()))
    time.sleep(seconds)
    with open(os.path.join(folder, f"{name}.done"), "w") as f:
        f.write("done")
    return name


@pytest.fixture(scope="module")
def local_ray():
    """A 2-CPU local instance for this module, shut down at its end."""
    # The task functions above travel by value: Ray's workers cannot import test modules.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    before = signal.getsignal(signal.SIGTERM)
    started = _ray.connect(None, num_cpus=2)
    assert started and _ray.cluster_cpus() == 2
    yield
    _ray.shutdown()
    assert not ray.is_initialized()
    assert signal.getsignal(signal.SIGTERM) == before  # Ray's handler is removed


def _closed_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_results_come_back_in_completion_order_and_sort_to_task_order(local_ray):
    # The first task is the slowest: it finishes after the others.
    tasks = [(_square, {"x": i, "delay": 1.5 if i == 0 else 0.0}) for i in range(6)]
    got = list(_ray.ray_backend(tasks, workers=2))
    order = [i for i, _ in got]
    assert sorted(order) == list(range(6)) and order[0] != 0
    by_index = dict(got)
    assert [by_index[i]["square"] for i in range(6)] == [i * i for i in range(6)]
    assert by_index[0]["pid"] != os.getpid()  # ran in a Ray worker, not the driver


def test_closing_early_cancels_every_pending_task(local_ray, tmp_path):
    tasks = [(_mark_and_sleep, {"folder": str(tmp_path), "name": "fast", "seconds": 0.0})]
    tasks += [(_mark_and_sleep, {"folder": str(tmp_path), "name": f"slow{i}",
                                 "seconds": 120.0}) for i in range(3)]
    it = _ray.ray_backend(tasks, workers=2)
    first = next(it)
    assert first == (0, "fast")
    deadline = time.monotonic() + 20
    while not list(tmp_path.glob("slow*.started")) and time.monotonic() < deadline:
        time.sleep(0.1)
    started = list(tmp_path.glob("slow*.started"))
    assert started, "no slow task started within 20 s"
    t0 = time.monotonic()
    it.close()  # what the runner does on Ctrl-C
    # close() does not wait for the tasks (120 s each): at most for Ray to report them
    # cancelled (bounded by CANCEL_WAIT_S; a loaded machine can take that long).
    assert time.monotonic() - t0 < _ray.CANCEL_WAIT_S + 20 < 120
    # The workers that ran the slow tasks are gone and no slow task finished.
    pids = [int(p.read_text()) for p in started]
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids)
    assert not list(tmp_path.glob("slow*.done"))
    # The instance is still usable (the command's own session is left running).
    assert dict(_ray.ray_backend([(_square, {"x": 3, "delay": 0.0})], workers=2))[0][
        "square"] == 9


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting to be reaped is not running
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_a_closed_loopback_port_is_a_one_line_error_at_once():
    port = _closed_loopback_port()
    t0 = time.monotonic()
    with pytest.raises(_ray.RayBackendError) as exc:
        _ray.check_address(f"127.0.0.1:{port}")
    assert time.monotonic() - t0 < 5
    msg = str(exc.value)
    assert "\n" not in msg and f"127.0.0.1:{port}" in msg and "refused" in msg


@pytest.mark.parametrize("bad", ["", "nohost", "127.0.0.1:", "127.0.0.1:0", "h:99999", ":80"])
def test_malformed_addresses_are_rejected(bad):
    with pytest.raises(ValueError, match="HOST:PORT"):
        _ray.parse_address(bad)


def test_address_forms():
    assert _ray.parse_address("auto") is None
    assert _ray.parse_address("127.0.0.1:6379") == ("127.0.0.1", 6379)
    assert _ray.parse_address("ray://head.example:10001") == ("head.example", 10001)
    assert _ray.parse_address("[::1]:6379") == ("::1", 6379)
