"""The catalogue: every problem file in problems/ solves end to end from the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from slow_catalogue import SLOW_CATALOGUE

import catalogue_baseline
from conftest import PROBLEMS
from hevopt.api import read_result
from hevopt.cli import main
from hevopt.problem import is_problem_file

CATALOGUE = sorted(p for p in PROBLEMS.glob("*.toml") if is_problem_file(p))


def _kind(path) -> str:
    from hevopt.config import read_toml

    return str(read_toml(path)["kind"])


def _solves_an_ocp(path) -> bool:
    """A torque OCP, or a comparison with an optimal-control strategy: tens of seconds each."""
    from hevopt.config import read_toml

    data = read_toml(path)
    strategies = data.get("strategies", [])
    return data["kind"] == "torque-ocp" or any(str(s).startswith("ocp") for s in strategies)


# The OCP solves and the long studies run in the slow tier (.ci/run runs it after the fast one).
TIERED = [pytest.param(p, marks=pytest.mark.slow)
          if _solves_an_ocp(p) or p.name in SLOW_CATALOGUE else p for p in CATALOGUE]


def test_catalogue_is_not_empty():
    assert any(p.name == "paper-two-mass.toml" for p in CATALOGUE)


@pytest.mark.parametrize("path", TIERED, ids=lambda p: p.stem)
def test_problem_solves_from_the_cli(path, tmp_path, capsys):
    out = tmp_path / path.stem
    # a study runs its samples in-process here (a local Dask cluster: tests/test_study_cluster.py)
    extra = ["--workers", "0"] if _kind(path) == "study" else []
    status = main(["solve", str(path), "--out", str(out), *extra])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    result = json.loads((out / "result.json").read_text())
    assert result["status"] in ("solved", "optimal", "feasible", "simulated")
    # the typed result reads back from the file losslessly (the output set's manifest aside)
    typed = read_result(out / "result.json")
    assert typed.to_json() == {k: v for k, v in result.items() if k != "outputs"}
    assert any(p.suffix == ".png" for p in out.iterdir())
    assert path.stem in captured.out or result["problem"]["name"] in captured.out
    # the torque OCP's targets on the nominal and every perturbed plant (by event
    # for a comparison)
    targets = result.get("targets", {})
    if result["kind"] == "compare":
        targets = {f"{ev}.{lb}": t for ev, by in targets.items() for lb, t in by.items()}
    # on the driveline plant, where the OCP is posed, every target is met; on the vehicle plant
    # its torques are only evaluated (blind to the mount path): the targets are reported there,
    # each with its rule and both peaks, and missed on the nominal plant (docs/paper.md)
    spec = result["problem"]["spec"]
    plant = spec.get("plant") if isinstance(spec, dict) else None
    plant = plant.get("kind", "driveline") if isinstance(plant, dict) else (plant or "driveline")
    for label, target in targets.items():
        if plant == "driveline":
            assert target["met"], (label, target)
        else:
            assert {"met", "rule", "ocp_feedback", "compensation_feedback"} <= set(target)
    if path.name == "paper-start-stop.toml":  # it compares all strategies, at both events
        assert set(result["targets"]) == {"start", "stop"}
    if path.name == "fleet-crank-ocp.toml":  # the warm re-solves at N = 1000 (docs/studies.md)
        import csv
        import statistics

        with open(out / "samples.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        modes = [r["ocp.stats.resolve.mode"] for r in rows]
        assert set(modes) <= {"warm", "cold"} and modes.count("warm") >= 0.75 * len(rows)
        assert statistics.median(float(r["ocp.iterations"]) for r in rows) <= 12
    # the numbers as recorded before the code was restructured (tests/catalogue_baseline.py);
    # problems added since have no recorded result
    recorded = catalogue_baseline.load(path.stem)
    if path.stem in catalogue_baseline.RECORDED:
        assert recorded is not None
        assert catalogue_baseline.differences(recorded, result) == []


def test_analysis_result_keys(tmp_path):
    out = tmp_path / "a"
    assert main(["solve", str(PROBLEMS / "paper-two-mass.toml"), "--out", str(out),
                 "--quiet"]) == 0
    r = json.loads((out / "result.json").read_text())
    for k in ("J_d", "J_b", "k_b", "c_b", "peak_hz", "peak_gain", "antiresonance_hz", "poles"):
        assert k in r["two_mass"]
    for k in ("f", "peak_hz", "peak_gain", "attenuation_db", "poles"):
        assert k in r["closed_loop"]
    assert r["chain"]["modes_hz"] == sorted(r["chain"]["modes_hz"])
    assert len(r["chain"]["damping_ratios"]) == len(r["chain"]["modes_hz"])
    assert abs(r["two_mass"]["peak_hz"] - 5.44) <= 0.01
    assert r["closed_loop"]["attenuation_db"] > 0


def test_console_script_help_and_version():
    run = [sys.executable, "-m", "hevopt.cli"]
    h = subprocess.run([*run, "--help"], capture_output=True, text=True, check=True)
    assert "solve" in h.stdout and "validate" in h.stdout and "export" in h.stdout
    v = subprocess.run([*run, "--version"], capture_output=True, text=True, check=True)
    import hevopt

    assert v.stdout.strip() == f"hevopt {hevopt.__version__}"


def test_default_output_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", str(PROBLEMS / "paper-two-mass.toml"), "--quiet", "--no-figures"]) == 0
    assert (tmp_path / "results" / "paper-two-mass" / "result.json").is_file()


def test_public_api_resolves():
    import hevopt

    for name in hevopt.__all__:
        assert getattr(hevopt, name) is not None, name


@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_catalogue_file_validates(path, capsys):
    """``hevopt validate``: each problem with the files it includes, and the vehicle file."""
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    kind = "vehicle file" if not is_problem_file(path) else "problem"
    assert f"{path}: valid " in out and kind in out
    if is_problem_file(path):
        assert "reference-vehicle.toml" in out  # checked with its vehicle
