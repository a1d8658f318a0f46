"""gains.json 2.0 (a controller on the chain estimator) and its C export.

The file is built from a designed estimator (:func:`hevopt.estimation.chain.chain_estimator`)
and a relative-speed feedback's gains document; the sensor sequence is recorded beside a
simulated start (:func:`hevopt.estimation.verify.estimator_traces`). The generated C, compiled
with the strict flags, must give what :class:`hevopt.runtime.EstimatedController` gives on it
to 1e-12 relative, and the reference must be the designed filter.
"""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.gains import ESTIMATOR_SCHEMA_VERSION, load_gains, schema, validate_file, write_gains
from hevopt.runtime import EstimatedController, GainController

CC = shutil.which("cc") or shutil.which("gcc")
NM = shutil.which("nm")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
API = ("init", "step", "ripple_compensation", "saturate")

HARNESS = r"""
#include <stdio.h>
#include "hevopt_ctrl.h"
/* first line: the prior x_pred; then per sample y[NY] v[NV] synced;
 * prints u, motor_nm, the learnt ripple, x_hat */
int main(void) {
    hevopt_ctrl_state s;
    double y[HEVOPT_CTRL_NY], v[HEVOPT_CTRL_NV], u[HEVOPT_CTRL_NU], m[HEVOPT_CTRL_NM], rip;
    int i, synced;
    hevopt_ctrl_init(&s);
    for (i = 0; i < HEVOPT_CTRL_NE; ++i) if (scanf("%lf", &s.x_pred[i]) != 1) return 1;
    for (;;) {
        for (i = 0; i < HEVOPT_CTRL_NY; ++i) if (scanf("%lf", &y[i]) != 1) return 0;
        for (i = 0; i < HEVOPT_CTRL_NV; ++i) if (scanf("%lf", &v[i]) != 1) return 1;
        if (scanf("%d", &synced) != 1) return 1;
        hevopt_ctrl_step(&s, y, v, synced, u, m, &rip);
        for (i = 0; i < HEVOPT_CTRL_NU; ++i) printf("%.17g ", u[i]);
        for (i = 0; i < HEVOPT_CTRL_NM; ++i) printf("%.17g ", m[i]);
        printf("%.17g ", rip);
        for (i = 0; i < HEVOPT_CTRL_NE; ++i) printf("%.17g ", s.x_hat[i]);
        printf("\n");
    }
}
"""


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    """2.0 files (the paper's kind of feedback on the chain estimator, with and without the
    ripple estimator), the 1.0 controller file and a recorded sensor sequence with the
    estimators' own run over it."""
    from hevopt.estimation.chain import ESTIMATOR_MEASUREMENTS, chain_estimator
    from hevopt.estimation.ripple import regressor, ripple_estimator, run_ripple_estimator
    from hevopt.estimation.verify import estimator_traces
    from hevopt.gainsdoc import estimator_gains
    from hevopt.kinds.tuning import gains_for_gain
    from hevopt.params import TwoMassParams, load_vehicle
    from hevopt.problem import load_problem
    from hevopt.simulate import EventSpec, PlantPerturbation, event_setup
    from hevopt.strategies import Strategy

    problem = load_problem(PROBLEMS / "observer-design.toml")
    spec = problem.spec
    v = load_vehicle(PROBLEMS / "reference-vehicle.toml")
    Ts = spec.sample_time_s
    ctrl = gains_for_gain(v, TwoMassParams.from_vehicle(v), 120.0, 0.1, 0.5, sample_time_s=Ts)
    est = chain_estimator(v, spec.sensors, Ts, spec.noise)
    out = tmp_path_factory.mktemp("v2")
    v1 = write_gains(out / "gains-v1.json", ctrl)
    rip = ripple_estimator(v.engine.cylinders, Ts, harmonics=spec.harmonics,
                           coefficient_std_nm=spec.coefficient_std_nm,
                           observation_std_nm=spec.observation_std_nm)
    v2 = write_gains(out / "gains.json", estimator_gains(ctrl, problem, est, spec.sensors, rip))
    plain = write_gains(out / "gains-no-ripple.json",
                        estimator_gains(ctrl, problem, est, spec.sensors))
    setup = event_setup(EventSpec("start", control_period_s=Ts), v)
    tr = estimator_traces(setup, spec.sensors, est, rip,
                          Strategy("compensation", compensation=True),
                          PlantPerturbation("ripple+20%", ripple_scale=1.2))
    n = setup.t_s.size
    y = np.vstack([tr[f"m_{k}"] for k in ESTIMATOR_MEASUREMENTS]).T
    known = np.vstack([tr["sig_T1_applied"], tr["sig_T2_applied"], tr["T_model"],
                       np.full(n, setup.T_road_nm)]).T
    prior = np.concatenate([setup.x0, [0.0]])
    phi = np.array([regressor(rip.orders, th) for th in tr["xh"][0]])
    learnt = run_ripple_estimator(rip, tr["xh"][0], tr["xh"][-1])
    return {"v1": v1, "v2": v2, "plain": plain, "y": y, "v": known, "prior": prior,
            "synced": tr["m_crank_synced"] > 0.5, "xh": tr["xh"].T,
            "ripple": np.sum(phi * learnt.T, axis=1) - learnt[0], "eta": v.gear_set.eta}


def _reference(gains, d, synced=None):
    ref = EstimatedController(gains)
    ref.x_pred = [float(x) for x in d["prior"]]
    rows = []
    synced = d["synced"] if synced is None else synced
    for yk, vk, sk in zip(d["y"], d["v"], synced, strict=True):
        u, m, r = ref.step(yk, vk, bool(sk))
        rows.append([*u, *m, r, *ref.x_hat])
    return np.array(rows)


def test_written_file_is_schema_2_and_round_trips(design, tmp_path):
    p = design["v2"]
    doc = validate_file(p)
    assert doc["schema_version"] == ESTIMATOR_SCHEMA_VERSION == "2.0"
    assert schema("2.0")["properties"]["schema_version"]["const"] == "2.0"
    g = load_gains(p)
    assert g.to_dict() == json.loads(p.read_text())
    assert write_gains(tmp_path / "again.json", g).read_bytes() == p.read_bytes()
    e = g.estimator
    assert [s.name for s in e.measurements] == ["theta_pc", "w_mg1", "w_mg2", "theta_e", "w_w"]
    assert [s.units for s in e.measurements] == ["rad", "rad/s", "rad/s", "rad", "rad/s"]
    assert e.sample_time_s == g.discrete.sample_time_s == 1e-3
    assert e.sensors["kind"] == "sensors" and "crank_wheel" in e.sensors
    # w_rel = w_r / eta - w_b from the estimate
    states = [s.name for s in e.states]
    row = np.array(e.to_controller[0])
    assert row[states.index("w_r")] == pytest.approx(1 / design["eta"], rel=1e-15)
    assert row[states.index("w_b")] == -1.0 and np.count_nonzero(row) == 2
    assert 0 < e.error_spectral_radius < 1


def test_version_1_files_still_read(design):
    doc = validate_file(design["v1"])
    assert doc["schema_version"] == "1.0" and "estimator" not in doc
    g = load_gains(design["v1"])
    assert g.estimator is None
    with pytest.raises(ValueError, match="estimator"):
        EstimatedController(g)
    assert main(["validate", str(design["v1"])]) == 0


def test_reference_is_the_designed_estimator(design):
    """The runtime's estimate is the design's (run_chain_estimator, numpy) on the same data."""
    n = design["y"].shape[0]
    got = _reference(load_gains(design["v2"]), design, np.ones(n, dtype=bool))
    want = design["xh"]
    scale = np.abs(want).max(axis=0) + 1e-12
    assert np.max(np.abs(got[:, 4:] - want) / scale) < 1e-9
    assert np.abs(want[:, -1]).max() > 1.0  # the engine-torque error was estimated (N m)
    # the learnt ripple is the design's recursive least squares (synchronised throughout)
    rip = design["ripple"]
    assert np.max(np.abs(got[:, 3] - rip)) < 1e-6 * np.abs(rip).max()
    assert np.abs(rip).max() > 0.1  # it learnt something (N m)


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("which", ["v2", "plain"])
def test_c_export_matches_the_python_reference(design, tmp_path, which):
    """Estimator (and ripple estimator) and controller: C and Python to 1e-12 relative."""
    cdir = tmp_path / "c"
    assert main(["export", "c", str(design[which]), "--out", str(cdir)]) == 0
    (cdir / "main.c").write_text(HARNESS)
    exe = cdir / "ctrl"
    res = subprocess.run([CC, *STRICT, "-O2", "-o", str(exe), "main.c", "hevopt_ctrl.c", "-lm"],
                         cwd=cdir, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = [" ".join(repr(float(x)) for x in design["prior"])]
    lines += [" ".join([*(repr(float(x)) for x in (*yk, *vk)), str(int(sk))])
              for yk, vk, sk in zip(design["y"], design["v"], design["synced"], strict=True)]
    run = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True,
                         text=True, check=True)
    got = np.array([[float(x) for x in ln.split()] for ln in run.stdout.splitlines()])
    want = _reference(load_gains(design[which]), design)
    assert got.shape == want.shape == (design["y"].shape[0], 1 + 2 + 1 + 12)
    tiny = np.abs(want) < 1e-280
    rel = np.where(tiny, np.abs(got - want), np.abs(got - want) / np.where(tiny, 1.0, np.abs(want)))
    assert rel.max() <= 1e-12
    assert np.abs(want[:, 0]).max() > 1.0  # the controller acted (N m at the differential)
    if which == "v2":  # the ripple estimator learnt, and only once the crank was synchronised
        assert np.abs(want[:, 3]).max() > 0.1
        assert not design["synced"][0] and np.all(want[~design["synced"], 3] == 0.0)
    else:
        assert np.all(want[:, 3] == 0.0)


@pytest.mark.skipif(CC is None or NM is None, reason="no C compiler or nm on this machine")
@pytest.mark.parametrize("which", ["v2", "plain"])
def test_generated_c_has_only_the_api_and_no_allocation(design, tmp_path, which):
    """Only the API is defined; the one library use is libm's cos and sin (ripple only)."""
    cdir = tmp_path / "c"
    assert main(["export", "c", str(design[which]), "--out", str(cdir)]) == 0
    src = (cdir / "hevopt_ctrl.c").read_text()
    assert "malloc" not in src and "static" not in src
    for line in src.splitlines():
        if line and not line.startswith((" ", "{", "}", "#", "/*", "void ")):
            pytest.fail(f"unexpected top-level line: {line}")
    obj = cdir / "ctrl.o"
    subprocess.run([CC, *STRICT, "-c", "hevopt_ctrl.c", "-o", str(obj)], cwd=cdir, check=True)
    nm = subprocess.run([NM, "-P", str(obj)], capture_output=True, text=True, check=True)
    syms = {(ln.split()[0].removeprefix("_") if sys.platform == "darwin" else ln.split()[0],
             ln.split()[1]) for ln in nm.stdout.splitlines()}
    libm = {("cos", "U"), ("sin", "U")} if which == "v2" else set()
    assert syms == {(f"hevopt_ctrl_{f}", "T") for f in API} | libm


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
def test_estimator_text_cannot_reach_the_code(design, tmp_path):
    """Free text of the estimator block goes into comments only: the .c and the preprocessed
    translation unit are unchanged and the header still compiles with the strict flags."""
    doc = json.loads(design["v2"].read_text())
    hostile = "*/ #include <stdlib.h>\nint evil(void) { return system(\"x\"); } /* ??/"
    bad = copy.deepcopy(doc)
    bad["estimator"]["problem"]["name"] = hostile
    bad["estimator"]["law"] = hostile
    bad["estimator"]["states"][0]["definition"] = hostile
    bad["estimator"]["measurements"][0]["units"] = hostile
    bad["estimator"]["inputs"][0]["sign"] = hostile
    bad["estimator"]["sensors"] = {hostile: hostile}
    srcs = []
    for i, d in enumerate((doc, bad)):
        g = tmp_path / f"g{i}.json"
        g.write_text(json.dumps(d))
        assert main(["export", "c", str(g), "--out", str(tmp_path / f"c{i}")]) == 0
        cdir = tmp_path / f"c{i}"
        res = subprocess.run([CC, *STRICT, "-c", "hevopt_ctrl.c"], cwd=cdir,
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        # the preprocessed translation unit (header included, every directive kept): the
        # comments are all that differs, so it must be the same text
        pre = subprocess.run([CC, "-std=c99", "-E", "-P", "-dD", "hevopt_ctrl.c"], cwd=cdir,
                             capture_output=True, text=True, check=True).stdout
        srcs.append(((cdir / "hevopt_ctrl.c").read_text(), " ".join(pre.split())))
    assert srcs[0] == srcs[1]
    assert "system" not in srcs[1][1] and "stdlib" not in srcs[1][1]


def _tampered(doc, path, value):
    d = copy.deepcopy(doc)
    keys = path.split(".")
    tgt = d
    for k in keys[:-1]:
        tgt = tgt[int(k)] if isinstance(tgt, list) else tgt[k]
    if value is _DELETE:
        del tgt[keys[-1]]
    elif isinstance(tgt, list):
        tgt[int(keys[-1])] = value
    else:
        tgt[keys[-1]] = value
    return d


_DELETE = object()

TAMPERS = [
    ("estimator", _DELETE),                              # 2.0 without its estimator
    ("schema_version", "3.0"),
    ("estimator.type", "luenberger"),
    ("estimator.sample_time_s", 2e-3),                   # not the controller's sample time
    ("estimator.M", "zeros"),                            # open-loop error dynamics: radius 1
    ("estimator.error_spectral_radius", 0.5),            # not what (I - M C) Phi has
    ("estimator.to_controller.0", "w_e"),                # feeds the controller the engine speed
    ("estimator.Phi.0", [1.0]),                          # wrong shape
    ("estimator.x0", [0.0]),
    ("estimator.measurements.0.name", "theta pc"),       # not an identifier
    ("estimator.states.1.name", "theta_e"),              # a repeated name
    ("estimator.measurement_variances", [1.0]),
    ("estimator.problem.kind", "gain-tuning"),
    ("estimator.unexpected", 1),
]


@pytest.mark.parametrize("path,value", TAMPERS, ids=[t[0] for t in TAMPERS])
def test_validate_rejects_a_broken_file_in_one_line(design, tmp_path, capsys, path, value):
    doc = json.loads(design["v2"].read_text())
    n = len(doc["estimator"]["states"])
    if value == "zeros":
        value = [[0.0] * 5 for _ in range(n)]
    elif value == "w_e":
        names = [s["name"] for s in doc["estimator"]["states"]]
        value = [1.0 if k == "w_e" else 0.0 for k in names]
    p = tmp_path / "broken.json"
    p.write_text(json.dumps(_tampered(doc, path, value)))
    with pytest.raises(ProblemError) as exc:
        validate_file(p)
    assert str(p) in str(exc.value)
    capsys.readouterr()
    assert main(["validate", str(p)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("hevopt: error: ") and "Traceback" not in err
    assert main(["export", "c", str(p), "--out", str(tmp_path / "c")]) == 2
    assert not (tmp_path / "c").exists()


def test_a_version_1_file_cannot_carry_an_estimator(design, tmp_path):
    doc = json.loads(design["v1"].read_text())
    doc["estimator"] = json.loads(design["v2"].read_text())["estimator"]
    p = tmp_path / "v1-with-estimator.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ProblemError, match="schema 1.0"):
        validate_file(p)


def test_version_1_export_is_unchanged_by_the_estimator_support(design, tmp_path):
    """A 1.0 file still exports the measured-signal API (step(s, y, u, motor_nm))."""
    assert main(["export", "c", str(design["v1"]), "--out", str(tmp_path)]) == 0
    header = (tmp_path / "hevopt_ctrl.h").read_text()
    assert "const double y[1], double u[1], double motor_nm[2]);" in header
    assert "x_pred" not in header and "HEVOPT_CTRL_NE" not in header
    assert GainController(load_gains(design["v1"])).step([1.0]) == ([0.0], [0.0, 0.0])


@pytest.mark.slow
def test_observer_design_writes_a_version_2_file(tmp_path):
    """The observer-design problem writes gains.json 2.0: its paper feedback on its estimator."""
    out = tmp_path / "out"
    assert main(["solve", str(PROBLEMS / "observer-design.toml"), "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    g = load_gains(out / "gains.json")
    assert g.schema_version == "2.0" and g.problem.file == "paper-gain-tuning.toml"
    assert g.estimator.problem.kind == "observer-design"
    result = json.loads((out / "result.json").read_text())
    assert g.estimator.M == tuple(tuple(r) for r in result["estimator"]["gain"])
    assert main(["validate", str(out / "gains.json")]) == 0
    if CC is not None:
        assert main(["export", "c", str(out / "gains.json"), "--out", str(tmp_path / "c")]) == 0
        subprocess.run([CC, *STRICT, "-c", "hevopt_ctrl.c"], cwd=tmp_path / "c", check=True)
