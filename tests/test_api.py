"""The Python API: problems from dicts, the packaged reference vehicle, EventSpec's defaults, the
typed re-exports of ``hevopt``, and the README's example (run from README.md itself)."""

from __future__ import annotations

import ast
import contextlib
import io
import re
import subprocess
import sys
import tomllib

import pytest

import hevopt
from conftest import PROBLEMS, ROOT
from hevopt.errors import ProblemError

TUNING = {"kind": "gain-tuning",
          "requirements": {"max_overshoot": 0.05, "max_settling_time_s": 0.25}}


def _readme_block(marker: str) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(rf"<!-- {marker} -->\n```python\n(.*?)```\n<!-- /{marker} -->", text, re.S)
    assert m is not None, f"README.md has no <!-- {marker} --> python block"
    return m.group(1)


# --- the reference vehicle as package data ---------------------------------------------------

def test_packaged_vehicle_is_the_catalogue_file():
    packaged = ROOT / "hevopt" / "data" / "reference-vehicle.toml"
    assert packaged.read_bytes() == (PROBLEMS / "reference-vehicle.toml").read_bytes()
    assert "data/*.toml" in (ROOT / "pyproject.toml").read_text()
    v = hevopt.reference_vehicle()
    assert v == hevopt.load_vehicle(PROBLEMS / "reference-vehicle.toml")
    assert v.digest() == hevopt.load_vehicle(PROBLEMS / "reference-vehicle.toml").digest()


# --- problems from dicts ---------------------------------------------------------------------

@pytest.mark.parametrize("stem", ["paper-gain-tuning", "paper-start-stop", "paper-two-mass"])
def test_problem_from_dict_equals_the_file(stem):
    file = PROBLEMS / f"{stem}.toml"
    data = tomllib.loads(file.read_text(encoding="utf-8"))
    from_file = hevopt.load_problem(file)
    from_dict = hevopt.problem_from_dict(data, base_dir=PROBLEMS, name=stem)
    a, b = from_file.to_dict(), from_dict.to_dict()
    assert a.pop("file") == f"{stem}.toml" and b.pop("file") == stem
    assert a == b
    # the same spec; the strategies' source labels name the problem (its path, or name=)
    assert repr(from_dict.spec) == repr(from_file.spec).replace(str(file), stem)


@pytest.mark.parametrize("vehicle", ["params", "dict", "path"])
def test_problem_from_dict_vehicle_forms(vehicle):
    path = PROBLEMS / "reference-vehicle.toml"
    given = {"params": hevopt.load_vehicle(path),
             "dict": tomllib.loads(path.read_text(encoding="utf-8")), "path": path}[vehicle]
    p = hevopt.problem_from_dict(TUNING, vehicle=given)
    assert p.vehicle.digest() == hevopt.load_vehicle(path).digest()
    assert p.name == "gain-tuning" and str(p.file) == "<dict>"


def _message(exc: pytest.ExceptionInfo[ProblemError]) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_problem_from_dict_errors_are_the_files(tmp_path):
    """The same getters as a file: the same one-line message, naming the dict (or name=)."""
    vehicle = (PROBLEMS / "reference-vehicle.toml").resolve()
    text = (f'kind = "gain-tuning"\nvehicle = "{vehicle}"\n'
            "[requirements]\nmax_overshoot = -0.05\nmax_settling_time_s = 0.25\n")
    file = tmp_path / "bad.toml"
    file.write_text(text)
    with pytest.raises(ProblemError) as on_file:
        hevopt.load_problem(file)
    data = tomllib.loads(text)
    with pytest.raises(ProblemError) as on_dict:
        hevopt.problem_from_dict(data)
    with pytest.raises(ProblemError) as named:
        hevopt.problem_from_dict(data, name="my-problem")
    expected = _message(on_file).replace(str(file), "<dict>")
    assert "key 'requirements.max_overshoot'" in expected
    assert _message(on_dict) == expected
    assert _message(named) == expected.replace("<dict>", "my-problem")
    # a misspelt key: reported as unknown with the suggestion, as for a file
    typo = {**TUNING, "requirements": {"max_overshot": 0.05, "max_settling_time_s": 0.25}}
    with pytest.raises(ProblemError, match=r"^<dict>: .*max_overshot.*max_overshoot"):
        hevopt.problem_from_dict(typo, vehicle=hevopt.reference_vehicle())


def test_problem_from_dict_relative_include_needs_base_dir():
    with pytest.raises(ProblemError, match=r"^<dict>: key 'vehicle'.*base_dir") as exc:
        hevopt.problem_from_dict({**TUNING, "vehicle": "reference-vehicle.toml"})
    _message(exc)
    data = tomllib.loads((PROBLEMS / "paper-start-stop.toml").read_text(encoding="utf-8"))
    del data["vehicle"]
    with pytest.raises(ProblemError, match=r"^<dict>: key 'strategy\.compensation_feedback\."
                                           r"tuning'.*base_dir"):
        hevopt.problem_from_dict(data, vehicle=hevopt.reference_vehicle())
    # an absolute include needs none
    p = hevopt.problem_from_dict({**TUNING, "vehicle": str(PROBLEMS.resolve() / "reference-"
                                                             "vehicle.toml")})
    assert p.vehicle.name == "reference-vehicle"
    with pytest.raises(ProblemError, match=r"^<dict>: key 'vehicle'.*relative to base_dir.*none is there"):
        hevopt.problem_from_dict({**TUNING, "vehicle": "nowhere.toml"}, base_dir=PROBLEMS)


def test_problem_from_dict_rejects_bad_vehicles_and_data():
    with pytest.raises(ProblemError, match=r"^<dict>: key 'vehicle'.*not both"):
        hevopt.problem_from_dict({**TUNING, "vehicle": "x.toml"}, vehicle=hevopt.reference_vehicle())
    with pytest.raises(ProblemError, match=r"^<dict>:vehicle: "):
        hevopt.problem_from_dict(TUNING, vehicle={"name": "v"})
    with pytest.raises(ProblemError, match=r"^<dict>: key 'vehicle'"):
        hevopt.problem_from_dict(TUNING, vehicle=3.0)  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match=r"^<dict>: .*a table is expected"):
        hevopt.problem_from_dict([1, 2])  # type: ignore[arg-type]
    deep: dict = {}
    d = deep
    for _ in range(200):
        d["a"] = {}
        d = d["a"]
    with pytest.raises(ProblemError, match="nested"):
        hevopt.problem_from_dict({**TUNING, "x": deep}, vehicle=hevopt.reference_vehicle())


# --- EventSpec defaults ----------------------------------------------------------------------

@pytest.mark.parametrize("stem", ["paper-start-stop", "engine-start-event"])
def test_event_spec_defaults_are_the_catalogue_events(stem):
    """``EventSpec(event)`` is the catalogue's event, field for field."""
    events = hevopt.load_problem(PROBLEMS / f"{stem}.toml").spec.events
    for name, spec in events.items():
        assert hevopt.EventSpec(name) == spec


def test_event_spec_explicit_values_win():
    spec = hevopt.EventSpec("stop", ramp_time_s=0.5, pre_time_s=0.2)
    assert (spec.ramp_time_s, spec.pre_time_s, spec.fire_ramp_s) == (0.5, 0.2, 0.03)
    assert hevopt.EventSpec("start").ramp_time_s == 1.0
    nan = float("nan")
    assert hevopt.EventSpec("start", ramp_time_s=nan).ramp_time_s != 1.0  # not the sentinel


# --- typed re-exports ------------------------------------------------------------------------

def test_type_checking_imports_are_the_lazy_exports():
    tree = ast.parse((ROOT / "hevopt" / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If)
                 and isinstance(n.test, ast.Name) and n.test.id == "TYPE_CHECKING")
    typed = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom)
        for alias in node.names:
            assert alias.asname == alias.name  # an explicit re-export
            typed[alias.name] = f"hevopt.{node.module}"
    assert typed == hevopt._EXPORTS
    for name in ["TorqueOCP", "Transcription", "solve_event_ocp", "event_setup",
                 "problem_from_dict", "reference_vehicle", "TuningResult"]:
        assert name in hevopt.__all__


def test_import_hevopt_stays_light():
    code = ("import sys, hevopt; hevopt.problem_from_dict; hevopt.reference_vehicle();"
            "print(sorted(m for m in ('numpy', 'casadi', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == "[]"


@pytest.mark.slow
def test_readme_example_type_checks(tmp_path, monkeypatch):
    """mypy --strict (when installed; not a dependency) on the README example as a user's
    script: the names it uses have their types, not ``Any``. (MYPYPATH: an editable install
    is an import hook that mypy does not follow.)"""
    api = pytest.importorskip("mypy.api")
    monkeypatch.setenv("MYPYPATH", str(ROOT))
    script = tmp_path / "user.py"
    script.write_text(_readme_block("example:python") + "\n"
                      "reveal_type(tuned.f)\nreveal_type(run.metrics.peak_abs_accel)\n"
                      "reveal_type(sol.objective)\nreveal_type(hevopt.solve)\n")
    out, err, status = api.run([str(script), "--strict", "--cache-dir", str(tmp_path / "cache"),
                                "--follow-imports=silent"])
    assert status == 0, out + err
    revealed = re.findall(r'Revealed type is "([^"]*)"', out)
    assert revealed[:3] == ["float"] * 3, out
    assert "Any" not in revealed[3] and "TuningResult" in revealed[3], out


# --- the README example ----------------------------------------------------------------------

def test_readme_example_is_short_python():
    """The fast tier's check of the README block (the slow tier runs it): about ten lines of
    valid Python, no file read but the packaged vehicle."""
    code = _readme_block("example:python")
    compile(code, "README.md:example:python", "exec")
    assert len(code.strip().splitlines()) <= 14
    assert ".toml\"" not in code and ".json" not in code and "open(" not in code


@pytest.mark.slow
def test_readme_example_runs():
    """The README's block, exec'd: f is the catalogue's tuning, the start meets the paper's
    compensation + feedback target (< 0.4 m/s^2, Fig. 26) and the OCP solves."""
    code = _readme_block("example:python")
    assert len(code.strip().splitlines()) <= 14
    ns: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md:example:python", "exec"), ns)
    assert abs(ns["tuned"].f - 275.1) < 0.05  # problems/paper-gain-tuning.toml's f
    assert ns["run"].status != "failed"
    assert ns["run"].metrics.peak_abs_accel < 0.4
    assert ns["sol"].status == "Solve_Succeeded"
    numbers = re.findall(r"= (-?[0-9.]+(?:e-?[0-9]+)?)", out.getvalue())
    assert len(numbers) == 3 and float(numbers[0]) == pytest.approx(ns["tuned"].f, abs=0.05)
