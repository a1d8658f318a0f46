"""Hostile inputs: problem, vehicle and included files give exit 2 and one line, never a traceback.

Huge integers, numbers that overflow, deep nesting, unusable file names, files that are not
regular files or are too large, over-long lists; misspelt keys reported with a suggestion before
a missing-key error; ``hevopt validate`` checking the tuning and gains files a problem includes.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.config import MAX_INPUT_BYTES, MAX_LIST_LENGTH

VEHICLE = (PROBLEMS / "reference-vehicle.toml").read_text()
BASE = 'kind = "analysis"\nvehicle = "reference-vehicle.toml"\n'
TUNING = 'kind = "gain-tuning"\nvehicle = "reference-vehicle.toml"\n'
REQ = "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\n"


def _one_line(err: str, must: list[str]) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err[:2000]
    assert lines[0].startswith("hevopt: error: "), lines[0][:500]
    assert "Traceback" not in err
    assert len(lines[0]) < 1000, lines[0][:1000]
    for m in must:
        assert m in lines[0], (m, lines[0])
    return lines[0]


def _write(tmp: Path, text: str, vehicle: str = VEHICLE, name: str = "p.toml") -> Path:
    (tmp / "reference-vehicle.toml").write_text(vehicle)
    p = tmp / name
    p.write_text(text)
    return p


def _solve_and_validate(tmp: Path, capsys, problem: Path, must: list[str]) -> str:
    """Both ``solve`` and ``validate`` give exit 2 and the same one-line error; nothing written."""
    assert main(["validate", str(problem)]) == 2  # first: a solve that ran would take long
    line = _one_line(capsys.readouterr().err, must)
    out = tmp / "out"
    assert main(["solve", str(problem), "--out", str(out), "--quiet"]) == 2
    assert _one_line(capsys.readouterr().err, must) == line
    assert not out.exists()
    return line


def _digits(n: int) -> str:
    return "1" + "2" * (n - 1)


# --- item 13: values that overflow, nest or run long ------------------------------------------

@pytest.mark.parametrize("text, must", [
    (BASE + f"[feedback]\nf = {_digits(400)}\n", ["p.toml", "feedback.f", "400 digits", "1e+12"]),
    (BASE + f"[feedback]\nf = -{_digits(400)}\n", ["feedback.f", "400 digits"]),
    (BASE + f"[feedback]\nf = 1.0\nsweep = [1, {_digits(400)}]\n",
     ["feedback.sweep", "400 digits", "1e+12"]),
    (BASE + f"[feedback]\nf = {_digits(5000)}\n", ["p.toml", "feedback.f", "5000 digits"]),
    (BASE + f"[feedback]\nf = 1.0\nsweep = [1, {_digits(5000)}]\n",
     ["feedback.sweep", "5000 digits"]),
    (BASE + "[feedback]\nf = 0x" + "f" * 5000 + "\n", ["feedback.f", "digits"]),
    (BASE + "[feedback]\nf = 1e400\n", ["feedback.f", "inf", "finite"]),
    (BASE + "[feedback]\nf = 1.0\nsweep = [1.0, -1e400]\n", ["feedback.sweep", "-inf", "finite"]),
    (BASE + "[feedback]\nf = 1.0\nsweep = [0, 1e308]\n", ["feedback.sweep", "1e+308", "1e+12"]),
    (BASE + "[feedback]\nf = 1.0\nsweep = [" + ", ".join(["1.0"] * (MAX_LIST_LENGTH + 1))
     + "]\n", ["feedback.sweep", f"at most {MAX_LIST_LENGTH}"]),
    (BASE + f"zzz = {_digits(5000)}\n", ["zzz", "5000 digits", "1e+12", "line 3"]),
    (BASE + f"zzz = [[{_digits(400)}]]\n", ["zzz", "unknown key", "400 digits"]),
    (BASE + "zzz = " + "[" * 5000 + "]" * 5000 + "\n", ["p.toml", "nested"]),
    (BASE + "zzz = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n", ["p.toml", "nested"]),
    (BASE + "zzz" + ".a" * 5000 + " = 1\n", ["p.toml", "nested"]),
    (BASE + "[" + ".".join(["t"] * 3000) + "]\n", ["p.toml", "nested"]),
    (BASE + "zzz = " + "[" * 40 + "]" * 40 + "\n", ["p.toml", "nested", "zzz", "20"]),
    (BASE + "zzz = [" + ", ".join(["1"] * 50_000) + "]\n", ["zzz", "unknown key"]),
    (BASE + 'zzz = "' + "x" * 1_000_000 + '"\n', ["zzz", "unknown key"]),
    (BASE + '"' + "k" * 100_000 + '" = 1\n', ["p.toml", "unknown key", "kkk"]),
    (BASE + '"a\\nb\\u0000" = 1\n', ["p.toml", "unknown key", "a\\nb"]),
], ids=["int400", "int400-neg", "int400-list", "int5000", "int5000-list", "hex-huge", "inf",
        "inf-list", "sweep-1e308", "sweep-long", "int5000-unknown", "int400-nested-unknown",
        "arrays-5000-deep", "tables-5000-deep", "dotted-5000-deep", "header-3000-deep",
        "arrays-40-deep", "list-50000-unknown", "string-1e6-unknown", "key-1e5-chars",
        "key-newline-nul"])
def test_hostile_values_are_one_line_errors(tmp_path, capsys, text, must):
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, text), must)


def test_integer_getter_bounds_huge_integers(tmp_path, capsys):
    veh = VEHICLE.replace("cylinders = 4", f"cylinders = {_digits(400)}")
    line = _solve_and_validate(tmp_path, capsys, _write(tmp_path, BASE, veh),
                               ["reference-vehicle.toml", "engine.cylinders", "400 digits"])
    assert "<= 16" in line


def test_vehicle_huge_integer_and_overflow(tmp_path, capsys):
    veh = VEHICLE.replace("J_e = 0.18", f"J_e = {_digits(400)}")
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, BASE, veh),
                        ["reference-vehicle.toml", "inertia.J_e", "400 digits"])
    veh = VEHICLE.replace("J_e = 0.18", "J_e = 1e999")
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, BASE, veh),
                        ["reference-vehicle.toml", "inertia.J_e", "inf"])


def test_list_length_is_bounded_everywhere(tmp_path, capsys):
    # a list getter other than the sweep: the compare problem's robustness scales
    text = (PROBLEMS / "paper-start-stop.toml").read_text()
    shutil.copy(PROBLEMS / "paper-gain-tuning.toml", tmp_path)
    long = "[" + ", ".join(["1.1"] * (MAX_LIST_LENGTH + 1)) + "]"
    text = text.replace("mass_scale = [0.85, 1.15]", f"mass_scale = {long}")
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, text),
                        ["robustness.mass_scale", f"at most {MAX_LIST_LENGTH}"])


@pytest.mark.parametrize("key, value, must", [
    ("vehicle", '"' + "v" * 5000 + '.toml"', ["vehicle", "vvv", "too long"]),
    ("vehicle", '"' + "/".join(["d" * 200] * 30) + '.toml"', ["vehicle", "too long"]),
    ("vehicle", '"ref\\u0000.toml"', ["vehicle", "\\x00", "NUL"]),
    ("vehicle", '""', ["vehicle", "''"]),
    ("name", '"' + "n" * 5000 + '"', ["name", "nnn", "at most"]),
    ("name", '"a\\u0000b"', ["name", "\\x00", "NUL"]),
    ("kind", '"analysis\\u0000"', ["kind", "\\x00", "NUL"]),
], ids=["vehicle-long-name", "vehicle-long-path", "vehicle-nul", "vehicle-empty", "name-long",
        "name-nul", "kind-nul"])
def test_unusable_vehicle_and_name(tmp_path, capsys, key, value, must):
    lines = {"kind": '"analysis"', "vehicle": '"reference-vehicle.toml"', key: value}
    text = "".join(f"{k} = {v}\n" for k, v in lines.items())
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, text), ["p.toml", *must])


def test_long_name_does_not_reach_the_default_output_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, BASE + 'name = "' + "n" * 300 + '"\n')
    assert main(["solve", str(p), "--quiet", "--no-figures"]) == 2
    _one_line(capsys.readouterr().err, ["p.toml", "name"])
    assert not (tmp_path / "results").exists()


def _fifo(path: Path) -> Path:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    os.mkfifo(path)
    return path


def _special(tmp: Path, what: str, name: str) -> Path:
    """A path at tmp/name that is not a readable regular file of an allowed size."""
    p = tmp / name
    if what == "fifo":
        return _fifo(p)
    if what == "folder":
        p.mkdir()
        return p
    if what == "big":
        with open(p, "wb") as fh:  # sparse: no 10 MB written
            fh.truncate(MAX_INPUT_BYTES + 1)
        return p
    if what == "devzero":
        if not Path("/dev/zero").exists():
            pytest.skip("no /dev/zero")
        p.symlink_to("/dev/zero")
        return p
    raise AssertionError(what)


SPECIAL = ["fifo", "folder", "big", "devzero"]
SPECIAL_MUST = {"fifo": "regular file", "folder": "regular file", "big": "bytes",
                "devzero": "regular file"}


@pytest.mark.parametrize("what", SPECIAL)
def test_problem_path_not_a_regular_file(tmp_path, capsys, what):
    p = _special(tmp_path, what, "p.toml")
    for argv in (["solve", str(p), "--out", str(tmp_path / "out"), "--quiet"],
                 ["validate", str(p)]):
        assert main(argv) == 2
        _one_line(capsys.readouterr().err, ["p.toml", SPECIAL_MUST[what]])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("what", SPECIAL)
def test_vehicle_include_not_a_regular_file(tmp_path, capsys, what):
    p = tmp_path / "p.toml"
    p.write_text('kind = "analysis"\nvehicle = "v.toml"\n')
    _special(tmp_path, what, "v.toml")
    _solve_and_validate(tmp_path, capsys, p, ["v.toml", SPECIAL_MUST[what]])


def test_vehicle_include_absolute_dev_zero(tmp_path, capsys):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    p = tmp_path / "p.toml"
    p.write_text('kind = "analysis"\nvehicle = "/dev/zero"\n')
    _solve_and_validate(tmp_path, capsys, p, ["/dev/zero", "regular file"])


def _compare_with(tmp: Path, source_line: str) -> Path:
    """A compare problem whose compensation_feedback gain comes from ``source_line``."""
    text = (PROBLEMS / "engine-start-event.toml").read_text()
    text = re.sub(r"^strategies = .*$", 'strategies = ["uncontrolled", "compensation_feedback"]',
                  text, count=1, flags=re.M)
    text = re.sub(r"^\[strategy\.compensation_feedback\]\n[^\[]*",
                  "", text, flags=re.M)
    text += f"\n[strategy.compensation_feedback]\n{source_line}\n"
    return _write(tmp, text)


def test_compare_helper_is_valid(tmp_path, capsys):
    p = _compare_with(tmp_path, "gain_f = 150.0")
    assert main(["validate", str(p)]) == 0, capsys.readouterr().err


@pytest.mark.parametrize("key", ["tuning", "gains"])
@pytest.mark.parametrize("what", SPECIAL)
def test_included_tuning_and_gains_not_regular_files(tmp_path, capsys, key, what):
    inc = "t.toml" if key == "tuning" else "g.json"
    _special(tmp_path, what, inc)
    p = _compare_with(tmp_path, f'{key} = "{inc}"')
    _solve_and_validate(tmp_path, capsys, p, [inc, SPECIAL_MUST[what]])


# --- item 14: a misspelt key is reported as unknown, with a suggestion ------------------------

@pytest.mark.parametrize("text, vehicle_edit, must", [
    # required key misspelt (today: "'requirements.max_overshoot' missing")
    (TUNING + REQ.replace("max_overshoot", "max_overshot"), None,
     ["p.toml", "requirements.max_overshot", "unknown key", "did you mean 'max_overshoot'?"]),
    (TUNING + REQ.replace("max_settling_time_s", "max_setling_time_s"), None,
     ["requirements.max_setling_time_s", "did you mean 'max_settling_time_s'?"]),
    # a required table misspelt
    (TUNING + REQ.replace("[requirements]", "[requirement]"), None,
     ["'requirement'", "unknown key", "did you mean 'requirements'?"]),
    # top level of the problem
    ('kind = "analysis"\nvehicel = "reference-vehicle.toml"\n', None,
     ["'vehicel'", "did you mean 'vehicle'?"]),
    ('knd = "analysis"\nvehicle = "reference-vehicle.toml"\n', None,
     ["'knd'", "did you mean 'kind'?"]),
    # an optional key misspelt: done() suggests
    (BASE + "[feedback]\nf = 1.0\nsweeep = [1.0]\n", None,
     ["feedback.sweeep", "unknown key", "did you mean 'sweep'?"]),
    (BASE + "[feedbak]\nf = 1.0\n", None, ["'feedbak'", "did you mean 'feedback'?"]),
    # vehicle file: a required key and a required table, nested
    (BASE, ("J_e = 0.18", "J_ee = 0.18"),
     ["reference-vehicle.toml", "inertia.J_ee", "unknown key", "did you mean 'J_e'?"]),
    (BASE, ("[inertia]", "[inertai]"), ["reference-vehicle.toml", "'inertai'",
                                        "did you mean 'inertia'?"]),
    (BASE, ("idle_speed_rpm", "idle_sped_rpm"),
     ["engine.idle_sped_rpm", "did you mean 'idle_speed_rpm'?"]),
    (BASE, ("firing_peak_deg_atdc", "firing_peak_deg_atd"),  # optional key
     ["engine.firing_peak_deg_atd", "did you mean 'firing_peak_deg_atdc'?"]),
], ids=["required", "required-2", "required-table", "vehicle-key", "kind-key", "optional",
        "optional-table", "vehicle-required", "vehicle-table", "vehicle-engine",
        "vehicle-optional"])
def test_misspelt_key_reported_first_with_suggestion(tmp_path, capsys, text, vehicle_edit, must):
    veh = VEHICLE if vehicle_edit is None else VEHICLE.replace(*vehicle_edit)
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, text, veh), must)


@pytest.mark.parametrize("file, edit, must", [
    # an optional key misspelt: its default fails a later check before done() would report it
    ("fixed-gain-evaluation.toml", ("objective =", "bjective ="),
     ["'bjective'", "unknown key", "did you mean 'objective'?"]),
    # one of two alternatives looked for with has(), in an array of tables
    ("paper-gain-tuning.toml", ("scale = [0.25, 4.0]", "cale = [0.25, 4.0]"),
     ["locus[2].cale", "did you mean 'scale'?"]),
], ids=["optional-default-fails-later", "alternatives-in-array-of-tables"])
def test_misspelt_key_reported_before_its_consequence(tmp_path, capsys, file, edit, must):
    text = (PROBLEMS / file).read_text()
    assert edit[0] in text
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, text.replace(*edit)), must)


def test_misspelt_strategy_gain_key(tmp_path, capsys):
    shutil.copy(PROBLEMS / "paper-gain-tuning.toml", tmp_path / "t.toml")
    p = _compare_with(tmp_path, 'tunning = "t.toml"')
    _solve_and_validate(tmp_path, capsys, p, ["strategy.compensation_feedback.tunning",
                                              "did you mean 'tuning'?"])


@pytest.mark.parametrize("edit, must", [
    # a sibling is not a misspelling: J_S2 is a key of its own, J_S1 is missing
    (("J_S1 = 0.0241", ""), ["inertia.J_S1", "required"]),
    (("k_Ti = 120114.0", ""), ["compliance.k_Ti", "required"]),
    (("[mg1]", "[mg3]"), ["'mg3'", "unknown key"]),
])
def test_missing_key_with_a_sibling_is_still_missing(tmp_path, capsys, edit, must):
    line = _solve_and_validate(tmp_path, capsys, _write(tmp_path, BASE, VEHICLE.replace(*edit)),
                               ["reference-vehicle.toml", *must])
    assert "J_S2" not in line.split(";")[0] and "c_Ti" not in line.split(";")[0]


def test_two_misspellings_report_the_first(tmp_path, capsys):
    req = REQ.replace("max_overshoot", "max_overshot").replace("max_settling_time_s",
                                                                "max_setling_time_s")
    _solve_and_validate(tmp_path, capsys, _write(tmp_path, TUNING + req),
                        ["requirements.max_overshot", "did you mean 'max_overshoot'?"])


# --- item 15: validate checks the files a problem includes --------------------------------------

def test_validate_reports_an_invalid_tuning_include(tmp_path, capsys):
    bad = (PROBLEMS / "paper-gain-tuning.toml").read_text().replace(
        "max_overshoot = 0.05", "max_overshoot = -0.05")
    (tmp_path / "t.toml").write_text(bad)
    p = _compare_with(tmp_path, 'tuning = "t.toml"')
    _solve_and_validate(tmp_path, capsys, p, ["t.toml", "requirements.max_overshoot", "-0.05"])


def test_validate_reports_the_tuning_includes_vehicle(tmp_path, capsys):
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "t.toml").write_text((PROBLEMS / "paper-gain-tuning.toml").read_text()
                                .replace('vehicle = "reference-vehicle.toml"', 'vehicle = "v2.toml"'))
    (sub / "v2.toml").write_text(VEHICLE.replace("J_e = 0.18", "J_e = -1.0"))
    p = _compare_with(tmp_path, 'tuning = "sub/t.toml"')
    _solve_and_validate(tmp_path, capsys, p, ["v2.toml", "inertia.J_e"])


@pytest.mark.parametrize("kind_line, must", [
    ('kind = "analysis"', ["t.toml", "gain-tuning", "'analysis'"]),
    ('kind = "' + "k" * 10_000 + '"', ["t.toml", "kind"]),
    (f"kind = {_digits(5000)}", ["t.toml", "kind", "5000 digits"]),
])
def test_tuning_include_of_another_kind(tmp_path, capsys, kind_line, must):
    (tmp_path / "t.toml").write_text(kind_line + '\nvehicle = "reference-vehicle.toml"\n')
    p = _compare_with(tmp_path, 'tuning = "t.toml"')
    _solve_and_validate(tmp_path, capsys, p, must)


def test_tuning_include_of_itself(tmp_path, capsys):
    p = _compare_with(tmp_path, 'tuning = "p.toml"')
    _solve_and_validate(tmp_path, capsys, p, ["p.toml", "gain-tuning"])


def test_validate_reports_an_invalid_gains_include(tmp_path, capsys):
    (tmp_path / "g.json").write_text(json.dumps({"schema_version": "1.0"}))
    p = _compare_with(tmp_path, 'gains = "g.json"')
    _solve_and_validate(tmp_path, capsys, p, ["g.json"])


def test_validate_lists_what_it_checked(tmp_path, capsys):
    shutil.copy(PROBLEMS / "paper-gain-tuning.toml", tmp_path / "t.toml")
    p = _compare_with(tmp_path, 'tuning = "t.toml"')
    assert main(["validate", str(p)]) == 0
    out = capsys.readouterr().out
    assert "valid event problem" in out and "t.toml" in out and "reference-vehicle.toml" in out


# --- validate of a vehicle file -------------------------------------------------------------

def test_validate_a_vehicle_file(tmp_path, capsys):
    assert main(["validate", str(PROBLEMS / "reference-vehicle.toml")]) == 0
    assert "valid vehicle file 'reference-vehicle'" in capsys.readouterr().out
    v = tmp_path / "v.toml"
    v.write_text(VEHICLE.replace("J_e = 0.18", "J_e = -0.18"))
    assert main(["validate", str(v)]) == 2
    _one_line(capsys.readouterr().err, ["v.toml", "inertia.J_e", "positive"])


def test_validate_a_toml_that_is_neither(tmp_path, capsys):
    v = tmp_path / "x.toml"
    v.write_text("a = 1\n")
    assert main(["validate", str(v)]) == 2
    _one_line(capsys.readouterr().err, ["x.toml", "kind", "vehicle file"])


# --- the message itself never fails -----------------------------------------------------------

class _BadRepr:
    def __repr__(self) -> str:
        raise RuntimeError("no repr")


def _deep(n: int) -> list:
    v: list = []
    for _ in range(n):
        v = [v]
    return v


@pytest.mark.parametrize("value, shown", [
    (10**5000, "<integer of about 5001 digits>"), (-(10**400), "<integer -100000... of 401 digits>"),
    ([1, 10**5000], "<integer of about"), (_deep(100_000), "[[[[[...]]]]]"),
    ({"a": _deep(50)}, "{'a': [[[[...]]]]}"), (list(range(10**6)), "..."),
    ("x" * 10**6, "'xxx"), (_BadRepr(), "<_BadRepr>"), ("a\nb", "'a\\nb'"),
    (float("inf"), "inf"), ([1.5, True, None], "[1.5, True, None]"),
], ids=["int5000", "int400-neg", "list-int", "deep", "dict-deep", "long-list", "long-str",
        "bad-repr", "newline", "inf", "plain"])
def test_error_message_never_fails_and_stays_short(value, shown):
    from hevopt.errors import ProblemError

    text = str(ProblemError("f.toml", "a\nkey" * 100, value, "allowed\nhere"))
    assert "\n" not in text and len(text) < 500
    assert shown in text, text


def test_misspelt_gain_key_of_the_ocp_feedback_strategy(tmp_path, capsys):
    """``[strategy.ocp_feedback]`` holds OCP options beside its gain: a misspelt ``tuning``
    there is named with its suggestion too (a property test's find)."""
    for name in ("paper-start-stop.toml", "paper-gain-tuning.toml"):
        shutil.copy(PROBLEMS / name, tmp_path / name)
    (tmp_path / "reference-vehicle.toml").write_text(VEHICLE)
    p = tmp_path / "paper-start-stop.toml"
    text = p.read_text()
    edit = ('[strategy.ocp_feedback]\ntuning = "', '[strategy.ocp_feedback]\nuning = "')
    assert edit[0] in text
    p.write_text(text.replace(*edit))
    _solve_and_validate(tmp_path, capsys, p, ["strategy.ocp_feedback.uning",
                                              "did you mean 'tuning'?"])
