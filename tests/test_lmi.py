"""LMI regional pole placement: poles verified by numpy at every vertex, infeasibility reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hevopt.lmi as lmi_mod
from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.discrete import discrete_check
from hevopt.errors import NoSolutionError
from hevopt.lmi import chain_relative, regional_state_feedback, two_mass_relative
from hevopt.models.driveline import chain_model, chain_param_vector
from hevopt.requirements import RegionSpec, Requirements, region_violation

VEHICLE = PROBLEMS / "reference-vehicle.toml"

REQ2 = Requirements(max_overshoot=0.05, max_settling_time_s=0.25, max_natural_hz=15.0)
REQC = Requirements(max_overshoot=0.15, max_settling_time_s=0.4, max_natural_hz=50.0)


def worst(poles: np.ndarray, regions) -> float:
    return max(region_violation(complex(s), r) for s in poles for r in regions)


def test_two_mass_lmi_poles_inside_regions(tm):
    m = two_mass_relative(tm)
    res = regional_state_feedback([m], REQ2.regions())
    poles = np.linalg.eigvals(m.A + m.B @ res.K)  # recomputed here
    assert worst(poles, REQ2.regions()) < 0
    assert res.gain_norm <= res.gain_bound * (1 + 1e-6)
    assert res.K.shape == (1, 2)


def test_gain_weight_makes_the_paper_gain_score_f(tm):
    m = two_mass_relative(tm)
    f = 275.0
    assert np.linalg.norm(m.relative_speed_gain(f) @ np.diag(m.weights), 2) == pytest.approx(f)


def test_a_stricter_region_needs_a_larger_gain_bound(tm):
    m = two_mass_relative(tm)
    loose = regional_state_feedback([m], Requirements(0.05, 0.4, max_natural_hz=15).regions())
    tight = regional_state_feedback([m], Requirements(0.05, 0.15, max_natural_hz=15).regions())
    assert tight.gain_bound > loose.gain_bound


def test_disjoint_regions_are_infeasible(tm):
    m = two_mass_relative(tm)
    regions = [RegionSpec("half-plane", max_real_part=-20.0),
               RegionSpec("disk", center=0.0, radius=10.0)]
    with pytest.raises(NoSolutionError) as exc:
        regional_state_feedback([m], regions)
    assert "infeasible" in str(exc.value)
    assert exc.value.exit_status == 3


def test_the_solver_is_not_taken_at_its_word(tm, monkeypatch):
    """A solver that claims success with a stale solution is caught by the eigenvalue check."""
    m = two_mass_relative(tm)
    regional_state_feedback([m], Requirements(0.3, 1.0).regions())  # fills the template
    monkeypatch.setattr(lmi_mod, "_solve", lambda prob, solver: "optimal")
    with pytest.raises(NoSolutionError, match="eigenvalue check"):
        regional_state_feedback([m], Requirements(0.01, 0.15).regions())


def test_relative_chain_keeps_every_elastic_eigenvalue(vehicle):
    import casadi as ca

    p = chain_param_vector(vehicle)
    x, u = ca.SX.sym("x", 9), ca.SX.sym("u", 4)
    xdot = chain_model()(x, u, p)[0]
    A = np.array(ca.Function("a", [x, u], [ca.jacobian(xdot, x)])(np.zeros(9), np.zeros(4)))
    full = np.linalg.eigvals(A)
    elastic = full[np.abs(full) > 1e-6]
    assert (np.abs(full) <= 1e-6).sum() == 3  # crank angle + two rigid-body speed modes
    rel = np.linalg.eigvals(chain_relative(vehicle).A)
    assert np.allclose(np.sort_complex(rel), np.sort_complex(elastic), rtol=1e-9)


def _corners(vehicle):
    out = []
    for mass in (1400.0, 1900.0):
        for kds in (0.8, 1.2):
            for kti in (0.8, 1.2):
                out.append((f"m{mass:g} kDs{kds} kTi{kti}", vehicle.with_changes(
                    mass_kg=mass, k_Ds=vehicle.compliance.k_Ds * kds,
                    k_Ti=vehicle.compliance.k_Ti * kti)))
    return out


def test_robust_chain_lmi_holds_at_all_8_vertices(vehicle):
    corners = _corners(vehicle)
    models = [chain_relative(v) for _, v in corners]
    W = chain_relative(vehicle).weights
    res = regional_state_feedback(models, REQC.regions(), labels=[lb for lb, _ in corners],
                                  weights=W)
    assert len(res.poles) == 8
    # more vertices can only make the certified bound larger (same norm weights)
    fewer = regional_state_feedback(models[:4], REQC.regions(), weights=W)
    assert res.gain_bound >= fewer.gain_bound * (1 - 1e-6)
    for _, v in corners:  # fresh models, numpy eigenvalues
        m = chain_relative(v)
        assert worst(np.linalg.eigvals(m.A + m.B @ res.K), REQC.regions()) < 0
    # the nominal vehicle lies inside the box and is placed as well
    m0 = chain_relative(vehicle)
    assert worst(np.linalg.eigvals(m0.A + m0.B @ res.K), REQC.regions()) < 0
    # one period of delay at 0.2 ms keeps the poles in the regions; 5 ms does not
    s_cont = np.linalg.eigvals(m0.A + m0.B @ res.K)
    ok = discrete_check(m0.A, m0.B, res.K, np.eye(6), s_cont, REQC.regions(), 2e-4)
    bad = discrete_check(m0.A, m0.B, res.K, np.eye(6), s_cont, REQC.regions(), 5e-3)
    assert ok.requirements_met and not bad.requirements_met


@pytest.fixture(scope="module")
def robust_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    status = main(["solve", str(PROBLEMS / "robust-lmi-chain.toml"), "--out", str(out),
                   "--quiet", "--no-figures"])
    return status, out


def test_robust_problem_file_via_cli(robust_run, vehicle):
    status, out = robust_run
    assert status == 0
    r = json.loads((out / "result.json").read_text())
    assert r["requirements_met"] and r["robust"]["grid_requirements_met"]
    K = np.array(r["gain"]["K"])
    regions = [RegionSpec(**d) for d in r["requirements"]["regions"]]
    for _, v in _corners(vehicle):
        m = chain_relative(v)
        assert worst(np.linalg.eigvals(m.A + m.B @ K), regions) < 0
    assert len(r["vertices"]) == 9  # 8 corners + nominal


def test_infeasible_lmi_problem_exits_3(tmp_path):
    p = tmp_path / "lmi-bad.toml"
    p.write_text(f'kind = "gain-tuning"\nvehicle = "{VEHICLE.as_posix()}"\nmethod = "lmi"\n'
                 "[requirements]\nmax_overshoot = 0.05\nmax_settling_time_s = 0.25\n"
                 "[lmi]\n[[lmi.regions]]\ntype = \"disk\"\ncenter = -5.0\nradius = 4.0\n")
    assert main(["solve", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 3


def test_lmi_two_mass_problem_file(tmp_path, tm):
    out = tmp_path / "o"
    assert main(["solve", str(PROBLEMS / "lmi-two-mass.toml"), "--out", str(out),
                 "--quiet"]) == 0
    r = json.loads((out / "result.json").read_text())
    m = two_mass_relative(tm)
    poles = np.linalg.eigvals(m.A + m.B @ np.array(r["gain"]["K"]))
    regions = [RegionSpec(**d) for d in r["requirements"]["regions"]]
    assert worst(poles, regions) < 0
    assert r["discrete"]["requirements_met"] is True
    assert (out / "lmi_poles.png").stat().st_size > 0


def test_repeated_solves_of_a_cached_problem(vehicle):
    """The compiled template is re-used; a second solve must not inherit solver state."""
    m = chain_relative(vehicle)
    regions = Requirements(0.10, 0.25, max_natural_hz=40.0).regions()
    first = regional_state_feedback([m], regions)
    second = regional_state_feedback([m], regions)
    assert np.allclose(first.K, second.K, rtol=1e-6, atol=1e-6 * np.abs(first.K).max())


def test_result_poles_that_disagree_with_the_eigenvalues_raise(monkeypatch):
    """The re-verification of the LMI poles on each vertex's model was an ``assert`` (gone under
    ``python -O``); it is a check that raises."""
    import dataclasses

    from hevopt.kinds.tuning import solve
    from hevopt.problem import load_problem

    real = lmi_mod.regional_state_feedback

    def shifted(*args, **kwargs):
        res = real(*args, **kwargs)
        return dataclasses.replace(res, poles=tuple(p - 1.0 for p in res.poles))

    monkeypatch.setattr(lmi_mod, "regional_state_feedback", shifted)
    with pytest.raises(RuntimeError, match="disagree"):
        solve(load_problem(PROBLEMS / "lmi-two-mass.toml"))


def test_a_stalled_clarabel_solve_is_tried_again_with_other_settings():
    """Clarabel's InsufficientProgress (a stall near the optimum, CPU-dependent) reaches cvxpy
    as a SolverError: the solve is repeated with the fallback settings, in turn."""
    import cvxpy as cp

    seen: list[dict] = []

    class Stalls:
        status = "optimal_inaccurate"

        def solve(self, **kw):
            seen.append(kw)
            if len(seen) < 3:
                raise cp.error.SolverError("Solver 'CLARABEL' failed.")

    assert lmi_mod._solve(Stalls(), "CLARABEL") == "optimal_inaccurate"
    assert [{k: v for k, v in kw.items() if k not in ("solver", "warm_start")} for kw in seen] \
        == [{}, *lmi_mod._CLARABEL_RETRIES]
    seen.clear()
    Stalls.solve = lambda self, **kw: (_ for _ in ()).throw(cp.error.SolverError("no"))
    assert lmi_mod._solve(Stalls(), "CLARABEL").startswith("solver_error")
