"""Bad input: a one-line error naming file, key, value and what is allowed; exit 2; no output."""

from __future__ import annotations

import re
import shutil
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import PROBLEMS
from hevopt.cli import main

VEHICLE = (PROBLEMS / "reference-vehicle.toml").read_text()


def _run(tmp: Path, problem_text: str, vehicle_text: str | None = VEHICLE, capsys=None):
    tmp.mkdir(parents=True, exist_ok=True)
    if vehicle_text is not None:
        (tmp / "reference-vehicle.toml").write_text(vehicle_text)
    prob = tmp / "p.toml"
    prob.write_text(problem_text)
    out = tmp / "out"
    status = main(["solve", str(prob), "--out", str(out), "--quiet", "--no-figures"])  # errors, not figures
    return status, out


def _one_line_error(err: str, must: list[str]) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hevopt: error: ")
    assert "Traceback" not in err
    for m in must:
        assert m in lines[0], (m, lines[0])


BASE = 'kind = "analysis"\nvehicle = "reference-vehicle.toml"\n'


@pytest.mark.parametrize("text, vehicle_edit, must", [
    (BASE + "colour = 3\n", None, ["p.toml", "colour", "unknown key"]),
    ('vehicle = "reference-vehicle.toml"\n', None, ["p.toml", "kind", "required"]),
    ('kind = "nonsense"\n' + 'vehicle = "reference-vehicle.toml"\n', None,
     ["kind", "'nonsense'", "analysis"]),
    (BASE + "[feedback]\nf = \"fast\"\n", None, ["feedback.f", "'fast'", "number"]),
    (BASE + "[feedback]\nf = nan\n", None, ["feedback.f", "nan", "finite"]),
    (BASE + "[feedback]\nf = -1.0\n", None, ["feedback.f", "-1.0", ">= 0"]),
    (BASE + "[two_mass]\nJ_d = 0.0\n", None, ["two_mass.J_d", "0.0", "positive"]),
    (BASE + "[two_mass]\nk_b = -5\n", None, ["two_mass.k_b", "-5", "positive"]),
    ('kind = "analysis"\nvehicle = "missing.toml"\n', None, ["vehicle", "missing.toml"]),
    (BASE, ("J_e = 0.18", "J_e = -0.18"), ["reference-vehicle.toml", "inertia.J_e", "positive"]),
    (BASE, ("k_Ds = 8100.0", "k_Ds = inf"), ["reference-vehicle.toml", "compliance.k_Ds", "finite"]),
    (BASE, ("[battery]", "[battery]\nvoltage = 200"), ["battery.voltage", "unknown key"]),
    (BASE, ("cylinders = 4", "cylinders = 4.5"), ["engine.cylinders", "integer"]),
    ("kind = [\n", None, ["p.toml", "TOML"]),
])
def test_clear_one_line_errors(tmp_path, capsys, text, vehicle_edit, must):
    veh = VEHICLE if vehicle_edit is None else VEHICLE.replace(*vehicle_edit)
    status, out = _run(tmp_path, text, veh)
    assert status == 2
    _one_line_error(capsys.readouterr().err, must)
    assert not out.exists()


@pytest.mark.parametrize("make", ["folder", "binary"])
def test_unreadable_vehicle_include(tmp_path, capsys, make):
    inc = tmp_path / "reference-vehicle.toml"
    if make == "folder":
        inc.mkdir()  # a folder where a file is expected
    else:
        inc.write_bytes(b"\xff\xfe\x00 not text")
    (tmp_path / "p.toml").write_text(BASE)
    out = tmp_path / "out"
    status = main(["solve", str(tmp_path / "p.toml"), "--out", str(out), "--quiet"])
    assert status == 2
    _one_line_error(capsys.readouterr().err, ["reference-vehicle.toml"])
    assert not out.exists()


def test_existing_output_not_overwritten_on_bad_input(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("previous")
    prob = tmp_path / "p.toml"
    shutil.copy(PROBLEMS / "reference-vehicle.toml", tmp_path / "reference-vehicle.toml")
    prob.write_text(BASE + "[feedback]\nf = true\n")
    assert main(["solve", str(prob), "--out", str(out), "--quiet"]) == 2
    assert (out / "result.json").read_text() == "previous"
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


# --- property-based: malformed and random problem files -----------------------------------

hostile_value = st.sampled_from([
    "1" * 400, "-" + "9" * 400, "1" * 5000, "0x" + "f" * 3000, "1e400", "-1e400", "1e308",
    "[1, " + "2" * 400 + "]", "[0, 1e308]", "[" * 50 + "]" * 50, "[" * 3000 + "]" * 3000,
    "{a = " * 30 + "1" + "}" * 30, '"' + "x" * 20_000 + '"', '"a\\u0000b"', '"a\\nb"',
    "[" + ", ".join(["1.0"] * 1001) + "]", '["' + "y" * 300 + '"]', '"' + "../" * 2000 + '"',
])
"""Values that overflow, nest deep or run long (hardening issue, item 13)."""

toml_scalar = st.one_of(
    hostile_value,
    st.integers(-10**6, 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: "nan" if x != x else ("inf" if x == float("inf") else
                                        ("-inf" if x == float("-inf") else repr(x)))),
    st.text(string.ascii_letters + " _-", max_size=12).map(lambda s: '"' + s + '"'),
    st.sampled_from(["true", "false", "[]", "[1, 2]", '["a"]', "{}", "{ a = 1 }"]),
)
keys = st.sampled_from(["kind", "vehicle", "name", "f", "J_d", "J_b", "k_b", "c_b", "sweep",
                        "description", "zzz", "objective"])
tables = st.sampled_from(["", "[feedback]", "[two_mass]", "[requirements]", "[other]"])


@st.composite
def problem_texts(draw):
    lines = []
    if draw(st.booleans()):
        lines.append('kind = "analysis"')
    if draw(st.booleans()):
        lines.append('vehicle = "reference-vehicle.toml"')
    for _ in range(draw(st.integers(0, 6))):
        tbl = draw(tables)
        if tbl:
            lines.append(tbl)
        lines.append(f"{draw(keys)} = {draw(toml_scalar)}")
    if draw(st.booleans()):
        lines.append(draw(st.text(max_size=20)))  # arbitrary junk, often not TOML
    return "\n".join(lines) + "\n"


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=problem_texts())
def test_random_problem_files_never_traceback(tmp_path_factory, capsys, text):
    tmp = tmp_path_factory.mktemp("h")
    try:
        status, out = _run(tmp, text)
    except SystemExit as exc:  # argparse never runs here, but be explicit
        pytest.fail(f"SystemExit {exc}")
    err = capsys.readouterr().err
    assert status in (0, 2, 3)
    if status in (2, 3):
        _one_line_error(err, [])
        assert not out.exists()
    if status == 0:
        assert (out / "result.json").is_file()


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(key=st.sampled_from(["J_S1", "J_e", "k_Ti", "c_Ds", "mass_kg", "Z_R", "bore_m",
                            "peak_power_w", "power_limit_w"]), value=toml_scalar)
def test_random_vehicle_values_never_traceback(tmp_path_factory, capsys, key, value):
    veh = re.sub(rf"^{key} = [^#\n]*", lambda _: f"{key} = {value} ", VEHICLE, count=1,
                 flags=re.M)
    tmp = tmp_path_factory.mktemp("v")
    status, out = _run(tmp, BASE + "[feedback]\nf = 10.0\n", veh)
    err = capsys.readouterr().err
    assert status in (0, 2, 3)  # 3: a valid vehicle whose two-mass model has no peak in band
    if status == 2:
        _one_line_error(err, ["reference-vehicle.toml"])
    if status in (2, 3):
        _one_line_error(err, [])
        assert not out.exists()


# --- property-based: one key of a valid catalogue problem edited --------------------------

CATALOGUE = {p.name: p.read_text() for p in sorted(PROBLEMS.glob("*.toml"))}
PROBLEM_NAMES = sorted(n for n, text in CATALOGUE.items() if re.search(r"^kind = ", text, re.M))
KEY_LINE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)[ \t]*=[ \t]*(.*)$")


@st.composite
def edited_problems(draw):
    """``(action, name, text, old key, new key)``: a catalogue problem with one key's value
    replaced, a key inserted into one of its tables, or one key misspelt."""
    name = draw(st.sampled_from(PROBLEM_NAMES))
    lines = CATALOGUE[name].splitlines()
    at_keys = [i for i, ln in enumerate(lines) if KEY_LINE.match(ln)]
    action = draw(st.sampled_from(["replace", "insert", "misspell"]))
    old = new = ""
    if action == "replace":
        i = draw(st.sampled_from(at_keys))
        old = new = KEY_LINE.match(lines[i]).group(1)
        lines[i] = f"{old} = {draw(toml_scalar)}"
    elif action == "insert":
        heads = [-1] + [i for i, ln in enumerate(lines) if ln.startswith("[")]
        i = draw(st.sampled_from(heads))
        new = draw(st.sampled_from(["f", "zzz", "kind", "name", "vehicle", "tuning", "gains",
                                    "sweep", "N", "points", "scale", "event", "start"]))
        lines.insert(i + 1, f"{new} = {draw(toml_scalar)}")
    else:
        i = draw(st.sampled_from(at_keys))
        m = KEY_LINE.match(lines[i])
        old = m.group(1)
        j = draw(st.integers(0, len(old) - 1))
        new = old[:j] + old[j + 1:] if len(old) > 2 else old + "x"
        lines[i] = f"{new} = {m.group(2)}"
    return action, name, "\n".join(lines) + "\n", old, new


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=edited_problems())
def test_edited_catalogue_problems_validate_or_one_line(tmp_path_factory, capsys, case):
    """``hevopt validate`` of a valid problem with one key edited: exit 0, or exit 2 with one
    line; a misspelt key is always an error naming the key (as unknown or as missing)."""
    action, name, text, old, new = case
    tmp = tmp_path_factory.mktemp("e")
    for other, body in CATALOGUE.items():
        (tmp / other).write_text(body)
    (tmp / name).write_text(text)
    status = main(["validate", str(tmp / name)])
    err = capsys.readouterr().err
    assert status in (0, 2), err
    if status == 2:
        _one_line_error(err, [name])
    else:
        assert err == ""
    if action == "misspell" and new != old and not re.search(rf"^{re.escape(new)}[ \t]*=",
                                                              CATALOGUE[name], re.M):
        assert status == 2
        line = err.splitlines()[0]
        assert f".{new}'" in line or f"'{new}'" in line or f".{old}'" in line or f"'{old}'" in line
