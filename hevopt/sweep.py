"""Torque-OCP solves in a second process, beside the main solve: a cranking-time sweep, or
the OCPs of other events.

IPOPT's linear algebra (MUMPS) is single-threaded and about two thirds of a torque-OCP solve,
and MUMPS is not thread-safe (IPOPT serialises its calls), so on a machine with two or more
cores the Pareto sweep runs in a child Python process (``python -m hevopt.sweep JOB OUT``)
while the main process solves the OCP itself. The child rebuilds the NLP (its compiled stage
functions come from the cache the main process has just filled), solves each given cranking
time from the compensation strategy's warm start, as the main process would, and writes the
solutions (or the reason there is none) to a pickle that the main process reads once. A job
is a list of tasks, each an OCP, its event setup, its transcription and the cranking times to
solve it at (a comparison's events: one task each, at its given cranking time).

``$HEVOPT_WORKERS=0`` keeps everything in one process; the results are the same either way.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["SweepWorker", "Task", "solve_points", "sweep_workers"]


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
    ``{"T": T, "error": NoSolutionError}`` per time (``nlp``: a built NLP to re-use)."""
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
"""The child's command line (before its job and output paths)."""


Task = tuple[Any, Any, Any, tuple[float, ...]]
"""``(ocp, setup, transcription, cranking times)``: what :func:`solve_points` takes."""


@dataclass
class SweepWorker:
    """A child process solving ``tasks``; :meth:`results` waits for it.

    ``results`` is ``None`` when the child failed (``error`` says how); the caller then solves
    those times itself.
    """

    tasks: tuple[Task, ...]
    _proc: subprocess.Popen[bytes] | None = None
    _dir: tempfile.TemporaryDirectory[str] | None = None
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
        w._dir = tempfile.TemporaryDirectory(prefix="hevopt_sweep_")
        job = Path(w._dir.name) / "job.pkl"
        job.write_bytes(pickle.dumps(w.tasks))
        env = dict(os.environ)
        # the child imports the same hevopt as this process, installed or not
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        try:
            with open(job.with_name("stderr.txt"), "wb") as err:  # a file: never a full pipe
                w._proc = subprocess.Popen(
                    [*_CHILD, str(job), str(job.with_name("out.pkl"))],
                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, env=env)
        except OSError as exc:
            w.error = f"could not start: {exc}"
        return w

    def results(self) -> list[dict[str, Any]] | None:
        """:func:`solve_points`' rows of every task in order, each with its ``"task"`` index."""
        if self._proc is None or self._dir is None:
            return None
        try:
            self._proc.wait()
            out = Path(self._dir.name) / "out.pkl"
            if self._proc.returncode != 0 or not out.exists():
                err = (Path(self._dir.name) / "stderr.txt").read_bytes()
                tail = err.decode(errors="replace").strip().splitlines()[-1:] or [""]
                self.error = f"exit status {self._proc.returncode}: {tail[0][:200]}"
                return None
            return pickle.loads(out.read_bytes())
        finally:
            self._dir.cleanup()
            self._dir = None

    def stop(self) -> None:
        """End the child if it still runs (the caller gave up on it)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        if self._dir is not None:
            self._dir.cleanup()
            self._dir = None


def main(argv: Sequence[str] | None = None) -> int:
    job, out = (argv if argv is not None else sys.argv[1:])
    tasks = pickle.loads(Path(job).read_bytes())
    from .results import atomic_write  # noqa: PLC0415

    rows = [dict(r, task=i) for i, (ocp, setup, tr, times) in enumerate(tasks)
            for r in solve_points(ocp, setup, tr, times)]
    data = pickle.dumps(rows)
    atomic_write(out, lambda p: p.write_bytes(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
