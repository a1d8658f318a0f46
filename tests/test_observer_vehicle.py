"""The sensors and the estimators on the vehicle plant: the sensors read its own signals (the
motors' and the crank's angles relative to the housing, the wheel's spin, the body's
acceleration), the estimator keeps the torsional chain as its model, and the compare kind no
longer refuses non-ideal sensors there."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.plant import DRIVELINE, PLANT_STATES, PlantConfig
from hevopt.problem import load_problem
from hevopt.sensors import IDEAL, SensorSet

VEHICLE = PROBLEMS / "reference-vehicle.toml"
VEHICLE_PLANT = PlantConfig("vehicle")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope="module")
def short_starts(vehicle):
    from hevopt.simulate import EventSpec, event_setup

    spec = EventSpec("start", ramp_time_s=0.6, duration_s=0.8)
    return {cfg.kind: event_setup(spec, vehicle, cfg, sensors=SensorSet())
            for cfg in (DRIVELINE, VEHICLE_PLANT)}


def test_a_compare_on_the_vehicle_plant_takes_the_sensors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(f'kind = "compare"\nvehicle = "{VEHICLE}"\nplant = "vehicle"\n'
                 'events = ["start"]\nstrategies = ["compensation", "compensation_observer"]\n'
                 'sensors = "default"\n')
    spec = load_problem(p).spec
    assert spec.plant.is_vehicle and spec.sensors == SensorSet()


def test_event_setup_on_the_vehicle_plant_takes_the_sensors(vehicle):
    from hevopt.simulate import EventSpec, event_setup

    s = event_setup(EventSpec("stop"), vehicle, VEHICLE_PLANT, SensorSet())
    assert s.sensors == SensorSet() and s.to_dict()["sensors"]["kind"] == "sensors"


@pytest.mark.parametrize("plant", ["driveline", "vehicle"])
def test_the_observer_strategies_run_on_sensors_and_the_estimate_tracks(short_starts, plant):
    """On each plant, with the default sensors: the observer-based strategies reach the goal,
    the carrier speed the controller uses (the estimate) follows the plant's within a small
    error, and the estimated relative speed is closer to the truth than the one the raw
    measurements give (resolvers through the kinematics, the ABS wheel speed)."""
    from hevopt.observer_strategies import observer_for
    from hevopt.simulate import run_event
    from hevopt.strategies import Strategy

    setup = short_starts[plant]
    obs = observer_for(setup)
    cof = Strategy("cof", compensation=True, feedback_gain=275.0, observer=obs)
    co = Strategy("co", compensation=True, observer=obs)
    cf = replace(cof, name="cf", observer=None)
    runs = {st.name: run_event(setup, st) for st in (cof, co, cf)}
    assert not any(r.failed for r in runs.values())
    s = runs["cof"].signals
    sel = runs["cof"].t_s >= 0
    # the carrier: about 0.05 rad/s rms against a ramp to 105 rad/s
    assert _rms((s["w_pc_ctrl"] - s["w_pc"])[sel]) < 0.1
    true = s["w_d"] - s["w_b"]
    err = _rms((s["w_rel_ctrl"] - true)[sel])
    assert err < 0.3 * _rms(true[sel])
    r = runs["cf"].signals
    assert err < _rms((r["w_rel_ctrl"] - (r["w_d"] - r["w_b"]))[sel])
    # the sensors ran: the tooth wheel's angle is not the crank's
    assert not np.array_equal(s["theta_e_meas"], s["theta_e"])
    assert np.max(np.abs(s["theta_e_meas"] - s["theta_e"])) < 2 * np.radians(6.0)


def test_the_chain_map_holds_the_vehicles_static_twists(vehicle):
    """The chain's states of the vehicle plant's steady initial state: the damper carries the
    engine's torque, the half-shafts and the tyres the road load, the housing's pitch
    included in the half-shafts' twist."""
    from hevopt.observed import chain_state_map
    from hevopt.simulate import NOMINAL, EventSpec, _sim_inputs, event_setup
    from hevopt.strategies import Strategy

    setup = event_setup(EventSpec("stop"), vehicle, VEHICLE_PLANT)
    (z0, *_), model = _sim_inputs(setup, Strategy("u"), NOMINAL)
    nx = len(VEHICLE_PLANT.states())
    T = chain_state_map(VEHICLE_PLANT, vehicle)
    assert T.shape == (len(PLANT_STATES) + 1, nx)
    xc = T @ z0[:nx]
    X = dict(zip(PLANT_STATES, xc[:-1], strict=True))
    c = vehicle.compliance
    assert X["phi_Ds"] * c.k_Ds == pytest.approx(setup.T_road_nm, rel=1e-6)
    assert X["phi_Ti"] * c.k_Ti == pytest.approx(setup.T_road_nm, rel=1e-6)
    names = VEHICLE_PLANT.states()
    q = dict(zip(names, z0[:nx], strict=True))
    assert X["phi_Dp"] == q["q_crank"] - q["q_carrier"] != 0.0
    assert X["theta_e"] == q["q_crank"]
    assert X["w_e"] == pytest.approx(vehicle.engine.idle_speed_rad_s)
    assert X["w_b"] == pytest.approx(setup.x0[PLANT_STATES.index("w_b")])
    assert xc[-1] == pytest.approx(X["w_w"])  # the ABS speed: no pitch rate at rest


def test_the_full_state_reference_reads_the_vehicles_exact_chain_states(short_starts):
    """``full_state`` (the LMI check's reference) on the vehicle plant: the controller's
    speeds are the plant's own, mapped to the chain's states."""
    from hevopt.estimation.loops import relative_speed_gain
    from hevopt.observer_strategies import observer_for
    from hevopt.simulate import run_event
    from hevopt.strategies import Strategy

    ideal = replace(short_starts["vehicle"], sensors=IDEAL)
    K = relative_speed_gain(ideal.vehicle, 100.0)
    st = Strategy("k", compensation=True,
                  observer=observer_for(ideal, ripple=False, state_gain=K, full_state=True))
    run = run_event(ideal, st)
    s = run.signals
    assert not run.failed
    np.testing.assert_allclose(s["w_pc_ctrl"], s["w_pc"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(s["w_rel_ctrl"], s["w_d"] - s["w_b"], rtol=0, atol=1e-9)


@pytest.mark.slow
def test_compare_on_the_vehicle_plant_with_sensors_round_trips(tmp_path):
    from hevopt.kinds.event import EventResult, solve, summary

    p = tmp_path / "c.toml"
    p.write_text(f'kind = "compare"\nvehicle = "{VEHICLE}"\nplant = "vehicle"\n'
                 'events = ["start"]\nsensors = "default"\n'
                 'strategies = ["compensation_feedback", "compensation_observer_feedback"]\n'
                 "[start]\nramp_time_s = 0.6\nduration_s = 0.8\n"
                 "[robustness]\nmount_stiffness_scale = [1.2]\n"
                 "[strategy.compensation_feedback]\ngain_f = 275.0\n"
                 "[strategy.compensation_observer_feedback]\ngain_f = 275.0\n")
    r = solve(load_problem(p))
    data = r.to_json()
    assert set(data["realism"]["start"]) == {"compensation_feedback",
                                             "compensation_observer_feedback"}
    real = r.realism["start"]["compensation_observer_feedback"]
    assert real.ideal != real.sensors
    assert EventResult.from_json(data).to_json() == data
    assert "cost of realism" in summary(r)


@pytest.mark.slow  # solves a (small) torque OCP
def test_the_ocp_strategies_run_on_the_vehicle_plant_with_sensors():
    import hevopt
    from hevopt.problem import problem_from_dict

    tr = {"N": 100, "rk4_steps": 2, "jit": False}
    ocp = {"gain_f": 275.1, "transcription": tr}
    data = {"kind": "compare", "vehicle": "reference-vehicle.toml", "events": ["start"],
            "plant": "vehicle", "sensors": "default",
            "strategies": ["ocp", "ocp_feedback", "ocp_observer_feedback"],
            "strategy": {"ocp": {"transcription": tr}, "ocp_feedback": ocp,
                         "ocp_observer_feedback": ocp}}
    r = hevopt.solve(problem_from_dict(data, base_dir=PROBLEMS))
    assert not any(run.failed for run in r.runs["start"].values())
    real = r.realism["start"]["ocp_observer_feedback"]
    assert real.sensors != real.ideal
