"""``hevopt init KIND``: every kind's template solves as written; files are never clobbered."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.problem import KINDS, load_problem
from hevopt.templates import REFERENCE_VEHICLE_FILE, template_kinds, template_text

SLOW_KINDS = {"torque-ocp"}  # an OCP solve: about a minute


def _kind_params() -> list:
    return [pytest.param(k, marks=pytest.mark.slow) if k in SLOW_KINDS else k for k in KINDS]


def test_every_kind_has_a_template():
    assert set(template_kinds()) == set(KINDS)


@pytest.mark.parametrize("kind", _kind_params())
def test_template_solves_as_written(kind, tmp_path, capsys):
    problem = tmp_path / "mine" / f"{kind}.toml"
    assert main(["init", kind, "--out", str(problem)]) == 0
    out = capsys.readouterr().out
    assert f"solve it with: hevopt solve {problem}" in out
    assert load_problem(problem).kind == kind  # every key it holds is accepted
    extra = ["--workers", "0"] if kind == "study" else []
    res = tmp_path / "out"
    assert main(["solve", str(problem), "--out", str(res), "--quiet", "--no-figures", *extra]) == 0
    doc = json.loads((res / "result.json").read_text())
    assert doc["problem"]["kind"] == kind


@pytest.mark.parametrize("kind", KINDS)
def test_template_text_is_for_users(kind):
    text = template_text(kind)
    assert tomllib.loads(text)["kind"] == kind
    assert f"# Solve it with:  hevopt solve {kind}.toml" in text
    assert not re.search(r"#\d|\bissues?\b|/work/|/tmp/|/home/", text, re.I)
    assert all(ord(c) < 128 for c in text)  # plain ASCII: any editor, any terminal
    # every key set outside an array of tables ([[parameter]]) says what it is
    seen: set[tuple[str, str]] = set()
    table = ""
    for line in text.splitlines():
        if line.startswith("["):
            table = line.split("]")[0] + "]"
        key = re.match(r"^([A-Za-z_0-9]+) = ", line)
        if key and not table.startswith("[["):
            assert "#" in line or (table, key[1]) in seen, line
        if key:
            seen.add((table, key[1]))


def test_vehicle_is_the_reference_copy_beside_the_problem(tmp_path):
    assert main(["init", "analysis", "--out", str(tmp_path / "a.toml")]) == 0
    written = (tmp_path / REFERENCE_VEHICLE_FILE).read_text()
    assert written == (PROBLEMS / "reference-vehicle.toml").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.toml", REFERENCE_VEHICLE_FILE]


def test_vehicle_option_names_the_file_to_edit(tmp_path):
    problem = tmp_path / "e.toml"
    assert main(["init", "event", "--out", str(problem), "--vehicle"]) == 0
    assert (tmp_path / "vehicle.toml").is_file()
    assert not (tmp_path / REFERENCE_VEHICLE_FILE).exists()
    assert 'vehicle = "vehicle.toml"' in problem.read_text()
    assert load_problem(problem).vehicle.name == "vehicle"  # the copy's own name
    assert main(["init", "analysis", "--out", str(tmp_path / "b.toml"), "--vehicle",
                 "my-car.toml"]) == 0
    assert 'vehicle = "my-car.toml"' in (tmp_path / "b.toml").read_text()


def test_study_writes_its_base_beside_it(tmp_path):
    problem = tmp_path / "fleet.toml"
    assert main(["init", "study", "--out", str(problem)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fleet-base.toml", "fleet.toml", REFERENCE_VEHICLE_FILE]
    assert 'base = "fleet-base.toml"' in problem.read_text()
    spec = load_problem(problem).spec
    assert spec.base_kind == "event" and spec.base_file.name == "fleet-base.toml"


def test_refuses_to_overwrite_unless_forced(tmp_path, capsys):
    problem = tmp_path / "g.toml"
    assert main(["init", "gain-tuning", "--out", str(problem)]) == 0
    problem.write_text("# mine\n")
    capsys.readouterr()
    assert main(["init", "gain-tuning", "--out", str(problem)]) == 2
    err = capsys.readouterr().err
    # one line naming the option and the file (a long path is shortened in the message)
    assert err.count("\n") == 1 and "--force" in err and "'--out'" in err
    assert str(problem)[:30] in err
    assert problem.read_text() == "# mine\n"
    assert main(["init", "gain-tuning", "--out", str(problem), "--force"]) == 0
    text = problem.read_text()
    assert 'kind = "gain-tuning"' in text and "hevopt solve g.toml" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml", REFERENCE_VEHICLE_FILE]


def test_shared_vehicle_kept_but_an_edited_one_is_not_overwritten(tmp_path, capsys):
    assert main(["init", "analysis", "--out", str(tmp_path / "a.toml")]) == 0
    assert main(["init", "event", "--out", str(tmp_path / "e.toml")]) == 0  # same vehicle: kept
    vehicle = tmp_path / REFERENCE_VEHICLE_FILE
    vehicle.write_text(vehicle.read_text().replace("Z_R = 78", "Z_R = 80"))
    capsys.readouterr()
    assert main(["init", "gain-tuning", "--out", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err
    assert "--vehicle" in err and err.count("\n") == 1
    assert not (tmp_path / "g.toml").exists()  # all or nothing
    assert "Z_R = 80" in vehicle.read_text()


def test_unknown_kind_lists_the_kinds(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "gain-tunning"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gain-tunning" in err
    assert all(k in err for k in KINDS)
    assert list(tmp_path.iterdir()) == []


def test_default_out_is_kind_in_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "compare"]) == 0
    assert load_problem(Path("compare.toml")).kind == "compare"


@pytest.mark.parametrize("args", [
    ["--vehicle", "../escape.toml"],
    ["--vehicle", "sub/v.toml"],
    ["--vehicle", "v.json"],
    ["--vehicle", "p.toml"],          # the problem file itself
    ["--out", "{tmp}/p.txt"],
])
def test_bad_names_are_refused(args, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    base = [] if "--out" in args else ["--out", str(tmp_path / "p.toml")]
    assert main(["init", "analysis", *base, *args]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
    assert not (tmp_path.parent / "escape.toml").exists()


def test_symlinked_target_is_refused_even_with_force(tmp_path):
    elsewhere = tmp_path / "elsewhere.toml"
    elsewhere.write_text("# keep\n")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "p.toml").symlink_to(elsewhere)
    assert main(["init", "analysis", "--out", str(tmp_path / "d" / "p.toml"), "--force"]) == 2
    assert elsewhere.read_text() == "# keep\n"


_COMMENTED_KEY = re.compile(r"^# ([A-Za-z_0-9]+) = (.*?)(\s{2,}#.*)?$")
_COMMENTED_TABLE = re.compile(r"^# (\[[A-Za-z_.]+\])(\s{2,}#.*)?$")


def _optional_variants(text: str) -> list[tuple[str, str]]:
    """The template with each commented-out optional key (or commented table, with its keys)
    switched on, one at a time: ``(what, text)``. Keys naming other files are left out."""
    lines = text.splitlines()
    out = []
    i = 0
    while i < len(lines):
        if _COMMENTED_TABLE.match(lines[i]):
            j = i + 1
            while j < len(lines) and (_COMMENTED_KEY.match(lines[j])
                                      or re.match(r"^\s+#", lines[j])):  # a comment's next line
                j += 1
            on = [ln[2:] if k in range(i, j) and ln.startswith("# ") else ln
                  for k, ln in enumerate(lines)]
            out.append((lines[i], "\n".join(on)))
            i = j
            continue
        m = _COMMENTED_KEY.match(lines[i])
        if m and m[1] != "name" and not re.search(r"\.(toml|json)\"", m[2]):
            on = [ln[2:] if k == i else ln for k, ln in enumerate(lines)]
            out.append((lines[i], "\n".join(on)))
        i += 1
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_commented_options_are_accepted_too(kind, tmp_path):
    """What a template offers in comments is valid as written, once switched on."""
    problem = tmp_path / f"{kind}.toml"
    assert main(["init", kind, "--out", str(problem)]) == 0
    for what, text in _optional_variants(problem.read_text()):
        problem.write_text(text)
        try:
            load_problem(problem)
        except Exception as exc:  # noqa: BLE001 - say which line
            pytest.fail(f"{kind}: switching on {what!r}: {exc}")


def test_a_vehicle_copy_to_edit_carries_its_own_name(tmp_path, monkeypatch):
    """``--vehicle NAME`` is the user's car: its copy is named after the file, not the
    reference (whose name the results would otherwise carry); the default copy keeps it."""
    from hevopt.params import load_vehicle

    monkeypatch.chdir(tmp_path)
    assert main(["init", "event", "--vehicle", "my-car.toml"]) == 0
    assert load_vehicle(tmp_path / "my-car.toml").name == "my-car"
    assert main(["init", "compare", "--out", "c.toml"]) == 0
    assert load_vehicle(tmp_path / "reference-vehicle.toml").name == "reference-vehicle"
