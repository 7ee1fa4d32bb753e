"""Where the independent runs of a sweep are computed: this process, a process pool, Dask.

One small interface over existing engines; fusionlab schedules nothing itself.

* :class:`SerialExecutor` — in this process, one task at a time (the default).
* :class:`ProcessExecutor` — a :class:`concurrent.futures.ProcessPoolExecutor` on
  this machine, all cores by default.
* :class:`DaskExecutor` — `Dask distributed <https://distributed.dask.org>`_: a
  running scheduler (``dask://HOST:PORT``) or a ``LocalCluster`` started here
  (``dask-local`` / ``dask-local:N``). Needs the ``dask`` extra
  (``pip install 'fusionlab[dask]'``); Dask is imported only when chosen.

:func:`ordered_map` runs a stream of :class:`Task` objects on an executor with a
bounded number in flight and yields their results **in submission order**, so
whatever the executor and the number of workers, the caller sees the same sequence
(:func:`fusionlab.runner.run_scenario` relies on it for identical results).
Tasks are pulled from their iterator only when there is room, so a lazily
generated stream (recordings read from disk or simulated) keeps only about
``in_flight`` items alive, never the whole sweep.

What travels to workers: a task's function and arguments are pickled (standard
:mod:`pickle` for the process pool, cloudpickle for Dask), so functions and
classes must be importable in the workers under the same module names — true
for fusionlab itself and for plugins installed with an entry point; a remote Dask
cluster needs fusionlab and the plugins installed on its workers.

The command-line spelling (``--executor``, ``--workers``) is parsed by
:func:`parse_executor`.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import threading
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

from .errors import FusionlabError, ParameterError

__all__ = [
    "EXECUTOR_SPECS",
    "DaskExecutor",
    "Executor",
    "ProcessExecutor",
    "Ready",
    "SerialExecutor",
    "Task",
    "cpu_count",
    "ordered_map",
    "parse_executor",
]

#: The forms ``--executor`` accepts, for messages.
EXECUTOR_SPECS = "serial, process, dask://HOST:PORT, dask-local or dask-local:N"
#: Seconds to wait for a Dask scheduler to answer before giving up.
DASK_CONNECT_TIMEOUT = 30.0


def cpu_count() -> int:
    """Cores this process may use (its CPU affinity where the OS reports one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class Executor(ABC):
    """Runs picklable ``fn(*args)`` calls somewhere; see the module docstring.

    Use as a context manager, or :meth:`start` / :meth:`shutdown`. ``submit``
    returns a future-like handle with ``done()``, ``result()`` and ``cancel()``.
    """

    #: True if tasks run in the calling process (nothing is pickled).
    in_process: ClassVar[bool] = False
    #: How :func:`fusionlab.runner.run_scenario` cuts a sweep into tasks: ``"run"``
    #: (one estimator on one recording: the finest grain, the best balance when there
    #: are few recordings; the recording is sent with each), ``"recording"`` (every
    #: estimator of one recording in one task: the recording is sent once, fewer and
    #: longer tasks) or ``"auto"`` (``"recording"`` when there are at least four
    #: recordings per worker, else ``"run"``). Measurements:
    #: ``benchmarks/sweeps.py --granularity``.
    task_granularity: str = "run"

    def __init__(self) -> None:
        self._started = False

    @property
    def started(self) -> bool:
        return self._started

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many tasks run at the same time (known once started, for Dask)."""

    @property
    def default_in_flight(self) -> int:
        """Tasks kept submitted at once by :func:`ordered_map`: two per worker."""
        return 2 * self.workers

    def start(self) -> None:
        """Start the engine (idempotent)."""
        if not self._started:
            self._start()
            self._started = True

    def shutdown(self, *, cancel: bool = False) -> None:
        """Stop the engine; with ``cancel``, drop queued tasks and stop running ones."""
        if self._started:
            self._started = False
            self._shutdown(cancel)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.shutdown(cancel=exc_type is not None)

    @abstractmethod
    def _start(self) -> None: ...

    @abstractmethod
    def _shutdown(self, cancel: bool) -> None: ...

    @abstractmethod
    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        """Schedule ``fn(*args)``; returns a future-like handle."""

    def wait_any(self, handles: Sequence[Any]) -> None:
        """Block until at least one of ``handles`` is done."""
        wait_futures(handles, return_when=FIRST_COMPLETED)

    def cancel(self, handles: Sequence[Any]) -> None:
        """Cancel the handles that have not started (best effort)."""
        for h in handles:
            h.cancel()

    def put(self, value: Any) -> Any:
        """``value`` ready to be passed to several tasks (Dask sends it to the cluster once)."""
        return value

    def check_portable(self, value: Any, what: str) -> None:
        """Raise :class:`ParameterError` if ``value`` cannot be sent to the workers."""
        if self.in_process:
            return
        try:
            self._serialise(value)
        except Exception as exc:  # any pickling failure means "cannot travel"
            raise ParameterError(
                f"{what} cannot be sent to the worker processes of the {self.describe()} "
                f"executor: {type(exc).__name__}: {exc}",
                where="executor",
                hint="define the component class at module level in an importable module "
                "(a plugin installed with an entry point), or use the serial executor",
            ) from exc

    def _serialise(self, value: Any) -> bytes:
        return pickle.dumps(value)

    @abstractmethod
    def describe(self) -> str:
        """Short description for messages (``"process (2 workers)"``)."""


class SerialExecutor(Executor):
    """Everything in the calling process, one task at a time, when submitted."""

    in_process = True

    @property
    def workers(self) -> int:
        return 1

    @property
    def default_in_flight(self) -> int:
        return 1

    def _start(self) -> None:
        pass

    def _shutdown(self, cancel: bool) -> None:
        pass

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as by a pool
            fut.set_exception(exc)
        return fut

    def describe(self) -> str:
        return "serial"


#: Seconds :meth:`ProcessExecutor.start` waits for every worker to be up (a loaded
#: machine starts a worker that imports numpy and scipy in a few seconds).
WORKER_START_TIMEOUT = 300.0

_start_barrier: Any = None  # in a worker: the barrier its pool's start-up tasks meet at


def _start_worker(barrier: Any) -> None:
    # Ctrl-C reaches the whole process group: only the parent handles it (it cancels
    # the pending runs and keeps the finished ones); workers must not die mid-task.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    global _start_barrier
    _start_barrier = barrier


def _meet_the_other_workers(timeout: float) -> None:
    """A start-up task: returns once one such task runs in every worker of the pool."""
    _start_barrier.wait(timeout)


class ProcessExecutor(Executor):
    """A local process pool (:class:`concurrent.futures.ProcessPoolExecutor`).

    Parameters
    ----------
    workers:
        Worker processes; default :func:`cpu_count`.
    start_method:
        :mod:`multiprocessing` start method, or ``None`` (default) to choose when
        the pool starts: ``"fork"`` if this process runs a single thread then
        (workers inherit every module already imported: no start-up cost),
        otherwise ``"forkserver"`` (forking a multi-threaded process can deadlock
        the child) with fusionlab's imported modules preloaded, or ``"spawn"``
        where neither exists. With ``"forkserver"`` or ``"spawn"`` a script must
        guard its entry point with ``if __name__ == "__main__":``.

    Tasks: :attr:`Executor.task_granularity` ``"auto"``.

    :meth:`start` returns once every worker is running (at most
    :data:`WORKER_START_TIMEOUT` seconds), whatever the start method: no worker
    starts while tasks run. The workers ignore SIGINT: Ctrl-C is handled by the
    caller, which cancels what is queued (:meth:`shutdown` with ``cancel=True`` also stops running tasks).
    """

    task_granularity = "auto"

    def __init__(self, workers: int | None = None, *, start_method: str | None = None):
        super().__init__()
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            raise ParameterError(f"workers must be a positive integer, got {workers!r}")
        self._workers = workers or cpu_count()
        methods = multiprocessing.get_all_start_methods()
        if start_method is not None and start_method not in methods:
            raise ParameterError(f"start method {start_method!r} is not available here; "
                                 f"available: {', '.join(methods)}")
        self._requested_method = start_method
        self.start_method: str | None = start_method
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        return self._workers

    def _choose_method(self) -> str:
        methods = multiprocessing.get_all_start_methods()
        if self._requested_method is not None:
            return self._requested_method
        if "fork" in methods and threading.active_count() == 1:
            return "fork"
        return "forkserver" if "forkserver" in methods else "spawn"

    def _start(self) -> None:
        self.start_method = self._choose_method()
        ctx = multiprocessing.get_context(self.start_method)
        if self.start_method == "forkserver":
            # the server imports these once and every worker forks from it (only the
            # first forkserver of a process takes the list)
            ctx.set_forkserver_preload(sorted(m for m in sys.modules if m.startswith("fusionlab")))
        pool = ProcessPoolExecutor(max_workers=self._workers, mp_context=ctx,
                                   initializer=_start_worker, initargs=(ctx.Barrier(self._workers),))
        # Start every worker now: with "fork", while this process has a single thread;
        # with the other methods the pool would start them one by one as tasks arrive,
        # and a start that overlaps a dying worker fails the submit with an OSError
        # instead of BrokenProcessPool (CPython 3.11 closes the task queue under it).
        # The start-up tasks wait for each other, so each of them holds its own worker.
        starts = [pool.submit(_meet_the_other_workers, WORKER_START_TIMEOUT) for _ in range(self._workers)]
        try:
            for f in starts:
                f.result()
        except BaseException as exc:
            pool.shutdown(wait=False, cancel_futures=True)
            if isinstance(exc, threading.BrokenBarrierError):
                raise FusionlabError(
                    f"the process executor's {self._workers} workers did not all start within "
                    f"{WORKER_START_TIMEOUT:.0f} s", where="executor",
                    hint="use fewer workers (--workers) or the serial executor") from exc
            raise
        self._pool = pool

    def _shutdown(self, cancel: bool) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if not cancel:
            pool.shutdown(wait=True)
            return
        # the running tasks would otherwise finish first (workers ignore SIGINT);
        # ProcessPoolExecutor has no public way to stop them before Python 3.14
        terminate = getattr(pool, "terminate_workers", None)
        if terminate is not None:
            terminate()
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.terminate()

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future:
        if self._pool is None:
            raise RuntimeError("ProcessExecutor.submit before start()")
        return self._pool.submit(fn, *args)

    def describe(self) -> str:
        return f"process ({self._workers} worker{'s' if self._workers != 1 else ''})"


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ParameterError(
            "the Dask executor needs dask.distributed, which is not installed",
            where="executor",
            hint="install the extra: pip install 'fusionlab[dask]'",
        ) from exc
    return distributed


class DaskExecutor(Executor):
    """Dask distributed: a running scheduler, or a local cluster started for the run.

    Parameters
    ----------
    address:
        Scheduler address (``"tcp://HOST:PORT"``); ``None`` starts a
        ``LocalCluster`` of worker processes on the loopback interface.
    workers:
        Local cluster only: worker processes (one thread each); default
        :func:`cpu_count`.
    cluster_options:
        Local cluster only: further ``LocalCluster`` keyword arguments.

    Tasks are whole recordings (:attr:`Executor.task_granularity`): a recording is
    scattered to one worker, and tasks that need it would wait for that worker
    rather than spread (measured: one task per run was up to 1.7 times slower).

    A local cluster's workers run without Dask's sampling profiler (it slows
    pure-Python estimators by 20-30 %); for a cluster of your own, start the workers
    with ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` for the same effect.
    """

    task_granularity = "recording"

    def __init__(self, address: str | None = None, workers: int | None = None,
                 **cluster_options: Any):
        super().__init__()
        if address is not None and workers is not None:
            raise ParameterError("the number of workers of a running Dask cluster is the "
                                 "cluster's own; give workers only for a local cluster")
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            raise ParameterError(f"workers must be a positive integer, got {workers!r}")
        self.address = address
        self._requested = workers
        self.cluster_options = cluster_options
        self._client: Any = None
        self._cluster: Any = None
        self._nthreads = 0

    @property
    def workers(self) -> int:
        if self._client is None:
            return self._requested or cpu_count()
        return self._nthreads

    def _start(self) -> None:
        distributed = _import_distributed()
        if self.address is None:
            import logging

            import dask

            options: dict[str, Any] = {
                "n_workers": self._requested or cpu_count(), "threads_per_worker": 1,
                "processes": True, "host": "127.0.0.1", "dashboard_address": None,
                # no dashboard; the scheduler's small HTTP server on any free loopback port
                # rather than 8787, which another cluster may hold
                "scheduler_kwargs": {"dashboard_address": "127.0.0.1:0"},
                "silence_logs": logging.ERROR,
            }
            options.update(self.cluster_options)
            # the worker processes inherit an ignored SIGINT (it survives exec): Ctrl-C
            # is this process's to handle, as for the process pool
            main = threading.current_thread() is threading.main_thread()
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:
                # the workers' sampling profiler (for the dashboard, off here) holds the GIL
                # every few ms: measured 20-30 % slower runs of the pure-Python filters
                with dask.config.set({"distributed.worker.profile.enabled": False}):
                    self._cluster = distributed.LocalCluster(**options)
            finally:
                if main:
                    signal.signal(signal.SIGINT, previous)
            self._client = distributed.Client(self._cluster)
        else:
            try:
                self._client = distributed.Client(self.address, timeout=DASK_CONNECT_TIMEOUT)
            except OSError as exc:
                raise ParameterError(
                    f"cannot reach the Dask scheduler at {self.address}: {exc}",
                    where="executor",
                    hint="start one with `dask scheduler` and workers with `dask worker ADDRESS`",
                ) from exc
        self._nthreads = max(1, sum(self._client.nthreads().values()))

    def _shutdown(self, cancel: bool) -> None:
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        if self._client is None:
            raise RuntimeError("DaskExecutor.submit before start()")
        return self._client.submit(fn, *args, pure=False)

    def wait_any(self, handles: Sequence[Any]) -> None:
        _import_distributed().wait(list(handles), return_when="FIRST_COMPLETED")

    def cancel(self, handles: Sequence[Any]) -> None:
        if self._client is not None and handles:
            self._client.cancel(list(handles))

    def put(self, value: Any) -> Any:
        if self._client is None:
            raise RuntimeError("DaskExecutor.put before start()")
        return self._client.scatter(value, hash=False)

    def _serialise(self, value: Any) -> bytes:
        from distributed.protocol import pickle as dask_pickle

        return dask_pickle.dumps(value)

    def describe(self) -> str:
        if self.address is not None:
            return f"dask ({self.address})"
        return f"dask local cluster ({self.workers} workers)"


# -- ordered, bounded map --------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """One call to run on an executor.

    ``fallback`` turns an exception that escaped ``fn`` (or a worker that died, or
    arguments that could not be sent) into the result to yield instead; without it
    the exception propagates from :func:`ordered_map`.
    """

    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    fallback: Callable[[BaseException], Any] | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Ready:
    """A result known without running anything, yielded in its place in the order."""

    value: Any


@dataclass
class _Slot:
    handle: Any = None
    value: Any = None
    error: BaseException | None = None
    fallback: Callable[[BaseException], Any] | None = None
    ready: bool = False

    def done(self) -> bool:
        return self.ready or self.handle.done()

    def result(self) -> Any:
        if self.ready:
            if self.error is not None:
                return self._fail(self.error)
            return self.value
        try:
            return self.handle.result()
        except Exception as exc:  # noqa: BLE001 - the task's failure, delivered to the caller
            return self._fail(exc)

    def _fail(self, exc: BaseException) -> Any:
        if self.fallback is None:
            raise exc
        return self.fallback(exc)


def ordered_map(executor: Executor, tasks: Iterable[Task | Ready], *,
                in_flight: int | None = None) -> Iterator[Any]:
    """Run ``tasks`` on ``executor`` and yield their results in the order given.

    Parameters
    ----------
    executor:
        A started executor.
    tasks:
        :class:`Task` (run remotely) or :class:`Ready` (yielded as is) items, pulled
        lazily: at most ``in_flight`` tasks are submitted and unfinished at a time.
    in_flight:
        Default :attr:`Executor.default_in_flight` (two per worker; one, serial).

    Interruption: if :class:`KeyboardInterrupt` arrives while waiting, queued tasks
    are cancelled, the results of tasks already finished are yielded (in order,
    skipping the unfinished), then the interrupt is re-raised. Closing the
    generator early cancels what is still queued.
    """
    limit = in_flight if in_flight is not None else executor.default_in_flight
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise ParameterError(f"in_flight must be a positive integer, got {limit!r}")
    source = iter(tasks)
    window: deque[_Slot] = deque()  # every slot not yet yielded, in order
    running: list[_Slot] = []  # the submitted slots not seen finished, at most `limit`
    exhausted = False

    def prune() -> None:
        running[:] = [s for s in running if not s.handle.done()]

    try:
        while True:
            prune()
            while not exhausted and len(running) < limit:
                try:
                    item = next(source)
                except StopIteration:
                    exhausted = True
                    break
                if isinstance(item, Ready):
                    window.append(_Slot(value=item.value, ready=True))
                    continue
                try:
                    slot = _Slot(handle=executor.submit(item.fn, *item.args), fallback=item.fallback)
                except Exception as exc:  # noqa: BLE001 - a broken pool, an unpicklable argument
                    slot = _Slot(error=exc, fallback=item.fallback, ready=True)
                else:
                    running.append(slot)
                window.append(slot)
                del item  # the task's arguments (a recording) now live in the engine only
            while window and window[0].done():
                yield window.popleft().result()
            if not window:
                if exhausted:
                    return
                continue
            prune()
            if running and (exhausted or len(running) >= limit):
                executor.wait_any([s.handle for s in running])
    except KeyboardInterrupt:
        finished = [s for s in window if s.done()]
        executor.cancel([s.handle for s in running])
        finished = [s for s in finished if s.ready or not s.handle.cancelled()]
        window.clear()
        for s in finished:
            yield s.result()
        raise
    except GeneratorExit:
        executor.cancel([s.handle for s in running])
        raise


# -- the command-line spelling -----------------------------------------------------------------


def parse_executor(spec: str | None = None, workers: int | str | None = None) -> Executor:
    """The executor named on the command line.

    Parameters
    ----------
    spec:
        ``"serial"``, ``"process"``, ``"dask://HOST:PORT"`` (a running scheduler;
        ``tcp://HOST:PORT`` is accepted too), ``"dask-local"`` or
        ``"dask-local:N"`` (a local cluster of N worker processes). ``None``:
        ``"process"`` if ``workers`` is given, else ``"serial"``.
    workers:
        ``--workers N``: worker processes of ``process`` or ``dask-local``
        (default: all cores). ``--workers 1`` without ``--executor`` is the serial
        executor. ``"auto"``: every core this process may use (:func:`cpu_count`;
        serial on a one-core machine).

    Raises
    ------
    ParameterError
        An unknown form, a malformed address or count, or ``workers`` that
        contradicts the spec (naming the option concerned).
    """
    if workers == "auto":
        workers = cpu_count()
    elif workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                  or workers < 1):
        raise ParameterError(f"--workers must be a positive integer or 'auto', got {workers!r}")
    if spec is None:
        if workers is None or workers == 1:
            return SerialExecutor()
        return ProcessExecutor(workers)
    text = spec.strip()
    if text == "serial":
        if workers not in (None, 1):
            raise ParameterError(f"--workers {workers} contradicts --executor serial (one process)",
                                 hint="use --executor process for a pool")
        return SerialExecutor()
    if text == "process":
        return ProcessExecutor(workers)
    if text == "dask-local" or text.startswith("dask-local:"):
        n: int | None = None
        if text != "dask-local":
            count = text.partition(":")[2]
            if not count.isdigit() or int(count) < 1:
                raise ParameterError(f"--executor {spec!r}: the worker count after 'dask-local:' "
                                     "must be a positive integer", hint="e.g. dask-local:4")
            n = int(count)
        if n is not None and workers is not None and n != workers:
            raise ParameterError(f"--executor {spec!r} and --workers {workers} disagree",
                                 hint="give the worker count once")
        return DaskExecutor(workers=n if n is not None else workers)
    for scheme in ("dask://", "tcp://"):
        if text.startswith(scheme):
            address = text[len(scheme):]
            host, sep, port = address.rpartition(":")
            if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ParameterError(f"--executor {spec!r}: expected {scheme}HOST:PORT with a "
                                     "port number in 1..65535", hint="e.g. dask://127.0.0.1:8786")
            if workers is not None:
                raise ParameterError(f"--workers does not apply to a running Dask cluster ({spec})",
                                     hint="the cluster has its own workers")
            return DaskExecutor(f"tcp://{host}:{port}")
    raise ParameterError(f"unknown executor {spec!r}; expected one of: {EXECUTOR_SPECS}",
                         where="--executor")
