"""Events that miss their goal say so (issue item 9); the battery limit binds (item 10)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.metrics import IDLE_BAND, STOP_REST, event_goal
from hevopt.problem import load_problem
from hevopt.simulate import event_setup, run_event
from hevopt.strategies import FeedforwardTable, Strategy, StrategyKind, register_strategy

EVENT_TOML = (PROBLEMS / "engine-start-event.toml").read_text()
VEHICLE_TOML = (PROBLEMS / "reference-vehicle.toml").read_text()


def _write(tmp_path, text, vehicle=VEHICLE_TOML):
    (tmp_path / "reference-vehicle.toml").write_text(vehicle)
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def start():
    pr = load_problem(PROBLEMS / "engine-start-event.toml")
    return event_setup(pr.spec.events["start"], pr.vehicle)


# ---------------------------------------------------------------------------------------------
# the one goal rule

def test_goal_rule_on_known_speeds():
    t = np.arange(-0.1, 1.5, 1e-3)
    idle = 100.0
    ramp = 1.0
    held = np.clip(t / ramp, 0, 1) * idle
    assert event_goal(t, held, event="start", idle_speed_rad_s=idle, ramp_time_s=ramp).reached
    over = held * np.where(t > 1.2, 1.25, 1.0)  # above the band at the end
    g = event_goal(t, over, event="start", idle_speed_rad_s=idle, ramp_time_s=ramp)
    assert not g.reached and "idle" in g.reason and "1194 rpm on average" in g.reason
    pulsing = held * (1 + 0.05 * np.sin(2 * math.pi * 25 * t))  # firing pulses at idle
    assert event_goal(t, pulsing, event="start", idle_speed_rad_s=idle,
                      ramp_time_s=ramp).reached
    stalls = np.where((t > 1.45) & (t < 1.46), 0.0, held)
    assert not event_goal(t, stalls, event="start", idle_speed_rad_s=idle,
                          ramp_time_s=ramp).reached
    stalled = np.minimum(held, 0.5 * idle)
    assert not event_goal(t, stalled, event="start", idle_speed_rad_s=idle,
                          ramp_time_s=ramp).reached
    low = held * IDLE_BAND[0] * 0.999
    assert not event_goal(t, low, event="start", idle_speed_rad_s=idle, ramp_time_s=ramp).reached
    down = np.clip(1 - t / 0.8, 0, 1) * idle
    assert event_goal(t, down, event="stop", idle_speed_rad_s=idle, ramp_time_s=0.8).reached
    creeping = down + STOP_REST * idle * 1.01
    g = event_goal(t, creeping, event="stop", idle_speed_rad_s=idle, ramp_time_s=0.8)
    assert not g.reached and "rest" in g.reason
    # a window that ends with the ramp judges the last sample
    short = t <= ramp
    assert event_goal(t[short], held[short], event="start", idle_speed_rad_s=idle,
                      ramp_time_s=ramp).reached


# ---------------------------------------------------------------------------------------------
# failures in the kinds

def test_start_at_400_kmh_fails_and_exits_3(tmp_path, capsys):
    """At 400 km/h MG2 is beyond its speed limit: no torque, the engine never starts."""
    text = EVENT_TOML.replace("speed_kmh = 30.0", "speed_kmh = 400.0")
    assert text != EVENT_TOML
    status = main(["solve", str(_write(tmp_path, text)), "--out", str(tmp_path / "o"),
                   "--quiet"])
    err = capsys.readouterr().err
    assert status == 3
    assert "no strategy reaches the start event's goal" in err
    for name in ("uncontrolled", "compensation", "compensation_feedback"):
        assert f"{name}: the engine did not reach and hold idle" in err
    assert "motor limits bound 100%" in err
    assert not (tmp_path / "o").exists()


def _never_cranks(opts, setup):
    zero = np.zeros(2)
    table = FeedforwardTable(t_s=np.array([0.0, 1.0]), T_mg1_nm=zero, T_mg2_nm=zero,
                             source="no torque")
    return Strategy("never_cranks", feedforward=table, speed_loop=False)


def _no_opts(t, ctx):
    if t is not None:
        t.done()


def test_a_failed_strategy_is_reported_not_hidden(tmp_path, capsys):
    """One strategy misses the goal (on the nominal and a perturbed plant), one reaches it:
    exit 0, the failures in result.json and in the summary."""
    register_strategy(StrategyKind("never_cranks", _no_opts, _never_cranks))
    text = (EVENT_TOML.replace('kind = "event"', 'kind = "compare"')
            .replace('event = "start"', 'events = ["start"]')
            .replace('strategies = ["uncontrolled", "compensation", "compensation_feedback"]',
                     'strategies = ["uncontrolled", "never_cranks"]')
            .replace("[strategy.compensation_feedback]\ngain_f = 150.0", "")
            .replace("[paper]", "[robustness]\nmass_scale = [1.15]\n\n[paper]"))
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("gain_f")
                     and not ln.startswith("[strategy.compensation_feedback]"))
    out = tmp_path / "o"
    assert main(["solve", str(_write(tmp_path, text)), "--out", str(out),
                 "--no-figures"]) == 0
    printed = capsys.readouterr().out
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "simulated" and r["failed_runs"] == 2
    goals = r["goals"]["start"]
    for label in ("nominal", "mass+15%"):
        assert goals["uncontrolled"][label] == {"status": "simulated", "reason": None}
        assert goals["never_cranks"][label]["status"] == "failed"
        assert "did not reach and hold idle" in goals["never_cranks"][label]["reason"]
    assert r["runs"]["start"]["never_cranks"]["status"] == "failed"
    assert r["runs"]["start"]["uncontrolled"]["failure"] is None
    assert "FAILED start never_cranks (nominal)" in printed
    assert "FAILED start never_cranks (mass+15%)" in printed
    assert "; 2 failed their goal)" in printed


# ---------------------------------------------------------------------------------------------
# the battery limit

def _electrical(T, w, eff):
    p = T * w
    return np.where(p > 0, p / eff, p * eff)


def test_battery_limit_holds_on_the_command(start):
    """4 kW against the compensation's 7.1 kW peak: the command's electrical power at the
    measured speeds never exceeds it; the battery's peak (actual torques, after the motors'
    lag) only by the lag; the binding share is reported; the engine still starts."""
    v = start.vehicle
    limit = 4000.0
    s8 = replace(start, vehicle=replace(v, battery=replace(v.battery, power_limit_w=limit)))
    run = run_event(s8, Strategy("compensation", compensation=True))
    free = run_event(start, Strategy("compensation", compensation=True))
    sig = run.signals
    eff = (v.mg1.efficiency, v.mg2.efficiency)
    p_cmd = (_electrical(sig["T1_cmd"], sig["w_mg1"], eff[0])
             + _electrical(sig["T2_cmd"], sig["w_mg2"], eff[1]))
    assert np.max(np.abs(p_cmd)) <= limit * (1 + 1e-9)
    assert free.metrics.battery_peak_power_w > 1.5 * limit
    assert run.metrics.battery_peak_power_w <= 1.1 * limit
    assert 0 < run.metrics.battery_limited_fraction < 1
    assert free.metrics.battery_limited_fraction == 0.0
    assert run.status == "simulated", run.failure


def test_a_500_w_battery_cannot_start_the_engine(tmp_path, capsys):
    """power_limit_w = 500: below the 30 km/h cruise's own power; the start fails, exit 3,
    and the reason says the battery bound."""
    vehicle = VEHICLE_TOML.replace("power_limit_w = 30000.0", "power_limit_w = 500.0")
    assert vehicle != VEHICLE_TOML
    status = main(["solve", str(_write(tmp_path, EVENT_TOML, vehicle)), "--out",
                   str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 3 and "no strategy reaches the start event's goal" in err
    m = [float(x) for x in __import__("re").findall(r"the battery's (\d+)%", err)]
    assert len(m) == 3 and min(m) >= 50


def test_default_battery_limit_does_not_bind(start):
    for st in (Strategy("uncontrolled"), Strategy("compensation_feedback", compensation=True,
                                                  feedback_gain=150.0)):
        m = run_event(start, st).metrics
        assert m.battery_limited_fraction == 0.0
        assert m.battery_peak_power_w < start.vehicle.battery.power_limit_w
        assert math.isfinite(m.battery_peak_power_w)
