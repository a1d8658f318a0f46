"""gains.json: schema validation, tamper detection, lossless round trip through load_gains()."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

import hevopt
from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.gains import (
    SCHEMA_VERSION,
    Gains,
    check_document,
    load_gains,
    schema,
    validate_file,
    write_gains,
)
from hevopt.models.driveline import chain_matrices, chain_param_vector
from hevopt.params import load_vehicle


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    out = {}
    for name in ("paper-gain-tuning", "lmi-chain"):
        d = tmp_path_factory.mktemp(name)
        assert main(["solve", str(PROBLEMS / f"{name}.toml"), "--out", str(d), "--quiet",
                     "--no-figures"]) == 0
        out[name] = d / "gains.json"
    return out


def test_schema_is_shipped_and_versioned():
    s = schema()
    assert s["properties"]["schema_version"]["const"] == SCHEMA_VERSION
    assert SCHEMA_VERSION in s["$id"]


@pytest.mark.parametrize("name", ["paper-gain-tuning", "lmi-chain"])
def test_written_files_validate(files, name):
    doc = validate_file(files[name])
    assert doc["schema_version"] == SCHEMA_VERSION
    assert main(["validate", str(files[name])]) == 0


@pytest.mark.parametrize("name", ["paper-gain-tuning", "lmi-chain"])
def test_lossless_round_trip(files, name, tmp_path):
    p = files[name]
    g = load_gains(p)
    assert isinstance(g, Gains)
    assert g.to_dict() == json.loads(p.read_text())
    again = write_gains(tmp_path / "again.json", g)
    assert again.read_bytes() == p.read_bytes()
    assert load_gains(again) == g


def test_gains_are_frozen(files):
    g = load_gains(files["paper-gain-tuning"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.controller.f = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        g.achieved["requirements_met"] = False  # type: ignore[index]
    assert hevopt.load_gains is load_gains


def test_content_of_the_scalar_controller(files):
    g = load_gains(files["paper-gain-tuning"])
    c, d, a = g.controller, g.discrete, g.actuation
    assert c.type == "relative-speed-feedback"
    assert [s.name for s in c.inputs] == ["w_rel"] and c.inputs[0].units == "rad/s"
    assert c.gain == ((-c.f,),) and c.f > 0
    assert d.sample_time_s == 1e-3 and d.delay_samples == 1
    # running the difference equation on a step of w_rel gives -f one sample late
    A, B, C, D = (np.array(m, dtype=float) for m in (d.state_space.A, d.state_space.B,
                                                        d.state_space.C, d.state_space.D))
    x, u = np.array(d.state_space.x0), []
    for _ in range(3):
        u.append(float((C @ x + D @ [1.0])[0]))
        x = A @ x + B @ [1.0]
    assert u == [0.0, -c.f, -c.f]
    assert d.transfer_function is not None and d.transfer_function.num == (0.0, -c.f)
    # differential torque -> ring torque (Eq. 36) -> motors as a pure ring torque
    v = load_vehicle(PROBLEMS / "reference-vehicle.toml")
    assert a.ring_factor == pytest.approx(1 / v.gear_set.eta)
    F = chain_matrices(chain_param_vector(v)).F
    q = F[:, :2] @ np.array(a.to_motors)[:, 0]
    assert abs(q[1]) < 1e-12  # nothing on the carrier
    assert q[2] == pytest.approx(1 / v.gear_set.eta, rel=1e-12)  # T_r = T / eta on the ring
    assert g.model.vehicle_digest == v.digest()


def test_state_feedback_file(files):
    g = load_gains(files["lmi-chain"])
    assert g.controller.type == "state-feedback" and g.controller.f is None
    assert [s.name for s in g.controller.outputs] == ["T_MG1", "T_MG2"]
    assert g.actuation.output_location == "motors"
    assert np.array(g.controller.gain).shape == (2, 6)
    assert g.discrete.transfer_function is None
    assert g.model.name == "torsional-chain"


def _tamper(doc: dict, path: str, value: object) -> dict:
    d = copy.deepcopy(doc)
    keys = path.split(".")
    tgt = d
    for k in keys[:-1]:
        tgt = tgt[int(k)] if isinstance(tgt, list) else tgt[k]
    last = keys[-1]
    if value is _DELETE:
        del tgt[last]
    elif isinstance(tgt, list):
        tgt[int(last)] = value
    else:
        tgt[last] = value
    return d


_DELETE = object()

TAMPERS = [
    ("schema_version", "2.0"),
    ("format", "other"),
    ("created_utc", "yesterday"),
    ("controller.gain", [[-1.0]]),                     # no longer the discrete DC gain / -f
    ("controller.f", 10.0),
    ("controller.type", "pid"),
    ("controller.inputs.0.name", "w rel"),            # not an identifier
    ("controller.inputs.0.units", _DELETE),
    ("discrete.sample_time_s", 0.0),
    ("discrete.delay_samples", -1),
    ("discrete.state_space.C", [[-1.0]]),
    ("discrete.state_space.B", [[1.0, 0.0]]),          # wrong shape
    ("discrete.transfer_function.den", [2.0]),
    ("actuation.to_motors", [[0.5], [0.5]]),
    ("actuation.ring_factor", 1.0),
    ("actuation.ripple_compensation.k1", 0.75),        # the paper's misprinted i01/(i01 - i02)
    ("model.parameters.k_b", 9000.0),                  # digest no longer matches
    ("model.vehicle_digest", "abc"),
    ("requirements.regions", [{"type": "ellipse"}]),
    ("achieved.requirements_met", "yes"),
    ("unexpected", 1),
]


@pytest.mark.parametrize("path,value", TAMPERS, ids=[t[0] for t in TAMPERS])
def test_schema_rejects_tampered_file(files, tmp_path, path, value):
    doc = json.loads(files["paper-gain-tuning"].read_text())
    check_document(doc)  # the original is fine
    bad = _tamper(doc, path, value)
    p = tmp_path / "tampered.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(ProblemError) as exc:
        validate_file(p)
    assert str(p) in str(exc.value)
    assert main(["validate", str(p)]) == 2
    with pytest.raises(ProblemError):
        load_gains(p)


def test_invalid_json_and_nan_are_rejected(tmp_path):
    p = tmp_path / "g.json"
    p.write_text("{not json")
    with pytest.raises(ProblemError, match="valid JSON"):
        validate_file(p)
    p.write_text('{"schema_version": "1.0", "x": NaN}')
    with pytest.raises(ProblemError, match="finite"):
        validate_file(p)


def test_writer_refuses_invalid_data(files, tmp_path):
    doc = json.loads(files["paper-gain-tuning"].read_text())
    bad = _tamper(doc, "controller.f", -3.0)
    with pytest.raises(ProblemError):
        write_gains(tmp_path / "x.json", bad)
    assert not (tmp_path / "x.json").exists()
