"""Events on sensors: the sensors key and the new perturbations of a compare problem, runs with
the sensors and the estimators in the loop, the observer targets, the result's round trip."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.errors import ProblemError
from hevopt.kinds.targets import Limits, observer_targets
from hevopt.problem import load_problem
from hevopt.sensors import IDEAL, SensorSet

VEHICLE = PROBLEMS / "reference-vehicle.toml"
SHORT = "[start]\nramp_time_s = 0.6\nduration_s = 0.8\n"


def _compare(tmp_path, body: str, strategies: str = '"compensation_feedback"',
             events: str = '"start"') -> object:
    p = tmp_path / "c.toml"
    p.write_text(f'kind = "compare"\nvehicle = "{VEHICLE}"\nevents = [{events}]\n'
                 f'strategies = [{strategies}]\n{body}\n'
                 '[strategy.compensation_feedback]\ngain_f = 275.0\n')
    return p


# --- parsing --------------------------------------------------------------------------------

def test_sensors_and_the_new_perturbations_parse(tmp_path):
    p = _compare(tmp_path, 'sensors = "default"\n[robustness]\n'
                 'engine_mismatch = [{ ivc_deg_abdc = 80.0 }, { friction_scale = 1.3, '
                 'compression_ratio = 12.0 }]\nresolver_offset_deg = [0.5]\n'
                 'dropped_edge = [20]\naccel_bias_m_s2 = [0.05]\n')
    spec = load_problem(p).spec
    assert spec.sensors == SensorSet()
    labels = [pt.label for pt in spec.perturbations]
    assert labels == ["engine:ivc_deg_abdc=80", "engine:compression_ratio=12,friction_scale=1.3",
                      "resolver+0.5deg", "edge20lost", "accel+0.05"]
    assert spec.perturbations[2].resolver_offset_rad == pytest.approx(math.radians(0.5))
    # absent: ideal, as every file before sensors were modelled
    assert load_problem(_compare(tmp_path, "")).spec.sensors is IDEAL


@pytest.mark.parametrize("body, key", [
    ('sensors = "exact"', "sensors"),
    ("[sensors]\nmg1_resolver = { bits = 40 }", "sensors.mg1_resolver.bits"),
    ("[robustness]\nengine_mismatch = [{ ivc = 80.0 }]", "robustness.engine_mismatch[0].ivc"),
    ("[robustness]\nengine_mismatch = [{ ivc_deg_abdc = 200.0 }]",
     "robustness.engine_mismatch[0].ivc_deg_abdc"),
    ("[robustness]\ndropped_edge = [58]", "robustness.dropped_edge"),
    ("[robustness]\nresolver_offset_deg = [90.0]", "robustness.resolver_offset_deg"),
])
def test_bad_input_names_the_key(tmp_path, body, key):
    with pytest.raises(ProblemError) as e:
        load_problem(_compare(tmp_path, body))
    assert e.value.key == key


def test_lmi_feedback_needs_an_lmi_problem(tmp_path):
    p = _compare(tmp_path, '[strategy.lmi_feedback]\nlmi = "' + str(PROBLEMS / "paper-gain-tuning.toml")
                 + '"\n', strategies='"lmi_feedback"')
    with pytest.raises(ProblemError) as e:
        load_problem(p)
    assert e.value.key == "strategy.lmi_feedback.lmi" and "LMI" in e.value.allowed


def test_lmi_feedback_options(tmp_path):
    lmi = str(PROBLEMS / "lmi-chain.toml")
    p = _compare(tmp_path, f'[strategy.lmi_feedback]\nlmi = "{lmi}"\ngain_f = 100.0\n',
                 strategies='"compensation_feedback", "lmi_feedback"')
    opts = load_problem(p).spec.strategy_options["lmi_feedback"]
    assert opts.feedback.gain_f == 100.0 and not opts.learn_ripple
    p = _compare(tmp_path, f'[strategy.lmi_feedback]\nlmi = "{lmi}"\nlearn_ripple = true\n',
                 strategies='"compensation_feedback", "lmi_feedback"')
    opts = load_problem(p).spec.strategy_options["lmi_feedback"]
    assert opts.feedback is None and opts.learn_ripple
    p = _compare(tmp_path, f'[strategy.lmi_feedback]\nlmi = "{lmi}"\ngain = 1.0\n',
                 strategies='"compensation_feedback", "lmi_feedback"')
    with pytest.raises(ProblemError) as e:
        load_problem(p)
    assert e.value.key == "strategy.lmi_feedback.gain"


# --- the targets ----------------------------------------------------------------------------

def _m(x: float) -> SimpleNamespace:
    return SimpleNamespace(peak_abs_accel=x)


def test_observer_targets_apply_the_rules():
    rob = {"compensation_feedback": {"nominal": _m(0.2), "k_b+20%": _m(0.3), "mass+15%": _m(0.5)},
           "compensation_observer": {"nominal": _m(0.09), "k_b+20%": _m(0.17),
                                     "mass+15%": _m(0.1)},
           "lmi_feedback": {"nominal": _m(0.02), "k_b+20%": _m(0.19), "mass+15%": _m(0.01)}}
    lim = Limits(nominal_max_m_s2=0.10, perturbed_max_m_s2=0.20, perturbed_ratio_max=0.6)
    t = observer_targets(lim, rob, {"lmi_feedback": {"mass+15%": "stalled"}})
    assert t["nominal"].met and t["nominal"].best_strategy == "lmi_feedback"
    assert t["nominal"].limit == 0.10
    # 0.6 x 0.3 = 0.18 is below 0.20: the best (0.17) meets it
    assert t["k_b+20%"].limit == pytest.approx(0.18) and t["k_b+20%"].met
    # a run that failed its goal does not count: the best is then 0.1 <= min(0.2, 0.3)
    assert t["mass+15%"].best_strategy == "compensation_observer" and t["mass+15%"].met
    assert observer_targets(lim, {"compensation_feedback": rob["compensation_feedback"]},
                            {}) == {}
    assert observer_targets(None, rob, {}) == {}  # the file sets no target: none is checked
    rob["compensation_observer"]["nominal"] = _m(0.11)
    rob["lmi_feedback"]["nominal"] = _m(0.12)
    assert not observer_targets(lim, rob, {})["nominal"].met


# --- runs -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short_start(vehicle):
    from hevopt.simulate import EventSpec, event_setup

    spec = EventSpec("start", ramp_time_s=0.6, duration_s=0.8)
    return event_setup(spec, vehicle, sensors=SensorSet())


def test_the_paper_law_on_sensors_differs_from_ideal_and_is_seeded(short_start):
    from hevopt.simulate import run_event
    from hevopt.strategies import Strategy

    cf = Strategy("compensation_feedback", compensation=True, feedback_gain=275.0)
    on_sensors = run_event(short_start, cf)
    again = run_event(short_start, cf)
    ideal = run_event(replace(short_start, sensors=IDEAL), cf)
    assert not on_sensors.failed
    assert np.array_equal(on_sensors.signals["a_x"], again.signals["a_x"])
    assert not np.allclose(on_sensors.signals["a_x"], ideal.signals["a_x"], atol=1e-4)
    # the tooth wheel reads the rest angle until the first edges, then follows the crank
    meas, true = on_sensors.signals["theta_e_meas"], on_sensors.signals["theta_e"]
    assert meas[0] == pytest.approx(true[0])
    assert np.max(np.abs(meas - true)) < 2 * math.radians(6.0)
    assert "theta_e_meas" not in ideal.signals


def test_observer_in_the_loop_estimates_what_no_sensor_measures(short_start):
    from hevopt.observer_strategies import observer_for
    from hevopt.simulate import PlantPerturbation, run_event
    from hevopt.strategies import Strategy

    cof = Strategy("cof", compensation=True, feedback_gain=275.0,
                   observer=observer_for(short_start))
    run = run_event(short_start, cof, PlantPerturbation("r", ripple_scale=1.2))
    assert not run.failed
    s = run.signals
    true = s["w_d"] - s["w_b"]
    sel = run.t_s >= 0
    err = np.sqrt(np.mean((s["w_rel_ctrl"] - true)[sel] ** 2))
    assert err < 0.3 * np.sqrt(np.mean(true[sel] ** 2))
    # the paper's law on the raw measurements (resolver speeds through the kinematics, the
    # ABS wheel speed for the body's) reads a noisier relative speed
    raw = run_event(short_start, replace(cof, observer=None), PlantPerturbation("r", 1.2))
    r = raw.signals
    assert err < np.sqrt(np.mean((r["w_rel_ctrl"] - (r["w_d"] - r["w_b"]))[sel] ** 2))
    # the learnt ripple is applied once the crank is synchronised, and not before
    assert np.all(s["dT_learnt"][:50] == 0.0) and np.any(s["dT_learnt"] != 0.0)


def test_a_dropped_edge_and_a_resolver_offset_reach_the_sensors(short_start):
    from hevopt.simulate import PlantPerturbation, run_event
    from hevopt.strategies import Strategy

    st = Strategy("compensation", compensation=True)
    base = run_event(short_start, st)
    edge = run_event(short_start, st, PlantPerturbation("e", dropped_edge=3))
    assert not np.array_equal(base.signals["theta_e_meas"], edge.signals["theta_e_meas"])
    ideal = replace(short_start, sensors=IDEAL)
    a = run_event(ideal, st).signals["a_x"]
    b = run_event(ideal, st, PlantPerturbation("e", dropped_edge=3)).signals["a_x"]
    assert np.array_equal(a, b)  # ideal measurements have no faults


@pytest.mark.slow
def test_compare_with_observer_strategies_round_trips(tmp_path):
    from hevopt.kinds.event import EventResult, solve, summary

    p = _compare(tmp_path, 'sensors = "default"\n' + SHORT
                 + "[robustness]\nripple_scale = [1.2]\n[strategy.compensation_observer_feedback]\n"
                 "gain_f = 275.0\n[targets.observer]\nnominal_max_m_s2 = 0.1\n"
                 "perturbed_max_m_s2 = 0.2\n",
                 strategies='"compensation_feedback", "compensation_observer_feedback"')
    r = solve(load_problem(p))
    data = r.to_json()
    assert set(data["targets_observer"]["start"]) == {"nominal", "ripple+20%"}
    assert set(data["realism"]["start"]) == {"compensation_feedback",
                                             "compensation_observer_feedback"}
    assert EventResult.from_json(data).to_json() == data
    assert "meets [targets.observer] on" in summary(r) and "cost of realism" in summary(r)


@pytest.mark.slow  # solves a (small) torque OCP
def test_ocp_observer_feedback_runs_the_plan_on_the_estimates():
    """``ocp_observer_feedback``: the plan and loops of ``ocp_feedback``, the loops reading the
    estimator; on the car's sensors it lands near ``ocp_feedback`` on the same sensors."""
    import hevopt
    from hevopt.problem import problem_from_dict

    ocp = {"gain_f": 275.1, "transcription": {"N": 100, "rk4_steps": 2, "jit": False}}
    data = {"kind": "compare", "vehicle": "reference-vehicle.toml", "events": ["start"],
            "sensors": "default",
            "strategies": ["ocp_feedback", "ocp_observer_feedback"],
            "strategy": {"ocp_feedback": ocp, "ocp_observer_feedback": ocp}}
    r = hevopt.solve(problem_from_dict(data, base_dir=PROBLEMS))
    by = r.runs["start"]
    assert not by["ocp_observer_feedback"].failed
    plain, observed = (r.events["start"][s].peak_abs_accel
                       for s in ("ocp_feedback", "ocp_observer_feedback"))
    assert observed == pytest.approx(plain, rel=0.25) and observed != plain
    st = r.strategies["ocp_observer_feedback"]
    assert st.feedforward is not None and "estimated" in st.description
