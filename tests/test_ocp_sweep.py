"""Solves beside the main one: where they run (hevopt.kinds.ocp_sweep) and the executor layer's
background job that runs them (hevopt.study.execute.Background). The OCP rows themselves are
compared in tests/test_ocp.py (slow tier)."""

from __future__ import annotations

import logging
import os
import time

import pytest

from hevopt.kinds.ocp_sweep import sweep_workers
from hevopt.study.execute import Background


def test_no_second_process_within_a_dask_task(monkeypatch):
    """A study's sample runs in a Dask task: its sweep stays in that process (the study's
    workers use the cores, and a worker's process may not start a cluster)."""
    from distributed import Client, LocalCluster

    monkeypatch.setenv("HEVOPT_WORKERS", "1")
    assert sweep_workers() == 1
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster, set_as_default=False) as client:
        assert client.submit(sweep_workers, pure=False).result() == 0
    monkeypatch.setenv("HEVOPT_WORKERS", "0")
    assert sweep_workers() == 0


def _item(context, item):
    if item == "die":  # after a while: the earlier item's result has reached the caller
        time.sleep(2)
        os._exit(4)
    if item == "sleep":
        time.sleep(60)
    return (context, item, os.getpid())


@pytest.mark.slow
def test_a_background_job_gives_its_items_and_misses_a_dead_workers(tmp_path):
    """Every item's result, computed in a worker process and in the given order; the items of
    a worker that died are missing (not run again) and the error says why; a job stopped
    early has its worker killed at once."""
    job = Background(_item, "ctx", [(0, 1), (1, 2), (2, 3)])
    done = job.results()
    job.stop()
    assert job.error is None
    assert {i: v[:2] for i, v in done.items()} == {0: ("ctx", 1), 1: ("ctx", 2), 2: ("ctx", 3)}
    assert len({v[2] for v in done.values()} | {os.getpid()}) == 2  # one other process

    job = Background(_item, "ctx", [(0, 1), (1, "die"), (2, 3)])
    done = job.results()
    job.stop()
    assert set(done) == {0} and "KilledWorker" in job.error

    job = Background(_item, "ctx", [(0, "sleep")])
    while job._live is None or not job._live.pids:  # the worker is up
        time.sleep(0.05)
    pid = job._live.pids[0]
    t0 = time.monotonic()
    job.stop()
    assert time.monotonic() - t0 < 30  # not the minute of the sleeping item
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
