"""The key reference (hevopt.keyref): tied to the parsers, printed by ``hevopt keys``, generated
into docs/reference.md; the defaults that make a three-line event file solve."""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from keycheck import mismatches, record

from conftest import ROOT
from hevopt.cli import main
from hevopt.config import GetterCall, read_toml
from hevopt.keyref import KIND_NAMES, REQUIRED, Key, declarations, find
from hevopt.keyref.kinds import DEFAULT_REQUIREMENTS, DEFAULT_STRATEGIES, STRATEGIES
from hevopt.keyref.render import markdown, text
from hevopt.params import load_vehicle
from hevopt.problem import load_problem
from hevopt.templates import template_kinds, write_template

FIXTURES = ROOT / "tests" / "data" / "keys"


def _inputs(tmp: Path) -> list[Path]:
    files = sorted((ROOT / "problems").glob("*.toml")) + sorted(FIXTURES.glob("*.toml"))
    for kind in template_kinds():
        write_template(kind, tmp / f"{kind}.toml")
        files.append(tmp / f"{kind}.toml")
    return files


def test_every_key_the_parsers_read_is_declared_alike(tmp_path):
    """Each getter call made parsing the catalogue, the templates, the vehicle file and the
    maximal fixtures (every optional table) is declared with its type, default and bounds."""
    seen: set[tuple[str, str]] = set()
    bad: list[str] = []
    for f in _inputs(tmp_path):
        load = load_problem if "kind" in read_toml(f) else load_vehicle
        calls = record(f, load)
        assert calls, f
        bad += mismatches(calls, f)
        seen |= {(c.table, c.name) for c in calls}
    assert sorted(set(bad)) == []
    assert ("sensors.accelerometer", "bandwidth_hz") in seen  # the fixtures reach the branches
    assert ("lmi.regions[]", "radius") in seen and ("strategy.ocp.limits", "limit_margin") in seen


def test_the_check_finds_an_undeclared_or_different_key():
    f = ROOT / "problems" / "paper-start-stop.toml"
    calls = [GetterCall(f, "cruise", "speed_kmh", "number", 31.0, {"positive": True}),
             GetterCall(f, "cruise", "speed_kmh", "integer", 30.0, {"positive": True}),
             GetterCall(f, "cruise", "speed_kmh", "number", 30.0, {"nonnegative": True}),
             GetterCall(f, "cruise", "speed_kmh", "number", REQUIRED, {"positive": True}),
             GetterCall(f, "cruise", "speed_mph", "number", 30.0, {}),
             GetterCall(f, "cruise", "speed_kmh", "number", 30.0, {"positive": True})]
    bad = mismatches(calls, f)
    assert len(bad) == 5, bad
    assert any("not declared" in b for b in bad) and any("declared number" in b for b in bad)
    assert any("bounds '>= 0'" in b for b in bad) and any("default 31.0" in b for b in bad)


# --- static: every key name a parsing module can read ------------------------------------

PARSING = ["params.py", "vehicle_params.py", "sensors.py", "strategies.py", "perturb.py",
           "observer_strategies.py", "study/spec.py", "vehicle_analysis.py", "problem.py",
           "kinds/event.py", "kinds/event_observer.py", "kinds/tuning.py", "kinds/ocp.py",
           "kinds/ocp_strategies.py", "kinds/analysis.py", "kinds/study.py",
           "kinds/observer.py", "kinds/targets.py"]
GETTERS = {"number", "integer", "string", "boolean", "numbers", "strings", "path", "table",
           "tables", "raw", "has", "missing"}
NOT_KEYS = {"gains.json", "timeseries.npz", "trajectory.csv", "trajectory.json",
            "samples.parquet", "samples.csv"}  # OutputSet.path(name): files written, not keys


def _literal_names() -> dict[str, str]:
    """name -> where, for each getter call with a literal key name."""
    out: dict[str, str] = {}
    for rel in PARSING:
        path = ROOT / "hevopt" / rel
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr in GETTERS and node.args and \
                    isinstance(node.args[0], ast.Constant) and \
                    isinstance(node.args[0].value, str):
                out.setdefault(node.args[0].value, f"{rel}:{node.lineno}")
    return out


def _dynamic_names() -> dict[str, str]:
    """The names parsers read from their own constants (``for k in (...): t.number(k)``)."""
    from hevopt.kinds.tuning import _TWO_MASS_KEYS
    from hevopt.perturb import ENGINE_CHANGES
    from hevopt.strategies import _GAIN_KEYS
    from hevopt.study.spec import DISTRIBUTIONS

    names = {**{k: "kinds/tuning.py _TWO_MASS_KEYS" for k in _TWO_MASS_KEYS},
             **{k: "perturb.py ENGINE_CHANGES" for k in ENGINE_CHANGES},
             **{k: "strategies.py _GAIN_KEYS" for k in _GAIN_KEYS},
             **{k: "study/spec.py DISTRIBUTIONS" for ks in DISTRIBUTIONS.values() for k in ks}}
    names.update({k: "kinds/ocp_strategies.py weights" for k in (
        "accel", "jerk", "torque_rate", "energy", "ripple_robust", "crank_robust")})
    names.update({k: "kinds/targets.py _limits" for k in (
        "nominal_max_m_s2", "nominal_ratio_max", "perturbed_max_m_s2", "perturbed_ratio_max")})
    names.update({k: "robustness scales" for k in ("mount_stiffness_scale", "mount_loss_scale")})
    names.update({"max": "kinds/study.py", "min": "kinds/study.py"})
    return names


def test_every_key_name_a_parser_can_read_is_declared():
    declared = {k.name for kind in (*KIND_NAMES, "vehicle") for k in declarations(kind)}
    names = {**_literal_names(), **_dynamic_names()}
    missing = {n: where for n, where in names.items()
               if n not in declared and n not in NOT_KEYS}
    assert missing == {}
    assert len(names) > 200  # the scan finds the parsers' calls (241 names today)


def test_the_static_scan_finds_a_key_of_a_branch():
    names = _literal_names()
    assert names["max_real_part"].startswith("kinds/tuning.py")  # the LMI half-plane only
    assert names["offset_deg"].startswith("sensors.py")


def test_strategies_declared_are_the_registry():
    from hevopt import strategies
    from hevopt.problem import KINDS

    # strategies other tests registered at run time in this process are not the files' keys
    built_in = set(strategies.known_strategies()) - set(strategies._RUNTIME)
    assert set(STRATEGIES) == built_in
    assert KIND_NAMES == tuple(KINDS)


def test_declarations_are_unique_and_described():
    for kind in (*KIND_NAMES, "vehicle"):
        keys = declarations(kind)
        dotted = [k.dotted for k in keys]
        assert len(dotted) == len(set(dotted)), kind
        assert all(k.description for k in keys), kind
    assert find("event", "strategy.ocp_feedback.weights", "accel").default == 1.0
    assert find("compare", "paper.stop", "compensation").unit == "m/s^2"  # a <...> pattern
    assert find("event", "cruise", "speed_mph") is None


# --- hevopt keys and docs/reference.md -------------------------------------------------------

def test_reference_md_is_generated_and_current():
    doc = (ROOT / "docs" / "reference.md").read_text(encoding="utf-8")
    assert doc == markdown(), "docs/reference.md is stale: hevopt keys --markdown > " \
                              "docs/reference.md"
    for kind in KIND_NAMES:
        assert f'## `kind = "{kind}"`' in doc


def test_keys_cli_prints_a_kind(capsys):
    assert main(["keys", "event"]) == 0
    out = capsys.readouterr().out
    assert out == text("event")
    assert "speed_kmh: number [km/h], default 30; allowed: > 0" in out
    assert "strategies: list of strings, default " in out
    assert "Z_R" not in out  # the vehicle's keys are their own
    assert main(["keys", "vehicle"]) == 0
    assert "Z_R: number [teeth], default required; allowed: > 0" in capsys.readouterr().out


def test_keys_cli_all_and_markdown(capsys):
    assert main(["keys"]) == 0
    out = capsys.readouterr().out
    assert all(f'kind = "{k}"' in out for k in KIND_NAMES) and "vehicle file" in out
    assert out.index('kind = "observer-design"') < out.index("vehicle file (")
    assert main(["keys", "--markdown"]) == 0
    assert capsys.readouterr().out == markdown()


def test_keys_cli_rejects_an_unknown_kind(capsys):
    assert main(["keys", "evnt"]) == 2
    err = capsys.readouterr().err
    assert "evnt" in err and "event" in err and err.count("\n") == 1
    assert main(["keys", "event", "--markdown"]) == 2


def test_keys_imports_no_model():
    code = ("import sys, io, contextlib\nfrom hevopt.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()): main(['keys'])\n"
            "print([m for m in ('casadi', 'numpy', 'scipy') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_docs_name_the_keys_command():
    assert "hevopt keys" in (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert "hevopt keys" in (ROOT / "README.md").read_text(encoding="utf-8")


# --- defaults: a minimal file -----------------------------------------------------------------

def _minimal(tmp: Path, name: str, text: str) -> Path:
    (tmp / "reference-vehicle.toml").write_text(
        (ROOT / "problems" / "reference-vehicle.toml").read_text(encoding="utf-8"))
    p = tmp / name
    p.write_text(text)
    return p


def test_minimal_event_parses_to_the_paper_strategies_and_default_gain(tmp_path):
    from hevopt.strategies import DEFAULT_GAIN_SOURCE

    p = _minimal(tmp_path, "e.toml", 'kind = "event"\nvehicle = "reference-vehicle.toml"\n'
                                     'event = "start"\n')
    spec = load_problem(p).spec
    assert spec.strategies == DEFAULT_STRATEGIES
    fb = spec.strategy_options["compensation_feedback"]
    assert fb.gain_f is None and fb.source == DEFAULT_GAIN_SOURCE
    tuning = fb.problem.spec
    assert tuning.requirements.max_overshoot == 0.05
    assert tuning.requirements.max_settling_time_s == 0.25
    assert (tuning.method, tuning.objective, tuning.sample_time_s, tuning.delay_samples) == \
        ("root-locus", "min-gain", 1e-3, 1)
    assert spec.events["start"].ramp_time_s == 1.0


def test_minimal_gain_tuning_parses_with_the_default_requirements(tmp_path):
    p = _minimal(tmp_path, "g.toml", 'kind = "gain-tuning"\nvehicle = "reference-vehicle.toml"\n')
    req = load_problem(p).spec.requirements
    assert (req.max_overshoot, req.max_settling_time_s) == (
        DEFAULT_REQUIREMENTS["max_overshoot"], DEFAULT_REQUIREMENTS["max_settling_time_s"])
    assert find("gain-tuning", "requirements", "max_overshoot").default == 0.05


def test_minimal_files_solve_from_the_cli(tmp_path, capsys):
    """The three-line event file: the paper's strategies, the gain tuned by default (said in the
    summary and result.json); the two-line gain-tuning file gives the same f."""
    ev = _minimal(tmp_path, "ev.toml", 'kind = "event"\nvehicle = "reference-vehicle.toml"\n'
                                       'event = "start"\n')
    assert main(["solve", str(ev), "--out", str(tmp_path / "ev"), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "compensation_feedback: f = " in out and "default gain tuning" in out
    doc = json.loads((tmp_path / "ev" / "result.json").read_text())
    assert list(doc["strategies"]) == list(DEFAULT_STRATEGIES)
    cf = doc["strategies"]["compensation_feedback"]
    assert "default gain tuning" in cf["description"]
    peaks = {s: doc["events"]["start"][s]["peak_abs_accel"] for s in DEFAULT_STRATEGIES}
    assert peaks["compensation_feedback"] < peaks["compensation"] < peaks["uncontrolled"]
    gt = _minimal(tmp_path, "gt.toml", 'kind = "gain-tuning"\nvehicle = "reference-vehicle.toml"\n')
    assert main(["solve", str(gt), "--out", str(tmp_path / "gt"), "--no-figures"]) == 0
    tuned = json.loads((tmp_path / "gt" / "gains.json").read_text())
    f = tuned["controller"]["f"]
    assert cf["feedback_gain"] == pytest.approx(f, rel=1e-9)


@pytest.mark.slow
def test_minimal_torque_ocp_solves_from_the_cli(tmp_path, capsys):
    p = _minimal(tmp_path, "o.toml", 'kind = "torque-ocp"\nvehicle = "reference-vehicle.toml"\n'
                                     'event = "start"\n')
    assert main(["solve", str(p), "--out", str(tmp_path / "o"), "--no-figures"]) == 0
    assert "default gain tuning" in capsys.readouterr().out


def test_key_is_frozen():
    k = Key("cruise", "speed_kmh", "number")
    with pytest.raises(AttributeError):
        k.name = "x"  # type: ignore[misc]


# --- the declarations give the getters their defaults and bounds ---------------------------

def test_a_getter_without_default_takes_the_declared_one():
    from hevopt.config import MissingKeyError, Table
    from hevopt.errors import ProblemError

    assert Table({}, "p.toml", "cruise", kind="event").number("speed_kmh") == 30.0
    assert Table({}, "p.toml", "stop", kind="compare").number("ramp_time_s") == 0.8
    assert Table({}, "p.toml", "strategy.ocp.transcription", kind="compare").integer("N") is None
    with pytest.raises(ProblemError, match="a positive number is expected"):
        Table({"speed_kmh": 0.0}, "p.toml", "cruise", kind="event").number("speed_kmh")
    with pytest.raises(ProblemError, match="allowed: 'linear', 'cubic', 'quintic'"):
        Table({"profile": "cubc"}, "p.toml", "start", kind="event").string("profile")
    with pytest.raises(MissingKeyError):  # no kind: the call's own (required)
        Table({}, "p.toml", "cruise").number("speed_kmh")
    with pytest.raises(MissingKeyError):  # declared required
        Table({}, "v.toml", "gear_set", kind="vehicle").number("Z_R")
    # a call's own default and bounds win
    assert Table({}, "p.toml", "cruise", kind="event").number("speed_kmh", 40.0, lo=1.0) == 40.0


def test_python_defaults_are_the_declared_ones():
    """The dataclasses Python callers build with default as the files do."""
    from dataclasses import fields

    from hevopt.estimation.chain import EstimatorNoise
    from hevopt.kinds.event import KMH
    from hevopt.ocp import HESSIANS, SOLVERS, TRANSCRIPTIONS, OCPLimits, OCPWeights, Transcription
    from hevopt.simulate import PROFILES, EventSpec

    for ev in ("start", "stop"):
        d = EventSpec(ev)
        for name, value in (("ramp_time_s", d.ramp_time_s), ("pre_time_s", d.pre_time_s),
                            ("duration_s", d.duration_s), ("fire_ramp_s", d.fire_ramp_s),
                            ("profile", d.profile)):
            assert find("compare", ev, name).default == pytest.approx(value) \
                if not isinstance(value, str) else find("compare", ev, name).default == value
        assert find("compare", ev, "rest_crank_deg").default == pytest.approx(
            math.degrees(d.rest_crank_rad))
    d = EventSpec("start")
    assert find("event", "start", "fire_delay_s").default == d.fire_delay_s
    assert find("event", "cruise", "speed_kmh").default == pytest.approx(d.speed_m_s / KMH)
    for name in ("rolling_resistance", "drag_area_m2", "air_density_kg_m3"):
        assert find("event", "cruise", name).default == getattr(d, name)
    for name in ("control_period_s", "delay_periods", "speed_loop_hz", "speed_loop_damping",
                 "lead_compensation"):
        assert find("event", "controller", name).default == getattr(d, name)
    assert find("event", "simulation", "substeps").default == d.substeps
    assert dict(find("event", "start", "profile").bounds)["choices"] == tuple(PROFILES)
    for cls, table in ((OCPWeights, "ocp.weights"), (OCPLimits, "ocp.limits"),
                       (Transcription, "ocp.transcription"), (EstimatorNoise, "estimator")):
        kind = "observer-design" if table == "estimator" else "torque-ocp"
        for f in fields(cls):
            k = find(kind, table, f.name)
            if k is not None:
                assert k.default == getattr(cls(), f.name), (table, f.name)
    from hevopt.params import EngineParams

    engine = {f.name: f.default for f in fields(EngineParams)}
    for name in ("firing_peak_deg_atdc", "friction_smoothing_rad_s", "idle_manifold_pressure_pa"):
        assert find("vehicle", "engine", name).default == engine[name]
    choices = {n: dict(find("torque-ocp", "ocp.transcription", n).bounds)["choices"]
               for n in ("method", "solver", "hessian")}
    assert choices == {"method": tuple(TRANSCRIPTIONS), "solver": tuple(SOLVERS),
                       "hessian": tuple(HESSIANS)}


def test_a_study_retunes_the_default_gain_on_the_sample_vehicle():
    from dataclasses import replace

    from hevopt.kinds.tuned_gain import resolve_tunings
    from hevopt.strategies import DEFAULT_GAIN_SOURCE, default_gain_on
    from hevopt.study.run import _retuned

    car = load_vehicle(ROOT / "problems" / "reference-vehicle.toml")
    heavy = replace(car, inertia=replace(car.inertia, mass_kg=1800.0))
    nominal = resolve_tunings({"f": default_gain_on(car)})["f"]
    retuned = _retuned(default_gain_on(car), heavy)
    assert retuned.source == DEFAULT_GAIN_SOURCE and retuned.gain_f is not None
    assert nominal.gain_f is not None and retuned.gain_f != pytest.approx(nominal.gain_f)


def test_a_dotted_path_placeholder_spans_dots_and_a_name_placeholder_does_not():
    from hevopt.keyref import find

    dotted = find("study", "requirements.events.start.ocp_feedback.peak_abs_accel", "max")
    assert dotted is not None and dotted.table == "requirements.<metric...>"
    assert find("study", "requirements", "peak_abs_accel").name == "<metric...>"
    # a one-name placeholder stays one name
    assert find("compare", "paper.start", "ocp") is not None
    assert find("compare", "paper.start.extra", "ocp") is None
