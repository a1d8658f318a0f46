"""Design studies (kind = "study"): design, keys, statistics, failed samples, tables, extract.

The cluster and resume tests are in tests/test_study_cluster.py (slow tier).
"""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.config import Table
from hevopt.errors import ProblemError
from hevopt.problem import load_problem
from hevopt.study.apply import apply_sample
from hevopt.study.sampling import design
from hevopt.study.spec import Distribution, parse_parameter
from hevopt.study.stats import metric_stats, requirement_probability, summarise, wilson_interval

BASE = PROBLEMS / "paper-start-stop.toml"
VEHICLE = PROBLEMS / "reference-vehicle.toml"


def _study(tmp_path: Path, body: str, name: str = "s") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'kind = "study"\nbase = "{BASE}"\nvehicle = "{VEHICLE}"\n' + body)
    return p


def _params(*tables: dict):
    return tuple(parse_parameter(Table(t, "x.toml", f"parameter[{i}]"))
                 for i, t in enumerate(tables))


MASS = {"key": "vehicle.inertia.mass_kg", "distribution": "uniform", "low": 1400.0,
        "high": 1700.0}
KDS = {"key": "vehicle.compliance.k_Ds", "distribution": "normal", "mean": 8100.0, "std": 400.0}


# --- the design -----------------------------------------------------------------------------

@pytest.mark.parametrize("sampler", ["sobol", "lhs", "random"])
def test_design_is_reproducible_by_seed(sampler):
    params = _params(MASS, KDS)
    a = design(params, 16, sampler, 3)
    assert a == design(params, 16, sampler, 3)
    assert a != design(params, 16, sampler, 4)
    assert len(a) == 16
    assert all(1400.0 <= r["vehicle.inertia.mass_kg"] <= 1700.0 for r in a)


def test_lhs_puts_one_point_in_each_stratum():
    (p,) = _params(MASS)
    rows = design((p,), 10, "lhs", 0)
    u = sorted((r["vehicle.inertia.mass_kg"] - 1400.0) / 300.0 for r in rows)
    assert [int(x * 10) for x in u] == list(range(10))


def test_grid_is_full_factorial_with_common_sampled_points():
    params = _params(MASS, {"key": "cruise.speed_kmh", "distribution": "grid",
                            "values": [20.0, 30.0, 50.0]})
    rows = design(params, 4, "sobol", 1)
    assert len(rows) == 12
    assert [r["cruise.speed_kmh"] for r in rows] == [20.0] * 4 + [30.0] * 4 + [50.0] * 4
    masses = [r["vehicle.inertia.mass_kg"] for r in rows]
    assert masses[0:4] == masses[4:8] == masses[8:12]


def test_distributions_inverse_cdf_against_independent_values():
    nd = statistics.NormalDist(8100.0, 400.0)
    d = Distribution("normal", mean=8100.0, std=400.0)
    for u in (0.01, 0.3, 0.5, 0.9):
        assert d.value(u) == pytest.approx(nd.inv_cdf(u), rel=1e-12)
    t = Distribution("truncnormal", mean=0.0, std=2.0, low=-1.0, high=5.0)
    vals = [t.value(u) for u in np.linspace(0, 1, 101)]
    assert min(vals) >= -1.0 and max(vals) <= 5.0
    # lognormal by the mean and std of the value itself
    ln = Distribution("lognormal", mean=2.0, std=0.5)
    x = np.array([ln.value(u) for u in (np.arange(20000) + 0.5) / 20000])
    assert x.mean() == pytest.approx(2.0, rel=2e-3) and x.std() == pytest.approx(0.5, rel=2e-2)
    c = Distribution("choice", values=(1, 2, 3))
    assert [c.value(u) for u in (0.0, 0.34, 0.99)] == [1, 2, 3]


def test_sobol_sensitivity_uses_salib_design_size(tmp_path):
    p = _study(tmp_path, 'samples = 8\nsensitivity = "sobol"\n'
                         '[[parameter]]\nkey = "plant.ripple_scale"\ndistribution = "uniform"\n'
                         'low = 0.8\nhigh = 1.2\n'
                         '[[parameter]]\nkey = "cruise.speed_kmh"\ndistribution = "uniform"\n'
                         'low = 20.0\nhigh = 40.0\n')
    spec = load_problem(p).spec
    assert len(design(spec.parameters, 8, "sobol", 0, "sobol")) == 8 * (2 + 2)


# --- keys -----------------------------------------------------------------------------------

def test_dotted_keys_are_applied_to_copies():
    from hevopt.config import read_toml

    base, veh = read_toml(BASE), read_toml(VEHICLE)
    b, v, plant = apply_sample(base, veh, {"vehicle.inertia.mass_kg": 1600.0,
                                           "cruise.speed_kmh": 42.0, "plant.ripple_scale": 1.1})
    assert v["inertia"]["mass_kg"] == 1600.0 and b["cruise"]["speed_kmh"] == 42.0
    assert plant == {"ripple_scale": 1.1, "crank_error_deg": 0.0, "k_b_scale": 1.0,
                     "mass_scale": 1.0}
    assert veh["inertia"]["mass_kg"] == 1500.0 and base["cruise"]["speed_kmh"] == 30.0


@pytest.mark.parametrize("key, allowed", [
    ("vehicle.inertia.mass", "vehicle.inertia.mass_kg"),
    ("vehicle.inertia", "vehicle.inertia.mass_kg"),
    ("cruise.speed", "cruise.speed_kmh"),
    ("plant.ripple", "plant.ripple_scale"),
    ("sensors.crank_noise_deg", "no sensor models"),
    ("kind", "allowed:"),
])
def test_bad_key_names_file_key_and_allowed(tmp_path, key, allowed):
    p = _study(tmp_path, f'samples = 4\n[[parameter]]\nkey = "{key}"\ndistribution = "uniform"\n'
                         'low = 1.0\nhigh = 2.0\n')
    with pytest.raises(ProblemError) as e:
        load_problem(p)
    assert e.value.file == str(p) and e.value.key == "parameter[0].key"
    assert e.value.value == key and allowed in e.value.allowed


def test_plant_keys_need_an_event_base_and_strings_need_a_choice(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text(f'kind = "study"\nbase = "{PROBLEMS / "paper-two-mass.toml"}"\n'
                 f'vehicle = "{VEHICLE}"\nsamples = 2\n[[parameter]]\nkey = "plant.ripple_scale"\n'
                 'distribution = "uniform"\nlow = 0.8\nhigh = 1.2\n')
    with pytest.raises(ProblemError, match="event or compare base"):
        load_problem(p)
    q = _study(tmp_path, 'samples = 2\n[[parameter]]\nkey = "start.profile"\n'
                         'distribution = "uniform"\nlow = 0.0\nhigh = 1.0\n', "b")
    with pytest.raises(ProblemError, match="is a string"):
        load_problem(q)
    r = _study(tmp_path, '[[parameter]]\nkey = "start.profile"\ndistribution = "grid"\n'
                         'values = ["linear", "cubic"]\n', "c")
    assert len(design(load_problem(r).spec.parameters, 1, "sobol", 0)) == 2


def test_requirement_on_an_unknown_metric_is_rejected(tmp_path):
    p = _study(tmp_path, 'samples = 2\nmetrics = ["vdv"]\n[[parameter]]\n'
                         'key = "plant.ripple_scale"\ndistribution = "uniform"\nlow = 0.8\n'
                         'high = 1.2\n[requirements]\npeak_abs_accel = { max = 0.3 }\n')
    with pytest.raises(ProblemError) as e:
        load_problem(p)
    assert e.value.key == "requirements.peak_abs_accel" and "vdv" in e.value.allowed


# --- statistics -----------------------------------------------------------------------------

def test_wilson_interval_by_hand():
    # 7 of 10: the textbook Wilson score interval [0.3968, 0.8922]
    lo, hi = wilson_interval(7, 10)
    assert lo == pytest.approx(0.39677, abs=1e-5) and hi == pytest.approx(0.89221, abs=1e-5)
    z2 = 1.959963984540054 ** 2
    assert wilson_interval(0, 8) == (0.0, pytest.approx(z2 / (8 + z2)))
    assert wilson_interval(8, 8) == (pytest.approx(8 / (8 + z2)), 1.0)


def test_metric_stats_against_numpy():
    rng = np.random.default_rng(5)
    y = rng.normal(1.0, 0.2, 37)
    s = metric_stats(list(y), list(range(100, 137)), failed=3)
    assert s["mean"] == pytest.approx(statistics.fmean(y), rel=1e-12)
    assert s["std"] == pytest.approx(statistics.stdev(y), rel=1e-12)
    for q in (5, 50, 95):
        assert s[f"p{q}"] == pytest.approx(np.percentile(y, q), rel=1e-12)
    assert s["worst"] == max(y) and s["worst_sample"] == 100 + int(np.argmax(y))
    better = metric_stats(list(y), list(range(37)), 0, higher_is_better=True)
    assert better["worst"] == min(y)
    assert s["n"] == 37 and s["failed"] == 3


def _records():
    rng = np.random.default_rng(2)
    out = []
    for i in range(40):
        x = float(rng.uniform(0, 1))
        out.append({"sample": i, "status": "ok", "reason": None,
                    "values": {"a": x, "b": float(rng.uniform(0, 1))},
                    "metrics": {"start.s.peak_abs_accel": 0.1 + 0.4 * x},
                    "runs": {"start.s": None}})
    out[3]["runs"]["start.s"] = "the engine did not reach idle"
    out[3]["status"], out[3]["reason"] = "failed", "start.s: the engine did not reach idle"
    return out


def test_requirement_probability_counts_failed_runs_as_not_met():
    recs = _records()
    k = sum(1 for r in recs if r["runs"]["start.s"] is None
            and r["metrics"]["start.s.peak_abs_accel"] <= 0.3)
    p = requirement_probability(recs, "start.s", {"peak_abs_accel": {"max": 0.3}})
    assert p["met"] == k and p["n"] == 40 and p["probability"] == k / 40
    assert (p["low"], p["high"]) == wilson_interval(k, 40)


def test_summary_rank_sensitivity_finds_the_driving_parameter():
    recs = _records()
    s = summarise(recs, ["start.s"], ["peak_abs_accel"], {}, ["a", "b"], "rank", None, 0)
    st = s["stats"]["start"]["s"]["peak_abs_accel"]
    assert st["n"] == 39 and st["failed"] == 1
    sens = s["sensitivity"]["start"]["s"]["peak_abs_accel"]["indices"]
    assert sens["a"]["rho"] == pytest.approx(1.0)
    assert abs(sens["b"]["rho"]) < 0.5


def test_sobol_indices_of_an_additive_function():
    from hevopt.study.sampling import unit_design
    from hevopt.study.stats import sobol_sensitivity

    u = unit_design(2, 256, "sobol", 0, "sobol")
    y = 4 * u[:, 0] + 1 * u[:, 1]  # variances 16/12 and 1/12: S = 16/17 and 1/17
    problem = {"num_vars": 2, "names": ["a", "b"], "bounds": [[0, 1], [0, 1]]}
    s = sobol_sensitivity(problem, y, 0)
    assert s["a"]["ST"] == pytest.approx(16 / 17, abs=0.05)
    assert s["b"]["S1"] == pytest.approx(1 / 17, abs=0.05)


# --- solving: a failed sample, the tables, extract ------------------------------------------

@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """A two-sample study: one sample with a negative half-shaft stiffness (bad values)."""
    d = tmp_path_factory.mktemp("study")
    p = _study(d, 'events = ["start"]\nstrategies = ["compensation"]\n'
                  '[[parameter]]\nkey = "vehicle.compliance.k_Ds"\ndistribution = "grid"\n'
                  'values = [-100.0, 7700.0]\n'
                  '[[parameter]]\nkey = "plant.crank_error_deg"\ndistribution = "grid"\n'
                  'values = [3.0]\n'
                  '[requirements]\npeak_abs_accel = { max = 0.6 }\n', "two")
    out = d / "out"
    assert main(["solve", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    return p, out, json.loads((out / "result.json").read_text())


def test_a_failed_sample_is_counted_with_its_reason(solved):
    _, _, r = solved
    st = r["study"]
    assert st["samples"] == 2 and st["failed"] == 1
    assert st["failures"][0]["sample"] == 0 and "k_Ds" in st["failures"][0]["reason"]
    s = st["stats"]["start"]["compensation"]["peak_abs_accel"]
    assert s["n"] == 1 and s["failed"] == 1 and s["worst_sample"] == 1
    prob = st["probability"]["start"]["compensation"]
    assert prob["n"] == 2 and prob["met"] <= 1


def test_tables_have_one_row_per_sample(solved):
    import pyarrow.parquet as pq

    _, out, r = solved
    rows = pq.read_table(out / "samples.parquet").to_pylist()
    with open(out / "samples.csv", newline="") as fh:
        crow = list(csv.DictReader(fh))
    assert len(rows) == len(crow) == r["study"]["samples"]
    assert [x["sample"] for x in rows] == [0, 1]
    assert rows[0]["status"] == "failed" and rows[0]["start.compensation.peak_abs_accel"] is None
    assert rows[1]["start.compensation.peak_abs_accel"] == \
        r["study"]["stats"]["start"]["compensation"]["peak_abs_accel"]["worst"]
    assert float(crow[1]["start.compensation.peak_abs_accel"]) == \
        rows[1]["start.compensation.peak_abs_accel"]
    assert not any(p.name.endswith(".hevopt-study") for p in out.parent.iterdir())  # store gone


def test_extracted_sample_reproduces_its_row(solved, tmp_path):
    import pyarrow.parquet as pq

    _, out, _ = solved
    assert main(["study", "extract", str(out / "result.json"), "1", "--out",
                 str(tmp_path / "x")]) == 0
    files = sorted(p.name for p in (tmp_path / "x").iterdir())
    assert files == ["sample-1.toml", "vehicle.toml"]
    again = tmp_path / "again"
    assert main(["solve", str(tmp_path / "x" / "sample-1.toml"), "--out", str(again),
                 "--workers", "0", "--quiet", "--no-figures"]) == 0
    row = pq.read_table(again / "samples.parquet").to_pylist()[0]
    orig = pq.read_table(out / "samples.parquet").to_pylist()[1]
    keys = [k for k in orig if k not in ("sample", "wall_time_s")]
    assert {k: row[k] for k in keys} == {k: orig[k] for k in keys}
    assert main(["study", "extract", str(out / "result.json"), "5"]) == 2


def test_workers_option_is_for_studies_only(capsys):
    assert main(["solve", str(PROBLEMS / "paper-two-mass.toml"), "--workers", "2"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_cli_start_up_does_not_import_dask():
    import subprocess
    import sys

    code = ("import sys, hevopt.cli; hevopt.cli._parser(); "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


def test_nan_free_std_of_one_sample():
    s = metric_stats([0.5], [0], 0)
    assert s["std"] == 0.0 and not math.isnan(s["mean"])


def test_worker_context_builds_once_per_key():
    from hevopt.study.execute import worker_context

    calls = []

    def build():
        calls.append(1)
        return object()

    a = worker_context("test-key-a", build)
    assert worker_context("test-key-a", build) is a and len(calls) == 1
    worker_context("test-key-b", build)
    assert len(calls) == 2


def test_analysis_base_metrics_from_result_paths(tmp_path):
    """Another kind's sample is solved as the CLI would; the two-mass peak rises with k_Ds."""
    from hevopt.kinds.study import solve

    p = tmp_path / "an.toml"
    p.write_text(f'kind = "study"\nbase = "{PROBLEMS / "paper-two-mass.toml"}"\n'
                 f'vehicle = "{VEHICLE}"\nmetrics = ["two_mass.peak_hz"]\n[[parameter]]\n'
                 'key = "vehicle.compliance.k_Ds"\ndistribution = "grid"\n'
                 'values = [7000.0, 8100.0, 9000.0]\n')
    r = solve(load_problem(p))
    peaks = [rec["metrics"]["two_mass.peak_hz"] for rec in r.records]
    assert peaks[0] < peaks[1] < peaks[2]
    assert peaks[1] == pytest.approx(5.44, abs=0.01)  # the calibrated vehicle's peak
    bad = tmp_path / "bad.toml"
    bad.write_text(p.read_text().replace('"two_mass.peak_hz"', '"two_mass.peak_khz"'))
    with pytest.raises(ProblemError) as e:
        solve(load_problem(bad))
    assert e.value.key == "metrics" and e.value.value == "two_mass.peak_khz"


def test_retune_on_the_nominal_vehicle_is_the_shipped_controller(tmp_path):
    from hevopt.kinds.study import solve

    body = ('events = ["start"]\nstrategies = ["compensation"]\n[[parameter]]\n'
            'key = "vehicle.inertia.mass_kg"\ndistribution = "grid"\n'
            'values = [1500.0, 1800.0]\n')
    shipped = solve(load_problem(_study(tmp_path, body, "a"))).records
    retuned = solve(load_problem(_study(tmp_path, "retune = true\n" + body, "b"))).records
    assert shipped[0]["metrics"] == retuned[0]["metrics"]  # 1500 kg: the nominal car
    assert shipped[1]["metrics"] != retuned[1]["metrics"]  # 1800 kg: plan made for it


def test_store_keeps_whole_records_and_refuses_another_study(tmp_path):
    from hevopt.study.store import SampleStore, store_dir

    folder = store_dir(tmp_path / "results" / "x")
    assert folder == tmp_path / "results" / ".x.hevopt-study"
    s = SampleStore(folder, "d1", resume=False)
    for i in range(3):
        s.add({"sample": i, "status": "ok", "values": {"a": 0.1 * i}, "metrics": {}})
    s.close()
    with open(folder / "samples.jsonl", "a") as fh:
        fh.write('{"sample": 3, "sta')  # the torn line of a run killed mid-write
    again = SampleStore(folder, "d1", resume=True)
    assert sorted(again.records) == [0, 1, 2] and again.records[2]["values"]["a"] == 0.1 * 2
    again.add({"sample": 3, "status": "ok", "values": {"a": 0.3}, "metrics": {}})
    again.close()
    assert sorted(SampleStore(folder, "d1", resume=True).records) == [0, 1, 2, 3]
    with pytest.raises(ProblemError, match="another study"):
        SampleStore(folder, "d2", resume=True)
    fresh = SampleStore(folder, "d2", resume=False)
    assert fresh.records == {}
    fresh.remove()
    assert not folder.exists()


def test_a_vehicle_mass_sample_moves_the_vehicle_plants_body_too():
    """``vehicle.inertia.mass_kg`` on a vehicle with the vehicle plant's tables: the body takes
    the payload (as the robustness study's mass_scale does), unless the study sets the body's
    mass itself; the powertrain keeps its own."""
    import tomllib

    veh = tomllib.loads((PROBLEMS / "reference-vehicle.toml").read_text())
    m0, body0 = veh["inertia"]["mass_kg"], veh["body"]["mass_kg"]
    _, v, _ = apply_sample({}, veh, {"vehicle.inertia.mass_kg": m0 + 120.0})
    assert v["inertia"]["mass_kg"] == m0 + 120.0
    assert v["body"]["mass_kg"] == pytest.approx(body0 + 120.0)
    assert v["powertrain"]["mass_kg"] == veh["powertrain"]["mass_kg"]
    _, v, _ = apply_sample({}, veh, {"vehicle.inertia.mass_kg": m0 + 120.0,
                                     "vehicle.body.mass_kg": 1000.0})
    assert v["body"]["mass_kg"] == 1000.0
    assert veh["body"]["mass_kg"] == body0  # the caller's tables are not changed


def test_samples_run_on_the_plant_and_sensors_the_base_names(tmp_path):
    """A study runs each sample as the CLI runs its base: paper-start-stop.toml is on the vehicle
    plant, so a sample at the nominal numbers gives the vehicle plant's peak (and its paths),
    not the torsional chain's."""
    import hevopt
    from hevopt.plant import PlantConfig
    from hevopt.simulate import EventSpec, event_setup, run_event
    from hevopt.strategies import Strategy

    assert load_problem(BASE).spec.plant.is_vehicle
    p = _study(tmp_path, 'events = ["start"]\nstrategies = ["uncontrolled"]\n'
                         'metrics = ["peak_abs_accel", "peak_abs_accel_mounts"]\n'
                         '[[parameter]]\nkey = "plant.ripple_scale"\ndistribution = "grid"\n'
                         'values = [1.0]\n')
    out = tmp_path / "out"
    assert main(["solve", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    stats = json.loads((out / "result.json").read_text())["study"]["stats"]["start"]
    got = stats["uncontrolled"]
    base = load_problem(BASE)
    want = run_event(event_setup(base.spec.events["start"], hevopt.reference_vehicle(),
                                 base.spec.plant), Strategy("uncontrolled")).metrics
    driveline = run_event(event_setup(EventSpec("start"), hevopt.reference_vehicle(),
                                      PlantConfig()), Strategy("uncontrolled")).metrics
    assert got["peak_abs_accel"]["p50"] == pytest.approx(want.peak_abs_accel, rel=1e-12)
    assert got["peak_abs_accel_mounts"]["p50"] == pytest.approx(want.peak_abs_accel_mounts)
    assert abs(want.peak_abs_accel - driveline.peak_abs_accel) > 1e-3


def test_a_torque_ocp_sample_skips_the_sweep_no_metric_reads():
    from hevopt.study.run import without_unread_sweep

    problem = load_problem(PROBLEMS / "crank-ocp.toml")
    assert problem.spec.pareto_crank_times_s == (0.35, 0.5, 0.7)
    lean = without_unread_sweep(problem, ("ocp.objective", "ocp.iterations"))
    assert lean.spec.pareto_crank_times_s == ()
    assert lean.spec.ocp == problem.spec.ocp and lean.vehicle == problem.vehicle
    kept = without_unread_sweep(problem, ("ocp.objective", "pareto.0.objective"))
    assert kept is problem


def test_a_metric_in_words_keeps_its_words_in_the_sample_tables(tmp_path):
    from hevopt.study.tables import sample_table, write_csv

    records = [{"sample": i, "status": "ok", "values": {"vehicle.inertia.mass_kg": m},
                "metrics": {"ocp.stats.resolve.mode": mode, "ocp.iterations": its}}
               for i, (m, mode, its) in enumerate([(1450.0, "warm", 5), (1750.0, "cold", 95)])]
    records.append({"sample": 2, "status": "failed", "reason": "no solution",
                    "values": {"vehicle.inertia.mass_kg": 1600.0}})
    table = sample_table(records, ["vehicle.inertia.mass_kg"],
                         ["ocp.stats.resolve.mode", "ocp.iterations"], [])
    assert table.column("ocp.stats.resolve.mode").to_pylist() == ["warm", "cold", None]
    assert table.column("ocp.iterations").to_pylist() == [5.0, 95.0, None]
    with open(write_csv(table, tmp_path / "samples.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["ocp.stats.resolve.mode"] for r in rows] == ["warm", "cold", ""]
