"""Executors: map a function over tasks in-process, on a Dask ``LocalCluster`` or a scheduler.

One layer for every parallel job of hevopt (a study's samples; a Pareto sweep's points and a
comparison's OCPs beside the main solve)::

    with open_executor(workers=None, scheduler=None) as ex:      # one worker per core
        for index, out in ex.map_unordered(fn, context, items):   # as they finish
            ...

    job = Background(fn, context, items)    # returns at once: a thread starts the cluster
    ...                                     # the caller works meanwhile
    done = job.results()                    # {index: out} of the items computed
    job.stop()                              # the cluster closed (also after an error)

``fn(context, item)`` runs once per item; ``context`` (what every item needs: the problem, a
nominal solution) is shipped to each worker once (Dask: scattered to every worker). Whatever a
worker should build once and keep (symbolic models, compiled functions, an NLP to warm-start)
goes through :func:`worker_context`, a cache in the worker's process keyed by the caller.

Executors:

- ``workers=0``: in this process, in order (what most tests use).
- ``workers=N`` (default: one per core): a ``distributed.LocalCluster`` of N worker processes
  with one thread each (the simulations and solvers are single-threaded; BLAS and OpenMP are
  held to one thread so that N processes share N cores and results do not depend on the
  threads).
- ``scheduler="tcp://HOST:8786"``: an existing Dask cluster (``dask scheduler`` and
  ``dask worker`` on the machines, each worker with ``--nthreads 1`` and hevopt installed).

Every executor gives the same results: each item is computed by the same function on the same
context, in one thread. A worker that dies has its items re-run by Dask on the others (not a
:class:`Background` job's: their caller computes what is missing itself).

A local cluster's workers keep their scratch space in a temporary folder of its own
(``hevopt-dask-*``), removed when the cluster closes; the workers die with this process
(Dask's nanny: a pipe that closes when it ends, however it ends), and :func:`abandon_all` (the
CLI's SIGTERM handler) kills them and removes their folders at once. The folder of a process
killed outright (SIGKILL) is removed by the next local cluster's start.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, TypeVar

__all__ = ["Background", "DaskExecutor", "Executor", "InProcessExecutor", "abandon_all",
           "open_executor", "worker_context"]

T = TypeVar("T")

SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Environment of the local cluster's workers: one thread each (see the module)."""

WORKER_CONFIG = {"distributed.worker.profile.enabled": False}
"""Dask settings of the local cluster's workers: no statistical profiler (its thread samples
every worker's stack every 10 ms and took a quarter of a sample's time, measured: 1.34 s a
sample with it, 1.07 s without, 0.97 s in-process). Workers of an existing cluster are
configured where they start (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``)."""

CONTEXTS_KEPT = 4
"""Contexts :func:`worker_context` keeps per process (least recently used dropped)."""

_CONTEXTS: collections.OrderedDict[str, Any] = collections.OrderedDict()
_LOCK = threading.Lock()


def worker_context(key: str, build: Callable[[], T]) -> T:
    """``build()``, once per process for each ``key``; the kept value afterwards.

    A Dask worker keeps what it built for every task it runs (symbolic models, compiled
    functions, a solver instance); ``key`` must name everything ``build`` depends on (a digest).
    """
    with _LOCK:
        if key in _CONTEXTS:
            _CONTEXTS.move_to_end(key)
            return _CONTEXTS[key]
    value = build()
    with _LOCK:
        _CONTEXTS[key] = value
        while len(_CONTEXTS) > CONTEXTS_KEPT:
            _CONTEXTS.popitem(last=False)
    return value


@dataclass
class Executor:
    """Maps ``fn(context, item)`` over items; see :func:`open_executor`."""

    name: str = "in-process"
    workers: int = 0
    dashboard: str | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def map_unordered(self, fn: Callable[[Any, Any], Any], context: Any,
                      items: Iterable[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """Where the work ran (for a result's statistics)."""
        return {"executor": self.name, "workers": self.workers, **self.info}


class InProcessExecutor(Executor):
    """Each item in this process, in order."""

    def map_unordered(self, fn: Callable[[Any, Any], Any], context: Any,
                      items: Iterable[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        for index, item in items:
            yield index, fn(context, item)


def _call(fn: Callable[[Any, Any], Any], context: Any, item: Any) -> Any:
    return fn(context, item)


class DaskExecutor(Executor):
    """Items as Dask tasks on ``client``'s cluster, at most ``window`` in flight (so a study of
    a million samples does not hold a million futures), results as they finish."""

    def __init__(self, client: Any, name: str, workers: int, dashboard: str | None) -> None:
        super().__init__(name=name, workers=workers, dashboard=dashboard)
        self.client = client

    def map_unordered(self, fn: Callable[[Any, Any], Any], context: Any,
                      items: Iterable[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        import uuid

        from distributed import as_completed

        ctx = self.client.scatter(context, broadcast=True, hash=False)
        tag = uuid.uuid4().hex[:8]
        window = max(8, 4 * max(self.workers, 1))
        pending = iter(items)
        index_of: dict[str, int] = {}
        live: dict[str, Any] = {}

        def submit() -> Any:
            try:
                index, item = next(pending)
            except StopIteration:
                return None
            fut = self.client.submit(_call, fn, ctx, item, key=f"hevopt-{tag}-{index}",
                                     pure=False)
            index_of[fut.key] = index
            live[fut.key] = fut
            return fut

        first = [f for f in (submit() for _ in range(window)) if f is not None]
        done = as_completed(first, loop=self.client.loop)
        try:
            for fut in done:
                out = fut.result()
                live.pop(fut.key, None)
                yield index_of.pop(fut.key), out
                fut.release()
                nxt = submit()
                if nxt is not None:
                    done.add(nxt)
        finally:
            if live:  # stopped early (an error, an interrupt): nothing left running
                self.client.cancel(list(live.values()))
            self.client.cancel([ctx])


def _has_dashboard() -> bool:
    """Dask serves its dashboard only with bokeh installed."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


BACKGROUND_CONFIG = {"distributed.scheduler.allowed-failures": 0}
"""Dask settings of a :class:`Background` job's cluster: a task whose worker dies fails at once
(its caller computes it itself) instead of running again on the restarted worker."""


SCRATCH_PREFIX = "hevopt-dask-"
"""Name prefix of the local clusters' scratch folders (in the temporary folder)."""


class _Live:
    """A local cluster of this process while it runs: its scratch folder (locked while this
    process lives, see :func:`_scratch_folder`) and its worker processes, for
    :func:`abandon_all`."""

    def __init__(self) -> None:
        self.folder, self._lock = _scratch_folder()
        self.pids: list[int] = []

    def kill(self) -> None:
        """Kill the workers now (SIGKILL: one may be deep in a solver)."""
        for pid in self.pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def abandon(self) -> None:
        self.kill()
        self.remove()


def _scratch_folder() -> tuple[str, int | None]:
    """A new scratch folder and the descriptor of its lock file, ``flock``-ed while this
    process lives; first the folders of processes that died without removing theirs (killed
    by SIGKILL: their workers died with them, see the module) are removed."""
    try:
        import fcntl
    except ImportError:  # no flock: nothing to tell a dead process's folder by
        return tempfile.mkdtemp(prefix=SCRATCH_PREFIX), None
    base = tempfile.gettempdir()
    with contextlib.suppress(OSError):
        for name in os.listdir(base):
            if name.startswith(SCRATCH_PREFIX):
                _remove_if_dead(os.path.join(base, name), fcntl)
    folder = tempfile.mkdtemp(prefix=SCRATCH_PREFIX)
    # locked under another name, then renamed: the lock file exists only locked
    fd = os.open(os.path.join(folder, "lock.new"), os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.rename(os.path.join(folder, "lock.new"), os.path.join(folder, "lock"))
    return folder, fd


def _remove_if_dead(folder: str, fcntl: Any) -> None:
    """Remove ``folder`` if it is this user's real folder whose lock no process holds."""
    try:
        st = os.lstat(folder)
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
            return
        fd = os.open(os.path.join(folder, "lock"), os.O_RDWR | os.O_NOFOLLOW)
    except OSError:  # not ours, being made (no lock yet) or gone
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held: its process is alive
        os.close(fd)
        return
    shutil.rmtree(folder, ignore_errors=True)
    os.close(fd)


_LIVE: dict[int, _Live] = {}
"""Local clusters still open, by ``id`` (for :func:`abandon_all`)."""


def abandon_all() -> None:
    """Kill the workers of every local cluster still open and remove their scratch folders
    (the CLI's SIGTERM handler, just before this process dies of it)."""
    for live in list(_LIVE.values()):
        live.abandon()


@contextlib.contextmanager
def _local_client(n: int, config: dict[str, Any] | None = None, *,
                  silence: int = logging.ERROR) -> Iterator[tuple[Any, _Live]]:
    """A client of a new local cluster of ``n`` single-threaded workers in a temporary folder,
    closed and removed at the end."""
    import dask
    from distributed import Client, LocalCluster

    live = _Live()
    _LIVE[id(live)] = live
    try:
        # temporary-directory: the in-process scheduler's scratch space goes there too
        settings = {**WORKER_CONFIG, **(config or {}), "temporary-directory": live.folder}
        with dask.config.set(settings):  # the nannies hand this config to their workers
            # any free port: the scheduler's HTTP server (health, metrics; the dashboard with
            # bokeh) would otherwise take 8787 or warn that another cluster has it
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=silence,
                                   env=dict(SINGLE_THREAD_ENV), local_directory=live.folder)
        try:
            client = Client(cluster, set_as_default=False)
            try:
                live.pids = list(client.run(os.getpid).values())
                yield client, live
            finally:
                client.close()
        finally:
            cluster.close()
    finally:
        _LIVE.pop(id(live), None)
        live.remove()


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None
                  ) -> Iterator[Executor]:
    """The executor for ``--workers`` / ``--scheduler`` (see the module), closed at the end.

    Parameters
    ----------
    workers
        ``0``: in-process; ``N``: a local cluster of N single-threaded worker processes;
        ``None``: one per core.
    scheduler
        Address of an existing scheduler (``tcp://HOST:8786``); ``workers`` is then ignored.
    """
    if scheduler is None and workers == 0:
        yield InProcessExecutor()
        return
    if scheduler is not None:
        from distributed import Client

        client = Client(scheduler, set_as_default=False)
        try:
            n = len(client.scheduler_info().get("workers", {}))
            yield DaskExecutor(client, "scheduler", n, client.dashboard_link)
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    with _local_client(n) as (client, _):
        dash = client.dashboard_link if _has_dashboard() else None
        yield DaskExecutor(client, "local-cluster", n, dash)


class Background:
    """``fn(context, item)`` for ``items`` (``(index, item)`` pairs) on a local cluster of
    ``workers`` processes that a thread starts and feeds, so that the caller works meanwhile
    (a Pareto sweep's points beside the main solve); the items run in the given order.

    :meth:`results` waits for them; an item whose worker died (or every item, when the cluster
    could not start) is missing from its answer, :attr:`error` says why, and the caller
    computes it itself. :meth:`stop` (always, at the end) waits for the cluster to close,
    killing its workers first if items are still running (the caller gave up on them).
    """

    def __init__(self, fn: Callable[[Any, Any], Any], context: Any,
                 items: Iterable[tuple[int, Any]], *, workers: int = 1) -> None:
        self.items = list(items)
        self.error: str | None = None
        self._done: dict[int, Any] = {}
        self._finished = threading.Event()
        self._stopping = threading.Event()
        self._live: _Live | None = None
        self._thread = threading.Thread(target=self._run, args=(fn, context, workers),
                                        name="hevopt-background", daemon=True)
        self._thread.start()

    def _run(self, fn: Callable[[Any, Any], Any], context: Any, workers: int) -> None:
        try:
            # CRITICAL: a worker's death is the caller's to report, not the scheduler's log
            with _local_client(workers, BACKGROUND_CONFIG, silence=logging.CRITICAL
                               ) as (client, live):
                self._live = live
                if self._stopping.is_set():
                    return
                ex = DaskExecutor(client, "local-cluster", workers, None)
                for index, out in ex.map_unordered(fn, context, self.items):
                    self._done[index] = out
                    if self._stopping.is_set():
                        return
                self._finished.set()  # the results are in; the cluster closes meanwhile
        except Exception as exc:  # noqa: BLE001 - any failure: the caller computes the items
            if not self._stopping.is_set():
                self.error = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        finally:
            self._live = None
            self._finished.set()

    def results(self) -> dict[int, Any]:
        """``{index: fn(context, item)}`` of the items computed, once every item is."""
        self._finished.wait()
        return dict(self._done)

    def stop(self) -> None:
        """End the job: its workers killed if it has not finished, the cluster closed."""
        self._stopping.set()
        live = self._live
        if live is not None and not self._finished.is_set():
            live.kill()
        self._thread.join()
