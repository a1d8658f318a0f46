"""The vehicle plant (powertrain on mounts, body, suspension, driveline): derived properties.

Checks against quantities computed independently of the model's matrices: momentum from the
bodies' velocities, static mount deflections and housing rotation from the mount geometry
(numpy), and the driveline-only chain model.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from conftest import PROBLEMS
from hevopt.errors import ProblemError
from hevopt.models import vehicle as V
from hevopt.models.driveline import chain_model, chain_param_vector
from hevopt.models.engine import engine_param_vector, engine_torque
from hevopt.params import load_vehicle, parse_vehicle
from hevopt.vehicle_params import rotation_matrix

G = 9.81
BODY_AND_WHEELS = ("body_x", "body_z", "body_pitch", "body_roll",
                   "wheel_z_fl", "wheel_z_fr", "wheel_z_rl", "wheel_z_rr")


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(PROBLEMS / "reference-vehicle.toml")


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def _hand_mount_stiffness(vehicle, which: str) -> np.ndarray:
    """6x6 stiffness of the powertrain on its mounts (body held), from the geometry alone."""
    K = np.zeros((6, 6))
    for m in vehicle.plant.mounts:
        R = rotation_matrix(m.orientation_deg)
        k = np.diag(m.static_stiffness_n_per_m if which == "static" else m.dynamic_stiffness_n_per_m)
        A = np.hstack([np.eye(3), -_skew(np.array(m.position_m))])  # d = u + theta x r
        K += A.T @ R @ k @ R.T @ A
    return K


def _state_space(fn: ca.Function, nx: int, nu: int, args: list) -> tuple[np.ndarray, ...]:
    """Jacobians of a linear model function at zero: A, B, C, D."""
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    xdot, y = fn(x, u, *args)[:2]
    return tuple(np.array(ca.evalf(ca.jacobian(e, s))) for e in (xdot, y) for s in (x, u))


def _simulate(A, B, C, D, u: np.ndarray, dt: float) -> np.ndarray:
    """Exact discretisation with the input held over each step (stiff-safe)."""
    from scipy.linalg import expm

    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A * dt, B * dt
    E = expm(big)
    Ad, Bd = E[:n, :n], E[:n, n:]
    x = np.zeros(n)
    ys = []
    for uk in u:
        ys.append(C @ x + D @ uk)
        x = Ad @ x + Bd @ uk
    return np.array(ys)


# ---------------------------------------------------------------------------------------------

def test_plant_tables_are_parsed(vehicle):
    pl = vehicle.plant
    assert [m.name for m in pl.mounts] == ["top_right", "top_left", "front", "back"]
    assert pl.mounts[0].dynamic_stiffness_n_per_m == (169e3, 169e3, 230e3)  # Table 2, N/mm -> N/m
    assert pl.powertrain.mass_kg == 195.7
    assert pl.total_mass_kg == pytest.approx(vehicle.inertia.mass_kg, rel=1e-3)
    assert "plant" in vehicle.to_dict()


def test_plant_tables_all_or_none(vehicle, tmp_path):
    import tomllib

    data = tomllib.loads((PROBLEMS / "reference-vehicle.toml").read_text())
    without = {k: v for k, v in data.items()
               if k not in ("powertrain", "mounts", "mount_damping", "body", "suspension")}
    assert parse_vehicle(without, "v.toml").plant is None
    partial = dict(without, body=data["body"])
    with pytest.raises(ProblemError, match="powertrain"):
        parse_vehicle(partial, "v.toml")
    bad = dict(data, body=dict(data["body"], pitch_inertia=1.0))
    with pytest.raises(ProblemError, match="pitch_inertia"):
        parse_vehicle(bad, "v.toml")


def test_matrices_symmetric_and_definite(vehicle):
    p = V.vehicle_param_vector(vehicle)
    m = V.vehicle_matrices(p)
    for X in (m.M, m.C, m.K):
        np.testing.assert_allclose(X, X.T, atol=1e-9 * np.abs(X).max())
    assert np.linalg.eigvalsh(m.M).min() > 0
    assert np.linalg.eigvalsh(m.K).min() > -1e-6 * np.abs(m.K).max()
    # grounded with body held in x: only the gear set's two-speed freedom remains free
    modes = V.modal_analysis(V.vehicle_matrices(p, fixed=("body_x",)))
    assert np.sum(modes.frequencies_hz < 1e-3) == 1


def test_momentum_conserved_when_free(vehicle):
    """Tyres free of the ground, no road: the gas torque, motors and every spring are internal,
    so the linear (x, z) and angular (x, y) momentum stay constant over a second of firing."""
    p = V.vehicle_param_vector(vehicle)
    m = V.vehicle_matrices(p, ground=False)
    dofs, n = m.dofs, len(m.dofs)
    Minv = np.linalg.inv(m.M)
    eng = engine_torque(vehicle.engine.cylinders)
    pe = engine_param_vector(vehicle.engine)
    ic, iw = dofs.index("crank"), dofs.index("carrier")

    def f(x: np.ndarray) -> np.ndarray:
        q, qd = x[:n], x[n:]
        T_eng = float(eng(q[ic], qd[ic], pe, 1.0)[0])  # crank angle and speed relative to the block
        u = np.array([5.0, -8.0, T_eng, 0.0])  # motors on as well: also internal
        return np.concatenate([qd, Minv @ (m.F @ u - m.C @ qd - m.K @ q)])

    x = np.zeros(2 * n)
    x[n + ic] = x[n + iw] = 105.0  # 1000 rpm
    dt, steps = 2e-4, 5000
    lin0, ang0 = V.momentum(p, x[:n], x[n:], dofs=dofs, ground=False)
    drift_lin = drift_ang = 0.0
    swing_pt = swing_ry = 0.0
    ipx, iry = dofs.index("powertrain_x"), dofs.index("powertrain_ry")
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        lin, ang = V.momentum(p, x[:n], x[n:], dofs=dofs, ground=False)
        drift_lin = max(drift_lin, *np.abs((lin - lin0)[[0, 2]]))
        drift_ang = max(drift_ang, *np.abs((ang - ang0)[[0, 1]]))
        swing_pt = max(swing_pt, abs(vehicle.plant.powertrain.mass_kg * x[n + ipx]))
        swing_ry = max(swing_ry, abs(vehicle.plant.powertrain.Jyy * x[n + iry]))
    # the parts exchange momentum (the powertrain's own swings) while the total stays put
    assert swing_pt > 1e-3 and swing_ry > 1e-3
    assert drift_lin <= 1e-9 * swing_pt
    assert drift_ang <= 1e-9 * max(swing_ry, abs(ang0[1]))


def test_static_mount_deflection_under_weight(vehicle):
    p = V.vehicle_param_vector(vehicle, stiffness="static")
    m = V.vehicle_matrices(p, fixed=BODY_AND_WHEELS, driveline=False)
    M_pt = vehicle.plant.powertrain.mass_kg
    weight = np.array([0, 0, -M_pt * G, 0, 0, 0])
    q = V.static_response(m, f_pt=weight)
    d_model = V.mount_deflections(p, q, dofs=m.dofs)
    # by hand: rigid body on springs, from the geometry and Table 2's static stiffness
    qh = np.linalg.solve(_hand_mount_stiffness(vehicle, "static"), weight)
    force = np.zeros(3)
    moment = np.zeros(3)
    for i, mt in enumerate(vehicle.plant.mounts):
        r = np.array(mt.position_m)
        R = rotation_matrix(mt.orientation_deg)
        d_hand = R.T @ (qh[:3] + np.cross(qh[3:], r))
        np.testing.assert_allclose(d_model[i], d_hand, rtol=1e-9, atol=1e-12)
        f_local = np.array(mt.static_stiffness_n_per_m) * d_model[i]
        force += R @ f_local
        moment += np.cross(r, R @ f_local)
    # the mounts carry the weight (and no net moment about the CG)
    np.testing.assert_allclose(force, [0, 0, -M_pt * G], atol=1e-6 * M_pt * G)
    np.testing.assert_allclose(moment, 0, atol=1e-6 * M_pt * G)
    assert -q[m.index("powertrain_z")] == pytest.approx(
        M_pt * G / sum(mt.static_stiffness_n_per_m[2] for mt in vehicle.plant.mounts), rel=0.3)


def test_housing_rotation_under_steady_torques(vehicle):
    p = V.vehicle_param_vector(vehicle, stiffness="static")
    K6 = _hand_mount_stiffness(vehicle, "static")
    # a pure moment about the crank axis on the housing
    m = V.vehicle_matrices(p, fixed=BODY_AND_WHEELS, driveline=False)
    q = V.static_response(m, f_pt=[0, 0, 0, 0, 100.0, 0])
    qh = np.linalg.solve(K6, [0, 0, 0, 0, 100.0, 0])
    np.testing.assert_allclose(q[:6], qh, rtol=1e-9)
    # MG1 torque with the carrier locked and the wheels held: the stator reaction and the gear
    # set's reactions come from the derivation; net, the housing carries the output torque
    g = vehicle.gear_set
    tau = 50.0
    m = V.vehicle_matrices(p, fixed=(*BODY_AND_WHEELS, "carrier", "wheel_spin"))
    q = V.static_response(m, u=[tau, 0, 0, 0])
    T_wheel = g.eta * g.i01 * tau
    qh = np.linalg.solve(K6, [0, 0, 0, 0, -T_wheel, 0])
    np.testing.assert_allclose(q[:6], qh, rtol=1e-8)
    assert abs(q[m.index("powertrain_ry")]) > 1e-4  # a visible roll of the housing


def _start_inputs(vehicle, t: np.ndarray) -> np.ndarray:
    """An engine-start-like history: MG1 cranks to 1000 rpm in 0.4 s against the gas torque's
    second-order ripple, MG2 holds the ring, then a firing ripple."""
    g = vehicle.gear_set
    w = np.minimum(t / 0.4, 1.0) * 1000 * 2 * math.pi / 60
    theta = np.cumsum(w) * (t[1] - t[0])
    ramp = np.clip(t / 0.05, 0, 1) * np.clip((0.45 - t) / 0.05, 0, 1)
    T_mg1 = -25.0 * ramp
    T_mg2 = -g.i01 * T_mg1 / g.i02 + 10.0 * ramp
    T_eng = 60.0 * np.sin(2 * theta) - 12.0 * np.tanh(w / 5) + 20.0 * (t > 0.45) * np.sin(2 * theta)
    return np.column_stack([T_mg1, T_mg2, T_eng, np.zeros_like(t)])


def _compare_with_chain(vehicle, *, mount_scale: float, fixed: tuple[str, ...]) -> float:
    dt = 2e-4
    t = np.arange(0.0, 0.8, dt)
    u = _start_inputs(vehicle, t)
    pc = chain_param_vector(dataclasses.replace(
        vehicle, inertia=dataclasses.replace(vehicle.inertia,
                                             mass_kg=vehicle.plant.total_mass_kg)))
    A, B, C, D = _state_space(chain_model(), 9, 4, [pc])
    a_chain = _simulate(A, B, C, D, u, dt)[:, 0]
    pv = V.vehicle_param_vector(vehicle, mount_scale=mount_scale)
    n = len(V.free_dofs(fixed))
    A, B, C, D = _state_space(V.vehicle_model(fixed), 2 * n, 4, [pv, np.zeros(6)])
    a_veh = _simulate(A, B, C, D, u, dt)[:, V.VEHICLE_OUTPUTS.index("a_x")]
    assert np.abs(a_chain).max() > 0.05  # the history does move the car
    return float(np.abs(a_veh - a_chain).max() / np.abs(a_chain).max())


def test_rigid_mounts_reduce_to_the_chain(vehicle):
    """Mounts x 1e4, body pitch, heave and roll held: the body's acceleration is the chain's."""
    err = _compare_with_chain(vehicle, mount_scale=1e4, fixed=("body_pitch", "body_z", "body_roll"))
    assert err < 0.01


def test_real_mounts_change_the_body_acceleration(vehicle):
    """With the mounts as they are and the body free, the second path is visible."""
    err = _compare_with_chain(vehicle, mount_scale=1.0, fixed=())
    assert err > 0.02


def test_outputs_and_fixed_dofs(vehicle):
    p = V.vehicle_param_vector(vehicle)
    fixed = ("body_pitch", "wheel_spin")
    dofs = V.free_dofs(fixed)
    assert "body_pitch" not in dofs and len(dofs) == len(V.VEHICLE_DOFS) - 2
    fn = V.vehicle_model(fixed)
    n = len(dofs)
    x = np.zeros(2 * n)
    x[n + dofs.index("ring")] = 10.0
    xdot, y, energy = (np.array(a).ravel() for a in fn(x, [0, 0, 0, 0], p, np.zeros(6)))
    Y = dict(zip(V.VEHICLE_OUTPUTS, y, strict=True))
    g = vehicle.gear_set
    assert Y["w_mg1"] == pytest.approx(g.i01 * 10.0)
    assert Y["w_mg2"] == pytest.approx(g.i02 * 10.0)
    assert Y["w_d"] == pytest.approx(10.0 / g.eta)
    assert energy[0] > 0
    with pytest.raises(ValueError, match="unknown DOF"):
        V.free_dofs(("body_yaw",))


def test_compiled_vehicle_period_matches_the_virtual_machine_and_serves_every_variant(vehicle):
    """The vehicle plant's period is compiled once per sparsity pattern with the model's
    numbers as an input: the same numbers as the virtual machine's period with the model as
    constants, and a variant (stiffer mounts, more loss) re-uses the library."""
    from hevopt.controller import CTRL_PARAMS, SCHEDULE
    from hevopt.period import _bind_model, _compiled_vehicle_period, _period_expr
    from hevopt.plant import PlantConfig

    cfg = PlantConfig("vehicle")
    nominal = cfg.linear_model(vehicle)
    variant = cfg.linear_model(vehicle, mount_scale=1.2, mount_loss_scale=1.3)
    assert variant.pattern == nominal.pattern and variant != nominal
    compiled = _compiled_vehicle_period(4, 2, 1, cfg, nominal.pattern)
    if compiled is None:
        pytest.skip("no C compiler: the period runs in the virtual machine")
    rng = np.random.default_rng(3)
    nz = len(cfg.states()) + 3
    args = [rng.normal(size=nz), rng.normal(size=len(SCHEDULE)), np.array([1.0, 20.0]),
            np.abs(rng.normal(size=len(cfg.params()))) + 0.1,
            np.abs(rng.normal(size=len(CTRL_PARAMS)))]
    args[4][CTRL_PARAMS.index("Ts")] = 1e-3
    for model in (nominal, variant):
        vm = _period_expr(cfg.function(4, model), 4, 2, 1, cfg)
        fast = _bind_model(_compiled_vehicle_period(4, 2, 1, cfg, model.pattern), model)
        for a, b in zip(vm(*args), fast(*args), strict=True):
            assert np.allclose(np.array(a), np.array(b), rtol=1e-12, atol=1e-12)
    assert _compiled_vehicle_period(4, 2, 1, cfg, variant.pattern) is compiled
    with pytest.raises(ValueError, match="outside the pattern"):
        bad = type(nominal).of(nominal.A + 1.0, nominal.B, nominal.C, nominal.D)
        bad.nonzeros(nominal.pattern)
    assert ca.DM(nominal.nonzeros(nominal.pattern)).numel() == nominal.pattern.count
