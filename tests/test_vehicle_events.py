"""Events on the vehicle plant from problem files: the path split in the results, the mount
perturbations, the DOFs an event cannot hold; and the minimal event file."""

from __future__ import annotations

import json

import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.kinds.event import EventResult
from hevopt.problem import problem_from_dict


def _problem(**extra):
    data = {"kind": "compare", "vehicle": "reference-vehicle.toml", "events": ["stop"],
            "strategies": ["uncontrolled", "compensation"], **extra}
    return problem_from_dict(data, base_dir=PROBLEMS)


@pytest.fixture(scope="module")
def vehicle_result():
    import hevopt

    return hevopt.solve(_problem(plant="vehicle",
                                 robustness={"mount_stiffness_scale": [1.2],
                                             "mount_loss_scale": [0.5],
                                             "damper_damping_scale": [2.0]}))


def test_vehicle_results_carry_the_paths_and_the_seat(vehicle_result):
    m = vehicle_result.events["stop"]["uncontrolled"]
    assert m.peak_abs_accel_driveline > 0 and m.peak_abs_accel_mounts > 0
    assert m.peak_path in ("driveline", "mounts")
    # the parts and a small rest (the wheels' pitch coupling) make up the body's peak
    assert abs(m.peak_share_driveline + m.peak_share_mounts - 1.0) < 0.1
    assert 0 <= m.peak_engine_rpm <= 1100
    assert m.seat_peak_abs_ax > 0 and m.peak_abs_az > 0
    rob = vehicle_result.robustness["stop"]["compensation"]
    assert set(rob) == {"nominal", "mounts+20%", "mount_loss-50%", "c_Dp+100%"}
    assert rob["mounts+20%"].peak_abs_accel != rob["nominal"].peak_abs_accel
    # the damper's damping is what the compensation's success hinges on: doubled, the
    # compensated stop shakes far less (the uncontrolled one only a little)
    assert rob["c_Dp+100%"].peak_abs_accel < 0.7 * rob["nominal"].peak_abs_accel
    unc = vehicle_result.robustness["stop"]["uncontrolled"]
    assert abs(unc["c_Dp+100%"].peak_abs_accel / unc["nominal"].peak_abs_accel - 1) < 0.15
    data = json.loads(json.dumps(vehicle_result.to_json()))
    assert EventResult.from_json(data) == vehicle_result
    assert data["problem"]["spec"]["plant"] == {"kind": "vehicle", "fixed": []}


def test_the_stop_crank_speed_fluctuates_most_near_400_rpm(vehicle_result):
    """The paper's Fig. 9: the stop's crank speed fluctuates most "around 400 rpm". Here the
    swing grows as the engine slows (each compression pulse acts on a slower crank, and the
    manifold refills) and is largest over the last firing interval completed above 100 rpm."""
    m = vehicle_result.events["stop"]["uncontrolled"]
    assert 300.0 <= m.speed_fluctuation_engine_rpm <= 500.0
    assert m.speed_fluctuation_rpm > 5.0
    # far below that speed the body's peak: the crank's last swings as it comes to rest
    assert m.peak_engine_rpm < m.speed_fluctuation_engine_rpm


def test_the_driveline_plant_reports_where_the_peak_is_but_no_paths():
    import hevopt

    r = hevopt.solve(_problem(strategies=["uncontrolled"]))
    m = r.events["stop"]["uncontrolled"]
    assert m.peak_engine_rpm is not None and m.peak_abs_accel_driveline is None
    assert "peak_abs_accel_mounts" not in r.to_json()["events"]["stop"]["uncontrolled"]


@pytest.mark.parametrize(("extra", "key", "allowed"), [
    ({"robustness": {"mount_stiffness_scale": [1.2]}}, "robustness.mount_stiffness_scale",
     'plant = "vehicle"'),
    ({"plant": "vehicle", "vehicle_plant": {"fixed": ["body_x"]}}, "vehicle_plant.fixed",
     "cannot be held"),
    ({"plant": "vehicle", "vehicle_plant": {"fixed": ["crank"]}}, "vehicle_plant.fixed",
     "cannot be held"),
    ({"plant": "vehicle", "vehicle_plant": {"identify": True}}, "vehicle_plant.identify",
     "unknown"),
    ({"plant": "vehicle", "robustness": {"mass_scale": [0.1]}}, "robustness.mass_scale",
     "comes off the body"),
])
def test_bad_vehicle_event_keys(extra, key, allowed):
    with pytest.raises(ProblemError) as e:
        _problem(**extra)
    assert f"'{key}'" in str(e.value) and allowed in str(e.value)


def test_holding_the_bodys_pitch_changes_the_stop(vehicle_result):
    import hevopt

    r = hevopt.solve(_problem(plant="vehicle", strategies=["uncontrolled"],
                              vehicle_plant={"fixed": ["body_pitch", "body_z", "body_roll"]}))
    held = r.events["stop"]["uncontrolled"]
    free = vehicle_result.events["stop"]["uncontrolled"]
    assert held.peak_abs_az < 1e-9  # no heave, no pitch: no vertical body acceleration
    assert held.peak_abs_accel != pytest.approx(free.peak_abs_accel, rel=1e-3)


def test_a_minimal_event_file_solves(tmp_path, capsys):
    """Four lines: the settings tables default to the catalogue's (EventSpec's defaults)."""
    (tmp_path / "veh.toml").write_text((PROBLEMS / "reference-vehicle.toml").read_text())
    p = tmp_path / "start.toml"
    p.write_text('kind = "event"\nevent = "start"\nstrategies = ["uncontrolled"]\n'
                 'vehicle = "veh.toml"\n')
    out = tmp_path / "out"
    assert main(["solve", str(p), "--out", str(out), "--no-figures", "--quiet"]) == 0
    spec = json.loads((out / "result.json").read_text())["problem"]["spec"]["events"]["start"]
    assert spec["ramp_time_s"] == 1.0 and spec["pre_time_s"] == 0.1
    assert spec["speed_m_s"] == pytest.approx(30 / 3.6)


def test_the_ocp_is_posed_on_the_driveline_plant_whatever_plant_evaluates_it(vehicle):
    """An OCP built on a vehicle-plant setup has the driveline plant's warm start (the
    compensation strategy simulated on the driveline plant), not the vehicle plant's states."""
    import numpy as np

    from hevopt.ocp import TorqueOCP, Transcription, build_event_nlp
    from hevopt.ocp.solve import _warm_start
    from hevopt.plant import PlantConfig
    from hevopt.simulate import EventSpec, event_setup

    ocp = TorqueOCP(event="start", crank_time_s=(1.0, 1.0))
    tr = Transcription(N=80, rk4_steps=2, jit=False)
    on = {kind: build_event_nlp(ocp, event_setup(EventSpec("start"), vehicle, PlantConfig(kind)),
                                tr) for kind in ("driveline", "vehicle")}
    assert not on["vehicle"].setup.plant_config.is_vehicle
    for a, b in zip(_warm_start(on["driveline"], 1.0), _warm_start(on["vehicle"], 1.0),
                    strict=True):
        assert np.array_equal(a, b)


def test_a_heavier_car_is_heavier_on_the_vehicle_plant_too(vehicle):
    """The mass perturbation adds its payload to the body of the vehicle plant (whose body
    mass, not the driveline plant's ``mass_kg``, is what moves)."""
    from hevopt.simulate import PlantPerturbation

    heavy = PlantPerturbation("mass+15%", mass_scale=1.15).plant_vehicle(vehicle)
    assert heavy.plant.body.mass_kg == pytest.approx(vehicle.plant.body.mass_kg
                                                     + 0.15 * vehicle.inertia.mass_kg)
    assert heavy.inertia.mass_kg == pytest.approx(1.15 * vehicle.inertia.mass_kg)
    import hevopt

    r = hevopt.solve(_problem(plant="vehicle", strategies=["uncontrolled"],
                              robustness={"mass_scale": [1.15]}))
    by = r.robustness["stop"]["uncontrolled"]
    assert by["mass+15%"].peak_abs_accel < by["nominal"].peak_abs_accel  # more mass, less shake
