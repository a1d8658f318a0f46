"""Loop margins of the sampled loops (hevopt.margins), checked against independent computations.

The independent reference builds the two-mass plant from the equations of motion (not from
hevopt's CasADi model), samples it with ``expm`` of the augmented matrix, evaluates the loop on
the unit circle with numpy and finds the crossings by ``brentq``; the vehicle is not in the
catalogue.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq, minimize_scalar

from hevopt.margins import (
    discrete_loop,
    input_loop_margins,
    loop_margins,
    two_mass_loop_margins,
    two_mass_plant,
)
from hevopt.params import TwoMassParams

TS = 1e-3
OFF_CATALOGUE = TwoMassParams(J_d=5.0, J_b=180.0, k_b=6000.0, c_b=30.0)
F = 200.0  # N m s/rad


def _relative_ct(tm: TwoMassParams) -> tuple[np.ndarray, np.ndarray]:
    """``[w_rel, phi]`` from the equations of motion: J_d w_d' = T - T_s, J_b w_b' = T_s."""
    j = 1.0 / tm.J_d + 1.0 / tm.J_b
    A = np.array([[-tm.c_b * j, -tm.k_b * j], [1.0, 0.0]])
    B = np.array([[1.0 / tm.J_d], [0.0]])
    return A, B


def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


class _Reference:
    """The loop ``L = f z^-d C (zI - Ad)^-1 Bd`` and its margins, by numpy and brentq."""

    def __init__(self, tm: TwoMassParams, f: float, Ts: float, d: int) -> None:
        A, B = _relative_ct(tm)
        self.Ad, self.Bd = _zoh(A, B, Ts)
        self.f, self.Ts, self.d = f, Ts, d

    def Lv(self, w: np.ndarray) -> np.ndarray:
        """``L`` on an array of frequencies (rad/s): ``C adj(zI - Ad) Bd / det`` for 2 x 2."""
        z = np.exp(1j * w * self.Ts)
        (a, b), (c, d) = self.Ad
        b1, b2 = self.Bd[:, 0]
        det = (z - a) * (z - d) - b * c
        p = ((z - d) * b1 + b * b2) / det  # first row of the inverse times Bd
        return self.f * p * z ** (-self.d)

    def L(self, w: float) -> complex:
        return complex(self.Lv(np.array([w]))[0])

    def _roots(self, fun, grid, vec):  # noqa: ANN001, ANN202
        v = vec(grid)
        return [brentq(fun, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15)
                for i in range(grid.size - 1) if v[i] * v[i + 1] < 0]

    def margins(self) -> dict[str, float]:
        wn = math.pi / self.Ts
        grid = np.geomspace(1e-2, wn * (1 - 1e-9), 20000)
        wc = self._roots(lambda w: abs(self.L(w)) - 1.0, grid, lambda w: np.abs(self.Lv(w)) - 1)
        # phase +-180: Im L changes sign with Re L < 0
        w180 = [w for w in self._roots(lambda w: self.L(w).imag, grid, lambda w: self.Lv(w).imag)
                if self.L(w).real < 0]
        gms = [1.0 / abs(self.L(w)) for w in w180]
        i = int(np.argmin([abs(math.log(g)) for g in gms]))
        pms = [abs(math.degrees(np.angle(self.L(w))) % 360.0 - 180.0) for w in wc]
        j = int(np.argmin(pms))
        lags = [(np.angle(self.L(w)) + math.pi) % (2 * math.pi) / w for w in wc]
        s = 1.0 / np.abs(1.0 + self.Lv(grid))
        k = int(np.argmax(s))
        res = minimize_scalar(lambda w: -1.0 / abs(1.0 + self.L(w)),
                              bounds=(grid[k - 1], grid[min(k + 1, grid.size - 1)]),
                              method="bounded", options={"xatol": 1e-12})
        return {"gain_margin_db": 20 * math.log10(gms[i]), "phase_crossover_hz": w180[i] / 2 / math.pi,
                "phase_margin_deg": pms[j], "gain_crossover_hz": wc[j] / 2 / math.pi,
                "delay_margin_s": min(lags), "sensitivity_peak": -res.fun,
                "sensitivity_peak_hz": res.x / 2 / math.pi}


def _closed_loop(Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray, d: int) -> np.ndarray:
    """State ``[x; u[k-1]; ...; u[k-d]]`` of ``x+ = Ad x + Bd u[k-d]``, ``u[k] = K x[k]``."""
    n, m = Bd.shape
    N = n + m * d
    M = np.zeros((N, N), dtype=complex)
    if d == 0:
        return Ad + Bd @ K
    M[:n, :n] = Ad
    M[:n, N - m:] = Bd
    M[n:n + m, :n] = K
    for j in range(1, d):
        M[n + m * j:n + m * (j + 1), n + m * (j - 1):n + m * j] = np.eye(m)
    return M


@pytest.fixture(scope="module")
def off_catalogue():
    return two_mass_loop_margins(OFF_CATALOGUE, F, TS, 1)


def test_margins_match_an_independent_computation_off_catalogue(off_catalogue):
    ref = _Reference(OFF_CATALOGUE, F, TS, 1).margins()
    got = off_catalogue.to_dict()
    for key, want in ref.items():
        # where a flat maximum sits is known to ~sqrt(eps) relative only; its value is sharp
        rel = 1e-5 if key == "sensitivity_peak_hz" else 1e-6
        assert got[key] == pytest.approx(want, rel=rel), key
    assert off_catalogue.closed_loop_stable
    # the numbers this vehicle has (a regression anchor for the definitions used)
    assert got["phase_crossover_hz"] < 1 / (2 * TS) and got["gain_margin_db"] > 20.0


def test_two_mass_plant_is_the_minimal_T_to_w_rel_transfer():
    P = two_mass_plant(OFF_CATALOGUE)
    tm = OFF_CATALOGUE
    j = 1 / tm.J_d + 1 / tm.J_b
    for w in (0.3, 7.0, 40.0, 900.0):
        s = 1j * w
        want = s / (tm.J_d * (s * s + tm.c_b * j * s + tm.k_b * j))
        assert complex(P(s)) == pytest.approx(want, rel=1e-12)
    assert P.nstates == 2


def test_delay_margin_times_crossover_is_the_phase_margin(off_catalogue):
    m = off_catalogue
    assert m.delay_crossover_hz == m.gain_crossover_hz
    w_c = 2 * math.pi * m.gain_crossover_hz
    assert m.delay_margin_s * w_c == pytest.approx(math.radians(m.phase_margin_deg), rel=1e-9)


def test_one_more_sample_of_delay_costs_w_c_Ts_of_phase_and_Ts_of_delay_margin(off_catalogue):
    m1, m2 = off_catalogue, two_mass_loop_margins(OFF_CATALOGUE, F, TS, 2)
    assert m2.gain_crossover_hz == pytest.approx(m1.gain_crossover_hz, rel=1e-9)  # |L| unchanged
    w_c = 2 * math.pi * m1.gain_crossover_hz
    assert math.radians(m1.phase_margin_deg - m2.phase_margin_deg) == pytest.approx(w_c * TS,
                                                                                    rel=1e-6)
    assert m1.delay_margin_s - m2.delay_margin_s == pytest.approx(TS, rel=1e-6)


def test_delay_margin_in_whole_samples_separates_stable_from_unstable(off_catalogue):
    # n extra samples shift the phase by exactly w n Ts: stable below the delay margin, not above
    A, B = _relative_ct(OFF_CATALOGUE)
    Ad, Bd = _zoh(A, B, TS)
    K = -F * np.array([[1.0, 0.0]])
    n = math.floor(off_catalogue.delay_margin_s / TS)
    below = np.max(np.abs(np.linalg.eigvals(_closed_loop(Ad, Bd, K, 1 + n))))
    above = np.max(np.abs(np.linalg.eigvals(_closed_loop(Ad, Bd, K, 1 + n + 1))))
    assert below < 1.0 < above


def test_gain_margin_puts_a_closed_loop_pole_on_the_unit_circle(off_catalogue):
    A, B = _relative_ct(OFF_CATALOGUE)
    Ad, Bd = _zoh(A, B, TS)
    g = 10 ** (off_catalogue.gain_margin_db / 20)
    K = -F * g * np.array([[1.0, 0.0]])
    z = np.linalg.eigvals(_closed_loop(Ad, Bd, K, 1))
    assert np.max(np.abs(z)) == pytest.approx(1.0, abs=1e-6)
    # and the pole sits at the phase crossover frequency
    w = np.abs(np.angle(z[np.argmax(np.abs(z))])) / TS
    assert w / 2 / math.pi == pytest.approx(off_catalogue.phase_crossover_hz, rel=1e-6)


def test_phase_margin_as_a_phase_rotation_puts_a_pole_at_the_crossover(off_catalogue):
    A, B = _relative_ct(OFF_CATALOGUE)
    Ad, Bd = _zoh(A, B, TS)
    rot = np.exp(-1j * math.radians(off_catalogue.phase_margin_deg))
    z = np.linalg.eigvals(_closed_loop(Ad, Bd, -F * rot * np.array([[1.0, 0.0]]), 1))
    target = np.exp(1j * 2 * math.pi * off_catalogue.gain_crossover_hz * TS)
    assert np.min(np.abs(z - target)) < 1e-6


def test_no_gain_crossover_gives_none_and_the_dict_is_strict_json():
    # |L| <= f max|P| = 10 * 0.0x < 1 everywhere: no phase or delay margin
    m = two_mass_loop_margins(OFF_CATALOGUE, 10.0, TS, 1)
    assert m.phase_margin_deg is None and m.delay_margin_s is None
    assert m.gain_crossover_hz is None and m.gain_margin_db is not None
    json.dumps(m.to_dict(), allow_nan=False)
    # no delay, a strictly proper loop: the phase never reaches -180 below Nyquist
    m0 = loop_margins(discrete_loop(two_mass_plant(OFF_CATALOGUE), F, TS, 0))
    assert m0.sensitivity_peak >= 1.0
    json.dumps(m0.to_dict(), allow_nan=False)


def test_discrete_loop_rejects_bad_arguments():
    with pytest.raises(ValueError, match="sample_time_s"):
        discrete_loop(two_mass_plant(OFF_CATALOGUE), F, 0.0, 1)
    with pytest.raises(ValueError, match="delay_samples"):
        discrete_loop(two_mass_plant(OFF_CATALOGUE), F, TS, -1)


def _two_plants(coupling: float) -> tuple[np.ndarray, np.ndarray]:
    """Two two-mass plants side by side, their twists coupled by a spring (N m/rad per J)."""
    a1, b1 = _relative_ct(OFF_CATALOGUE)
    a2, b2 = _relative_ct(TwoMassParams(J_d=8.0, J_b=120.0, k_b=9000.0, c_b=20.0))
    A = np.zeros((4, 4))
    A[:2, :2], A[2:, 2:] = a1, a2
    A[0, 3] = A[2, 1] = -coupling
    B = np.zeros((4, 2))
    B[:2, :1], B[2:, 1:] = b1, b2
    return A, B


def test_input_loop_margins_of_decoupled_loops_are_the_scalar_margins():
    A, B = _two_plants(0.0)
    K = np.array([[-F, 0, 0, 0], [0, 0, -300.0, 0]])  # hevopt's u = K x: T_i = -f_i w_rel_i
    got = input_loop_margins(A, B, K, TS, 1, inputs=("T1", "T2"))
    want = (two_mass_loop_margins(OFF_CATALOGUE, F, TS, 1),
            two_mass_loop_margins(TwoMassParams(J_d=8.0, J_b=120.0, k_b=9000.0, c_b=20.0),
                                  300.0, TS, 1))
    for lm, w in zip(got.loops, want, strict=True):
        for key, value in w.to_dict().items():
            if key not in ("spectral_radius", "closed_loop_stable"):  # those are of the whole loop
                rel = 1e-5 if key == "sensitivity_peak_hz" else 1e-7  # a flat maximum's place
                assert getattr(lm, key) == pytest.approx(value, rel=rel), key
    assert got.delay_margin_s == pytest.approx(min(w.delay_margin_s for w in want), rel=1e-9)
    assert got.sensitivity_peak == pytest.approx(max(w.sensitivity_peak for w in want), rel=1e-9)
    assert set(got.to_dict()["inputs"]) == {"T1", "T2"}
    json.dumps(got.to_dict(), allow_nan=False)


def test_input_loop_margins_of_coupled_loops_by_perturbing_one_input():
    # coupled plant and a gain with cross terms: each input's margins perturb that input only
    A, B = _two_plants(400.0)
    K = np.array([[-F, -50.0, -40.0, 0.0], [30.0, 0.0, -300.0, -80.0]])
    got = input_loop_margins(A, B, K, TS, 1)
    Ad, Bd = _zoh(A, B, TS)
    assert got.closed_loop_stable
    assert np.max(np.abs(np.linalg.eigvals(_closed_loop(Ad, Bd, K.astype(complex), 1)))) < 1
    for i, lm in enumerate(got.loops):
        g = np.ones(2, dtype=complex)
        g[i] = 10 ** (lm.gain_margin_db / 20)
        z = np.linalg.eigvals(_closed_loop(Ad, Bd, g[:, None] * K, 1))
        assert np.max(np.abs(z)) == pytest.approx(1.0, abs=1e-6)
        # the phase margin is a lag or a lead, whichever is shorter
        target = np.exp(1j * 2 * math.pi * lm.gain_crossover_hz * TS)
        dist = []
        for sign in (-1, 1):
            g = np.ones(2, dtype=complex)
            g[i] = np.exp(sign * 1j * math.radians(lm.phase_margin_deg))
            z = np.linalg.eigvals(_closed_loop(Ad, Bd, g[:, None] * K, 1))
            dist.append(np.min(np.abs(z - target)))
        assert min(dist) < 1e-6
    assert got.gain_margin_db == min((lm.gain_margin_db for lm in got.loops), key=abs)


def test_a_negative_dc_loop_has_its_gain_margin_and_sensitivity_peak_at_zero_frequency():
    # x' = -a x + b u with u = +k x (hevopt's sign): L = -k z^-1 P_zoh, L(1) = -k b / a (the ZOH
    # keeps the DC gain), so GM = a / (k b) at w = 0 and max |S| = 1 / (1 - k b / a) there
    a, b, k = 2.0, 3.0, 0.4
    got = input_loop_margins(np.array([[-a]]), np.array([[b]]), np.array([[k]]), TS, 1)
    lm = got.loops[0]
    assert lm.gain_margin_db == pytest.approx(20 * math.log10(a / (k * b)), rel=1e-9)
    assert lm.phase_crossover_hz == 0.0
    assert lm.sensitivity_peak == pytest.approx(1 / (1 - k * b / a), rel=1e-9)
    assert lm.sensitivity_peak_hz == 0.0
    assert lm.phase_margin_deg is None  # |L| <= 0.6 < 1
    Ad, Bd = _zoh(np.array([[-a]]), np.array([[b]]), TS)
    z = np.linalg.eigvals(_closed_loop(Ad, Bd, np.array([[k * 10 ** (lm.gain_margin_db / 20)]]), 1))
    assert np.max(np.abs(z)) == pytest.approx(1.0, abs=1e-9)


def test_hevopt_sign_state_feedback_of_the_paper_loop_gives_the_scalar_margins(two_mass):
    # RelativeModel.relative_speed_gain(f) = -f C_rel is hevopt's u = K x form of T = -f w_rel:
    # input_loop_margins must read it with the sign that two_mass_loop_margins reads f
    from hevopt.lmi import two_mass_relative

    rm = two_mass_relative(two_mass)
    got = input_loop_margins(rm.A, rm.B, rm.relative_speed_gain(275.1), TS, 1, inputs=rm.inputs)
    want = two_mass_loop_margins(two_mass, 275.1, TS, 1)
    assert got.to_dict()["inputs"]["T_fb"]["phase_margin_deg"] == pytest.approx(
        want.phase_margin_deg, rel=1e-9)
    for key in ("gain_margin_db", "delay_margin_s", "sensitivity_peak"):
        assert got.to_dict()[key] == pytest.approx(getattr(want, key), rel=1e-9), key
    assert want.closed_loop_stable and want.phase_margin_deg > 0


def test_gain_tuning_reports_the_loop_margins_from_the_cli(tmp_path, capsys):
    """``closed_loop.margins`` of a problem file's loop (a vehicle not in the catalogue: the
    reference with its half-shaft stiffness and body mass changed) equals the independent
    computation; the summary prints the margins; the Bode figure has the loop's panels."""
    from conftest import PROBLEMS
    from hevopt.cli import main
    from hevopt.problem import load_problem

    vehicle = (PROBLEMS / "reference-vehicle.toml").read_text()
    vehicle = vehicle.replace("k_Ds = 8100.0", "k_Ds = 6500.0")
    assert "k_Ds = 6500.0" in vehicle
    (tmp_path / "reference-vehicle.toml").write_text(vehicle)
    prob = tmp_path / "p.toml"
    prob.write_text((PROBLEMS / "fixed-gain-evaluation.toml").read_text())
    out = tmp_path / "out"
    assert main(["solve", str(prob), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    r = json.loads((out / "result.json").read_text())
    spec = load_problem(prob).spec
    got = r["closed_loop"]["margins"]
    ref = _Reference(spec.two_mass, r["gain"]["f"], spec.sample_time_s, spec.delay_samples)
    for key, want in ref.margins().items():
        rel = 1e-5 if key == "sensitivity_peak_hz" else 1e-6
        assert got[key] == pytest.approx(want, rel=rel), key
    assert f"gain {got['gain_margin_db']:.3g} dB" in printed
    assert f"delay {1e3 * got['delay_margin_s']:.3g} ms" in printed
    assert (out / "bode_closed.png").is_file()
