"""The vehicle plant in an analysis problem: its modes, the paper's Table 3, the DOFs held."""

from __future__ import annotations

import json
import math

import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.kinds.analysis_records import AnalysisResult
from hevopt.models.vehicle import VEHICLE_DOFS
from hevopt.problem import problem_from_dict


def _solve(**plant):
    import hevopt

    data = {"kind": "analysis", "vehicle": "reference-vehicle.toml", "plant": "vehicle"}
    if plant:
        data["vehicle_plant"] = plant
    return hevopt.solve(problem_from_dict(data, base_dir=PROBLEMS))


@pytest.fixture(scope="module")
def free():
    return _solve()


def test_vehicle_block_lists_every_dof_and_ascending_labelled_modes(free):
    vm = free.vehicle
    assert free.plant == "vehicle"
    assert vm.dofs == VEHICLE_DOFS
    assert list(vm.modes_hz) == sorted(vm.modes_hz) and vm.modes_hz[0] > 0
    assert len(vm.mode_labels) == len(vm.modes_hz) == len(vm.free_dofs) - vm.rigid_modes
    assert set(vm.mode_labels) <= set(vm.free_dofs)
    # the car rolls freely and the gear set turns with torque-controlled motors
    assert vm.rigid_modes == 2
    for row in vm.mode_energy_share:
        assert math.isclose(sum(row), 1.0, rel_tol=1e-9)


def test_paper_table_3_side_by_side(free):
    rows = {m.label: m for m in free.vehicle.paper_hz}
    assert len(rows) == 13
    assert rows["R_YY"].paper_hz == 14.3 and rows["Rolling"].paper_hz == 1.2
    # the powertrain's six and the four wheels within 5 % (the body's three are out of reach
    # of a passenger car's inertias, see problems/vehicle-modes.toml)
    for label in ("X", "Y", "Z", "R_XX", "R_YY", "R_ZZ", "Front left wheel",
                  "Front right wheel", "Rear left wheel", "Rear right wheel"):
        assert abs(rows[label].error) <= 0.05, label
    assert free.vehicle.paper_max_abs_error == max(abs(m.error) for m in rows.values())


def test_a_wheel_alone_on_its_spring_and_tyre(vehicle):
    """Everything held but one wheel: sqrt((k_s + k_t) / m_u), from the vehicle file."""
    r = _solve(fixed=[d for d in VEHICLE_DOFS if d != "wheel_z_rl"])
    s = vehicle.plant.suspension
    i = 2  # rl in the file's corner order fl, fr, rl, rr
    k = s.spring_n_per_m[i] + s.tyre_n_per_m[i]
    expected = math.sqrt(k / s.unsprung_mass_kg[i]) / (2 * math.pi)
    assert r.vehicle.free_dofs == ("wheel_z_rl",)
    assert r.vehicle.modes_hz == pytest.approx((expected,), rel=1e-12)


def test_steady_responses_beside_tables_4_and_5(free):
    """By default the paper's 1000 and 1400 rpm: the engine's orders show where they must (the
    second order at twice the crank frequency) and the peaks are listed against the tables."""
    from hevopt.identify import TABLE4, TABLE5

    steady = {sr.speed_rpm: sr for sr in free.vehicle.steady}
    assert set(steady) == {1000.0, 1400.0}
    for rpm, table in ((1000.0, TABLE4), (1400.0, TABLE5)):
        peaks = {pk.label: pk for pk in steady[rpm].peaks}
        assert [pk.label for pk in steady[rpm].peaks] == [label for label, _ in table]
        assert peaks["Second order"].model_hz == pytest.approx(2 * rpm / 60, abs=0.5)
        for pk in peaks.values():
            assert pk.relative_error == pytest.approx(pk.model_hz / pk.paper_hz - 1)
    assert _solve(steady_rpm=[]).vehicle.steady == ()


def test_holding_dofs_removes_them(free):
    r = _solve(fixed=["body_pitch", "body_z", "body_roll"])
    vm = r.vehicle
    assert vm.fixed == ("body_pitch", "body_z", "body_roll")
    assert not {"body_pitch", "body_z", "body_roll"} & set(vm.free_dofs)
    assert len(vm.free_dofs) == len(free.vehicle.free_dofs) - 3
    assert "body_roll" not in vm.mode_labels


def test_result_reads_back(free):
    data = json.loads(json.dumps(free.to_json()))
    assert AnalysisResult.from_json(data) == free
    assert "identified" in data["vehicle"] and data["vehicle"]["identification"] is None


@pytest.mark.parametrize(("extra", "key", "allowed"), [
    ({"plant": "chassis"}, "plant", "'driveline', 'vehicle'"),
    ({"plant": "vehicle", "vehicle_plant": {"fixed": ["body_yaw"]}}, "vehicle_plant.fixed",
     "allowed items"),
    ({"plant": "vehicle", "vehicle_plant": {"fixed": ["body_z", "body_z"]}},
     "vehicle_plant.fixed", "at most once"),
    ({"vehicle_plant": {"fixed": []}}, "vehicle_plant", 'plant = "vehicle"'),
    ({"plant": "vehicle", "vehicle_plant": {"starts": 0}}, "vehicle_plant.starts", ">= 1"),
    ({"plant": "vehicle", "vehicle_plant": {"steady_rpm": [100.0]}}, "vehicle_plant.steady_rpm",
     "300-6000 rpm"),
])
def test_bad_plant_keys_are_rejected(extra, key, allowed):
    data = {"kind": "analysis", "vehicle": "reference-vehicle.toml", **extra}
    with pytest.raises(ProblemError) as e:
        problem_from_dict(data, base_dir=PROBLEMS)
    assert f"'{key}'" in str(e.value) and allowed in str(e.value)


def test_a_vehicle_without_the_plant_tables_is_rejected(vehicle):
    from dataclasses import replace

    bare = replace(vehicle, plant=None)
    with pytest.raises(ProblemError, match="no vehicle-plant tables"):
        problem_from_dict({"kind": "analysis", "plant": "vehicle"}, vehicle=bare)


def test_cli_writes_the_mode_shapes(tmp_path, capsys):
    p = tmp_path / "modes.toml"
    p.write_text('kind = "analysis"\nvehicle = "veh.toml"\nplant = "vehicle"\n')
    (tmp_path / "veh.toml").write_text((PROBLEMS / "reference-vehicle.toml").read_text())
    out = tmp_path / "out"
    assert main(["solve", str(p), "--out", str(out), "--quiet"]) == 0
    assert (out / "vehicle_modes.png").stat().st_size > 10_000
    data = json.loads((out / "result.json").read_text())
    assert data["vehicle"]["dofs"] == list(VEHICLE_DOFS)
