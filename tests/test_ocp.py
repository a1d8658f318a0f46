"""The torque OCP (issue 5): properties, not golden numbers.

Small problems (a 0.3 s start at 2 ms intervals) keep the suite fast; the catalogue test
(tests/test_problems.py) solves the full problems of problems/*ocp*.toml.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import sys
from dataclasses import replace

import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import NoSolutionError
from hevopt.ocp import (
    LOOKUP_COLUMNS,
    OCPLimits,
    TorqueOCP,
    Transcription,
    build_event_nlp,
    ocp_feedback_strategy,
    ocp_strategy,
    read_lookup_table,
    resimulate,
    ripple_path,
    solve_event_ocp,
    write_lookup_table,
)
from hevopt.ocp.solve import _warp_time
from hevopt.problem import load_problem
from hevopt.records import Status
from hevopt.simulate import NOMINAL, PlantPerturbation, event_setup, run_event
from hevopt.strategies import Strategy

SETTINGS = """[cruise]
speed_kmh = 30.0
rolling_resistance = 0.010
drag_area_m2 = 0.60
air_density_kg_m3 = 1.2

[controller]
control_period_s = 0.002
delay_periods = 1
speed_loop_hz = 0.5
speed_loop_damping = 1.0

[simulation]
substeps = 4
"""
"""The small problems' cruise, 2 ms controller and simulation settings."""

EVENT = """ramp_time_s = 0.2
profile = "cubic"
pre_time_s = 0.0
duration_s = 0.3
fire_ramp_s = 0.03
rest_crank_deg = 90.0
"""
"""The small problems' event: a 0.2 s ramp within 0.3 s."""

SMALL = """
kind = "torque-ocp"
vehicle = "{vehicle}"
event = "{event}"
strategies = ["compensation_feedback", "ocp", "ocp_feedback"]
""" + SETTINGS + """
[{event}]
""" + EVENT + """{extra_event}

[ocp]
crank_time_s = {crank}
{extra_ocp}

[ocp.limits]
wheel_torque_band_nm = 100.0
{limits}

[ocp.transcription]
N = 150
solver = "ipopt"
jit = false
max_iter = {max_iter}

[strategy.compensation_feedback]
gain_f = 150.0
[strategy.ocp_feedback]
gain_f = 150.0
"""


def _write(tmp_path, name="small.toml", *, event="start", crank="0.2", extra_ocp="",
           limits="", max_iter=300):
    extra_event = "fire_delay_s = 0.02" if event == "start" else ""
    text = SMALL.format(vehicle=(PROBLEMS / "reference-vehicle.toml").as_posix(), event=event,
                        crank=crank, extra_ocp=extra_ocp, limits=limits, max_iter=max_iter,
                        extra_event=extra_event)
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def small_start(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("ocp"))
    problem = load_problem(path)
    spec = problem.spec
    setup = event_setup(spec.event, problem.vehicle)
    nlp = build_event_nlp(spec.ocp, setup, spec.transcription)
    sol = solve_event_ocp(spec.ocp, setup, spec.transcription, nlp=nlp)
    return problem, setup, nlp, sol


def test_the_nlp_has_exact_block_derivatives(small_start):
    """The assembled Jacobian matches CasADi's own of the NLP (the Hessian and gradients:
    tests/test_nlp_hessian.py)."""
    import casadi as ca

    _, _, nlp, sol = small_start
    snlp = nlp._stage_nlp
    V = ca.MX.sym("V", snlp.n_var)
    P = ca.MX.sym("P", len(nlp.global_params()) + 4 * nlp.N)
    g = nlp.g_fun(V, P)
    v = np.concatenate([sol.states[k][:1] for k in sol.states])  # not used: a real point below
    del v
    grid = nlp.grid(sol.crank_time_s, False)
    p = np.concatenate([nlp.global_params(), grid.Q.T.ravel()])
    X = np.column_stack([sol.states[k] for k in sol.states])
    U = np.column_stack([sol.controls["T_MG1_cmd"], sol.controls["T_MG2_cmd"]])
    x = nlp.pack(X, U)
    J_ad = ca.Function("J", [V, P], [ca.jacobian(g, V)])(x, p)
    J_ours = nlp.solver.get_function("nlp_jac_g")(x, p)[1]
    assert float(ca.mmax(ca.fabs(J_ad - J_ours))) < 1e-8 * max(1.0, float(ca.mmax(ca.fabs(J_ad))))


def test_constraints_hold_and_objective_agrees_on_resimulation(small_start):
    _, _, nlp, sol = small_start
    assert sol.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    rs = resimulate(sol, nlp)
    assert rs.objective_rel_error < 0.01
    assert rs.constraint_violation < 1e-3, rs.worst_constraint
    assert rs.max_state_error < 5e-3  # RK4 at 2 ms against CVODES, in typical magnitudes


def test_engine_reaches_idle_and_limits_hold_in_the_plan(small_start):
    _, setup, nlp, sol = small_start
    v = setup.vehicle
    idle = v.engine.idle_speed_rad_s
    k_end = int(round(sol.crank_time_s / nlp.h0))
    assert np.all(sol.states["w_e"][k_end:] >= idle * (1 - 1e-6))
    assert np.all(sol.states["w_e"] >= -1e-6)
    assert np.max(np.abs(sol.controls["T_MG1_cmd"])) <= v.mg1.peak_torque_nm + 1e-6
    assert np.max(np.abs(sol.outputs["P_mg1"])) <= v.mg1.peak_power_w
    assert np.max(np.abs(sol.outputs["P_battery"])) <= v.battery.power_limit_w
    du = np.diff(np.concatenate([[sol.states["u1_prev"][0]], sol.controls["T_MG1_cmd"]]))
    assert np.max(np.abs(du)) <= v.mg1.torque_rate_limit_nm_s * nlp.h0 * (1 + 1e-6)


def test_replay_on_the_event_plant_reproduces_the_plan_and_beats_the_paper(small_start):
    problem, setup, _, sol = small_start
    run = run_event(setup, ocp_strategy(sol, setup), NOMINAL)
    planned = float(np.max(np.abs(sol.outputs["a_x"])))
    assert abs(run.metrics.peak_abs_accel - planned) < 0.01
    fb = run_event(setup, ocp_feedback_strategy(sol, setup, 150.0), NOMINAL)
    assert abs(fb.metrics.peak_abs_accel - planned) < 0.01
    ref = run_event(setup, Strategy("compensation_feedback", compensation=True,
                                    feedback_gain=150.0), NOMINAL)
    assert fb.metrics.peak_abs_accel <= 0.5 * ref.metrics.peak_abs_accel
    # the feedback acts on deviations only: on a perturbed plant it changes the result
    pert = PlantPerturbation("ripple+20%", ripple_scale=1.2)
    a = run_event(setup, ocp_strategy(sol, setup), pert).metrics.peak_abs_accel
    b = run_event(setup, ocp_feedback_strategy(sol, setup, 150.0), pert).metrics.peak_abs_accel
    assert a != pytest.approx(b)


def test_lookup_table_replays_the_commands(small_start, tmp_path):
    _, setup, _, sol = small_start
    csv, js = tmp_path / "t.csv", tmp_path / "t.json"
    write_lookup_table(sol, setup, csv, js)
    cols = read_lookup_table(csv)
    assert list(cols) == list(LOOKUP_COLUMNS)
    meta = json.loads(js.read_text())
    assert meta["rows"] == sol.N and meta["controller"]["delay_periods"] == 1
    # zero-order hold replay at arbitrary times returns the planned command
    t = np.array([0.0011, 0.1234, 0.2999])
    k = np.searchsorted(cols["t_s"], t, side="right") - 1
    assert np.allclose(cols["T_MG1_cmd_nm"][k], sol.controls["T_MG1_cmd"][k])


@pytest.mark.slow  # a full solve that ends infeasible
def test_too_low_battery_limit_is_exit_3(tmp_path, capsys):
    # cruising needs about 1.6 kW; cranking to 1000 rpm in 0.2 s needs far more than 4 kW
    path = _write(tmp_path, limits="battery_power_w = 4000.0", max_iter=150)
    status = main(["solve", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 3
    assert "solver status" in err and "battery 4.0 kW" in err
    assert "binding:" in err and "battery (" in err
    assert not (tmp_path / "out" / "result.json").exists()


@pytest.mark.slow  # a full solve that ends infeasible
def test_infeasible_is_detected_in_python(small_start):
    problem, setup, nlp, _ = small_start
    with pytest.raises(NoSolutionError) as exc:
        solve_event_ocp(problem.spec.ocp, setup, problem.spec.transcription, nlp=nlp,
                        limits=OCPLimits(battery_power_w=4000.0))
    assert exc.value.solver_status is not None
    # the iterations it spent go with it (a sweep point's count them), through a pickle too
    (first,) = exc.value.phases
    assert first["phase"] == "first solve" and first["iterations"] > 0
    back = pickle.loads(pickle.dumps(exc.value))
    assert (str(back), back.solver_status, back.phases) == (
        str(exc.value), exc.value.solver_status, exc.value.phases)


def test_cli_writes_outputs_and_quiet_silences_progress(tmp_path, capsys):
    path = _write(tmp_path, crank="0.2")
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    r = json.loads((out / "result.json").read_text())
    for k in ("status", "objective", "iterations", "build_time_s", "solve_time_s", "solver", "N"):
        assert k in r["ocp"]
    assert r["ocp"]["N"] == 150 and r["ocp"]["solver"] == "ipopt"
    assert "peak_abs_accel" in r["events"]["start"]["ocp_feedback"]
    assert (out / "trajectory.csv").exists() and (out / "ocp_strategies.png").exists()


def test_progress_display_prints_iterations(tmp_path, capsys):
    problem = load_problem(_write(tmp_path))
    spec = problem.spec
    setup = event_setup(spec.event, problem.vehicle)
    solve_event_ocp(spec.ocp, setup, spec.transcription, progress=True)
    out = capsys.readouterr().out
    assert "objective" in out and "constr. viol." in out
    assert len([ln for ln in out.splitlines() if ln.strip()[:1].isdigit()]) >= 3


def test_bad_ocp_input_is_exit_2(tmp_path, capsys):
    path = _write(tmp_path, crank="[0.25, 0.1]")
    assert main(["solve", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "crank_time_s" in capsys.readouterr().err
    path = _write(tmp_path, extra_ocp="target_rest_crank_deg = 90.0")
    assert main(["solve", str(path), "--out", str(tmp_path / "o")]) == 2


def test_stop_parks_at_the_target_angle_without_reverse_rotation(tmp_path):
    path = _write(tmp_path, event="stop", crank="0.2",
                  extra_ocp="target_rest_crank_deg = 90.0")
    problem = load_problem(path)
    spec = problem.spec
    setup = event_setup(spec.event, problem.vehicle)
    sol = solve_event_ocp(spec.ocp, setup, spec.transcription)
    assert np.all(sol.states["w_e"] >= -1e-6)
    k_end = int(round(sol.crank_time_s / (0.3 / 150)))
    assert np.all(sol.states["w_e"][k_end:] <= spec.ocp.limits.rest_speed_tol_rad_s + 1e-6)
    th = sol.states["theta_e"][k_end]
    interval = math.pi  # 4 cylinders
    assert abs((th - math.radians(90.0) + interval / 2) % interval - interval / 2) < 1e-6


@pytest.mark.slow
def test_collocation_and_free_time(small_start):
    problem, setup, _, sol = small_start
    spec = problem.spec
    tr = Transcription(method="collocation", degree=2, N=150, jit=False)
    nlp = build_event_nlp(spec.ocp, setup, tr)
    col = solve_event_ocp(spec.ocp, setup, tr, nlp=nlp)
    rs = resimulate(col, nlp)  # its own torques, re-simulated: the discretisation holds
    assert rs.objective_rel_error < 0.05 and rs.constraint_violation < 1e-3
    free = TorqueOCP(event="start", crank_time_s=(0.15, 0.25), ignition="after-crank")
    fs = solve_event_ocp(free, setup, spec.transcription)
    assert 0.15 - 1e-9 <= fs.crank_time_s <= 0.25 + 1e-9
    assert fs.stats["polish"]["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")



def test_collocation_on_a_short_grid_meets_the_limits_and_agrees_with_shooting(small_start):
    """Collocation (3 Legendre points) on 30 intervals of 10 ms, the same 0.2 s crank: the plan
    keeps the limits at its nodes, its torques re-simulated keep them too, and its objective is
    the 2 ms multiple-shooting plan's within 5 % (measured: 1.8 % apart, 4.1 % re-simulated,
    the collocation's own error 6 %: the grids differ in control resolution and discretisation
    error, and the two plans are local optima)."""
    problem, setup, _, ms = small_start
    spec = problem.spec
    tr = replace(spec.transcription, method="collocation", degree=3, N=30)
    nlp = build_event_nlp(spec.ocp, setup, tr)
    assert nlp.nv == 2 + 3 * nlp.nx  # the controls and three collocation states per interval
    col = solve_event_ocp(spec.ocp, setup, tr, nlp=nlp)
    assert col.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert col.N == 30 and col.crank_time_s == pytest.approx(ms.crank_time_s, abs=1e-12)
    v = setup.vehicle
    k_end = int(round(col.crank_time_s / nlp.h0))
    assert np.all(col.states["w_e"][k_end:] >= v.engine.idle_speed_rad_s * (1 - 1e-6))
    assert np.all(col.states["w_e"] >= -1e-6)
    for i, mg in ((1, v.mg1), (2, v.mg2)):
        u = col.controls[f"T_MG{i}_cmd"]
        assert np.max(np.abs(u)) <= mg.peak_torque_nm + 1e-6
        assert np.max(np.abs(col.outputs[f"P_mg{i}"])) <= mg.peak_power_w * (1 + 1e-6)
        du = np.diff(np.concatenate([[col.states[f"u{i}_prev"][0]], u]))
        assert np.max(np.abs(du)) <= mg.torque_rate_limit_nm_s * nlp.h0 * (1 + 1e-6)
    assert np.max(np.abs(col.outputs["P_battery"])) <= v.battery.power_limit_w * (1 + 1e-6)
    rs = resimulate(col, nlp)
    assert rs.constraint_violation < 1e-3, rs.worst_constraint
    assert rs.objective_rel_error < 0.1  # 10 ms intervals: the collocation's own error
    assert col.objective == pytest.approx(ms.objective, rel=0.05)
    assert rs.objective == pytest.approx(ms.objective, rel=0.1)


def test_polish_refines_the_free_time_solution_from_its_multipliers(small_start):
    """The polish (cranking time rounded to the controller grid) starts from the free-time
    solution and its multipliers: fewer iterations than the first solve, about the same
    objective."""
    problem, setup, nlp, _ = small_start
    fs = solve_event_ocp(problem.spec.ocp, setup, problem.spec.transcription, nlp=nlp,
                         crank_time_s=(0.15, 0.25))
    first, polish = fs.stats["first_solve"], fs.stats["polish"]
    assert polish["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert polish["iterations"] < first["iterations"]
    assert polish["objective"] == pytest.approx(first["objective"], rel=0.05)
    assert fs.crank_time_s == pytest.approx(fs.stats["free_crank_time_s"], abs=0.001)

def test_ripple_path_is_damped_by_the_feedback_and_keeps_its_dc_gain(small_start):
    _, setup, _, _ = small_start
    open_ = ripple_path(setup, None)
    closed = ripple_path(setup, 150.0)
    assert open_.fit_error < 0.02 and closed.fit_error < 0.02
    # f acts on the relative speed w_d - w_b: no static torque, so the DC gain is unchanged
    assert closed.dc_gain == pytest.approx(open_.dc_gain, rel=1e-6)
    w_res = 2 * math.pi * 5.44
    assert closed.gain(w_res) < 0.6 * open_.gain(w_res)
    # the gain at DC is that of the kept modes: sum(-r/p)
    assert closed.gain(0.0) == pytest.approx(closed.dc_gain, rel=1e-9)


def _ripple_measure(sol, path):
    """int (|G(j w_fire)| dT)^2 dt of a plan, from its node outputs (rectangle rule)."""
    w = path.orders * sol.outputs["w_e"]
    a = path.gain(w) * sol.outputs["dT_eng"]
    return float(np.sum(a**2 * np.diff(sol.t_s)))


@pytest.mark.slow  # a solve with its own compiled stage functions
def test_ripple_robust_term_lowers_the_plans_ripple_exposure(small_start):
    problem, setup, _, sol = small_start
    spec = problem.spec
    path = ripple_path(setup, 150.0)
    robust = replace(spec.ocp, weights=replace(spec.ocp.weights, ripple_robust=0.05),
                     feedback_gain=150.0)
    rs = solve_event_ocp(robust, setup, spec.transcription)
    assert rs.stats["ripple_path"]["feedback_gain"] == 150.0
    assert _ripple_measure(rs, path) < 0.8 * _ripple_measure(sol, path)
    X = rs.states["w_e"]
    assert X[-1] >= setup.vehicle.engine.idle_speed_rad_s - 1e-3


def test_ripple_robust_weight_is_read_from_the_file(tmp_path):
    p = _write(tmp_path, extra_ocp="[ocp.weights]\nripple_robust = 0.04")
    assert load_problem(p).spec.ocp.weights.ripple_robust == 0.04
    bad = _write(tmp_path, "bad.toml", extra_ocp="[ocp.weights]\nripple_robust = -1")
    with pytest.raises(Exception, match="ripple_robust"):
        load_problem(bad)


def _crank_measure(sol, path, setup):
    """int (|G(j w_fire)| d(dT)/d theta)^2 dt of a plan (rectangle rule), the slope of the
    model ripple by central differences of the engine's torque."""
    from hevopt.models.engine import engine_param_vector, engine_torque

    e = setup.vehicle.engine
    f = engine_torque(e.cylinders)
    th, w, fired = sol.outputs["theta_e"], sol.outputs["w_e"], sol.outputs["fired"]
    d = 1e-5
    dT = [np.array(f.map(th.size)(th + s, w, engine_param_vector(e), fired)[2]).ravel()
          for s in (d, -d)]
    a = path.gain(path.orders * w) * (dT[0] - dT[1]) / (2 * d)
    return float(np.sum(a**2 * np.diff(sol.t_s)))


@pytest.mark.slow  # a solve with its own compiled stage functions
def test_crank_robust_term_lowers_the_plans_crank_error_exposure(small_start):
    """The plan's exposure to a crank-angle error of the compensation, and so the peak |a_x|
    of ``ocp_feedback`` with a 5 degree error, fall with the crank-robustness term."""
    problem, setup, _, sol = small_start
    spec = problem.spec
    path = ripple_path(setup, 150.0)
    robust = replace(spec.ocp, weights=replace(spec.ocp.weights,
                                               crank_robust=math.radians(5.0) ** 2),
                     feedback_gain=150.0)
    rs = solve_event_ocp(robust, setup, spec.transcription)
    assert rs.stats["ripple_path"]["feedback_gain"] == 150.0
    assert _crank_measure(rs, path, setup) < 0.7 * _crank_measure(sol, path, setup)
    err = PlantPerturbation("crank+5deg", crank_error_rad=math.radians(5.0))
    peaks = [run_event(setup, ocp_feedback_strategy(s, setup, 150.0), err).metrics
             .peak_abs_accel for s in (sol, rs)]
    assert peaks[1] < peaks[0]


def test_crank_robust_weight_is_read_from_the_file(tmp_path):
    p = _write(tmp_path, extra_ocp="[ocp.weights]\ncrank_robust = 0.0076")
    w = load_problem(p).spec.ocp.weights
    assert w.crank_robust == 0.0076 and w.robust
    bad = _write(tmp_path, "bad.toml", extra_ocp="[ocp.weights]\ncrank_robust = -0.1")
    with pytest.raises(Exception, match="crank_robust"):
        load_problem(bad)


@pytest.mark.slow  # a solve with its own compiled stage functions
def test_a_solution_warm_starts_another_cranking_time_phase_by_phase(small_start):
    problem, setup, nlp, sol = small_start
    spec = problem.spec
    T_w, T, end = sol.crank_time_s, 0.16, setup.spec.duration_s
    t = np.array([-0.01, 0.0, 0.5 * T, T, 0.5 * (T + end), end])
    tw = _warp_time(t, T, T_w, end)
    # the pre-phase is untouched, the crank and what follows map onto the solution's own
    assert tw[0] == -0.01 and tw[1] == 0.0 and tw[-1] == pytest.approx(end)
    assert tw[2] == pytest.approx(0.5 * T_w) and tw[3] == pytest.approx(T_w)
    assert tw[4] == pytest.approx(0.5 * (T_w + end)) and np.all(np.diff(tw) > 0)
    warm = solve_event_ocp(spec.ocp, setup, spec.transcription, nlp=nlp, crank_time_s=(T, T),
                           warm=sol)
    assert warm.crank_time_s == pytest.approx(T)
    assert warm.stats["warm_start"] == "previous solution"
    assert warm.states["w_e"][-1] >= setup.vehicle.engine.idle_speed_rad_s - 1e-3


def test_mumps_blas_runs_on_one_thread_unless_the_environment_says_otherwise(small_start):
    import ctypes
    import os

    from hevopt.ocp import CASADI_OPENBLAS as lib

    _, _, nlp, sol = small_start
    assert sol.stats["blas_threads"] == nlp.blas_threads
    if os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS"):
        assert nlp.blas_threads == "as the environment sets"
    elif lib.exists():
        assert nlp.blas_threads == "1 thread"
        assert ctypes.CDLL(str(lib)).openblas_get_num_threads() == 1



def test_fatrop_gets_no_bounds_that_repeat_the_dynamics(small_start):
    """fatrop turns equal bounds into equality rows; T_c fixed at every node repeated the
    dynamics' T_c rows (rank-deficient: fatrop stalled on the reference), and u_prev's bounds
    the previous control's. With them left to the dynamics, fatrop solves."""
    from hevopt.ocp import OCP_STATES

    problem, setup, _, sol = small_start
    spec = problem.spec
    tr = replace(spec.transcription, solver="fatrop")
    nlp = build_event_nlp(spec.ocp, setup, tr)
    T = sol.crank_time_s
    grid = nlp.grid(T, False)
    x0 = nlp.to_ocp_state(setup.x0, setup.x0[-2:], T)
    b = nlp.bounds(grid, (T, T), x0, setup.x0[-2:], None)
    nz = nlp.nx + nlp.nv
    lo = b.lbx[nz:].copy()
    hi = b.ubx[nz:].copy()
    lo.resize(nlp.N * nz)
    hi.resize(nlp.N * nz)
    lo, hi = lo.reshape(nlp.N, nz), hi.reshape(nlp.N, nz)
    for n in ("T_c", "u1_prev", "u2_prev"):
        i = OCP_STATES.index(n)
        assert np.all(np.isinf(lo[:, i])) and np.all(np.isinf(hi[:, i]))
    assert not np.any(b.lbx[nz:] == b.ubx[nz:])  # nothing fixed after node 0 (a start)
    # IPOPT keeps them (it removes fixed variables)
    bi = small_start[2].bounds(grid, (T, T), x0, setup.x0[-2:], None)
    assert bi.lbx[nz + OCP_STATES.index("T_c")] == bi.ubx[nz + OCP_STATES.index("T_c")]
    fs = solve_event_ocp(spec.ocp, setup, tr, nlp=nlp)
    assert fs.status == "Solve_Succeeded"
    rs = resimulate(fs, nlp)
    assert rs.objective_rel_error < 0.01 and rs.constraint_violation < 1e-3

def _pareto_rows(result):
    keys = ("crank_time_s", "status", "objective", "iterations", "peak_abs_accel")
    return [tuple(getattr(r, k) for k in keys) for r in result.pareto]


def _worker_dies(jobs, item):
    """A task that kills its worker process (a crash in the solver)."""
    os._exit(4)


@pytest.mark.slow
def test_pareto_sweep_on_a_dask_worker_gives_the_same_rows(tmp_path, monkeypatch):
    """The sweep's solves on a Dask worker process, here, or re-used from the main solve (a
    sweep time equal to the given cranking time) give the same rows; the times of a worker
    that died are solved here."""
    import hevopt.kinds.ocp as kind
    from hevopt.api import solve

    path = _write(tmp_path, extra_ocp="[pareto]\ncrank_time_s = [0.15, 0.2, 0.25]")
    problem = load_problem(path)
    monkeypatch.setenv("HEVOPT_WORKERS", "0")
    here = solve(problem)
    assert here.stats["sweep"]["second_process"] == []
    assert here.stats["sweep"]["same_as_main_solve"] == [0.2]
    monkeypatch.setenv("HEVOPT_WORKERS", "1")
    worker = solve(problem)
    sw = worker.stats["sweep"]
    assert sw["second_process"] and sw["second_process_error"] is None
    assert sorted(sw["second_process"] + sw["here"]) == [0.15, 0.25]
    points = {p.crank_time_s: p.where for p in worker.phases[-1].points}
    assert {points[T] for T in sw["second_process"]} == {"second process"}
    assert _pareto_rows(worker) == _pareto_rows(here)
    assert all(r[1] is Status.SOLVED for r in _pareto_rows(here))
    # the main solve and the sweep point at its cranking time are the same solve
    row = next(r for r in here.pareto if r.crank_time_s == 0.2)
    assert row.objective == here.solution.objective
    monkeypatch.setattr(kind, "solve_task", _worker_dies)
    failed = solve(problem)
    assert "KilledWorker" in failed.stats["sweep"]["second_process_error"]
    assert _pareto_rows(failed) == _pareto_rows(here)


SMALL_COMPARE = """
kind = "compare"
vehicle = "{vehicle}"
events = ["start", "stop"]
strategies = ["compensation_feedback", "ocp", "ocp_feedback"]
""" + SETTINGS + """
[start]
""" + EVENT + """fire_delay_s = 0.02

[stop]
""" + EVENT + """
[strategy.compensation_feedback]
gain_f = 150.0
[strategy.ocp.transcription]
N = 150
jit = false
[strategy.ocp_feedback]
gain_f = 150.0
[strategy.ocp_feedback.transcription]
N = 150
jit = false

[robustness]
ripple_scale = [1.2]

[targets.ocp_feedback]
perturbed_ratio_max = 1.0
"""


@pytest.mark.slow
def test_a_comparison_solves_its_events_ocps_side_by_side(tmp_path, monkeypatch):
    """A comparison's torque OCPs (one per event, shared by ocp and ocp_feedback) are solved
    before the strategies are built, one of them on a Dask worker process; the results are
    those of one process, and the OCPs of a worker that died are solved here."""
    import hevopt.kinds.ocp_strategies as ocp_strategies
    from hevopt.api import solve

    path = tmp_path / "compare.toml"
    path.write_text(SMALL_COMPARE.format(
        vehicle=(PROBLEMS / "reference-vehicle.toml").as_posix()))
    problem = load_problem(path)

    # the strategies' solves, where they are looked up
    solve_here = ocp_strategies.solve_event_ocp
    calls: list[str] = []

    def counted(ocp, *args, **kwargs):
        calls.append(ocp.event)
        return solve_here(ocp, *args, **kwargs)

    monkeypatch.setattr(ocp_strategies, "solve_event_ocp", counted)

    def run(workers: str):
        monkeypatch.setattr(ocp_strategies, "_SOLVED", {})  # none memoised by another run
        monkeypatch.setenv("HEVOPT_WORKERS", workers)
        calls.clear()
        r = solve(problem)
        rows = {(ev, st, lb): m.peak_abs_accel for ev, by in r.robustness.items()
                for st, by_label in by.items() for lb, m in by_label.items()}
        return r, rows

    here, rows = run("0")
    assert here.stats["prepare"]["second_process"] == []
    assert calls == ["start", "stop"]  # once per event: ocp and ocp_feedback share it
    child, rows_child = run("1")
    assert child.stats["prepare"] == {"second_process": ["stop"], "second_process_error": None}
    assert calls == ["start"]  # the child's solution is used, not solved again
    assert rows_child == rows
    assert set(here.targets) == {"start", "stop"}  # both feedback strategies are there
    monkeypatch.setattr(ocp_strategies, "solve_task", _worker_dies)
    failed, rows_failed = run("1")
    assert "KilledWorker" in failed.stats["prepare"]["second_process_error"]
    assert calls == ["start", "stop"]
    assert rows_failed == rows


@pytest.mark.slow
def test_a_sweep_point_below_the_free_time_plan_is_reported(tmp_path, capsys):
    """With a free cranking time, a sweep point whose objective is below the plan's is named in
    stats.sweep_below_plan and the summary (the free-time solve found a local optimum), and
    only then."""
    path = _write(tmp_path, crank="[0.15, 0.25]",
                  extra_ocp='ignition = "after-crank"\n'
                            "[pareto]\ncrank_time_s = [0.12, 0.15, 0.2, 0.25]")
    assert main(["solve", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    r = json.loads((tmp_path / "out" / "result.json").read_text())
    plan = r["ocp"]["objective"]
    below = [p for p in r["pareto"] if p.get("objective") is not None
             and p["crank_time_s"] >= 0.15 and p["objective"] < plan * (1 - 1e-9)]
    note = r["stats"].get("sweep_below_plan")
    if below:
        best = min(below, key=lambda p: p["objective"])
        assert note == {"crank_time_s": best["crank_time_s"], "objective": best["objective"],
                        "plan_crank_time_s": r["ocp"]["crank_time_s"], "plan_objective": plan}
        assert "free-time solve ended in a local optimum" in out
    else:
        assert note is None and "local optimum" not in out
    # 0.12 s is outside the bounds: never the better plan
    assert note is None or note["crank_time_s"] >= 0.15


@pytest.mark.slow  # an OCP solved through the CLI with its phases (about 11 s)
def test_the_summary_and_result_count_the_iterations_of_every_phase(tmp_path, capsys,
                                                                   monkeypatch):
    """First solve, polish and sweep (its points here and in a second process) each with
    their iterations, status and wall time; ``ocp.iterations`` is their total, and so is the
    summary's count."""
    monkeypatch.setenv("HEVOPT_WORKERS", "1")
    path = _write(tmp_path, crank="[0.15, 0.25]",
                  extra_ocp='ignition = "after-crank"\n[pareto]\ncrank_time_s = [0.15, 0.2]')
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    o = json.loads((out / "result.json").read_text())["ocp"]
    st = o["stats"]
    assert [p["phase"] for p in o["phases"]] == ["first solve", "polish", "sweep"]
    first, polish, sweep = o["phases"]
    for p, s in ((first, st["first_solve"]), (polish, st["polish"])):
        assert (p["iterations"], p["solver_status"]) == (s["iterations"], s["status"])
        assert p["status"] == "solved"
        assert p["wall_time_s"] == s["solve_time_s"] > 0
    assert first["iterations"] > polish["iterations"] >= 1
    rows = {r["crank_time_s"]: r for r in json.loads((out / "result.json").read_text())["pareto"]}
    assert {p["where"] for p in sweep["points"]} == {"here", "second process"}
    for p in sweep["points"]:
        assert p["iterations"] >= rows[p["crank_time_s"]]["iterations"] > 0
        assert p["wall_time_s"] > 0 and p["status"] == rows[p["crank_time_s"]]["status"]
    assert sweep["iterations"] == sum(p["iterations"] for p in sweep["points"])
    assert (sweep["status"], sweep["solver_status"]) == ("solved", "2 of 2 points solved")
    assert o["iterations"] == first["iterations"] + polish["iterations"] + sweep["iterations"]
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("  OCP: "))
    line = lines[k + 1]  # the summary's, after its OCP line
    assert f"{o['iterations']} iterations in all" in line
    for p in o["phases"]:
        assert f"{p['phase']} {p['iterations']} (" in line
    assert "1 in a second process" in line


def test_the_ocp_package_is_split_and_imports_no_kind():
    """hevopt.ocp is a package of modules under 700 lines; importing it runs no kind (the kind
    orchestrates the sweep, :mod:`hevopt.kinds.ocp_sweep`), and the strategies ``ocp`` and
    ``ocp_feedback`` are the torque-OCP kind's, found by name (hevopt.problem.KIND_STRATEGIES)."""
    import subprocess

    from conftest import ROOT
    from hevopt.strategies import strategy_kind

    pkg = ROOT / "hevopt" / "ocp"
    assert pkg.is_dir() and not (ROOT / "hevopt" / "ocp.py").exists()
    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines()) for p in pkg.glob("*.py")}
    assert len(sizes) >= 8 and max(sizes.values()) < 700, sizes
    code = ("import sys, hevopt.ocp; print(sorted(m for m in sys.modules "
            "if m.startswith('hevopt.kinds')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.strip()
    assert out == "[]"
    import hevopt.kinds.ocp as kind

    for name in ("ocp", "ocp_feedback"):
        assert strategy_kind(name) is kind.EVENT_STRATEGIES[name]


def test_resimulation_checks_the_stages_own_constraints(small_start):
    """Torques the plan does not allow (a +/-120 N m square wave on top: too fast a change) are
    found by the stage's own path constraints, evaluated on the re-simulated states."""
    import dataclasses

    from hevopt.ocp import CONSTRAINTS

    _, _, nlp, sol = small_start
    U = {k: np.asarray(v) for k, v in sol.controls.items()}
    wiggle = {k: v + 120.0 * np.sign(np.sin(np.arange(v.size))) for k, v in U.items()}
    rs = resimulate(dataclasses.replace(sol, controls=wiggle), nlp)
    assert rs.worst_constraint in CONSTRAINTS
    assert rs.constraint_violation > 0.05  # the unchanged plan: < 1e-3 (above)
