"""Warm-started torque-OCP re-solves across vehicles: one parametric NLP, many cars.

Small problems (the 0.3 s start at 2 ms intervals of tests/test_ocp.py, with the robustness
terms) keep the fast tier fast; benchmarks/bench_study.py measures the N = 1000 reference.
"""

from __future__ import annotations

import copy
import statistics
from dataclasses import replace

import numpy as np
import pytest
from test_ocp import _write

from conftest import PROBLEMS
from hevopt.config import read_toml
from hevopt.ocp import build_event_nlp, resimulate, solve_event_ocp
from hevopt.ocp import warm as warm_mod
from hevopt.ocp.warm import OCPResolver
from hevopt.params import parse_vehicle
from hevopt.problem import load_problem
from hevopt.simulate import event_setup

ROBUST = "ripple_robust = 0.01\ncrank_robust = 0.0076"


def _car(mass_kg: float, k_Ds: float, **engine: float):
    data = copy.deepcopy(read_toml(PROBLEMS / "reference-vehicle.toml"))
    for table in (data, data.get("plant", {})):
        if "body" in table:  # the vehicle plant's body carries the added mass (payload)
            table["body"]["mass_kg"] += mass_kg - data["inertia"]["mass_kg"]
    data["inertia"]["mass_kg"] = mass_kg
    data["compliance"]["k_Ds"] = k_Ds
    data["engine"].update(engine)
    return parse_vehicle(data, "car")


@pytest.fixture(scope="module")
def robust_start(tmp_path_factory):
    """The small start with both robustness terms and ``ocp_feedback``'s gain in the path."""
    path = _write(tmp_path_factory.mktemp("warm"), crank="[0.15, 0.25]",
                  extra_ocp="[ocp.weights]\n" + ROBUST)
    problem = load_problem(path)
    spec = problem.spec
    ocp = replace(spec.ocp, feedback_gain=150.0)
    setup = event_setup(spec.event, problem.vehicle)
    resolver = OCPResolver.build(ocp, setup, spec.transcription)
    return problem, ocp, setup, resolver


@pytest.mark.slow
def test_the_parametric_nlp_solves_the_nominal_as_the_folded_one(robust_start):
    problem, ocp, setup, resolver = robust_start
    folded = solve_event_ocp(ocp, setup, problem.spec.transcription)
    assert resolver.nlp.parametric and resolver.nlp.theta.size > 100
    assert resolver.nominal.objective == pytest.approx(folded.objective, rel=1e-6)
    assert resolver.nominal.crank_time_s == pytest.approx(folded.crank_time_s)


def _planned_peak(sol) -> float:
    return float(np.max(np.abs(sol.outputs["a_x"][sol.t_s[:-1] >= 0])))


@pytest.mark.slow  # two solves at N = 150 (the fast tier keeps the NLP-sharing checks)
def test_a_warm_resolve_is_the_answer_of_the_cars_own_nlp(robust_start):
    problem, ocp, setup, resolver = robust_start
    tr = problem.spec.transcription
    car_setup = event_setup(problem.spec.event, _car(1560.0, 8400.0))
    sol, nlp = resolver.solve(car_setup)
    info = sol.stats["resolve"]
    assert info["mode"] == "warm"
    assert sol.stats["warm_start"] == "another vehicle's solution"
    assert sol.iterations <= 12
    # the same answer as the car's own NLP (built for it, its numbers folded in) from the
    # same start: objective within 1e-6 relative, the same cranking time and iterations
    own = build_event_nlp(ocp, car_setup, tr)
    anchor = resolver.anchors[tuple(info["anchor"]["index"])]
    start = anchor.start_for(bool(resolver.polished_start))
    again = solve_event_ocp(ocp, car_setup, tr, nlp=own, start=start)
    assert again.objective == pytest.approx(sol.objective, rel=1e-6)
    assert again.crank_time_s == pytest.approx(sol.crank_time_s)
    assert again.iterations == sol.iterations
    # checked as a cold solve is: the plan re-simulated on that car's plant
    rs = resimulate(sol, nlp)
    assert rs.objective_rel_error < 1e-3
    assert rs.constraint_violation < 1e-3
    # and not the nominal's answer: the car's numbers reached the NLP
    assert abs(sol.objective - resolver.nominal.objective) > 1e-3 * abs(sol.objective)


@pytest.mark.slow
@pytest.mark.parametrize("mass_kg, k_Ds", [(1560.0, 8400.0), (1450.0, 7800.0),
                                           (1620.0, 8900.0)])
def test_a_warm_resolve_is_near_the_cold_solve_in_far_fewer_iterations(robust_start, mass_kg,
                                                                       k_Ds):
    # a cold solve from the compensation strategy: the OCP has many local optima close to
    # each other; the warm one is continued from its anchor's (measured: objective within
    # 0.05-1.3 %, planned peak |a_x| within 1-2.2 %; from the nominal alone 0.05-0.2 %, the
    # 1.3 % is 1560 kg starting from the 1600 kg anchor) in far fewer iterations
    problem, ocp, setup, resolver = robust_start
    car_setup = event_setup(problem.spec.event, _car(mass_kg, k_Ds))
    sol, _ = resolver.solve(car_setup)
    cold = solve_event_ocp(ocp, car_setup, problem.spec.transcription)
    assert sol.objective == pytest.approx(cold.objective, rel=2e-2)
    assert _planned_peak(sol) == pytest.approx(_planned_peak(cold), rel=3e-2)
    assert sol.iterations < 0.5 * cold.iterations


def test_one_nlp_serves_many_cars(robust_start):
    problem, ocp, setup, resolver = robust_start
    built = dict(warm_mod.BUILD_COUNT)
    for m in (1480.0, 1580.0):
        sol, nlp = resolver.solve(event_setup(problem.spec.event, _car(m, 8100.0)))
        assert nlp.parametric and nlp.solver is resolver.nlp.solver
        assert sol.stats["resolve"]["mode"] == "warm"
    assert warm_mod.BUILD_COUNT == built  # nothing built for them


@pytest.mark.slow
def test_another_engine_gets_its_own_nlp(robust_start):
    problem, ocp, setup, resolver = robust_start
    built = dict(warm_mod.BUILD_COUNT)
    bore = read_toml(PROBLEMS / "reference-vehicle.toml")["engine"]["bore_m"]
    other = event_setup(problem.spec.event, _car(1500.0, 8100.0, bore_m=bore * 1.02))
    with pytest.raises(ValueError, match="engine"):
        resolver.nlp.for_setup(other)
    sol, nlp = resolver.solve(other)
    assert sol.stats["resolve"]["mode"] == "rebuilt" and not nlp.parametric
    assert "engine" in sol.stats["resolve"]["reason"]
    assert warm_mod.BUILD_COUNT["rebuilt"] == built["rebuilt"] + 1


@pytest.mark.slow
def test_a_failed_warm_start_falls_back_to_the_cold_solve(robust_start, monkeypatch):
    problem, ocp, setup, resolver = robust_start
    car_setup = event_setup(problem.spec.event, _car(1540.0, 8300.0))
    nlp = resolver.nlp.for_setup(car_setup)
    # warm starts that run out of iterations: the cold solve on the same NLP decides
    import hevopt.ocp.transcription as tr_mod

    for opts in tr_mod._RESOLVE:
        monkeypatch.setitem(opts, "max_iter", 1)
    keys = [(False, k) for k in range(len(tr_mod._RESOLVE))]
    for k in keys:
        nlp._warm_solvers.pop(k, None)
    try:
        sol, used = resolver.solve(car_setup, nlp=nlp)
    finally:
        for k in keys:
            nlp._warm_solvers.pop(k, None)
    info = sol.stats["resolve"]
    assert info["mode"] == "cold" and "warm starts failed" in info["reason"]
    assert info["warm_iterations"] == len(keys)  # one iteration each
    assert info["iterations"] == info["warm_iterations"] + sol.iterations
    assert used is nlp and sol.stats["warm_start"] == "compensation strategy"


def test_a_folded_nlp_is_not_re_used_for_another_car(robust_start):
    problem, ocp, setup, _ = robust_start
    nlp = build_event_nlp(ocp, setup, problem.spec.transcription)
    with pytest.raises(ValueError, match="parametric"):
        nlp.for_setup(setup)


@pytest.mark.slow
def test_a_torque_ocp_study_builds_one_nlp_and_warm_starts_every_sample(tmp_path):
    from hevopt.kinds.study import solve as solve_study
    from hevopt.study import execute

    base = _write(tmp_path, crank="[0.15, 0.25]", extra_ocp="[ocp.weights]\n" + ROBUST)
    study = tmp_path / "study.toml"
    study.write_text(f'kind = "study"\nbase = "{base.as_posix()}"\n'
                     f'vehicle = "{(PROBLEMS / "reference-vehicle.toml").as_posix()}"\n'
                     'samples = 3\nsampler = "lhs"\nseed = 1\n'
                     'metrics = ["ocp.objective", "ocp.iterations", "ocp.stats.resolve.mode"]\n'
                     '[[parameter]]\nkey = "vehicle.inertia.mass_kg"\n'
                     'distribution = "uniform"\nlow = 1450.0\nhigh = 1600.0\n'
                     'source = "test"\n')
    execute._CONTEXTS.clear()
    built = dict(warm_mod.BUILD_COUNT)
    result = solve_study(load_problem(study))
    recs = result.records
    assert [r["status"] for r in recs] == ["ok"] * 3
    assert warm_mod.BUILD_COUNT["parametric"] == built["parametric"] + 1  # once, not per sample
    assert [r["metrics"]["ocp.stats.resolve.mode"] for r in recs] == ["warm"] * 3
    # the target is the median: one sample of the three (1591 kg, from the 1600 kg anchor)
    # polishes in 32 iterations after a first solve of 3, measured
    assert statistics.median(r["metrics"]["ocp.iterations"] for r in recs) <= 12
    assert len({r["metrics"]["ocp.objective"] for r in recs}) == 3


@pytest.mark.slow
def test_a_retuned_compare_study_warm_starts_the_ocp_strategies(tmp_path, monkeypatch):
    from test_ocp import SMALL_COMPARE

    import hevopt.kinds.ocp_strategies as ocp_strategies
    from hevopt.kinds.study import solve as solve_study
    from hevopt.study import execute

    base = tmp_path / "compare.toml"
    base.write_text(SMALL_COMPARE.format(
        vehicle=(PROBLEMS / "reference-vehicle.toml").as_posix()))
    study = tmp_path / "study.toml"
    study.write_text(f'kind = "study"\nbase = "{base.as_posix()}"\n'
                     f'vehicle = "{(PROBLEMS / "reference-vehicle.toml").as_posix()}"\n'
                     'events = ["start"]\nstrategies = ["ocp"]\nretune = true\n'
                     '[[parameter]]\nkey = "vehicle.inertia.mass_kg"\n'
                     'distribution = "grid"\nvalues = [1550.0, 1600.0]\n')
    solve_here = ocp_strategies.solve_event_ocp
    calls: list[str] = []

    def counted(ocp, *args, **kwargs):
        calls.append(ocp.event)
        return solve_here(ocp, *args, **kwargs)

    monkeypatch.setattr(ocp_strategies, "solve_event_ocp", counted)
    monkeypatch.setattr(ocp_strategies, "_SOLVED", ocp_strategies._Memo())
    execute._CONTEXTS.clear()
    built = dict(warm_mod.BUILD_COUNT)
    result = solve_study(load_problem(study))
    assert [r["status"] for r in result.records] == ["ok", "ok"]
    assert calls == ["start"]  # the nominal plan only: the samples' OCPs were re-solved warm
    assert warm_mod.BUILD_COUNT["parametric"] == built["parametric"] + 1
    solved = [s for s in ocp_strategies._SOLVED.values() if "resolve" in s.stats]
    assert [s.stats["resolve"]["mode"] for s in solved] == ["warm", "warm"]
    peaks = [r["metrics"]["start.ocp.peak_abs_accel"] for r in result.records]
    assert peaks[0] != peaks[1]


def test_a_car_starts_from_the_anchor_nearest_to_its_mass(robust_start):
    _, _, setup, resolver = robust_start
    v = setup.vehicle
    m0, k0 = v.inertia.mass_kg, v.compliance.k_Ds
    assert resolver.anchor_keys == ("mass_kg",)
    assert resolver.anchors[(0,)].solution is resolver.nominal
    s = warm_mod.ANCHOR_STEP

    def index(r, dm, dk=0.0):
        return r.anchor_index(v.with_changes(mass_kg=m0 * (1 + dm * s),
                                             k_Ds=k0 * (1 + dk * s)))

    assert index(resolver, 0.4, -0.4) == (0,)
    assert index(resolver, 0.6, 3.0) == (1,)
    assert index(resolver, -1.6) == (-2,)
    assert index(resolver, 40.0) == (warm_mod.MAX_ANCHOR,)
    alone = OCPResolver(ocp=resolver.ocp, transcription=resolver.transcription,
                        nlp=resolver.nlp, nominal=resolver.nominal, anchor_step=0.0)
    assert index(alone, 3.0) == (0,)
    both = OCPResolver(ocp=resolver.ocp, transcription=resolver.transcription,
                       nlp=resolver.nlp, nominal=resolver.nominal,
                       anchor_keys=("mass_kg", "k_Ds"))
    assert index(both, 0.6, -1.2) == (1, -1)
    assert index(both, 0.4, 0.4) == (0, 0)
    # an anchor starts from its neighbour towards the nominal: the stiffness first
    assert both._parent((2, -1)) == (2, 0) and both._parent((2, 0)) == (1, 0)
    assert both._parent((0, 0)) is None


def _fresh(resolver):
    """A resolver on the same NLP and nominal with no anchor solved yet (a new worker)."""
    return OCPResolver(ocp=resolver.ocp, transcription=resolver.transcription,
                       nlp=resolver.nlp, nominal=resolver.nominal)


@pytest.mark.slow  # about 30 s: anchors and cars solved twice, N = 150
def test_a_heavier_car_re_solves_from_its_anchor_in_fewer_iterations(robust_start):
    problem, ocp, setup, resolver = robust_start
    tr = problem.spec.transcription
    heavy = event_setup(problem.spec.event, _car(1720.0, 8300.0))  # +15 %: anchor 2
    alone = OCPResolver(ocp=ocp, transcription=tr, nlp=resolver.nlp,
                        nominal=resolver.nominal, anchor_step=0.0)
    far, _ = alone.solve(heavy)
    fresh = _fresh(resolver)
    near, _ = fresh.solve(heavy)
    info = near.stats["resolve"]
    assert info["mode"] == "warm" and info["anchor"]["index"] == [2]
    assert info["anchor_iterations"] > 0  # anchors 1 and 2 solved for it, counted apart
    assert info["iterations"] < far.stats["resolve"]["iterations"]
    # still the car's own optimum: its own NLP from the same start (the anchor's)
    anchor = fresh.anchors[(2,)]
    own = build_event_nlp(ocp, heavy, tr)
    start = anchor.start_for(bool(fresh.polished_start))
    again = solve_event_ocp(ocp, heavy, tr, nlp=own, start=start)
    assert again.objective == pytest.approx(near.objective, rel=1e-6)
    assert again.iterations == near.iterations


@pytest.mark.slow  # about 30 s
def test_re_solves_do_not_depend_on_the_order_of_the_samples(robust_start):
    problem, _, _, resolver = robust_start
    cars = [event_setup(problem.spec.event, _car(m, k))
            for m, k in ((1650.0, 8000.0), (1580.0, 8500.0), (1420.0, 7900.0))]
    one, two = _fresh(resolver), _fresh(resolver)
    a = [one.solve(c)[0].objective for c in cars]
    b = [two.solve(c)[0].objective for c in reversed(cars)][::-1]
    assert a == pytest.approx(b, rel=1e-9)


def test_the_start_is_chosen_by_how_far_the_nominal_polish_moved_its_nodes(robust_start):
    _, ocp, _, resolver = robust_start
    # the small start: the middle of [0.15, 0.25] s is 100 intervals of 2 ms, the solution's
    # 0.182 s is 91: 10 %, under the threshold, so its cars start from the first solves
    assert resolver.nominal.polished.T_c == pytest.approx(resolver.nominal.crank_time_s)
    shift = warm_mod.polish_shift(resolver.nlp, ocp, resolver.nominal)
    assert shift == pytest.approx(9 / 91)
    assert shift < warm_mod.POLISHED_START_SHIFT and resolver.polished_start is False
    anchor = resolver.anchors[(0,)]
    assert anchor.start_for(False) is anchor.start
    assert anchor.start_for(True) is resolver.nominal.polished
    # a given cranking time has nothing to polish: no polished solution, no shift
    fixed = replace(ocp, crank_time_s=(0.2, 0.2))
    assert warm_mod.polish_shift(resolver.nlp, fixed, resolver.nominal) == 0.0


@pytest.mark.slow  # about 15 s: the nominal and a car from polished solutions, N = 150
def test_a_re_solve_from_a_polished_anchor_keeps_its_nodes(robust_start):
    problem, ocp, setup, resolver = robust_start
    tr = problem.spec.transcription
    polished = OCPResolver(ocp=ocp, transcription=tr, nlp=resolver.nlp,
                           nominal=resolver.nominal, polished_start=True)
    # the nominal from its own polished solution: the free-time solve on the grid of its
    # cranking time (91 intervals of 2 ms), where it already is; back to the same plan
    same, _ = polished.solve(setup)
    first = same.stats["first_solve"]
    assert same.stats["resolve"]["mode"] == "warm" and not same.stats["resolve"].get(
        "warm_attempts")
    assert same.crank_time_s == pytest.approx(resolver.nominal.crank_time_s)
    assert same.objective == pytest.approx(resolver.nominal.objective, rel=1e-3)
    assert first["iterations"] <= 5
    # a car: the answer of its own NLP from the same (polished) start
    car = event_setup(problem.spec.event, _car(1590.0, 8100.0))
    sol, _ = polished.solve(car)
    assert not sol.stats["resolve"].get("warm_attempts")  # the first options: resolve=0
    anchor = polished.anchors[tuple(sol.stats["resolve"]["anchor"]["index"])]
    own = build_event_nlp(ocp, car, tr)
    again = solve_event_ocp(ocp, car, tr, nlp=own, start=anchor.start_for(True))
    assert again.objective == pytest.approx(sol.objective, rel=1e-6)
    assert again.crank_time_s == pytest.approx(sol.crank_time_s)


def test_re_solves_use_their_own_linear_solver_options_and_cold_solves_mumps_defaults():
    import hevopt.ocp.transcription as tr_mod

    for opts in tr_mod._RESOLVE:
        assert opts.items() >= tr_mod._RESOLVE_LINEAR.items()
    assert not set(tr_mod._WARM_START) & set(tr_mod._RESOLVE_LINEAR)
