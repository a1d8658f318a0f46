"""gains.json: schema validation, tamper detection, lossless round trip through load_gains()."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import subprocess
import sys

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


# ---------------------------------------------------------------------------------------------
# hostile files: through the CLI as a user would, one line on stderr, exit 2, nothing exported

def _one_line_error(capsys, must: list[str]) -> None:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hevopt: error: ") and "Traceback" not in err
    for m in must:
        assert m in lines[0], (m, lines[0])


def _rejected_by_cli(p, tmp_path, capsys, must: list[str]) -> None:
    capsys.readouterr()
    assert main(["validate", str(p)]) == 2
    _one_line_error(capsys, [str(p), *must])
    out = tmp_path / "c-export"
    assert main(["export", "c", str(p), "--out", str(out)]) == 2
    _one_line_error(capsys, [str(p), *must])
    assert not out.exists()


BIG = "1" + "0" * 399  # an integer of 400 digits
TEXT_EDITS = [
    ('"sample_time_s": 0.001', '"sample_time_s": 1e400', ["discrete.sample_time_s", "1e400"]),
    ('"x0": [0.0]', '"x0": [-1e400]', ["discrete.state_space.x0[0]", "-1e400"]),
    ('"delay_samples": 1', f'"delay_samples": {BIG}', ["discrete.delay_samples", "10000"]),
    ('"x0": [0.0]', f'"x0": [{BIG}]', ["discrete.state_space.x0[0]", "10000"]),
    ('"x0": [0.0]', f'"x0": [{"9" * 5000}]', ["discrete.state_space.x0[0]", "9999"]),
    ('"i01": 3.0', '"i01": 3e13', ["actuation.i01", "3e13", "magnitude <= 1e+12"]),
    ('"i01": 3.0', '"i01": 3000000000000000', ["actuation.i01", "magnitude"]),
    ('"i01": 3.0', '"i01": Infinity', ["actuation.i01", "Infinity"]),
    ('"format": "hevopt-gains"', '"format": "hevopt-gains", "format": "hevopt-gains"',
     ["key 'format'", "at most once"]),
    ('"delay_samples": 1', '"delay_samples": 1, "delay_samples": 2',
     ["discrete.delay_samples", "at most once"]),
    ('"achieved": {', '"achieved": {"deep": ' + "[" * 5000 + "]" * 5000 + ", ",
     ["nested at most"]),
    ('"achieved": {', '"achieved": {"deep": ' + '{"a": ' * 100 + "1" + "}" * 100 + ", ",
     ["achieved.deep.a.a", "nested at most"]),
]


@pytest.mark.parametrize("old, new, must", TEXT_EDITS, ids=[m[0] for _, _, m in TEXT_EDITS])
def test_unusable_json_is_one_line_exit_2(files, tmp_path, capsys, old, new, must):
    text = json.dumps(json.loads(files["paper-gain-tuning"].read_text()))
    assert old in text
    p = tmp_path / "g.json"
    p.write_text(text.replace(old, new, 1))
    _rejected_by_cli(p, tmp_path, capsys, must)


def test_gains_reader_is_bounded(files, tmp_path, capsys):
    doc = json.loads(files["paper-gain-tuning"].read_text())
    doc["achieved"]["padding"] = "x" * 10_000_001  # valid, but over the input size limit
    p = tmp_path / "big.json"
    p.write_text(json.dumps(doc))
    _rejected_by_cli(p, tmp_path, capsys, ["at most 10000000 bytes"])
    _rejected_by_cli(tmp_path, tmp_path / "sub", capsys, ["regular file"])


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_gains_reader_does_not_block_on_a_fifo(tmp_path):
    fifo = tmp_path / "g.json"
    os.mkfifo(fifo)
    for cmd in (["validate", str(fifo)], ["export", "c", str(fifo), "--out", str(tmp_path / "c")]):
        res = subprocess.run([sys.executable, "-m", "hevopt.cli", *cmd], capture_output=True,
                             text=True, timeout=60)
        assert res.returncode == 2 and "regular file" in res.stderr, res.stderr
    assert not (tmp_path / "c").exists()


def _edited(doc: dict, edits: dict) -> dict:
    d = copy.deepcopy(doc)
    for path, value in edits.items():
        d = _tamper(d, path, value)
    return d


def _f(doc):
    return doc["controller"]["f"]


DOC_EDITS = [
    # to_motors = 0 passed as "split x ring_factor" with a ring factor ~ 0 = 1/eta for a huge eta
    ("ring-factor-zero", lambda d: {"actuation.eta": 1e12, "actuation.ring_factor": 0.0,
                                    "actuation.to_motors": [[0.0], [0.0]]},
     ["actuation"]),
    ("ring-factor-tiny", lambda d: {"actuation.eta": 1e12, "actuation.ring_factor": 1e-12,
                                    "actuation.to_motors": [[0.0], [0.0]]},
     ["actuation.to_motors[0][0]"]),
    ("motors-location-skips-split", lambda d: {"actuation.output_location": "motors",
                                               "actuation.to_motors": [[0.0], [0.0]]},
     ["actuation"]),
    # the delay removed from the transfer function, its DC gain kept
    ("tf-without-delay", lambda d: {"discrete.transfer_function.num": [-_f(d)]},
     ["discrete.transfer_function", "impulse response"]),
    ("tf-spread", lambda d: {"discrete.transfer_function.num": [0.0, -_f(d) / 2, -_f(d) / 2]},
     ["discrete.transfer_function"]),
    ("tf-pole-zero", lambda d: {"discrete.transfer_function.num": [0.0, -_f(d), 0.5 * _f(d)],
                                "discrete.transfer_function.den": [1.0, -0.5]},
     ["discrete.transfer_function"]),
    ("delay-2-with-one-state", lambda d: {"discrete.delay_samples": 2},
     ["discrete.delay_samples", "1 state"]),
    ("delay-0-with-one-state", lambda d: {"discrete.delay_samples": 0},
     ["discrete.delay_samples"]),
    # a slow filter with the right DC gain is not the delayed gain the design was checked with
    ("filter-with-dc-gain", lambda d: {"discrete.state_space.A": [[0.5]],
                                       "discrete.state_space.C": [[-_f(d) * 0.5]],
                                       "discrete.transfer_function": None},
     ["discrete.state_space", "impulse response"]),
    ("created-newline", lambda d: {"created_utc": d["created_utc"] + "\n"}, ["created_utc"]),
    ("digest-newline", lambda d: {"model.vehicle_digest": d["model"]["vehicle_digest"] + "\n"},
     ["model.vehicle_digest"]),
    ("name-newline", lambda d: {"controller.inputs.0.name": "w_rel\n"},
     ["controller.inputs[0].name"]),
]


@pytest.mark.parametrize("edit, must", [(e, m) for _, e, m in DOC_EDITS],
                         ids=[i for i, _, _ in DOC_EDITS])
def test_inconsistent_file_is_rejected(files, tmp_path, capsys, edit, must):
    doc = json.loads(files["paper-gain-tuning"].read_text())
    bad = _edited(doc, edit(doc))
    p = tmp_path / "g.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(ProblemError):
        check_document(bad, p)
    _rejected_by_cli(p, tmp_path, capsys, must)


def _hidden_unstable_mode(doc: dict) -> dict:
    """lmi-chain's delay line with an unstable mode K cannot see: same gain, same delay."""
    K = np.array(doc["controller"]["gain"])
    v = np.linalg.svd(K)[2][-1]  # K v = 0
    A = 2.0 * np.outer(v, v)     # eigenvalue 2, K A = 0: the impulse response is unchanged
    return _tamper(doc, "discrete.state_space.A", A.tolist())


def test_unstable_controller_needs_a_declaration(files, tmp_path, capsys):
    doc = _hidden_unstable_mode(json.loads(files["lmi-chain"].read_text()))
    p = tmp_path / "g.json"
    p.write_text(json.dumps(doc))
    _rejected_by_cli(p, tmp_path, capsys, ["discrete.state_space.A", "unstable_ok"])
    doc["discrete"]["unstable_ok"] = True
    p.write_text(json.dumps(doc))
    assert main(["validate", str(p)]) == 0
    g = load_gains(p)
    assert g.discrete.unstable_ok is True and g.to_dict() == doc
    assert main(["export", "c", str(p), "--out", str(tmp_path / "c")]) == 0
    assert "WARNING: the file declares an unstable controller" in \
        (tmp_path / "c" / "hevopt_ctrl.h").read_text()
    doc["discrete"]["unstable_ok"] = "yes"
    p.write_text(json.dumps(doc))
    assert main(["validate", str(p)]) == 2


def test_files_without_the_new_key_round_trip(files):
    g = load_gains(files["paper-gain-tuning"])
    assert g.discrete.unstable_ok is None
    assert "unstable_ok" not in g.to_dict()["discrete"]
