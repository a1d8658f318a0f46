"""Torque-OCP solves beside the main solve: a cranking-time sweep's points, a comparison's OCPs.

IPOPT's linear algebra (MUMPS) is single-threaded and about two thirds of a torque-OCP solve,
and MUMPS is not thread-safe (IPOPT serialises its calls), so on a machine with two or more
cores some of those solves run on one Dask worker process
(:class:`~hevopt.study.execute.Background`) while the main process solves the OCP itself.
Each is a task (:func:`solve_task`): the worker builds the NLP once per OCP
(:func:`~hevopt.study.execute.worker_context`; its compiled stage functions come from the
on-disk cache the main process has just filled, :mod:`hevopt.jitcache`) and solves at the
given cranking time from the compensation strategy's warm start, as the main process would,
so the results are the same wherever a point was solved.

``$HEVOPT_WORKERS=0`` keeps everything in one process.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["Job", "solve_points", "solve_task", "sweep_workers"]

Job = tuple[Any, Any, Any]
"""``(ocp, setup, transcription)``: one OCP on one event (:func:`solve_points`' first three)."""


def sweep_workers() -> int:
    """Worker processes for solves beside the main one: none within a Dask task (a study's
    sample: the study's workers use the cores already), else ``$HEVOPT_WORKERS`` if set (0
    turns them off, more than 1 counts as 1), else 1 on a machine with two or more cores."""
    if _in_dask_task():
        return 0
    try:
        return max(0, min(1, int(os.environ["HEVOPT_WORKERS"])))
    except (KeyError, ValueError):
        return 1 if (os.cpu_count() or 1) >= 2 else 0


def _in_dask_task() -> bool:
    dist = sys.modules.get("distributed")  # not imported: not a Dask worker either
    if dist is None:
        return False
    try:
        dist.get_worker()
    except ValueError:
        return False
    return True


def solve_points(ocp: Any, setup: Any, tr: Any, times: Sequence[float], *,
                 nlp: Any = None) -> list[dict[str, Any]]:
    """Solve the OCP at each given cranking time: ``{"T": T, "solution": OCPSolution}`` or
    ``{"T": T, "error": NoSolutionError}`` per time (``nlp``: a built NLP to re-use).

    :mod:`hevopt.ocp` is imported when called: a worker that unpickles :func:`solve_task`
    imports this module before it knows what to solve."""
    from ..errors import NoSolutionError  # noqa: PLC0415 - keeps this module light to import
    from ..ocp import build_event_nlp, solve_event_ocp  # noqa: PLC0415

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


def solve_task(jobs: Sequence[Job], item: tuple[int, float]) -> dict[str, Any]:
    """One solve on a worker: ``item = (j, T)``, the OCP ``jobs[j]`` at cranking time ``T``;
    :func:`solve_points`' row. The worker builds each job's NLP once and keeps it."""
    from ..ocp import build_event_nlp  # noqa: PLC0415
    from ..study.execute import worker_context  # noqa: PLC0415

    j, T = item
    ocp, setup, tr = jobs[j]
    # the key names everything the build depends on (pickles of frozen dataclasses and
    # arrays: equal jobs give equal bytes)
    key = "ocp-nlp-" + hashlib.sha256(pickle.dumps((ocp, setup, tr))).hexdigest()
    nlp = worker_context(key, lambda: build_event_nlp(ocp, setup, tr))
    return solve_points(ocp, setup, tr, (T,), nlp=nlp)[0]
