"""Running a command's work so that Ctrl-C and SIGTERM stop it cleanly.

Three pieces shared by every long command:

* :func:`command` runs a command's body with SIGTERM (and SIGHUP) turned into
  :class:`KeyboardInterrupt`; an interrupt ends it with one line on stderr and exit status
  :data:`EXIT_INTERRUPTED` (130), never a traceback.
* :class:`RunWriter` writes one JSON file per finished run (``<out>/runs/<name>.json``) the
  moment it finishes, atomically, so an interrupted command leaves every finished run.
* :func:`run_tasks` runs a list of independent tasks and returns their results.

The task runner's interface (backend-agnostic)
----------------------------------------------
A task is a picklable pair ``(function, kwargs)``: a module-level function and a dict of
picklable keyword arguments; ``function(**kwargs)`` returns a picklable result.
``run_tasks(tasks, workers=..., backend=..., on_result=...)`` returns the list of
results **in task order**, whatever order they finished in. ``on_result(index, result)``
is called in the calling process as each task finishes (completion order): progress bars
and :class:`RunWriter` go there.

A backend is a function ``backend(tasks, workers)`` that returns an iterator of
``(index, result)`` pairs in completion order; when the iterator is closed early
(``close()``: an interrupt or a failing task) it must cancel the pending tasks and stop its
workers before it returns. Backends register in :data:`BACKENDS` by name; ``"serial"``
(in this process) and ``"process"`` (a local pool of spawned processes that ignore SIGINT
and die with the parent) are built in, and ``"ray"`` (:mod:`acslam_gym.scripts._ray`:
Ray tasks on a local instance or a cluster; option ``address``).

On an interrupt :func:`run_tasks` stops the backend and raises :class:`TasksInterrupted`
(a ``KeyboardInterrupt``) that carries the results finished so far; a task that raises
stops the backend and the exception propagates.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

#: Exit status of a command stopped by SIGINT or SIGTERM (128 + SIGINT, the shell's).
EXIT_INTERRUPTED = 130

#: A task: a picklable module-level function and its keyword arguments.
Task = tuple[Callable[..., Any], dict[str, Any]]
#: A backend: ``backend(tasks, workers)`` -> iterator of ``(index, result)``.
Backend = Callable[[Sequence[Task], int], Iterator[tuple[int, Any]]]


class TasksInterrupted(KeyboardInterrupt):
    """An interrupt during :func:`run_tasks`; ``results`` maps the index of every task that
    finished to its result (``finished()`` lists them in task order)."""

    def __init__(self, results: dict[int, Any], signame: str = "SIGINT") -> None:
        super().__init__(signame)
        self.results = results

    def finished(self) -> list[Any]:
        """The finished tasks' results, in task order."""
        return [self.results[i] for i in sorted(self.results)]


# ---------------------------------------------------------------------- signals
def _signame(exc: BaseException) -> str:
    if exc.args and isinstance(exc.args[0], str) and exc.args[0].startswith("SIG"):
        return exc.args[0]
    return "SIGINT"


#: Signals received inside :func:`signals_as_interrupt` and not yet raised by
#: :func:`check_interrupt` (names, oldest first).
_PENDING: list[str] = []


def check_interrupt() -> None:
    """Raise ``KeyboardInterrupt(name)`` for a signal that came inside
    :func:`signals_as_interrupt` and that no code saw. Python raises the handler's
    ``KeyboardInterrupt`` wherever the main thread is; raised inside a finaliser (a
    generator the garbage collector closes, a ``__del__``) it is printed and dropped, and
    the command would run on. A loop that calls this once per step cannot miss a signal."""
    if _PENDING:
        name = _PENDING[0]
        _PENDING.clear()
        raise KeyboardInterrupt(name)


#: Source files whose Python functions C code calls back (pymunk's cffi callbacks: the
#: robot's velocity function runs inside ``space.step``). An exception raised in them is
#: printed as "Exception ignored from cffi callback" and dropped.
_C_CALLBACK_FILES = (os.path.join("pymunk", "_callbacks.py"),)
#: Seconds after which a signal that came inside a C callback is delivered again.
_REDELIVER_S = 0.005


def _inside_c_callback(frame: Any) -> bool:
    """True when ``frame`` (the frame a signal handler interrupted) runs inside a Python
    callback that C code called, where a raised ``KeyboardInterrupt`` would be dropped."""
    while frame is not None:
        if frame.f_code.co_filename.endswith(_C_CALLBACK_FILES):
            return True
        frame = frame.f_back
    return False


def _interrupt_signals() -> list[signal.Signals]:
    """SIGINT, SIGTERM and SIGHUP (where the platform has it): what stops a command."""
    return [signal.SIGINT, signal.SIGTERM] + (
        [signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])


@contextlib.contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """Inside the block, SIGINT, SIGTERM and SIGHUP raise ``KeyboardInterrupt("SIGINT")``
    (``"SIGTERM"``, ``"SIGHUP"``) in the main thread: one clean-up path for all three; each
    is also remembered for :func:`check_interrupt`. A signal that arrives while C code runs
    a Python callback (pymunk's physics step) is not raised there, where cffi would print
    and drop it: it is delivered again a few milliseconds later, and :func:`check_interrupt`
    raises it at once. Outside the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    active = [True]

    def redeliver(signum: int) -> None:
        if active[0] and _PENDING:
            signal.raise_signal(signum)  # the handler runs again in the main thread

    def handler(signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if name not in _PENDING:
            _PENDING.append(name)
        if _inside_c_callback(frame):
            # cffi would print the exception and drop it: come back once C has returned
            timer = threading.Timer(_REDELIVER_S, redeliver, args=(signum,))
            timer.daemon = True
            timer.start()
            return
        raise KeyboardInterrupt(name)

    old = {s: signal.signal(s, handler) for s in _interrupt_signals()
           if s != signal.SIGINT or signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        active[0] = False
        for s, h in old.items():
            signal.signal(s, h)
        _PENDING.clear()


def command(prog: str, body: Callable[[], int | None], out: str | Path | None = None,
            plots: bool = False) -> int:
    """Run a command's ``body()`` and return its exit status: its return value (None: 0),
    or :data:`EXIT_INTERRUPTED` after SIGINT / SIGTERM / SIGHUP, with one line on stderr
    naming the signal and the folder ``out`` that holds what finished. ``plots``: the
    command draws figures at its end, also after an interrupt; matplotlib is imported in
    the background while it works (:func:`acslam_gym.scripts._plot.preload`), so that
    stopping does not wait for the import."""
    if plots:
        from acslam_gym.scripts._plot import preload

        preload()
    try:
        with signals_as_interrupt():
            return int(body() or 0)
    except BackendUnavailable as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        where = f"; results so far in {Path(out).resolve()}" if out is not None else ""
        print(f"\n{prog}: interrupted by {_signame(exc)}{where}", file=sys.stderr)
        return EXIT_INTERRUPTED


# ---------------------------------------------------------------------- incremental results
class RunWriter:
    """One JSON file per finished run in ``<folder>/runs/``, written as each run finishes.

    ``add(name, record)`` writes ``runs/<name>.json``; ``names`` lists what was written.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder) / "runs"
        self.names: list[str] = []

    def add(self, name: str, record: dict[str, Any]) -> Path:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(name))
        from acslam_gym.scripts._common import write_json

        path = write_json(self.folder / f"{safe}.json", record)
        self.names.append(safe)
        return path


# ---------------------------------------------------------------------- task runner
def _call(item: tuple[int, Callable[..., Any], dict[str, Any]]) -> tuple[int, Any]:
    i, fn, kwargs = item
    return i, fn(**kwargs)


def serial_backend(tasks: Sequence[Task], workers: int) -> Iterator[tuple[int, Any]]:
    """Run the tasks one after the other in this process."""
    for i, (fn, kwargs) in enumerate(tasks):
        yield i, fn(**kwargs)


def _die_with_parent() -> None:
    """Linux: the kernel sends SIGTERM to this process when its parent dies (even by
    SIGKILL), so no worker outlives the command."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        pass


def worker_init() -> None:
    """Initialiser of every worker process: SIGINT is the parent's to handle (a terminal's
    Ctrl-C reaches the whole process group), SIGTERM ends the worker at once, and the
    worker dies with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()


def process_backend(tasks: Sequence[Task], workers: int) -> Iterator[tuple[int, Any]]:
    """A pool of ``workers`` spawned processes (:func:`worker_init`); terminated, not
    drained, when the iterator is closed early.

    At most two tasks per worker are handed to the pool at a time (the next one when one
    finishes). Handing it the whole list at once (``imap_unordered``) lets the pool's
    feeder thread block on a full pipe, and ``Pool.terminate`` then waits for that thread
    for ever (a known multiprocessing deadlock; it hung a failing-task run)."""
    import multiprocessing as mp
    import queue

    pool = mp.get_context("spawn").Pool(processes=workers, initializer=worker_init)
    came: queue.SimpleQueue[tuple[bool, Any]] = queue.SimpleQueue()
    todo = iter(enumerate(tasks))
    running = 0

    def submit() -> bool:
        nxt = next(todo, None)
        if nxt is None:
            return False
        i, (fn, kw) = nxt
        pool.apply_async(_call, ((i, fn, kw),), callback=lambda r: came.put((True, r)),
                         error_callback=lambda e: came.put((False, e)))
        return True

    finished = False
    try:
        while running < 2 * max(1, workers) and submit():
            running += 1
        while running:
            try:
                ok, value = came.get(timeout=0.5)  # a short wait: Ctrl-C comes through
            except queue.Empty:
                continue
            running -= 1
            if not ok:
                raise value
            if submit():
                running += 1
            yield value
        finished = True
    finally:
        if finished:
            pool.close()
        else:
            pool.terminate()
        pool.join()


#: Backends by name (another module may add one, e.g. a cluster backend).
def ray_backend(tasks: Sequence[Task], workers: int,
                address: str | None = None) -> Iterator[tuple[int, Any]]:
    """Ray tasks on a local instance of ``workers`` CPUs or the cluster at ``address``
    (:mod:`acslam_gym.scripts._ray`; Ray is imported only here)."""
    from acslam_gym.scripts._ray import ray_backend as backend

    return backend(tasks, workers, address)


BACKENDS: dict[str, Backend] = {"serial": serial_backend, "process": process_backend,
                                "ray": ray_backend}


class BackendUnavailable(RuntimeError):
    """The chosen backend cannot run (Ray missing, no cluster at the address): a one-line
    message; :func:`command` turns it into a usage error (exit 2)."""


def resolve_backend(args: Any, local_workers: int) -> tuple[str, int, dict[str, Any]]:
    """``(backend, workers, options)`` for :func:`run_tasks` from a command's
    ``--backend``, ``--workers`` and ``--ray-address``. ``--backend ray`` checks at once
    that Ray is installed and that the address answers (:class:`BackendUnavailable`);
    its workers default to every core (the local instance's size)."""
    import os

    workers = getattr(args, "workers", None)
    if getattr(args, "backend", "local") == "ray":
        from acslam_gym.scripts import _ray

        address = getattr(args, "ray_address", None)
        _ray.preflight(address)
        return "ray", int(workers or os.cpu_count() or 1), {"address": address}
    workers = int(workers or local_workers)
    return ("serial" if workers == 1 else "process"), workers, {}


def run_tasks(
    tasks: Sequence[Task],
    *,
    workers: int = 1,
    backend: str | None = None,
    on_result: Callable[[int, Any], None] | None = None,
    options: dict[str, Any] | None = None,
) -> list[Any]:
    """Run independent ``tasks`` (``(function, kwargs)`` pairs) and return their results in
    task order. ``backend``: a name in :data:`BACKENDS`; default ``"serial"`` for one
    worker, ``"process"`` for more. ``on_result(index, result)`` runs in this process as
    each task finishes. ``options``: keyword arguments of the backend (``address`` of
    ``"ray"``). An interrupt stops the workers and raises :class:`TasksInterrupted` with
    the results finished so far."""
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    name = backend or ("serial" if workers == 1 or len(tasks) <= 1 else "process")
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; expected one of {sorted(BACKENDS)}")
    results: dict[int, Any] = {}
    it = BACKENDS[name](list(tasks), int(workers), **(options or {}))
    try:
        for i, res in it:
            results[i] = res
            if on_result is not None:
                on_result(i, res)
    except KeyboardInterrupt as exc:
        with signals_ignored():
            it.close()
        raise TasksInterrupted(results, _signame(exc)) from None
    finally:
        it.close()
    return [results[i] for i in range(len(tasks))]


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP until the block ends (a file being written, such as a
    model checkpoint: a ``KeyboardInterrupt`` inside a C++ writer leaves half a file and a
    second error), then raise ``KeyboardInterrupt(name)`` for the first that came. Outside
    the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[str] = []

    def hold(signum: int, frame: Any) -> None:
        came.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, hold) for s in _interrupt_signals()
           if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if came:
        _PENDING.append(came[0])
        raise KeyboardInterrupt(came[0])


@contextlib.contextmanager
def signals_ignored() -> Iterator[None]:
    """Hold SIGINT and SIGTERM off during a short clean-up (stopping workers) in the main
    thread; a repeated Ctrl-C then cannot break the clean-up half way."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
