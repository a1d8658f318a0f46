"""Start and stop events: compensation, strategies, integrator, energy, outputs, errors."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.kinds.tuned_gain import resolve_tunings, tuned_gain
from hevopt.metrics import IDLE_BAND, event_goal
from hevopt.models.driveline import CHAIN_PARAMS, chain_model, chain_param_vector
from hevopt.models.engine import engine_param_vector, engine_torque
from hevopt.models.gearset import (
    gearset_dynamics,
    gearset_inverse_dynamics,
    ripple_compensation,
    ripple_split,
)
from hevopt.ocp import OCPLimits
from hevopt.params import TwoMassParams
from hevopt.plant import event_plant
from hevopt.problem import load_problem
from hevopt.simulate import (
    NOMINAL,
    PlantPerturbation,
    event_setup,
    rk4_step,
    run_event,
)
from hevopt.strategies import (
    FeedforwardTable,
    Strategy,
    StrategyKind,
    register_strategy,
    strategy_kind,
)

PAPER = PROBLEMS / "paper-start-stop.toml"


@pytest.fixture(scope="module")
def problem():
    return load_problem(PAPER)


@pytest.fixture(scope="module")
def setups(problem):
    return {ev: event_setup(spec, problem.vehicle) for ev, spec in problem.spec.events.items()}


@pytest.fixture(scope="module", params=["paper", pytest.param("ocp", marks=pytest.mark.slow)])
def nominal_runs(request, problem, setups):
    """The nominal runs of the paper's strategies, or (slow tier: each solves its events' OCPs)
    of the optimal-control ones, each beside ``uncontrolled``."""
    def wanted(name: str) -> bool:
        return name == "uncontrolled" or name.startswith("ocp") == (request.param == "ocp")

    out = {}
    options = resolve_tunings(problem.spec.strategy_options)
    for ev, setup in setups.items():
        out[ev] = {}
        for name in filter(wanted, problem.spec.strategies):
            strategy = strategy_kind(name).build(options[name], setup)
            out[ev][name] = run_event(setup, strategy)
    return out


# ---------------------------------------------------------------------------------------------
# the derived compensation

def _gs(vehicle):
    g, j = vehicle.gear_set, vehicle.inertia
    return [g.i01, g.i02, j.J_S1, j.J_S2, j.J_R, j.J_PC]


def test_compensation_keeps_the_ripple_off_the_rigid_gear_set(vehicle):
    """Eqs. (17)-(20): with the compensated torques both accelerations are the planned ones,
    whatever the ripple (the rigid set, the controller's model = the plant)."""
    gs = _gs(vehicle)
    fwd = gearset_dynamics()
    comp = ripple_compensation()
    rng = np.random.default_rng(4)
    for _ in range(20):
        a_pc, a_r, T_s, dT, T_L = rng.normal(size=5) * [300, 20, 20, 60, 30]
        T1r, T2r, d1, d2 = (float(v) for v in comp(*gs, a_pc, a_r, T_s, dT, T_L))
        a = [float(v) for v in fwd(*gs, T1r + d1, T2r + d2, T_s + dT, T_L)]
        assert a == pytest.approx([a_pc, a_r], rel=1e-9, abs=1e-9)
        a_unc = [float(v) for v in fwd(*gs, T1r, T2r, T_s + dT, T_L)]
        assert abs(a_unc[1] - a_r) > 1e-6 * abs(dT)  # without it the ring does feel the ripple
    # symbolically: the ring's acceleration does not depend on the ripple at all
    s = ca.SX.sym("s", 5)
    T1r, T2r, d1, d2 = comp(*gs, s[0], s[1], s[2], s[3], s[4])
    a_r = fwd(*gs, T1r + d1, T2r + d2, s[2] + s[3], s[4])[1]
    assert float(ca.Function("j", [s], [ca.jacobian(a_r, s[3])])(np.ones(5))) == pytest.approx(
        0.0, abs=1e-12)


def _continuous_run(vehicle, *, k_Dp: float, ripple: float, compensate: bool, t_end=0.4):
    """The chain with the engine ripple and compensation applied continuously (no sampling,
    delay or lag), motors at the steady references of a constant 300 rpm."""
    p = chain_param_vector(vehicle)
    if k_Dp != vehicle.compliance.k_Dp:  # a stiff damper, damped at zeta about 0.1
        p[CHAIN_PARAMS.index("k_Dp")] = k_Dp
        p[CHAIN_PARAMS.index("c_Dp")] = 0.2 * math.sqrt(k_Dp * vehicle.inertia.J_e)
    pe = engine_param_vector(vehicle.engine)
    eng = engine_torque()
    g = vehicle.gear_set
    w0 = 300 * 2 * math.pi / 60
    T_road = 50.0
    j = vehicle.inertia
    gs = [g.i01, g.i02, j.J_S1, j.J_S2, j.J_R + j.J_Rd * (g.eta_Rd / g.eta) ** 2,
          j.J_PC + j.J_e]
    T_s0 = float(eng(0.0, w0, pe, 0.0)[1])
    T1c, T2c = (float(v) for v in gearset_inverse_dynamics()(*gs, 0.0, 0.0, T_s0, T_road / g.eta))
    k1, k2 = (float(v) for v in ripple_split()(g.i01, g.i02))
    x = ca.SX.sym("x", 9)
    _, T_s, dT = eng(x[0], x[4], pe, 0.0)[:3]
    dT = ripple * dT
    c = 1.0 if compensate else 0.0
    u = ca.vertcat(T1c + c * k1 * dT, T2c + c * k2 * dT, T_s0 + dT, T_road)
    xdot, y, _ = chain_model()(x, u, p)
    grid = np.linspace(0, t_end, 401)
    F = ca.integrator("F", "cvodes", {"x": x, "ode": xdot}, 0.0, grid,
                      {"abstol": 1e-11, "reltol": 1e-11})
    w_b = 8.0
    x0 = np.array([0.6, 0, T_road / vehicle.compliance.k_Ds, T_road / vehicle.compliance.k_Ti,
                   w0, w0, g.eta * w_b, w_b, w_b])
    xs = np.array(F(x0=x0)["xf"])
    yf = ca.Function("y", [x], [y[0]])
    return np.array(yf.map(xs.shape[1])(xs)).ravel()


def test_compensation_removes_the_ripple_from_the_ring_when_rigid(vehicle):
    """A stiff damper makes crank and carrier one body: the controller's rigid model then
    matches the plant and the compensated body acceleration equals the ripple-free one."""
    stiff = 1e7
    free = _continuous_run(vehicle, k_Dp=stiff, ripple=0.0, compensate=False)
    unc = _continuous_run(vehicle, k_Dp=stiff, ripple=1.0, compensate=False)
    comp = _continuous_run(vehicle, k_Dp=stiff, ripple=1.0, compensate=True)
    effect = np.max(np.abs(unc - free))
    assert effect > 0.05  # m/s^2: the ripple does shake the body
    assert np.max(np.abs(comp - free)) < 2e-3 * effect
    # with the real damper the model does not match: the compensation only helps
    soft = vehicle.compliance.k_Dp
    comp_soft = _continuous_run(vehicle, k_Dp=soft, ripple=1.0, compensate=True)
    unc_soft = _continuous_run(vehicle, k_Dp=soft, ripple=1.0, compensate=False)
    free_soft = _continuous_run(vehicle, k_Dp=soft, ripple=0.0, compensate=False)
    assert 2e-3 * effect < np.max(np.abs(comp_soft - free_soft)) < np.max(
        np.abs(unc_soft - free_soft))


# ---------------------------------------------------------------------------------------------
# strategies on the events

def test_every_strategy_beats_uncontrolled(nominal_runs):
    for ev, by in nominal_runs.items():
        base = by["uncontrolled"].metrics
        for name, run in by.items():
            if name == "uncontrolled":
                continue
            m = run.metrics
            assert m.peak_abs_accel < base.peak_abs_accel, (ev, name)
            assert m.vdv < base.vdv, (ev, name)
        if "compensation" in by:
            assert (by["compensation_feedback"].metrics.peak_abs_accel
                    < by["compensation"].metrics.peak_abs_accel)


def test_uncontrolled_peaks_are_not_tuned_to_the_paper(problem, nominal_runs):
    """Nothing is calibrated toward the paper's uncontrolled 1.2 (start) and 1.3 (stop) m/s^2:
    with the sourced excitation the driveline plant's peaks sit well below them (about half),
    and well above what the paper's controllers leave (the shake is there to fight)."""
    for ev, by in nominal_runs.items():
        paper = problem.spec.paper[ev]
        peak = by["uncontrolled"].metrics.peak_abs_accel
        assert 0.25 * paper["uncontrolled"] < peak < 0.75 * paper["uncontrolled"], (ev, peak)
        assert peak > paper["compensation_feedback"], (ev, peak)


def test_events_reach_their_goal(nominal_runs, problem):
    """The library's one goal rule (hevopt.metrics.event_goal, which the kinds use): start,
    idle reached and held (the speed loop within 3 %, an OCP plan in its band above idle);
    stop, at rest. The default battery limit never binds."""
    idle = problem.vehicle.engine.idle_speed_rad_s
    assert 1 + OCPLimits().post_speed_band == IDLE_BAND[1]  # the OCP's goal is the rule's
    for ev, by in nominal_runs.items():
        for name, run in by.items():
            goal = event_goal(run.t_s, run.signals["w_e"], event=ev, idle_speed_rad_s=idle,
                              ramp_time_s=problem.spec.events[ev].ramp_time_s)
            assert goal.reached, (ev, name, goal.reason)
            assert run.status == "simulated" and run.failure is None, (ev, name)
            assert run.metrics.duration_s is not None, (ev, name)
            assert run.metrics.battery_limited_fraction == 0.0, (ev, name)
    for run in nominal_runs["start"].values():
        assert run.metrics.duration_s < problem.spec.events["start"].duration_s
        assert run.metrics.mg1_energy_j > 0  # MG1 cranks the engine
    for name, run in nominal_runs["stop"].items():
        # at rest the body feels no static leftover of the engine (speed loop: a pure
        # carrier torque)
        assert np.max(np.abs(run.signals["a_x"][-100:])) < 0.05, name


def test_steady_references_hold_the_wheel_torque(setups):
    """architecture.md, "what uncontrolled means": without ripple the planned ramp's inertial
    reaction is held, so the body feels (almost) nothing of the crank or the run-down."""
    for ev, setup in setups.items():
        run = run_event(setup, Strategy("uncontrolled"),
                        PlantPerturbation("no ripple", ripple_scale=0.0))
        assert run.metrics.peak_abs_accel < 0.05, ev
        assert run.metrics.engine_speed_error_rpm < 20.0, ev


def test_initial_state_is_steady(setups, problem):
    f = event_plant()
    setup = setups["start"]
    xdot = np.array(f(setup.x0, setup.x0[-2:], [0.0, setup.T_road_nm], setup.p)[0]).ravel()
    assert np.max(np.abs(xdot)) < 1e-8
    run = run_event(setup, Strategy("uncontrolled"))
    before = setup.t_s < 0
    assert np.max(np.abs(run.signals["a_x"][before])) < 1e-6


def test_motor_limits_hold(setups):
    setup = setups["start"]
    v = setup.vehicle
    weak = replace(v, mg1=replace(v.mg1, peak_torque_nm=30.0))
    s2 = replace(setup, vehicle=weak)
    run = run_event(s2, Strategy("compensation", compensation=True))
    assert np.max(np.abs(run.signals["T1_cmd"])) <= 30.0 + 1e-9
    assert run.metrics.limited_fraction > 0


def test_feedforward_table_replaces_the_references(setups):
    """The interface an OCP strategy uses: a torque table against time from the event's start."""
    setup = setups["start"]
    table = FeedforwardTable(t_s=setup.t_s, T_mg1_nm=setup.T_ref_nm[:, 0],
                             T_mg2_nm=setup.T_ref_nm[:, 1], source="steady references")
    run = run_event(setup, Strategy("table", feedforward=table, speed_loop=False))
    assert np.allclose(run.signals["T1_ref"], setup.T_ref_nm[:, 0])
    assert np.allclose(run.signals["T2_ref"], setup.T_ref_nm[:, 1])
    unc = run_event(setup, Strategy("uncontrolled", speed_loop=False))
    # the same references at the planned instead of the measured speed: a similar event
    assert run.metrics.peak_abs_accel == pytest.approx(unc.metrics.peak_abs_accel, rel=0.2)


def test_perturbations_change_the_plant_not_the_controller(vehicle):
    pert = PlantPerturbation("k_b+20%", k_b_scale=1.2, mass_scale=0.85)
    v2 = pert.plant_vehicle(vehicle)
    assert TwoMassParams.from_vehicle(v2).k_b == pytest.approx(
        1.2 * TwoMassParams.from_vehicle(vehicle).k_b)
    assert v2.inertia.mass_kg == pytest.approx(0.85 * vehicle.inertia.mass_kg)
    assert NOMINAL.plant_vehicle(vehicle) is vehicle


def test_crank_angle_error_hurts_the_compensation(setups):
    setup = setups["start"]
    comp = Strategy("compensation", compensation=True)
    good = run_event(setup, comp).metrics.peak_abs_accel
    bad = run_event(setup, comp, PlantPerturbation("crank+5", crank_error_rad=math.radians(5))
                    ).metrics.peak_abs_accel
    assert bad > good


# ---------------------------------------------------------------------------------------------
# numerics

def test_integrator_converges_at_fourth_order(problem):
    spec = replace(problem.spec.events["start"], duration_s=0.6, pre_time_s=0.0)
    a = {}
    for n in (1, 2, 4, 16):
        setup = event_setup(replace(spec, substeps=n), problem.vehicle)
        a[n] = run_event(setup, Strategy("uncontrolled")).signals["a_x"]
    e = {n: np.max(np.abs(a[n] - a[16])) for n in (1, 2, 4)}
    assert math.log2(e[1] / e[2]) > 3.5
    assert math.log2(e[2] / e[4]) > 3.5
    assert e[2] < 1e-5  # the catalogue's setting (substeps = 2): far below any metric


def test_undamped_unforced_chain_conserves_energy(vehicle):
    p = chain_param_vector(vehicle)
    for name in ("c_Dp", "c_Ds", "c_Ti"):
        p[CHAIN_PARAMS.index(name)] = 0.0
    chain = chain_model()
    x = ca.SX.sym("x", 9)
    u = ca.DM.zeros(4)
    h = 2.5e-4
    step = ca.Function("step", [x], [rk4_step(chain, x, [u, p], h, 4)])
    n = 1000  # 1 s
    sim = step.mapaccum("sim", n)
    rng = np.random.default_rng(7)
    x0 = np.concatenate([[0.0], rng.normal(size=3) * 2e-3, rng.normal(size=5) * 5 + [0, 0, 100, 25, 25]])
    xs = np.array(sim(x0))
    energy = ca.Function("E", [x], [chain(x, u, p)[2]]).map(n)
    E = np.array(energy(xs)).ravel()
    E0 = float(chain(x0, u, p)[2])
    assert np.max(np.abs(E - E0)) / E0 < 1e-6


# ---------------------------------------------------------------------------------------------
# problems, outputs and errors

EVENT_TOML = (PROBLEMS / "engine-start-event.toml").read_text()


def _write(tmp_path, text):
    (tmp_path / "reference-vehicle.toml").write_text(
        (PROBLEMS / "reference-vehicle.toml").read_text())
    p = tmp_path / "p.toml"
    p.write_text(text)
    return p


def test_a_strategy_without_its_gain_is_a_clear_error(tmp_path, capsys):
    # its table without a gain (no table at all: the default gain, tests/test_keys.py)
    text = "\n".join(ln for ln in EVENT_TOML.splitlines() if not ln.startswith("gain_f"))
    status = main(["solve", str(_write(tmp_path, text)), "--out", str(tmp_path / "o"),
                   "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "compensation_feedback" in lines[0] and "gain_f" in lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, key", [
    (("profile = \"cubic\"", "profile = \"sine\""), "start.profile"),
    (("ramp_time_s = 1.0", "ramp_time_s = -1.0"), "start.ramp_time_s"),
    (("strategies = [\"uncontrolled\",", "strategies = [\"bogus\", \"uncontrolled\","),
     "strategies"),
    (("[controller]", "[controller]\nwhatever = 1"), "controller.whatever"),
])
def test_bad_event_input_is_exit_2(tmp_path, capsys, edit, key):
    text = EVENT_TOML.replace(*edit)
    assert text != EVENT_TOML
    status = main(["solve", str(_write(tmp_path, text)), "--out", str(tmp_path / "o"),
                   "--quiet"])
    assert status == 2
    assert key in capsys.readouterr().err


def test_gain_from_a_gains_file_and_from_a_tuning_problem(tmp_path, problem, setups):
    tuned = problem.spec.strategy_options["compensation_feedback"]
    assert tuned.gain_f is None and tuned.tuning is not None
    with pytest.raises(ValueError, match="not solved yet"):  # the kind passes a number
        strategy_kind("compensation_feedback").build(tuned, setups["start"])
    solved = resolve_tunings({"s": tuned})["s"]
    f_tuned = strategy_kind("compensation_feedback").build(solved, setups["start"]).feedback_gain
    assert main(["solve", str(PROBLEMS / "paper-gain-tuning.toml"), "--out",
                 str(tmp_path / "gt"), "--quiet", "--no-figures"]) == 0
    gains = json.loads((tmp_path / "gt" / "gains.json").read_text())
    assert f_tuned == pytest.approx(gains["controller"]["f"])
    text = EVENT_TOML.replace("gain_f = 150.0", 'gains = "gt/gains.json"')
    pr = load_problem(_write(tmp_path, text))
    opts = pr.spec.strategy_options["compensation_feedback"]
    assert opts.gain_f == pytest.approx(gains["controller"]["f"])
    both = EVENT_TOML.replace("gain_f = 150.0", 'gain_f = 150.0\ngains = "gt/gains.json"')
    with pytest.raises(ProblemError, match="exactly one"):
        load_problem(_write(tmp_path, both))


TUNING_TOML = """kind = "gain-tuning"
vehicle = "v.toml"
method = "root-locus"
objective = "min-gain"
[requirements]
max_overshoot = 0.05
max_settling_time_s = 0.25
"""


def _tuning_files(tmp_path):
    (tmp_path / "v.toml").write_text((PROBLEMS / "reference-vehicle.toml").read_text())
    (tmp_path / "t.toml").write_text(TUNING_TOML)
    return tmp_path / "t.toml", tmp_path / "v.toml"


def _edit_keeping_mtime(path, old, new):
    st = path.stat()
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_mtime_ns == st.st_mtime_ns


def test_tuned_gain_cache_is_keyed_on_content_not_mtime(tmp_path, monkeypatch):
    """The memo of solved tunings: the same content is solved once; a vehicle edited under the
    same modification time is solved again (a stub solve: f from the vehicle's mass)."""
    import hevopt.problem
    from hevopt.kinds import tuned_gain as tg

    solves = []
    real = hevopt.problem.kind_module

    def solve(problem):
        solves.append(problem.vehicle.inertia.mass_kg)
        controller = SimpleNamespace(f=0.2 * problem.vehicle.inertia.mass_kg)
        return SimpleNamespace(gains=SimpleNamespace(controller=controller))

    monkeypatch.setattr(hevopt.problem, "kind_module", lambda kind: SimpleNamespace(
        parse=real(kind).parse, solve=solve))
    tg._solved_gain.cache_clear()
    t, v = _tuning_files(tmp_path)
    f1 = tuned_gain(t)
    assert tuned_gain(t) == f1 and len(solves) == 1  # memoised
    _edit_keeping_mtime(v, "mass_kg = 1500.0", "mass_kg = 1900.0")
    _edit_keeping_mtime(v, "mass_kg = 1153.3", "mass_kg = 1553.3")  # the body carries it
    f2 = tuned_gain(t)
    assert len(solves) == 2 and f2 == pytest.approx(0.2 * 1900.0) != f1
    _edit_keeping_mtime(t, "max_overshoot = 0.05", "max_overshoot = 0.04")
    tuned_gain(t)
    assert len(solves) == 3  # the tuning file's own bytes count too
    assert tg._solved_gain.cache_info().maxsize == tg.TUNED_CACHE_SIZE  # bounded
    tg._solved_gain.cache_clear()


@pytest.mark.slow
def test_tuned_gain_follows_the_vehicle_file_under_the_same_mtime(tmp_path):
    """The real gain-tuning solve: a stiffer half-shaft, same mtime, a different f."""
    t, v = _tuning_files(tmp_path)
    f1 = tuned_gain(t)
    _edit_keeping_mtime(v, "k_Ds = 8100.0", "k_Ds = 12000.0")
    f2 = tuned_gain(t)
    assert f1 > 0 and f2 > 0 and abs(f2 - f1) > 1e-3 * f1


def test_unavailable_or_registered_strategies(tmp_path):
    try:
        import hevopt.kinds.ocp as ocp_mod  # noqa: F401 - the kind that provides them
        has_ocp = hasattr(ocp_mod, "EVENT_STRATEGIES") and "ocp" in ocp_mod.EVENT_STRATEGIES
    except ImportError:
        has_ocp = False
    if not has_ocp:
        with pytest.raises(ProblemError, match="ocp"):
            strategy_kind("ocp")
    with pytest.raises(ProblemError, match="allowed"):
        strategy_kind("no-such-strategy")

    def build(opts, setup):
        return Strategy("half_feedback", feedback_gain=opts)

    def parse(t, ctx):
        f = t.number("gain_f", positive=True)
        t.done()
        return f

    register_strategy(StrategyKind("half_feedback", parse, build))
    text = EVENT_TOML.replace('"compensation_feedback"]', '"half_feedback"]').replace(
        "[strategy.compensation_feedback]", "[strategy.half_feedback]")
    pr = load_problem(_write(tmp_path, text))
    assert pr.spec.strategy_options["half_feedback"] == 150.0


def test_event_outputs(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["solve", str(PROBLEMS / "engine-start-event.toml"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "peak|a_x|" in printed and "compensation_feedback" in printed
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "simulated"
    for strategy in ("uncontrolled", "compensation", "compensation_feedback"):
        m = r["events"]["start"][strategy]
        for key in ("peak_abs_accel", "p2p_accel", "rms_accel", "vdv", "peak_jerk",
                    "duration_s", "peak_shaft_torque", "mg1_energy_j", "mg2_energy_j",
                    "mg1_peak_power_w", "mg2_peak_power_w"):
            assert isinstance(m[key], float), key
        assert r["paper"]["start"][strategy] > 0
    ts = np.load(out / "timeseries.npz")
    t = ts["start.t_s"]
    a = ts["start.uncontrolled.a_x"]
    assert a.shape == t.shape
    assert np.max(np.abs(a[t >= 0])) == pytest.approx(
        r["events"]["start"]["uncontrolled"]["peak_abs_accel"])
    assert json.loads(str(ts["meta"]))["units"]["a_x"] == "m/s^2"
    assert (out / "event_start.png").stat().st_size > 0


def test_the_summary_says_where_each_gain_comes_from():
    from hevopt.strategies import DEFAULT_GAIN_SOURCE, gain_lines

    rec = {"uncontrolled": SimpleNamespace(feedback_gain=None, description="steady"),
           "compensation_feedback": SimpleNamespace(
               feedback_gain=289.278, description="compensation plus transfer-path feedback "
               "f = 289.278 N m s/rad (gains file results/gain-tuning/gains.json)"),
           "feedback": SimpleNamespace(feedback_gain=275.1, description=f"f = 275.1 N m s/rad "
                                       f"({DEFAULT_GAIN_SOURCE})")}
    assert gain_lines(rec) == [
        "  compensation_feedback: f = 289.278 N m s/rad, from the gains file "
        "results/gain-tuning/gains.json",
        f"  feedback: f = 275.1 N m s/rad, the {DEFAULT_GAIN_SOURCE}"]
