"""The Ray backend of the scripts' task runner: the same tasks on a Ray cluster.

A task is a picklable pair ``(function, kwargs)`` (a module-level function and its keyword
arguments). :func:`ray_backend` runs a list of them as Ray tasks (one CPU each) and yields
``(index, result)`` pairs as they finish; the caller puts the results back in task order,
so the files a command writes do not depend on the number of workers or on the order in
which the tasks finish. Every task seeds itself from its own arguments (the run's seed),
never from the process it lands in: a run's values are bit-identical to the same run of
the local backends.

Where the tasks run:

* no address: a local Ray instance on this machine with ``workers`` CPUs (default: every
  core), bound to the loopback interface, started for the command and shut down when it
  ends;
* ``address="HOST:PORT"`` (a cluster's head, as printed by ``ray start --head``),
  ``"ray://HOST:PORT"`` (Ray Client) or ``"auto"`` (the cluster this node belongs to, or
  ``RAY_ADDRESS``): the command joins that cluster and leaves it running. Every node needs
  this package installed (the same version) and reads map files from its own disk.

If Ray is already initialised in this process (a user calling a script's ``main`` inside
their own Ray program), that session is used and left running.

Only this module imports Ray, and only when the Ray backend is chosen; nothing else in
the package needs it. Install it with the ``cluster`` extra: ``pip install
"acslam-gym[cluster]"``.

Closing the iterator early (an interrupt, a failing task) stops every task that has not
finished. On a local instance this module started, shutting the instance down ends its
workers with it; the tasks are not cancelled one by one first, because a force-cancelled
task's reply racing the cancel can abort the driver inside Ray's core worker (a C++ check
failure on a ``PushTaskReply``, exit status 1, seen in about one interrupt in twenty
under load with Ray 2.61). On a cluster, or a session the caller opened, every pending
task is cancelled (``ray.cancel(force=True)`` ends the worker processes running them) and
the driver waits until Ray reports them ended.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from acslam_gym.scripts._run import BackendUnavailable

_log = logging.getLogger(__name__)

#: Seconds to wait for a cluster's head to accept a TCP connection before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Tasks in flight per CPU of the cluster: enough to keep every CPU busy while results
#: travel back, few enough that the driver holds a bounded number of pending references.
IN_FLIGHT_PER_CPU = 2
#: Seconds to wait for cancelled tasks to end before giving up on them.
CANCEL_WAIT_S = 30.0


class RayBackendError(BackendUnavailable):
    """Ray is missing or the cluster cannot be reached; the message is one line that names
    the address and the cause."""


def _ray():
    try:
        import ray
    except ImportError:
        raise RayBackendError(
            "the ray backend needs Ray: pip install 'acslam-gym[cluster]'") from None
    return ray


def parse_address(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``"HOST:PORT"`` or ``"ray://HOST:PORT"``; None for ``"auto"``
    (Ray finds the cluster itself). Raises :class:`ValueError` for anything else."""
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"Ray address must be HOST:PORT, ray://HOST:PORT or 'auto', got "
                         f"{address!r}")
    text = address.strip()
    if text == "auto":
        return None
    rest = text[len("ray://"):] if text.startswith("ray://") else text
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"Ray address must be HOST:PORT, ray://HOST:PORT or 'auto', got "
                         f"{address!r}")
    return host, int(port)


def check_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Fail fast, with one line, when nothing listens at ``address`` (Ray itself retries
    for minutes before it gives up). ``"auto"`` is left to Ray."""
    hp = parse_address(address)
    if hp is None:
        return
    host, port = hp
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except ConnectionRefusedError:
        raise RayBackendError(f"no Ray cluster at {address}: connection refused (start one "
                              "with `ray start --head` or check the port)") from None
    except TimeoutError:
        raise RayBackendError(f"no Ray cluster at {address}: no answer within "
                              f"{timeout:g} s") from None
    except socket.gaierror as exc:
        raise RayBackendError(f"no Ray cluster at {address}: unknown host {host!r} "
                              f"({exc.strerror})") from None
    except OSError as exc:
        raise RayBackendError(f"no Ray cluster at {address}: "
                              f"{exc.strerror or type(exc).__name__}") from None


def preflight(address: str | None) -> None:
    """Before a command starts its work: Ray is installed (without importing it) and, when
    an address is given, something answers there. Raises :class:`RayBackendError`."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise RayBackendError("the ray backend needs Ray: pip install 'acslam-gym[cluster]'")
    if address is not None:
        check_address(address)


def connect(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Join the cluster at ``address`` or start a local instance with ``num_cpus`` CPUs
    (default: every core); return True when this call started something the caller must
    shut down (:func:`shutdown`). A Ray session already open in this process is reused."""
    if address is not None:
        check_address(address)
    if address is None and "ray" not in sys.modules:
        # A local instance: keep Ray on the loopback interface (it would otherwise bind
        # the machine's network address). Read by Ray when it is imported.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    ray = _ray()
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING,
                              "configure_logging": True}
    if address is None:
        n = (os.cpu_count() or 1) if num_cpus is None else int(num_cpus)
        kwargs.update(num_cpus=n, include_dashboard=False)
    else:
        kwargs["address"] = address
    # ray.init replaces the SIGTERM handler; a command's own handler (SIGTERM as an
    # interrupt: cancel, write what finished, exit 130) is put back. Without one, Ray's
    # stays: it stops the local instance's processes before the driver exits.
    main = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGTERM) if main else None
    try:
        ray.init(**kwargs)
    except ConnectionError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RayBackendError(f"cannot join the Ray cluster at {address}: {first}") from None
    finally:
        if main and callable(old):
            signal.signal(signal.SIGTERM, old)
    if main:
        _SAVED_SIGTERM[:] = [old]  # put back by shutdown()
    return True


#: The SIGTERM handler in force before :func:`connect` started Ray (Ray leaves its own).
_SAVED_SIGTERM: list[Any] = []


def shutdown() -> None:
    """Shut down this process's Ray session (the local instance it started, if any) and
    put back the SIGTERM handler that was in force before :func:`connect`."""
    ray = _ray()
    if ray.is_initialized():
        ray.shutdown()
    if _SAVED_SIGTERM and threading.current_thread() is threading.main_thread():
        old = _SAVED_SIGTERM.pop()
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def cluster_cpus() -> int:
    """CPUs of the connected cluster (at least 1)."""
    ray = _ray()
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def importable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` itself, or, for a function of a module run as ``python -m PACKAGE.MODULE``
    (whose functions live in ``__main__``), the same function imported from
    ``PACKAGE.MODULE``: Ray's workers then import it by name instead of receiving a copy
    that refers to the driver's ``__main__``."""
    if getattr(fn, "__module__", None) != "__main__":
        return fn
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is None or not spec.name or spec.name == "__main__":
        return fn
    import importlib

    return getattr(importlib.import_module(spec.name), fn.__name__, fn)


def _call(fn: Callable[..., Any], kwargs: dict[str, Any]) -> Any:
    """The body of every Ray task: one task of the runner."""
    return fn(**kwargs)


def cancel(refs: Sequence[Any], wait_s: float = CANCEL_WAIT_S) -> int:
    """Cancel ``refs`` (``force=True``: the worker processes running them are ended) and
    wait until Ray reports every one of them ended; return how many were cancelled."""
    if not refs:
        return 0
    ray = _ray()
    for r in refs:
        try:
            ray.cancel(r, force=True)
        except Exception as exc:  # a task that finished meanwhile cannot be cancelled
            _log.debug("cancel %s: %s", r, exc)
    _, late = ray.wait(list(refs), num_returns=len(refs), timeout=wait_s)
    if late:
        _log.warning("%d cancelled Ray task(s) not reported ended within %g s", len(late),
                     wait_s)
    return len(refs)


def ray_backend(tasks: Sequence[tuple[Callable[..., Any], dict[str, Any]]], workers: int | None,
                address: str | None = None) -> Iterator[tuple[int, Any]]:
    """Run ``tasks`` as Ray tasks (one CPU each) and yield ``(index, result)`` as they
    finish. ``workers``: the CPUs of the local instance (None: every core); ignored when
    joining a cluster at ``address``. Closing the iterator early cancels what is pending."""
    started = connect(address, workers if address is None else None)
    ray = _ray()
    pending: dict[Any, int] = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        window = IN_FLIGHT_PER_CPU * cluster_cpus()
        queue = iter((i, (importable(fn), kw)) for i, (fn, kw) in enumerate(tasks))
        for i, (fn, kwargs) in queue:
            pending[remote.remote(fn, kwargs)] = i
            if len(pending) >= window:
                break
        while pending:
            # A short timeout keeps the driver responsive to Ctrl-C between results; then
            # every result that is ready is fetched in one call (one round trip per batch,
            # not per task, when many workers finish at once).
            done, rest = ray.wait(list(pending), num_returns=1, timeout=0.5)
            if not done:
                continue
            if rest:
                more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
                done += more
            results = ray.get(done)
            for _ in done:  # refill the window before handing results on
                nxt = next(queue, None)
                if nxt is None:
                    break
                pending[remote.remote(nxt[1][0], nxt[1][1])] = nxt[0]
            for ref, result in zip(done, results, strict=True):
                yield pending.pop(ref), result
    finally:
        if pending and not (started and address is None):
            cancel(list(pending))  # a local instance's workers end with it instead
        if started:
            shutdown()
