"""Torque-OCP solves in a second process, beside the main solve: a cranking-time sweep, or
the OCPs of other events.

IPOPT's linear algebra (MUMPS) is single-threaded and about two thirds of a torque-OCP solve,
and MUMPS is not thread-safe (IPOPT serialises its calls), so on a machine with two or more
cores the Pareto sweep runs in a child Python process (``python -m hevopt.sweep OUT_FD PID``)
while the main process solves the OCP itself. The child rebuilds the NLP (its compiled stage
functions come from the cache the main process has just filled), solves each given cranking
time from the compensation strategy's warm start, as the main process would, and writes the
solutions (or the reason there is none) as a pickle that the main process reads once. A job
is a list of tasks, each an OCP, its event setup, its transcription and the cranking times to
solve it at (a comparison's events: one task each, at its given cranking time).

The child never outlives the main process, and nothing of theirs stays on disk:

- the job (the child's stdin), the result (a descriptor passed as ``OUT_FD``) and the child's
  stderr are anonymous temporary files (unlinked when made), so no temporary folder exists
  that a killed process could leave;
- on Linux the child asks the kernel to SIGKILL it when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``: whatever kills the parent, SIGKILL included, and even while
  the child is inside IPOPT), then checks that the parent (``PID``) did not die before that;
  elsewhere a thread of the child polls its parent's pid every half second. (Linux signals the
  child when the *thread* that started it ends: start workers from a thread that lives until
  their results are read, as the main thread does; a child killed early only costs time, the
  caller then solves its times itself.)
- the CLI's SIGTERM handler ends live children at once (:func:`abandon_all`).

``$HEVOPT_WORKERS=0`` keeps everything in one process; the results are the same either way.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import IO, Any

__all__ = ["SweepWorker", "Task", "abandon_all", "solve_points", "sweep_workers"]


def sweep_workers() -> int:
    """Child processes for a sweep: ``$HEVOPT_WORKERS`` if set (0 turns them off), else 1 on a
    machine with two or more cores, else 0."""
    try:
        return max(0, min(1, int(os.environ["HEVOPT_WORKERS"])))
    except (KeyError, ValueError):
        return 1 if (os.cpu_count() or 1) >= 2 else 0


def solve_points(ocp: Any, setup: Any, tr: Any, times: Sequence[float], *,
                 nlp: Any = None) -> list[dict[str, Any]]:
    """Solve the OCP at each given cranking time: ``{"T": T, "solution": OCPSolution}`` or
    ``{"T": T, "error": NoSolutionError}`` per time (``nlp``: a built NLP to re-use).

    :mod:`hevopt.ocp` is imported here, when called (in the child, or by the kind that runs
    the sweep): this module stays light, and the OCP package never imports it."""
    from .errors import NoSolutionError  # noqa: PLC0415 - keeps this module light to import
    from .ocp import build_event_nlp, solve_event_ocp  # noqa: PLC0415

    if not times:
        return []
    if nlp is None:
        nlp = build_event_nlp(ocp, setup, tr)
    out: list[dict[str, Any]] = []
    for T in times:
        try:
            sol = solve_event_ocp(ocp, setup, tr, nlp=nlp, crank_time_s=(T, T))
            out.append({"T": T, "solution": sol})
        except NoSolutionError as exc:
            out.append({"T": T, "error": exc})
    return out


_CHILD = [sys.executable, "-m", "hevopt.sweep"]
"""The child's command line (before its output descriptor and its parent's pid)."""

_LIVE: dict[int, SweepWorker] = {}
"""Workers whose child may still run, by ``id`` (for :func:`abandon_all`)."""


def abandon_all() -> None:
    """End every child still running (the CLI's SIGTERM handler)."""
    for w in list(_LIVE.values()):
        w.stop()


Task = tuple[Any, Any, Any, tuple[float, ...]]
"""``(ocp, setup, transcription, cranking times)``: what :func:`solve_points` takes."""


@dataclass(eq=False)
class SweepWorker:
    """A child process solving ``tasks``; :meth:`results` waits for it.

    ``results`` is ``None`` when the child failed (``error`` says how); the caller then solves
    those times itself.
    """

    tasks: tuple[Task, ...]
    _proc: subprocess.Popen[bytes] | None = None
    _out: IO[bytes] | None = None
    _err: IO[bytes] | None = None
    error: str | None = None

    @property
    def times(self) -> tuple[float, ...]:
        """Every task's cranking times, in order."""
        return tuple(T for task in self.tasks for T in task[3])

    @classmethod
    def start(cls, ocp: Any, setup: Any, tr: Any, times: Sequence[float]) -> SweepWorker:
        """Solve one OCP at ``times`` (a sweep)."""
        return cls.start_tasks([(ocp, setup, tr, tuple(times))])

    @classmethod
    def start_tasks(cls, tasks: Sequence[tuple[Any, Any, Any, Sequence[float]]]
                    ) -> SweepWorker:
        """Solve each task's OCP at its cranking times; the rows carry the task's index."""
        w = cls(tuple((o, s, t, tuple(float(T) for T in ts)) for o, s, t, ts in tasks))
        env = dict(os.environ)
        # the child imports the same hevopt as this process, installed or not
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        # anonymous files: nothing named on disk, whatever ends either process
        w._out, w._err = tempfile.TemporaryFile(), tempfile.TemporaryFile()
        try:
            with tempfile.TemporaryFile() as job:
                job.write(pickle.dumps(w.tasks))
                job.seek(0)
                w._proc = subprocess.Popen(
                    [*_CHILD, str(w._out.fileno()), str(os.getpid())],
                    stdin=job, stdout=subprocess.DEVNULL, stderr=w._err, env=env,
                    pass_fds=(w._out.fileno(),))
        except OSError as exc:
            w.error = f"could not start: {exc}"
            w._close()
            return w
        _LIVE[id(w)] = w
        return w

    def results(self) -> list[dict[str, Any]] | None:
        """:func:`solve_points`' rows of every task in order, each with its ``"task"`` index."""
        if self._proc is None or self._out is None or self._err is None:
            return None
        try:
            self._proc.wait()
            self._out.seek(0)
            data = self._out.read()
            if self._proc.returncode != 0 or not data:
                self._err.seek(0)
                err = self._err.read()
                tail = err.decode(errors="replace").strip().splitlines()[-1:] or [""]
                self.error = f"exit status {self._proc.returncode}: {tail[0][:200]}"
                return None
            return pickle.loads(data)
        finally:
            self._close()

    def stop(self) -> None:
        """End the child if it still runs (the caller gave up on it)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._close()

    def _close(self) -> None:
        _LIVE.pop(id(self), None)
        for f in (self._out, self._err):
            if f is not None:
                f.close()
        self._out = self._err = None


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """Make this (child) process end when ``parent_pid`` does (see the module)."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:  # it died before we asked: no one would tell us
        os._exit(1)
    if not armed:
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="hevopt-parent-watch").start()


def main(argv: Sequence[str] | None = None) -> int:
    """The child: ``OUT_FD PARENT_PID``, the job's pickle on stdin."""
    out_fd, parent = (argv if argv is not None else sys.argv[1:])
    _die_with_parent(int(parent))
    tasks = pickle.loads(sys.stdin.buffer.read())
    rows = [dict(r, task=i) for i, (ocp, setup, tr, times) in enumerate(tasks)
            for r in solve_points(ocp, setup, tr, times)]
    data = pickle.dumps(rows)
    with os.fdopen(int(out_fd), "wb") as fh:  # read by the parent only after we exit 0
        fh.write(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
