"""The two-mass resonance peak, open and closed loop: closed form against dense evaluation."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.analysis import (
    peak_band,
    resonance_peak,
    two_mass_gain,
    two_mass_matrices,
    two_mass_rational,
)
from hevopt.cli import main
from hevopt.errors import NoSolutionError
from hevopt.problem import load_problem

ZETAS = [1e-7, 1e-5, 1e-3, 0.03, 0.1, 0.3, 0.7, 1.0, 3.0, 10.0]


def _with_zeta(tm, zeta, f=0.0):
    """``tm`` with c_b set so that the elastic pair of the loop with gain f has damping
    ratio zeta (when f alone does not already damp it more)."""
    inv = 1 / tm.J_d + 1 / tm.J_b
    w0 = math.sqrt(tm.k_b * inv)
    c_b = max((2 * zeta * w0 - f / tm.J_d) / inv, 1e-12)
    return replace(tm, c_b=c_b)


def _dense_gain(tm, f, freq_hz):
    """|G| from the state-space matrices by complex solves, numpy only (independent of the
    closed form and of CasADi's real-arithmetic solve)."""
    A, B, C, _, _ = two_mass_matrices(tm, f)
    s = 2j * math.pi * np.asarray(freq_hz)
    M = s[:, None, None] * np.eye(3)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B, (s.size, 3, 1)))
    return np.abs((C @ x)[:, 0, 0])


def _dense_peak(tm, f, band):
    """Largest |G| on a grid over the band that also resolves the damped peak: log-spaced over
    the band plus a patch of +/- 40 half-widths around the undamped mode."""
    lo, hi = band
    inv = 1 / tm.J_d + 1 / tm.J_b
    w0 = math.sqrt(tm.k_b * inv)
    zeta = (tm.c_b * inv + f / tm.J_d) / (2 * w0)
    fm = w0 / (2 * math.pi)
    patch = fm * (1 + np.linspace(-40, 40, 40001) * min(zeta, 0.02))
    grid = np.concatenate([np.geomspace(lo, hi, 20001), patch[(patch > lo) & (patch < hi)]])
    grid.sort()
    g = _dense_gain(tm, f, grid)
    k = int(np.argmax(g))
    return grid[k], g[k], k in (0, grid.size - 1), zeta


def test_closed_form_is_the_casadi_model(two_mass):
    """The rational |G|^2 = P/Q of the peak is the model's |G|, open and closed loop: numpy's
    complex solves of the state-space model and CasADi's."""
    rng = np.random.default_rng(11)
    for _ in range(30):
        tm = two_mass.scaled(k_b=10 ** rng.uniform(-2, 2), c_b=10 ** rng.uniform(-2, 1),
                             J_d=10 ** rng.uniform(-1, 1))
        f = float(rng.choice([0.0, 10 ** rng.uniform(0, 3)]))
        freq = np.geomspace(*peak_band(tm), 50)
        g_cf = two_mass_rational(tm, f).gain(freq)
        assert np.allclose(g_cf, _dense_gain(tm, f, freq), rtol=1e-12, atol=0)
        # CasADi's real-arithmetic solve is the less precise of the two (2.5e-9 seen)
        assert np.allclose(g_cf, two_mass_gain(tm, f, freq), rtol=1e-7, atol=0)


@pytest.mark.parametrize("f", [0.0, 150.0])
@pytest.mark.parametrize("zeta", ZETAS)
def test_peak_agrees_with_dense_evaluation(two_mass, zeta, f):
    """Damping ratios 1e-7 to 10: the peak is the dense grid's maximum (never below it, and at
    most the grid's tip error above it), at the grid's frequency within a fraction of the
    peak's half-width; no peak left exactly where the grid's maximum is at a band edge."""
    tm = _with_zeta(two_mass, zeta, f)
    band = peak_band(tm)
    pk = resonance_peak(tm, f, band_hz=band)
    f_grid, g_grid, at_edge, z = _dense_peak(tm, f, band)
    assert math.isfinite(pk.gain)
    assert pk.gain >= g_grid * (1 - 1e-9)
    assert pk.gain <= g_grid * (1 + 1e-5)
    if at_edge:
        assert pk.freq_hz is None
    else:
        assert pk.freq_hz is not None
        assert abs(pk.freq_hz - f_grid) / f_grid <= 0.01 * max(z, 1e-3)


def test_lightly_damped_and_stiff_peaks_are_exact(two_mass):
    """The issue's cases: c_b = 1e-6 (peak 237 times too low with a 1e-4 Hz refinement of a
    1e-8 Hz wide peak) and k_b = 1e9 (too high): the undamped-limit closed form |G| at the
    mode, 1/(J_d a1) sqrt(P(0)) with a1 = c_b (1/J_d + 1/J_b), and the dense maximum."""
    tm = replace(two_mass, c_b=1e-6)
    pk = resonance_peak(tm)
    inv = 1 / tm.J_d + 1 / tm.J_b
    w0 = math.sqrt(tm.k_b * inv)
    rc = tm.J_b / (tm.J_d + tm.J_b)
    limit = rc / (tm.J_d * tm.c_b * inv)  # |G(j w0)| to first order in c_b
    assert pk.gain == pytest.approx(limit, rel=1e-6)
    assert pk.freq_hz == pytest.approx(w0 / (2 * math.pi), rel=1e-12)
    stiff = replace(two_mass, k_b=1e9)
    pk = resonance_peak(stiff)
    _, g_grid, _, _ = _dense_peak(stiff, 0.0, pk.band_hz)
    assert g_grid * (1 - 1e-9) <= pk.gain <= g_grid * (1 + 1e-6)


@pytest.mark.parametrize("change", [{"c_b": 1e-3}, {"k_b": 1e9}])
def test_peak_versus_f_sweep(two_mass, change):
    """The closed loop's peak-versus-f sweep (kind "analysis"'s [feedback] sweep) on a lightly
    damped and on a stiff plant: falling with f, each point the dense grid's maximum."""
    tm = replace(two_mass, **change)
    band = peak_band(tm)
    gains = []
    for f in (0.0, 1e-3, 0.1, 1.0, 10.0, 150.0):
        pk = resonance_peak(tm, f, band_hz=band)
        _, g_grid, _, _ = _dense_peak(tm, f, band)
        assert g_grid * (1 - 1e-9) <= pk.gain <= g_grid * (1 + 1e-5), f
        gains.append(pk.gain)
    assert all(b < a for a, b in zip(gains, gains[1:], strict=False))


def test_reference_numbers_stay(tmp_path):
    """paper-two-mass.toml: 5.4400 Hz, |G| = 0.02044; f = 150: 5.5271 Hz, 12.49 dB."""
    out = tmp_path / "o"
    assert main(["solve", str(PROBLEMS / "paper-two-mass.toml"), "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    r = json.loads((out / "result.json").read_text())
    assert round(r["two_mass"]["peak_hz"], 4) == 5.4400
    assert round(r["two_mass"]["peak_gain"], 5) == 0.02044
    assert round(r["closed_loop"]["peak_hz"], 4) == 5.5271
    assert round(r["closed_loop"]["attenuation_db"], 2) == 12.49
    # a maximum of the CasADi model's |G|, at the gain reported
    tm = load_problem(PROBLEMS / "paper-two-mass.toml").spec.two_mass
    fpk = r["two_mass"]["peak_hz"]
    g = two_mass_gain(tm, 0.0, fpk * np.array([1 - 1e-6, 1.0, 1 + 1e-6]))
    assert g[1] >= g[0] and g[1] >= g[2]
    assert g[1] == pytest.approx(r["two_mass"]["peak_gain"], rel=1e-10)


def _write_two_mass(tmp_path, line):
    text = (PROBLEMS / "paper-two-mass.toml").read_text()
    (tmp_path / "reference-vehicle.toml").write_text(
        (PROBLEMS / "reference-vehicle.toml").read_text())
    assert "[two_mass]" not in text
    p = tmp_path / "p.toml"
    p.write_text(text + f"\n[two_mass]\n{line}\n")
    return p


@pytest.mark.parametrize("line, allowed", [("k_b = 1e-320", ">= 1e-12"),
                                           ("c_b = 1e-13", ">= 1e-12"),
                                           ("J_d = 0.0", "positive")])
def test_absurd_two_mass_parameters_are_bad_input(tmp_path, capsys, line, allowed):
    status = main(["solve", str(_write_two_mass(tmp_path, line)), "--out",
                   str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert "two_mass." + line.split()[0] in err and allowed in err
    assert not (tmp_path / "o").exists()


def test_overdamped_two_mass_has_no_peak_exit_3(tmp_path, capsys):
    """k_b = 1e-12 N m/rad: damping ratio 1e7, no resonance peak in the band: exit 3, said."""
    status = main(["solve", str(_write_two_mass(tmp_path, "k_b = 1e-12")), "--out",
                   str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 3 and "no resonance peak" in err
    assert not (tmp_path / "o").exists()


def test_degenerate_model_is_no_solution(two_mass):
    """Through the API, below the files' bounds: a clear NoSolutionError, never NaN."""
    with pytest.raises(NoSolutionError, match="degenerates"):
        resonance_peak(replace(two_mass, k_b=1e-320))
    with pytest.raises(NoSolutionError, match="degenerates"):
        resonance_peak(replace(two_mass, k_b=1e-300))
