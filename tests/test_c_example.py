"""examples/c/main.c, the C export guide's example, against the Python reference.

A catalogue tuning problem's gains are exported with the prefix the example uses, the example
is compiled with the strict flags and fed sensor-like samples; every column it prints equals
what the Python reference gives (hevopt.runtime.GainController, the gear set's model for the
relative speed) to 1e-12 relative.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.gains import load_gains
from hevopt.models.gearset import gearset_inverse_kinematics
from hevopt.runtime import GainController

CC = shutil.which("cc") or shutil.which("gcc")
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "c" / "main.c"
PREFIX = "drive_ctrl"  # the example's (its build line in its header comment)
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")


@pytest.fixture(scope="module")
def gains_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tuning")
    assert main(["solve", str(PROBLEMS / "fixed-gain-evaluation.toml"), "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    return out / "gains.json"


@pytest.fixture(scope="module")
def example(gains_file, tmp_path_factory) -> Path:
    """The example compiled against the export (``--prefix drive_ctrl``)."""
    build = tmp_path_factory.mktemp("c-example")
    gen = build / "gen"
    assert main(["export", "c", str(gains_file), "--out", str(gen), "--prefix", PREFIX]) == 0
    exe = build / "damping"
    res = subprocess.run([CC, *FLAGS, "-I", str(gen), "-o", str(exe), str(EXAMPLE),
                          str(gen / f"{PREFIX}.c")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return exe


def _samples(gains_file: Path) -> np.ndarray:
    """The example's own samples (examples/c/samples.py, what its build line feeds it)."""
    spec = importlib.util.spec_from_file_location("c_samples", EXAMPLE.parent / "samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.samples(str(gains_file))


def _relative_speed(gains, rows: np.ndarray) -> np.ndarray:
    """w_rel = w_d - w_b from the motor and wheel speeds, by hevopt's gear-set model."""
    act = gains.actuation
    _, w_r = gearset_inverse_kinematics().map(len(rows))(act.i01, act.i02, rows[None, :, 0],
                                                        rows[None, :, 1])
    return np.array(ca.DM(w_r)).ravel() / act.eta - rows[:, 2]


def _controller(gains, rows: np.ndarray, w_rel: np.ndarray) -> np.ndarray:
    """The columns after w_rel, by the Python reference fed the same w_rel."""
    ctrl = GainController(gains)
    out = []
    for k, row in enumerate(rows):
        u, fb = ctrl.step([w_rel[k]])
        comp = ctrl.ripple_compensation(float(row[5]))
        cmd = ctrl.saturate([float(row[3 + m]) + comp[m] + fb[m] for m in range(2)])
        out.append([u[0], fb[0], fb[1], cmd[0], cmd[1]])
    return np.array(out)


def test_example_matches_the_python_reference(gains_file, example):
    gains = load_gains(gains_file)
    rows = _samples(gains_file)
    stdin = "\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n"
    res = subprocess.run([str(example)], input=stdin, capture_output=True, text=True,
                         check=True)
    lines = res.stdout.splitlines()
    head = lines[0].split()
    assert head[0] == "ratios"
    # the example's gear ratios are those of the vehicle the gains were tuned on
    np.testing.assert_allclose([float(v) for v in head[1:]],
                               [gains.actuation.i01, gains.actuation.i02, gains.actuation.eta],
                               rtol=1e-15)
    got = np.array([[float(v) for v in line.split()] for line in lines[1:]])
    assert got.shape == (len(rows), 6)
    # sensors -> w_rel: the model's kinematics, to 1e-12 of the speeds it is the difference of
    w_d = rows[:, 2] + got[:, 0]
    np.testing.assert_allclose(got[:, 0], _relative_speed(gains, rows), rtol=0.0,
                               atol=1e-12 * np.abs(w_d).max())
    # w_rel -> feedback, compensation, references, saturation: the runtime, to 1e-12 relative
    # (printed with 17 digits, so the C's w_rel reaches the reference exactly)
    np.testing.assert_allclose(got[:, 1:], _controller(gains, rows, got[:, 0]), rtol=1e-12,
                               atol=0.0)
    # the run exercises what the example shows: the feedback acting, both motors clipped
    assert np.abs(got[:, 1]).max() > 10.0
    for m, lim in enumerate(gains.actuation.motor_torque_limits_nm):
        assert np.abs(got[:, 4 + m]).max() == lim


def test_example_refuses_a_controller_it_was_not_written_for(tmp_path):
    """A state-feedback export (several inputs) stops the build with the example's message."""
    out = tmp_path / "lmi"
    assert main(["solve", str(PROBLEMS / "lmi-two-mass.toml"), "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    gen = tmp_path / "gen"
    assert main(["export", "c", str(out / "gains.json"), "--out", str(gen), "--prefix",
                 PREFIX]) == 0
    res = subprocess.run([CC, *FLAGS, "-I", str(gen), "-c", "-o", str(tmp_path / "m.o"),
                          str(EXAMPLE)], capture_output=True, text=True)
    assert res.returncode != 0 and "relative-speed feedback" in res.stderr
