"""Generated C runs the gains file's controller sample for sample like the Python reference."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.gains import load_gains
from hevopt.problem import is_problem_file, load_problem
from hevopt.runtime import GainController

CC = shutil.which("cc") or shutil.which("gcc")
TUNING = sorted(p for p in PROBLEMS.glob("*.toml")
                if is_problem_file(p) and load_problem(p).kind == "gain-tuning")

HARNESS = r"""
#include <stdio.h>
#include "hevopt_ctrl.h"
int main(void) {
    hevopt_ctrl_state s;
    double y[HEVOPT_CTRL_NY], u[HEVOPT_CTRL_NU], m[HEVOPT_CTRL_NM], r[2], dte;
    int i;
    hevopt_ctrl_init(&s);
    for (;;) {
        for (i = 0; i < HEVOPT_CTRL_NY; ++i) if (scanf("%lf", &y[i]) != 1) return 0;
        if (scanf("%lf", &dte) != 1) return 1;
        hevopt_ctrl_step(&s, y, u, m);
        hevopt_ctrl_ripple_compensation(dte, r);
        for (i = 0; i < HEVOPT_CTRL_NU; ++i) printf("%.17g ", u[i]);
        for (i = 0; i < HEVOPT_CTRL_NM; ++i) printf("%.17g ", m[i]);
        printf("%.17g %.17g ", r[0], r[1]);
        for (i = 0; i < HEVOPT_CTRL_NM; ++i) m[i] = 1e4 * (m[i] + 1.0);
        hevopt_ctrl_saturate(m);
        for (i = 0; i < HEVOPT_CTRL_NM; ++i) printf("%.17g ", m[i]);
        printf("\n");
    }
}
"""


@pytest.fixture(scope="module", params=TUNING, ids=lambda p: p.stem)
def gains_file(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param.stem)
    assert main(["solve", str(request.param), "--out", str(out), "--quiet", "--no-figures"]) == 0
    return out / "gains.json"


def test_catalogue_has_gain_tuning_problems():
    assert TUNING


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
def test_generated_c_matches_python(gains_file, tmp_path):
    _check_against_python(gains_file, tmp_path)


def _check_against_python(gains_file, tmp_path):
    """Export, compile with the strict flags and run the C against runtime.GainController."""
    assert main(["export", "c", str(gains_file), "--out", str(tmp_path)]) == 0
    (tmp_path / "main.c").write_text(HARNESS)
    exe = tmp_path / "ctrl"
    subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-o", str(exe), str(tmp_path / "main.c"), str(tmp_path / "hevopt_ctrl.c")],
                   check=True, cwd=tmp_path, capture_output=True, text=True)
    gains = load_gains(gains_file)
    ny = len(gains.controller.inputs)
    rng = np.random.default_rng(7)
    # a recorded-like input: a decaying 5.44 Hz oscillation of the inputs plus noise
    t = np.arange(3000) * gains.discrete.sample_time_s
    y = (np.sin(2 * np.pi * 5.44 * t)[:, None] * np.exp(-t)[:, None] * rng.uniform(0.5, 2, ny)
         + 0.05 * rng.normal(size=(t.size, ny)))
    dte = 40.0 * np.sin(2 * np.pi * 10.0 * t)
    stdin = "\n".join(" ".join(repr(float(v)) for v in [*row, d]) for row, d in zip(y, dte, strict=True))
    res = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    got = np.array([[float(v) for v in line.split()] for line in res.stdout.splitlines()])
    ctrl = GainController(gains)
    want = []
    for row, d in zip(y, dte, strict=True):
        u, m = ctrl.step(row)
        sat = ctrl.saturate([1e4 * (v + 1.0) for v in m])
        want.append([*u, *m, *ctrl.ripple_compensation(d), *sat])
    want = np.array(want)
    assert got.shape == want.shape
    scale = np.maximum(np.abs(want), 1e-300)
    rel = np.abs(got - want) / scale
    rel[np.abs(want) < 1e-280] = np.abs(got - want)[np.abs(want) < 1e-280]
    assert rel.max() <= 1e-12
    assert np.any(np.abs(want[:, 0]) > 0)  # the controller did something
    return y, got


FIXED = (PROBLEMS / "fixed-gain-evaluation.toml").read_text()


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("delay", [0, 1, 2])
def test_delay_samples_export_and_run(tmp_path, delay):
    """Delay 0 (no state) to 2: the C compiles with -Wextra -Werror and delays by `delay`."""
    (tmp_path / "reference-vehicle.toml").write_text(
        (PROBLEMS / "reference-vehicle.toml").read_text())
    assert "delay_samples = 1\n" in FIXED
    (tmp_path / "p.toml").write_text(FIXED.replace("delay_samples = 1\n",
                                                   f"delay_samples = {delay}\n"))
    out = tmp_path / "out"
    assert main(["solve", str(tmp_path / "p.toml"), "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    gains = load_gains(out / "gains.json")
    d = gains.discrete
    assert d.delay_samples == delay and len(d.state_space.A) == delay
    lag = f"y[k-{delay}]" if delay else "y[k]"
    assert d.difference_equation == f"u[k] = -150.0 * {lag}"
    assert d.transfer_function.num == (0.0,) * delay + (-150.0,)
    y, got = _check_against_python(out / "gains.json", tmp_path / "c")
    # u[k] = -150 y[k - delay]: the C output is the input shifted by `delay` samples
    assert np.all(got[:delay, 0] == 0.0)
    assert np.array_equal(got[delay:, 0], -150.0 * y[: y.shape[0] - delay, 0])


def test_generated_source_has_no_allocation_or_globals(gains_file, tmp_path):
    main(["export", "c", str(gains_file), "--out", str(tmp_path)])
    src = (tmp_path / "hevopt_ctrl.c").read_text()
    assert "malloc" not in src and "static" not in src
    # every top-level line is a function header, a brace, an include, a comment or blank
    for line in src.splitlines():
        if line and not line.startswith((" ", "{", "}", "#", "/*", "void ")):
            pytest.fail(f"unexpected top-level line: {line}")


def test_export_rejects_a_tampered_file(gains_file, tmp_path, capsys):
    doc = json.loads(gains_file.read_text())
    doc["discrete"]["sample_time_s"] = -1.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["export", "c", str(bad), "--out", str(tmp_path / "c")]) == 2
    assert "sample_time_s" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
