"""Scalar gain tuning (kind "gain-tuning", method "root-locus"): properties, not golden numbers."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.analysis import two_mass_gain, two_mass_matrices
from hevopt.cli import main
from hevopt.errors import NoSolutionError, ProblemError
from hevopt.lmi import chain_relative, two_mass_relative
from hevopt.models.driveline import chain_matrices, chain_param_vector
from hevopt.models.gearset import ring_torque_split
from hevopt.params import TwoMassParams
from hevopt.problem import load_problem
from hevopt.rootlocus import parameter_locus
from hevopt.tuning import (
    AGREEMENT_RTOL,
    OBJECTIVES,
    Requirements,
    damping_to_overshoot,
    discrete_check,
    elastic_poly,
    exact_optimum,
    feasible_interval,
    margin,
    model_step,
    nlp_optimum,
    overshoot_to_damping,
    peak_gain,
    region_violation,
    regions_met,
    speed_response,
    step_metrics,
    tune_gain,
)

VEHICLE = PROBLEMS / "reference-vehicle.toml"


REQ = Requirements(max_overshoot=0.05, max_settling_time_s=0.25)


def numpy_poles(tm: TwoMassParams, f: float) -> np.ndarray:
    """Elastic closed-loop poles from the numeric A' (eigenvalues; the s = 0 root dropped)."""
    lam = np.linalg.eigvals(two_mass_matrices(tm, f)[0])
    return lam[np.argsort(np.abs(lam))][1:]


def in_regions(tm: TwoMassParams, req: Requirements, f: float, rtol: float = 1e-9) -> bool:
    return regions_met(numpy_poles(tm, f), req.regions(), rtol=rtol)


def variants(tm: TwoMassParams) -> list[TwoMassParams]:
    rng = np.random.default_rng(7)
    out = [tm]
    for _ in range(5):
        out.append(tm.scaled(**{k: float(rng.uniform(0.6, 1.6)) for k in ("J_d", "J_b",
                                                                             "k_b", "c_b")}))
    return out


# --- the model's structure --------------------------------------------------------------------

def test_elastic_polynomial_is_eq35_corrected(tm):
    ep = elastic_poly(tm)
    s = 1 / tm.J_d + 1 / tm.J_b
    assert ep.a1_0 == pytest.approx(tm.c_b * s, rel=1e-12)
    assert ep.a1_slope == pytest.approx(1 / tm.J_d, rel=1e-12)  # f/J_d, not c_b * f/J_d
    assert ep.a0 == pytest.approx(tm.k_b * s, rel=1e-12)
    for f in (0.0, 137.0, 900.0):
        assert np.allclose(np.sort_complex(ep.poles(f)), np.sort_complex(numpy_poles(tm, f)),
                           rtol=1e-9)


def test_overshoot_damping_mapping_roundtrip():
    for mp in (1e-4, 0.01, 0.05, 0.3, 0.9):
        assert damping_to_overshoot(overshoot_to_damping(mp)) == pytest.approx(mp, rel=1e-12)


# --- the feasible interval and the optimum ----------------------------------------------------

@pytest.mark.parametrize("req", [
    REQ,
    Requirements(0.02, 0.2),
    Requirements(0.1, 0.4, min_damping=0.8),
    Requirements(0.05, 0.25, max_natural_hz=8.0),
    Requirements(0.05, 0.3, max_gain=500.0),
])
def test_interval_matches_brute_force_root_locus(tm, req):
    iv = feasible_interval([("n", tm)], req)
    grid = np.linspace(0.0, 1.5 * iv.f_max, 3001)
    ok = np.array([in_regions(tm, req, f, rtol=0.0) for f in grid])
    ok &= grid <= (req.max_gain if req.max_gain is not None else np.inf)
    inside = (grid > iv.f_min * (1 + 1e-9)) & (grid < iv.f_max * (1 - 1e-9))
    outside = (grid < iv.f_min * (1 - 1e-6)) | (grid > iv.f_max * (1 + 1e-6))
    assert ok[inside].all()
    assert not ok[outside].any()


def test_min_gain_is_on_the_region_boundary(tm):
    for t in variants(tm):
        try:
            g = tune_gain(t, REQ, "min-gain")
        except NoSolutionError:
            continue
        assert in_regions(t, REQ, g.f)
        if g.f > 0:
            assert not in_regions(t, REQ, g.f * (1 - 1e-6), rtol=0.0)
        # some pole sits on some region's boundary (to round-off)
        viol = max(region_violation(complex(s), r) for s in numpy_poles(t, g.f)
                   for r in REQ.regions())
        assert abs(viol) <= 1e-9 * max(abs(numpy_poles(t, g.f)))
        # the interval's upper end is a boundary too
        f_hi = g.interval.f_max
        assert in_regions(t, REQ, f_hi)
        assert not in_regions(t, REQ, f_hi * (1 + 1e-6), rtol=0.0)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_optimisation_agrees_with_exact_analysis(tm, objective):
    vs = variants(tm)[:3] if objective != "min-peak" else variants(tm)[:1]
    for t in vs:
        try:
            iv = feasible_interval([("n", t)], REQ)
        except NoSolutionError:
            continue
        f_exact, _ = exact_optimum([("n", t)], REQ, objective, iv)
        f_nlp = nlp_optimum([("n", t)], REQ, objective).f
        scale = t.J_d * elastic_poly(t).wn
        assert abs(f_nlp - f_exact) / max(abs(f_exact), scale) <= AGREEMENT_RTOL
        g = tune_gain(t, REQ, objective)
        assert g.agreement <= AGREEMENT_RTOL
        assert iv.f_min - 1e-9 * scale <= g.f <= iv.f_max + 1e-9 * scale
        assert in_regions(t, REQ, g.f)


def test_max_margin_is_a_local_maximum(tm):
    g = tune_gain(tm, REQ, "max-margin")
    ep = [elastic_poly(tm)]
    m0 = margin(ep, REQ, g.f)
    assert m0 == pytest.approx(g.margin, rel=1e-6, abs=1e-9)
    assert m0 > 0
    for d in (1e-3, 1e-2, 1e-1):
        assert margin(ep, REQ, g.f * (1 + d)) <= m0 + 1e-12
        assert margin(ep, REQ, g.f * (1 - d)) <= m0 + 1e-12


def test_min_peak_is_smallest_over_the_interval(tm):
    g = tune_gain(tm, REQ, "min-peak")
    best = peak_gain([("n", tm)], g.f)
    for f in np.linspace(g.interval.f_min, g.interval.f_max, 9):
        assert best <= peak_gain([("n", tm)], float(f)) * (1 + 1e-9)


def test_robust_gain_meets_every_vertex(tm):
    verts = [("nominal", tm)] + [(f"k{a}-J{b}", tm.scaled(k_b=a, J_b=b))
                                 for a in (0.8, 1.2) for b in (0.93, 1.27)]
    g = tune_gain(verts, REQ, "min-gain")
    for _, t in verts:
        assert in_regions(t, REQ, g.f)
    # and it is the smallest such gain: just below, some vertex fails
    assert not all(in_regions(t, REQ, g.f * (1 - 1e-6), rtol=0.0) for _, t in verts)


# --- infeasibility ----------------------------------------------------------------------------

def test_too_fast_settling_names_requirement_and_best(tm):
    wn = elastic_poly(tm).wn
    with pytest.raises(NoSolutionError) as exc:
        tune_gain(tm, Requirements(0.05, 0.5 * 4.0 / wn))
    msg = str(exc.value)
    assert "max_settling_time_s" in msg and "fastest settling time" in msg
    assert f"{4.0 / wn:.6g}" in msg
    # and that is the fastest any f gives: 4 / the largest decay rate of the slowest elastic
    # pole over a sweep of f, the poles as eigenvalues of the two-mass matrices
    from scipy.optimize import minimize_scalar

    def slowest(f):
        return numpy_poles(tm, f).real.max()  # -(decay rate of the slowest pole)

    fs = np.linspace(0.0, 2000.0, 401)
    k = int(np.argmin([slowest(f) for f in fs]))
    opt = minimize_scalar(slowest, bounds=(fs[max(k - 1, 0)], fs[k + 1]), method="bounded",
                          options={"xatol": 1e-10})
    assert 4.0 / -opt.fun == pytest.approx(4.0 / wn, rel=1e-6)
    assert exc.value.exit_status == 3


def test_conflicting_requirements_are_named(tm):
    with pytest.raises(NoSolutionError, match="max_gain"):
        tune_gain(tm, Requirements(0.05, 0.25, max_gain=100.0))
    with pytest.raises(NoSolutionError, match="max_natural_hz"):
        tune_gain(tm, Requirements(0.05, 0.25, max_natural_hz=4.0))


def _write_problem(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "p-gain-tuning.toml"
    p.write_text(f'kind = "gain-tuning"\nvehicle = "{VEHICLE.as_posix()}"\n{body}')
    return p


def test_cli_exit_3_when_infeasible(tmp_path):
    p = _write_problem(tmp_path, "[requirements]\nmax_overshoot = 0.05\n"
                                 "max_settling_time_s = 0.05\n")
    assert main(["solve", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 3
    assert not (tmp_path / "out" / "gains.json").exists()


@pytest.mark.parametrize("body", [
    "[requirements]\nmax_overshoot = 1.5\nmax_settling_time_s = 0.25\n",
    "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = -0.25\n",  # (absent: 0.25)
    "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\nbogus = 1\n",
    'objective = "fastest"\n[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\n',
    'method = "lmi"\nobjective = "max-margin"\n[requirements]\nmax_overshoot = 0.05\n'
    "max_settling_time_s = 0.25\n",
    "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\n"
    '[[locus]]\nparameter = "nope"\nrange = [1.0, 2.0]\n',
    "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\n"
    "[robust]\nmass_kg = [1900.0, 1400.0]\n",
])
def test_bad_input_is_a_problem_error(tmp_path, body):
    p = _write_problem(tmp_path, body)
    with pytest.raises(ProblemError) as exc:
        load_problem(p)
    assert str(p) in str(exc.value)
    assert main(["validate", str(p)]) == 2


# --- the CLI result ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["solve", str(PROBLEMS / "paper-gain-tuning.toml"), "--out", str(out),
                 "--quiet"]) == 0
    return out, json.loads((out / "result.json").read_text())


def test_result_json_has_required_keys(paper_result, tm):
    out, r = paper_result
    for key in ("f", "feasible_interval"):
        assert key in r["gain"]
    for key in ("poles", "elastic_zeta", "pole_damping_min", "settling_time_s",
                "step_overshoot", "step_settling_time_s", "peak_hz", "attenuation_db"):
        assert key in r["closed_loop"]
    assert "peak_hz" in r["open_loop"]
    assert r["requirements_met"] is True
    lo, hi = r["gain"]["feasible_interval"]
    assert lo <= r["gain"]["f"] <= hi
    # poles recomputed here lie in the regions
    assert in_regions(tm, REQ, r["gain"]["f"])
    assert r["closed_loop"]["attenuation_db"] > 0
    assert abs(r["open_loop"]["peak_hz"] - 5.44) < 0.01  # the vehicle file's calibration
    for name in ("root_locus.png", "bode_closed.png", "step.png", "gains.json",
                 "locus_chain_k_Dp.png"):
        assert (out / name).stat().st_size > 0


def _settling_2pct(t, y, y_final):
    """Last time (s) the sampled response is outside 2 % of its swing (no interpolation)."""
    err = np.abs(y - y_final) / abs(y_final - y[0])
    return float(t[np.nonzero(err > 0.02)[0][-1]])


def test_settling_time_is_that_of_the_slowest_pole(paper_result, tm):
    """The reported criterion 4/sigma is that of the slowest pole of the closed loop built
    here from the two-mass matrices (not the file's own poles), and the reported measured
    settling is the 2 % settling of the differential's acceleration G_a = s G(s), simulated
    here with python-control on a fine grid from the same matrices."""
    import control

    _, r = paper_result
    f = r["gain"]["f"]
    sigma = -numpy_poles(tm, f).real.max()
    assert r["closed_loop"]["settling_time_s"] == pytest.approx(4 / sigma, rel=1e-9)
    A, B, C, _, _ = two_mass_matrices(tm, f)
    acc = control.ss(A, B, C @ A, C @ B)  # the derivative of the differential's speed
    t = np.linspace(0.0, 12.0 / sigma, 50001)
    y = np.asarray(control.step_response(acc, T=t).outputs).ravel()
    ts = _settling_2pct(t, y, 1.0 / (tm.J_d + tm.J_b))  # the rigid body's acceleration
    # measured 3e-7 s apart (the reported one interpolates on a 0.5 ms grid)
    assert r["closed_loop"]["step_settling_time_s"] == pytest.approx(ts, abs=2e-5)
    assert ts < 0.9 * r["closed_loop"]["settling_time_s"]  # not the 4/sigma estimate


# --- step response, frequency response, discrete time -----------------------------------------

def test_zoh_of_a_double_integrator_is_exact():
    from hevopt.discrete import zoh

    Ts = 0.37
    Phi, Gam = zoh(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), Ts)
    assert np.allclose(Phi, [[1.0, Ts], [0.0, 1.0]], rtol=1e-14, atol=1e-15)
    assert np.allclose(Gam, [[Ts**2 / 2], [Ts]], rtol=1e-14, atol=1e-15)


def test_step_metrics_of_a_pure_second_order_system():
    wn, zeta = 20.0, 0.4
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    B = np.array([[0.0], [wn**2]])
    t, y, yf = model_step(A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1)), n=20000)
    sm = step_metrics(t, y, yf)
    assert yf == pytest.approx(1.0, rel=1e-12)
    assert sm.overshoot == pytest.approx(damping_to_overshoot(zeta), rel=1e-4)
    # the exact 2 % settling time: the last root of |y - 1| = 0.02 of the closed-form response
    # y = 1 - exp(-s t) (cos(wd t) + s/wd sin(wd t)), bracketed on a fine grid
    from scipy.optimize import brentq

    s_, wd = zeta * wn, wn * math.sqrt(1 - zeta**2)

    def e(tt):
        return np.abs(np.exp(-s_ * tt) * (np.cos(wd * tt) + s_ / wd * np.sin(wd * tt))) - 0.02

    tg = np.linspace(0.0, 10.0 / s_, 200001)
    i = np.nonzero(e(tg) > 0)[0][-1]
    ts = brentq(e, tg[i], tg[i + 1], xtol=1e-14)
    assert 0.8 < ts * s_ / 4 < 0.9  # 0.420 s: 0.84 x the envelope estimate 4/(zeta wn)
    assert sm.settling_time_s == pytest.approx(ts, rel=1e-5)


def test_relative_model_reproduces_the_two_mass_transfer_function(tm):
    rm = two_mass_relative(tm)
    freq = np.geomspace(0.3, 60.0, 25)
    for f in (0.0, 275.0):
        sysm = rm.step_system(rm.relative_speed_gain(f), "differential", on_T=True)
        g = np.abs(speed_response(*sysm, freq))
        assert np.allclose(g, two_mass_gain(tm, f, freq), rtol=1e-9)
        # G_a settles at the rigid-body acceleration 1/(J_d + J_b)
        _, _, yf = model_step(*sysm, n=10)
        assert yf == pytest.approx(1 / (tm.J_d + tm.J_b), rel=1e-12)


def test_discrete_poles_converge_to_continuous_ones(tm):
    rm = two_mass_relative(tm)
    f = tune_gain(tm, REQ).f
    s_cont = np.linalg.eigvals(rm.closed_loop_f(f))
    errs = []
    for Ts in (1e-2, 1e-3, 1e-4):
        d = discrete_check(rm.A, rm.B_T, np.array([[-f]]), rm.C_rel, s_cont, REQ.regions(), Ts)
        assert d.stable
        assert d.poles_z.size == 2 and d.extra_z.size == 1  # elastic pair + the delay pole
        errs.append(np.max(np.abs(np.sort_complex(d.poles_s) - np.sort_complex(s_cont))))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-2 * np.max(np.abs(s_cont))


def test_slow_sampling_breaks_the_requirements(tm):
    rm = two_mass_relative(tm)
    f = tune_gain(tm, REQ).f
    s_cont = np.linalg.eigvals(rm.closed_loop_f(f))
    d = discrete_check(rm.A, rm.B_T, np.array([[-f]]), rm.C_rel, s_cont, REQ.regions(), 0.05)
    assert not d.requirements_met


# --- root loci over named parameters ---------------------------------------------------------

def test_parameter_locus_passes_through_the_nominal_closed_loop(vehicle, tm):
    f = 275.0
    vals = np.array([0.8, 1.0, 1.25]) * tm.k_b
    loc = parameter_locus(vehicle, "k_b", vals, f=f)
    assert np.allclose(np.sort_complex(loc.poles[1]), np.sort_complex(numpy_poles(tm, f)))
    loc_f = parameter_locus(vehicle, "f", [0.0, 100.0, 800.0])
    for row, fv in zip(loc_f.poles, (0.0, 100.0, 800.0), strict=True):
        assert np.allclose(np.sort_complex(row), np.sort_complex(elastic_poly(tm).poles(fv)))
    # a vehicle parameter through Eqs. (21)-(24)
    loc_m = parameter_locus(vehicle, "mass_kg", [1500.0], f=f)
    assert np.allclose(np.sort_complex(loc_m.poles[0]), np.sort_complex(numpy_poles(tm, f)))


def test_damper_locus_on_the_chain_moves_only_with_k_dp(vehicle):
    vals = vehicle.compliance.k_Dp * np.array([0.5, 1.0, 2.0])
    loc = parameter_locus(vehicle, "k_Dp", vals, model="chain", f=275.0)
    ch = chain_relative(vehicle, inputs="differential")
    assert np.allclose(np.sort_complex(loc.poles[1]),
                       np.sort_complex(np.linalg.eigvals(ch.closed_loop_f(275.0))))
    assert not np.allclose(np.sort_complex(loc.poles[0]), np.sort_complex(loc.poles[2]))


def test_ring_split_is_a_pure_ring_torque(vehicle):
    g = vehicle.gear_set
    s1, s2 = (float(x) for x in ring_torque_split()(g.i01, g.i02))
    assert s1 == pytest.approx((1 - g.i02) / (g.i01 - g.i02), rel=1e-12)
    assert s2 == pytest.approx(-(1 - g.i01) / (g.i01 - g.i02), rel=1e-12)
    F = chain_matrices(chain_param_vector(vehicle)).F
    q = F[:, :2] @ np.array([s1, s2])
    assert abs(q[1]) < 1e-12  # no generalised force on the carrier
    assert q[2] == pytest.approx(1.0, rel=1e-12)  # unit torque on the ring


def test_two_mass_override_is_used(tmp_path):
    p = _write_problem(tmp_path, "[requirements]\nmax_overshoot = 0.05\n"
                                 "max_settling_time_s = 0.25\n[two_mass]\nk_b = 9000.0\n")
    prob = load_problem(p)
    assert prob.spec.two_mass.k_b == 9000.0
    g = tune_gain(prob.spec.two_mass, prob.spec.requirements)
    base = tune_gain(replace(prob.spec.two_mass, k_b=7588.277411203146), REQ)
    assert g.f != pytest.approx(base.f)
    assert math.isfinite(g.f)


def test_fixed_objective_evaluates_a_given_gain(tmp_path):
    """objective = "fixed" checks the requirements for f instead of tuning it."""
    import json

    from hevopt.cli import main

    out = tmp_path / "fx"
    assert main(["solve", str(PROBLEMS / "fixed-gain-evaluation.toml"), "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    r = json.loads((out / "result.json").read_text())
    assert r["gain"]["f"] == 150.0 and r["gain"]["objective"] == "fixed"
    lo, hi = r["gain"]["feasible_interval"]
    assert not lo <= 150.0 <= hi
    assert r["requirements_met"] is False  # outside the interval: not met, and said so
    g = json.loads((out / "gains.json").read_text())
    assert g["controller"]["f"] == 150.0


def test_gain_table_needs_the_fixed_objective(tmp_path, capsys):
    from hevopt.cli import main

    text = (PROBLEMS / "fixed-gain-evaluation.toml").read_text().replace(
        'objective = "fixed"', 'objective = "min-gain"')
    (tmp_path / "reference-vehicle.toml").write_text(
        (PROBLEMS / "reference-vehicle.toml").read_text())
    (tmp_path / "p.toml").write_text(text)
    assert main(["solve", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "gain" in capsys.readouterr().err


# --- evaluation, names and module layout (architecture issue) ---------------------------------

def test_closed_loop_damping_keys_say_which_damping(paper_result, tm):
    """``elastic_zeta`` is the elastic mode's a1 / (2 sqrt(a0)); ``pole_damping_min`` the least
    -Re s / |s| of the poles; no ambiguous ``zeta`` key is left."""
    out, r = paper_result
    f = r["gain"]["f"]
    cl, ol = r["closed_loop"], r["open_loop"]
    assert "zeta" not in cl and "zeta" not in ol
    assert cl["elastic_zeta"] == pytest.approx(elastic_poly(tm).zeta(f), rel=1e-12)
    assert ol["elastic_zeta"] == pytest.approx(elastic_poly(tm).zeta(0.0), rel=1e-12)
    poles = [complex(*p) for p in cl["poles"]]
    assert cl["pole_damping_min"] == pytest.approx(min(-s.real / abs(s) for s in poles), rel=1e-12)
    assert all("zeta" not in v and "elastic_zeta" in v for v in r["vertices"])
    achieved = json.loads((out / "gains.json").read_text())["achieved"]
    assert "zeta" not in achieved
    assert achieved["elastic_zeta"] == pytest.approx(cl["elastic_zeta"], rel=1e-12)


def test_chain_check_note_names_this_vehicles_own_modes():
    """The note gave "28.7 Hz wheel mode" for every vehicle; it now states the chain's poles."""
    from hevopt.kinds.tuning import solve

    problem = load_problem(PROBLEMS / "fixed-gain-evaluation.toml")
    stiff = replace(problem, vehicle=problem.vehicle.with_changes(
        k_Ti=2.0 * problem.vehicle.compliance.k_Ti))
    cc = solve(stiff).chain_check
    other = [complex(*p) for p in cc.other_poles]
    pair = max((s for s in other if s.imag > 0), key=lambda s: s.imag)
    hz = abs(pair) / (2 * math.pi)
    assert abs(hz - 28.7) > 1.0  # a stiffer tyre moves the chain's mode
    assert f"{hz:.4g} Hz" in cc.note
    assert "28.7 Hz" not in cc.note
    # other_poles and shuffle_mode together are all the chain's closed-loop poles
    every = sorted(cc.poles)
    assert sorted(cc.other_poles + cc.shuffle_mode.poles) == every


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_discrete_loop_closes_to_the_delayed_feedback_loop(tm, delay):
    """``discrete_loop`` is L(z) = C(z) P(z); closing it (u = K y adds: sign +1) gives the poles
    of the delayed closed loop, for the scalar gain and for a state feedback."""
    control = pytest.importorskip("control")
    from hevopt.discrete import delayed_feedback_loop, discrete_loop

    rm = two_mass_relative(tm)
    Ts = 2e-3
    cases = [(rm.A, rm.B_T, np.array([[-275.0]]), rm.C_rel),
             (rm.A, rm.B, np.array([[-300.0, -2.0e4]]), np.eye(2))]
    for A, B, K, C in cases:
        L = discrete_loop(A, B, K, C, Ts, delay)
        assert L.dt == Ts and L.ninputs == L.noutputs == B.shape[1]
        cl = control.feedback(L, np.eye(B.shape[1]), sign=1)
        want = np.linalg.eigvals(delayed_feedback_loop(A, B, K, C, Ts, delay))
        got = np.linalg.eigvals(cl.A)
        assert np.allclose(np.sort_complex(got), np.sort_complex(want), atol=1e-12)
        # the loop's DC gain at z = 1 is K times the plant's sampled DC gain
        assert np.allclose(L(1.0), K @ C @ np.linalg.solve(-A, B), rtol=1e-9)


def test_pole_matching_minimises_the_total_distance():
    """A greedy match in the order of ``s_cont`` takes -2.9 for -2 and leaves -1 for -3; the
    least total distance matches -1 to -2 and -2.9 to -3."""
    from hevopt.discrete import match_poles

    Ts = 1e-3
    s = np.array([-2.9, -1.0, -500.0])
    z = np.exp(s * Ts)
    matched, extra = match_poles(z, np.array([-2.0, -3.0]), Ts)
    assert np.allclose(np.log(matched) / Ts, [-1.0, -2.9], rtol=1e-9)
    assert np.allclose(np.log(extra) / Ts, [-500.0], rtol=1e-9)


def test_requirement_types_do_not_live_in_the_export_format():
    """tuning and lmi take RegionSpec from hevopt.requirements, not from the gains format;
    hevopt.gains.RegionSpec stays importable; the CLI's --help imports no scipy or control."""
    import subprocess
    import sys

    code = ("import sys, contextlib, io\n"
            "import hevopt.cli\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
            "    hevopt.cli.main(['--help'])\n"
            "assert not {'scipy', 'control'} & set(sys.modules), 'heavy import at --help'\n"
            "import hevopt.tuning, hevopt.lmi\n"
            "assert 'hevopt.gains' not in sys.modules, 'tuning/lmi import hevopt.gains'\n"
            "import hevopt.gains, hevopt.requirements\n"
            "assert hevopt.gains.RegionSpec is hevopt.requirements.RegionSpec\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr


def test_gain_tuning_modules_stay_under_700_lines():
    root = Path(__file__).resolve().parents[1] / "hevopt"
    for name in ("kinds/tuning.py", "tuning.py", "tuning_nlp.py", "gains.py", "gainsdoc.py",
                 "evaluation.py", "discrete.py", "response.py", "requirements.py", "lmi.py"):
        n = len((root / name).read_text().splitlines())
        assert n <= 700, f"hevopt/{name}: {n} lines"


def _tuning_at(tmp_path: Path, ts: float) -> Path:
    p = tmp_path / f"ts{ts:g}.toml"
    p.write_text(f'kind = "gain-tuning"\nvehicle = "{(PROBLEMS / "reference-vehicle.toml").as_posix()}"'
                 f"\n[discrete]\nsample_time_s = {ts}\n")
    return p


def test_a_gain_the_sampled_loop_cannot_hold_is_no_solution(tmp_path, capsys):
    """At 50 Hz with a period of delay the tuned f destabilises the loop: exit 3 with the
    reason and nothing written (no gains.json of an unstable controller)."""
    out = tmp_path / "out"
    assert main(["solve", str(_tuning_at(tmp_path, 0.02)), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "unstable once sampled at Ts = 0.02 s" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_the_headline_says_when_the_sampled_loop_misses_the_regions(tmp_path, capsys):
    """At Ts = 1 s the sampled loop is stable but its poles leave the regions: the first line
    says so, not only the line about the sampled loop."""
    assert main(["solve", str(_tuning_at(tmp_path, 1.0)), "--out", str(tmp_path / "o"),
                 "--no-figures"]) == 0
    head = capsys.readouterr().out.splitlines()[0]
    assert "lie in the requirements' regions" in head and "NOT once sampled at Ts = 1 s" in head
