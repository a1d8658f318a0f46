"""Typed results of the event, compare and torque-OCP kinds: the JSON form reads back into the
same records, the recorded catalogue results read back unchanged, statuses are hevopt's words
with the solver's beside them, bad data is refused naming where."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from record_strategies import assert_reads_back, records

import catalogue_baseline
import hevopt.kinds.event_records as er
import hevopt.kinds.ocp_records as orec
from conftest import PROBLEMS
from hevopt.kinds.event import EventResult
from hevopt.kinds.event import summary as event_summary
from hevopt.kinds.ocp import OCPResult
from hevopt.kinds.ocp import summary as ocp_summary
from hevopt.metrics import EventMetrics, Target
from hevopt.ocp import Resimulation
from hevopt.records import Status

KINDS = {"engine-start-event": EventResult, "paper-start-stop": EventResult,
         "crank-ocp": OCPResult, "stop-ocp": OCPResult}
"""The catalogue problems of these kinds, with their results' types."""


def _baseline(stem: str) -> dict[str, Any]:
    """The recorded result, its statuses as results have them now
    (:func:`catalogue_baseline.upgraded`)."""
    doc = catalogue_baseline.load(stem)
    assert doc is not None, stem
    return catalogue_baseline.upgraded(doc)


@pytest.fixture(scope="module")
def solved_event() -> EventResult:
    """A short real solve (three strategies, one event: a few seconds)."""
    from hevopt.api import solve

    r = solve(PROBLEMS / "engine-start-event.toml")
    assert isinstance(r, EventResult)
    return r


# ---------------------------------------------------------------------------------------------
# catalogue results

@pytest.mark.parametrize("stem", sorted(KINDS))
def test_recorded_results_read_back_unchanged(stem):
    """Every recorded result of these kinds (real solves) reads into its result type and
    writes back the same JSON, and the record read from that JSON is equal."""
    doc = _baseline(stem)
    cls = KINDS[stem]
    r = cls.from_json(doc)
    assert r.to_json() == doc
    assert cls.from_json(r.to_json()) == r
    assert cls.from_json(json.loads(json.dumps(r.to_json(), allow_nan=False))) == r
    assert catalogue_baseline.differences(catalogue_baseline.load(stem), r.to_json()) == []


def test_a_solved_event_reads_back_equal_and_keeps_its_series(solved_event):
    r = solved_event
    js = r.to_json()
    back = EventResult.from_json(json.loads(json.dumps(js, allow_nan=False)))
    assert back == r and back.to_json() == js
    assert catalogue_baseline.differences(_baseline("engine-start-event"), js) == []
    # the records are typed all the way down
    assert r.status is Status.SIMULATED and back.status is Status.SIMULATED
    run = r.runs["start"]["compensation"]
    assert isinstance(run, er.RunRecord) and run.status is Status.SIMULATED and not run.failed
    assert isinstance(r.events["start"]["compensation"], EventMetrics)
    assert isinstance(back.comparison["start"]["compensation"], er.ComparisonRow)
    assert isinstance(back.strategies["compensation"], er.StrategyRecord)
    assert back.goals["start"]["uncontrolled"]["nominal"] == er.GoalRecord(Status.SIMULATED, None)
    # the time series are attached, not written, and not compared
    assert run.signals["a_x"].shape == run.t_s.shape
    assert run.metrics == r.events["start"]["compensation"]
    assert "series" not in js["runs"]["start"]["compensation"]
    assert back.runs["start"]["compensation"].series is None and back.source is None
    with pytest.raises(ValueError, match="timeseries.npz"):
        back.runs["start"]["compensation"].signals  # noqa: B018
    # the summary needs only the JSON form
    assert event_summary(back) == event_summary(r)


def test_the_comparison_is_the_metrics_against_the_papers(solved_event):
    r = solved_event
    base = r.events["start"]["uncontrolled"].peak_abs_accel
    for name, row in r.comparison["start"].items():
        m = r.events["start"][name]
        assert row.peak_abs_accel == m.peak_abs_accel
        assert row.ratio_to_uncontrolled == pytest.approx(m.peak_abs_accel / base, rel=1e-15)
        assert row.paper == r.paper.of_event("start").get(name)


def test_the_ocp_summary_reads_the_json_form():
    """Solver word and phases in the summary come from the result's records (not from the
    solution's arrays, which a result read from JSON does not have)."""
    r = OCPResult.from_json(_baseline("crank-ocp"))
    text = ocp_summary(r)
    assert "OCP: Solve_Succeeded" in text
    assert f"{r.ocp.iterations} iterations in all: first solve" in text
    assert "Pareto sweep" in text and "meets [targets.ocp_feedback] on" in text


# ---------------------------------------------------------------------------------------------
# statuses

@pytest.mark.parametrize("stem", ["crank-ocp", "stop-ocp"])
def test_ocp_statuses_are_hevopts_words_with_the_solvers_beside(stem):
    old = catalogue_baseline.load(stem)
    r = OCPResult.from_json(_baseline(stem))
    assert r.status is Status.SOLVED
    def word(rec):  # the solver's word: solver_status where recorded so, else the old status
        return rec.get("solver_status", rec["status"])

    assert (r.ocp.status, r.ocp.solver_status) == (Status.SOLVED, word(old["ocp"]))
    for ph, was in zip(r.ocp.phases, old["ocp"]["phases"], strict=True):
        assert ph.solver_status == word(was) and ph.status is Status.SOLVED
        for q, qw in zip(ph.points or (), was.get("points", ()), strict=True):
            assert (q.status, q.solver_status) == (Status.SOLVED, word(qw))
    for row, was in zip(r.pareto, old["pareto"], strict=True):
        assert (row.status, row.solver_status) == (Status.SOLVED, word(was))
        assert row.solved and row.peak_abs_accel == was["peak_abs_accel"]


def test_the_baseline_rule_compares_the_solvers_word():
    """A torque-OCP baseline's solver words are compared: a changed ``solver_status`` or
    ``status`` is a difference (as an old baseline's ``status`` word is compared with today's
    ``solver_status``)."""
    base = catalogue_baseline.load("crank-ocp")
    good = _baseline("crank-ocp")
    assert catalogue_baseline.differences(base, good) == []
    bad = copy.deepcopy(good)
    bad["ocp"]["solver_status"] = "Maximum_Iterations_Exceeded"
    bad["pareto"][1]["status"] = "failed"
    bad["ocp"]["phases"][2]["points"][0]["solver_status"] = None
    found = catalogue_baseline.differences(base, bad)
    assert any(d.startswith("ocp.solver_status:") for d in found), found
    assert any(d.startswith("pareto[1].status:") for d in found), found
    assert any(d.startswith("ocp.phases[2].points[0].solver_status:") for d in found), found


def test_a_sweep_point_without_a_solution_is_no_solution():
    p = orec.PhaseRecord.of({
        "phase": "sweep", "iterations": 40, "status": "1 of 2 points solved", "wall_time_s": 2.0,
        "points": [{"crank_time_s": 0.3, "where": "here", "status": "no solution",
                    "solver_status": "Infeasible_Problem_Detected", "iterations": 30,
                    "wall_time_s": 1.5, "attempts": 2},
                   {"crank_time_s": 0.4, "where": "here", "status": "Solve_Succeeded",
                    "iterations": 10, "wall_time_s": 0.5, "attempts": 1}]})
    assert (p.status, p.solver_status) == (Status.NO_SOLUTION, "1 of 2 points solved")
    first, second = p.points
    assert (first.status, first.solver_status) == (Status.NO_SOLUTION,
                                                   "Infeasible_Problem_Detected")
    assert (second.status, second.solver_status) == (Status.SOLVED, "Solve_Succeeded")
    assert orec.solver_outcome("Infeasible_Problem_Detected") is Status.INFEASIBLE
    assert orec.solver_outcome("Maximum_Iterations_Exceeded") is Status.FAILED


# ---------------------------------------------------------------------------------------------
# bad data

@pytest.mark.parametrize(("stem", "where"), [
    ("engine-start-event", ("runs", "start", "uncontrolled")),
    ("crank-ocp", ("ocp", "phases", 0)),
    ("stop-ocp", ("pareto", 0)),
])
def test_from_json_rejects_an_unknown_key(stem, where):
    doc = _baseline(stem)
    node = doc
    for k in where:
        node = node[k]
    node["bogus_key"] = 1.0
    with pytest.raises(ValueError, match="bogus_key"):
        KINDS[stem].from_json(doc)


@pytest.mark.parametrize(("stem", "path", "value", "named"), [
    ("engine-start-event", ("events", "start", "compensation", "peak_abs_accel"), "big",
     "peak_abs_accel"),
    ("engine-start-event", ("goals", "start", "uncontrolled", "nominal", "status"), "fine",
     "status"),
    ("crank-ocp", ("ocp", "iterations"), "many", "iterations"),
    ("crank-ocp", ("ocp", "status"), "Solve_Succeeded", "status"),  # the solver's word
    ("stop-ocp", ("strategies", "ocp", "speed_loop"), 1, "speed_loop"),
])
def test_from_json_rejects_a_wrong_type(stem, path, value, named):
    doc = _baseline(stem)
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ValueError, match=named):
        KINDS[stem].from_json(doc)


def test_from_json_rejects_a_missing_key():
    doc = _baseline("paper-start-stop")
    del doc["comparison"]["stop"]["ocp"]["paper_ratio_to_uncontrolled"]
    with pytest.raises(ValueError, match="paper_ratio_to_uncontrolled"):
        EventResult.from_json(doc)


# ---------------------------------------------------------------------------------------------
# any record

RECORDS = sorted({getattr(m, n) for m in (er, orec) for n in m.__all__
                  if isinstance(getattr(m, n), type)}
                 | {EventMetrics, Target, Resimulation}, key=lambda c: c.__name__)


@pytest.mark.parametrize("cls", RECORDS, ids=lambda c: c.__name__)
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_any_record_reads_back_equal(cls, data):
    rec = data.draw(records(cls))
    assert_reads_back(cls, rec)


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_whole_results_read_back_equal(data):
    """Results of any shape, not only the catalogue's."""
    for cls in (EventResult, OCPResult):
        rec = data.draw(records(cls))
        assert_reads_back(cls, rec)
