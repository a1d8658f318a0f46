"""A torque OCP whose limits the steady operating point at the horizon's start already breaks
is exit 3 at once, naming the limit and the value, before any NLP is built or solved."""

from __future__ import annotations

import re
import shutil

import pytest

import hevopt.kinds.ocp
import hevopt.ocp
import hevopt.ocp.solve
from conftest import PROBLEMS
from hevopt.cli import main


def _no_nlp(*args, **kwargs):
    pytest.fail("an NLP was built although the limits were broken at t = 0")


@pytest.fixture
def no_nlp(monkeypatch):
    monkeypatch.setattr(hevopt.ocp.EventNLP, "__init__", _no_nlp)
    monkeypatch.setattr(hevopt.ocp, "build_event_nlp", _no_nlp)  # ocp_sweep's look-up
    monkeypatch.setattr(hevopt.ocp.solve, "build_event_nlp", _no_nlp)  # solve_event_ocp's
    monkeypatch.setattr(hevopt.kinds.ocp, "build_event_nlp", _no_nlp)
    monkeypatch.setenv("HEVOPT_WORKERS", "0")


def _crank_ocp(tmp_path, battery_w: float):
    """A copy of problems/crank-ocp.toml whose vehicle's battery limit is ``battery_w``."""
    for name in ("crank-ocp.toml", "paper-gain-tuning.toml"):
        shutil.copy(PROBLEMS / name, tmp_path / name)
    text = (PROBLEMS / "reference-vehicle.toml").read_text()
    new, n = re.subn(r"(?m)^power_limit_w = 30000\.0", f"power_limit_w = {battery_w!r}", text)
    assert n == 1
    (tmp_path / "reference-vehicle.toml").write_text(new)
    return tmp_path / "crank-ocp.toml"


def test_a_battery_below_the_cruise_draw_is_exit_3_before_any_solve(tmp_path, capsys, no_nlp):
    path = _crank_ocp(tmp_path, 500.0)
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hevopt: error: ")
    msg = err[0]
    assert "battery power limit" in msg and "0.50 kW" in msg and "power_limit_w" in msg
    # the value: the cruise's draw at t = 0 (about 1.6 kW on this vehicle)
    m = re.search(r"the motors draw ([0-9.]+) kW from the battery", msg)
    assert m is not None and 1.0 < float(m.group(1)) < 3.0, msg
    assert not out.exists()


def test_the_api_checks_the_limits_it_is_given_before_building(tmp_path, no_nlp):
    """``solve_event_ocp`` with a battery limit below the cruise's draw (a sweep over limits)
    says so without building an NLP; the vehicle's own limit passes the check."""
    from hevopt.errors import NoSolutionError
    from hevopt.ocp import OCPLimits, solve_event_ocp
    from hevopt.ocp.startcheck import start_limit_violations
    from hevopt.problem import load_problem
    from hevopt.simulate import event_setup

    problem = load_problem(_crank_ocp(tmp_path, 30000.0))
    spec = problem.spec
    setup = event_setup(spec.event, problem.vehicle)
    assert start_limit_violations(spec.ocp, setup) == []
    with pytest.raises(NoSolutionError) as exc:
        solve_event_ocp(spec.ocp, setup, spec.transcription,
                        limits=OCPLimits(battery_power_w=1000.0))
    msg = str(exc.value)
    assert "battery power limit" in msg and "1.00 kW (ocp.limits.battery_power_w)" in msg
    assert exc.value.solver_status is None  # no solver ran


@pytest.mark.slow  # the comparison tunes its feedback gain and simulates first
def test_a_strategy_cranking_past_its_events_ramp_names_the_file_and_table(tmp_path, capsys,
                                                                          no_nlp):
    """An ``[strategy.ocp]`` cranking time the event cannot have (scheduled ignition at the
    ramp's end) is exit 2 naming the problem file and the table, before any NLP is built."""
    for name in ("paper-start-stop.toml", "paper-gain-tuning.toml", "reference-vehicle.toml"):
        shutil.copy(PROBLEMS / name, tmp_path / name)
    prob = tmp_path / "paper-start-stop.toml"
    text, n = re.subn(r"(?m)^\[strategy\.ocp\].*$", "[strategy.ocp]\ncrank_time_s = 1.5",
                      prob.read_text())
    assert n == 1
    prob.write_text(text)
    assert main(["solve", str(prob), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(prob) in err[0] and "strategy.ocp.crank_time_s" in err[0], err[0]
    assert not (tmp_path / "out").exists()
