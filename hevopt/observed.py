"""Events on the sensors a car has: the sensors and the estimators inside the 1 kHz controller.

:mod:`hevopt.simulate` hands a run here when its setup's sensors are not ideal or its strategy
carries an :class:`~hevopt.estimation.observer.Observer`. One controller period is still one
CasADi function chained with ``mapaccum``; its state carries, beside the plant's, the command
and the speed loop's integral:

* the sensors' states (:data:`hevopt.sensors.SENSOR_STATES`), stepped at the sample with that
  sample's noise (:func:`hevopt.sensors.sensor_noise`, seeded);
* with an observer, the torque applied over the last period and the controller's engine
  torque there (the Kalman filter's inputs), the estimate (12 states, 14 with an
  accelerometer), the ripple coefficients and their covariance.

What the controller reads. Without an observer, the measurements directly: crank angle and
speed from the tooth wheel, the motor speeds from the resolvers, carrier and ring speeds from
them by the gear set's inverse kinematics, the differential's from the ring's, and for the
body's the ABS wheel speed (the tyre's twist rate is in it: no sensor measures the body's
wheel-equivalent speed). With an observer, the estimates: every speed and the crank angle
from the Kalman filter; the ripple compensation adds the learnt correction (harmonics only:
the steady term is the speed loop's) to the controller's model at the estimated angle; a state
gain adds ``K x_hat`` to the command.

Either plant. On the driveline plant the sensors read the chain's own states and outputs. On
the vehicle plant (``plant = "vehicle"``) they read the vehicle plant's signals: the tooth
wheel the crank's angle and the resolvers the motors' speeds relative to the housing (they
sit on it), the ABS sensor the wheel's spin relative to the body (``wheel_spin' -
body_pitch'``: it sits on the knuckle), the accelerometer the body's fore-aft acceleration at
its centre of gravity (its tilt with the body's pitch, ``-g pitch``, is left out: up to 0.008
m/s^2 peak to peak in the uncontrolled start). The estimator's model stays the torsional chain
(the ECU's reduced model; the engine mounts' path is unmodelled for it, and the estimator
reads it as model error): :func:`chain_state_map` gives the chain's states of the vehicle
plant's, which the ideal measurements and the exact-state reference (``full_state``) read.
The vehicle plant's period here runs in CasADi's virtual machine with the model's numbers as
constants, not compiled (:mod:`hevopt.period`): a 1.6 s start takes about 0.2-0.3 s, as on the
driveline plant (the sensors and the filter cost more than the plant), against 0.03 s for the
compiled period with ideal measurements.
"""

from __future__ import annotations

import time
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .controller import CONTROLLER_LOG, CTRL_PARAMS, SCHEDULE, event_controller
from .errors import NoSolutionError
from .estimation.chain import ESTIMATOR_STATES
from .estimation.observer import Observer
from .estimation.ripple import ripple_step
from .models.engine import engine_param_vector, engine_torque
from .models.gearset import gearset_inverse_kinematics, gearset_kinematics
from .numerics import rk4_step
from .params import VehicleParams
from .plant import DRIVELINE, PLANT_OUTPUTS, PLANT_STATES, PlantConfig, VehicleLinearModel
from .sensors import (
    MEASUREMENTS,
    SENSOR_PARAMS,
    SENSOR_STATES,
    SensorSet,
    sensor_initial_state,
    sensor_noise,
    sensor_param_vector,
    sensor_step,
)

__all__ = ["OBSERVED_SIGNALS", "chain_state_map", "observed_arrays"]

OBSERVED_SIGNALS = ("theta_e_meas", "w_e_meas", "w_b_meas", "w_rel_ctrl", "d_eng_est",
                    "dT_learnt", "w_pc_ctrl")
"""Signals an observed run adds: the tooth wheel's crank angle (rad) and speed (rad/s), the ABS
wheel speed (rad/s), the relative speed the controller uses (rad/s), the estimated engine-torque
error and the learnt ripple correction (N m; 0 without an observer), the carrier speed the
controller uses (rad/s: the estimate, or the resolvers' through the gear set's kinematics)."""

_NX = len(PLANT_STATES)
_NS = len(SENSOR_STATES)
_NE = len(ESTIMATOR_STATES)


def _obs_sizes(orders: tuple[float, ...]) -> tuple[int, int]:
    nc = 1 + 2 * len(orders) if orders else 0
    return nc, nc * nc


@lru_cache(maxsize=64)
def _period(cylinders: int, substeps: int, delay: int, observer: bool,
            orders: tuple[float, ...], ideal: bool = False, full_state: bool = False,
            with_gain: bool = False, plant_config: PlantConfig = DRIVELINE,
            model: VehicleLinearModel | None = None,
            chain_map: tuple[tuple[float, ...], ...] | None = None,
            ne: int = _NE, nm: int = 5) -> ca.Function:
    """One observed period. On the vehicle plant ``model`` is its linear model and
    ``chain_map`` (:func:`chain_state_map`) gives the chain's states and the ABS sensor's wheel
    speed from its states; ``ne`` and ``nm`` are the estimator's states and measurements (14
    and 6 with an accelerometer)."""
    vehicle = plant_config.is_vehicle
    plant = plant_config.function(cylinders, model)
    nx = len(plant_config.states())
    ctrl = event_controller(cylinders, extra_inputs=True)
    sens = sensor_step()
    nc, npc = _obs_sizes(orders)
    n_obs = (2 + 1 + ne + nc + npc + 2) if observer else 0
    nz = nx + 3 + _NS + n_obs
    z = ca.SX.sym("z", nz)
    s = ca.SX.sym("sched", len(SCHEDULE))
    w = ca.SX.sym("w", 2)
    p = ca.SX.sym("p", len(plant_config.params()))
    cp = ca.SX.sym("cp", len(CTRL_PARAMS))
    sp = ca.SX.sym("sp", len(SENSOR_PARAMS))
    noise = ca.SX.sym("noise", 3)
    t = ca.SX.sym("t")
    op = ca.SX.sym("op", _op_size(ne, nm))
    C = {k: cp[i] for i, k in enumerate(CTRL_PARAMS)}
    Ts = C["Ts"]
    x, u_app, integ = z[:nx], z[nx:nx + 2], z[nx + 2]
    sst = z[nx + 3:nx + 3 + _NS]
    y = plant(x, u_app, w, p)[1]
    ny = len(PLANT_OUTPUTS)
    Y = {k: y[i] for i, k in enumerate(PLANT_OUTPUTS)}
    if vehicle:  # the chain's states of the vehicle's, and the ABS sensor's wheel speed
        assert chain_map is not None
        Xm = ca.DM(np.array(chain_map))
        xc_all = ca.mtimes(Xm, x)
        x_chain, w_abs = xc_all[:_NX], xc_all[_NX]
    else:
        x_chain, w_abs = x, x[PLANT_STATES.index("w_w")]
    w_w_true = x_chain[PLANT_STATES.index("w_w")]
    theta_pc_true = x_chain[0] - x_chain[1]
    y_s = ca.vertcat(Y["theta_e"], Y["w_mg1"], Y["w_mg2"], w_abs, Y["a_x"])
    s_next, m = sens(sst, y_s, t, noise, sp)
    M = {k: m[i] for i, k in enumerate(MEASUREMENTS)}
    if ideal:  # the plant's own signals (the sensors' states run on, unused)
        M.update(theta_e=Y["theta_e"], w_e=Y["w_e"], w_mg1=Y["w_mg1"], w_mg2=Y["w_mg2"],
                 theta_pc=theta_pc_true, w_w=w_w_true, crank_synced=1.0)
    i01, i02, eta = C["i01"], C["i02"], C["eta"]
    yc = {k: y[i] for i, k in enumerate(PLANT_OUTPUTS)}  # the unused rows stay the plant's
    dT_add = ca.SX(0)
    T_add = ca.SX.zeros(2)
    extra_z: list[Any] = []
    d_est = ca.SX(0)
    if observer:
        o = nx + 3 + _NS
        u_prev = z[o:o + 2]
        T_model_prev = z[o + 2]
        wash = z[o + 3 + ne + nc + npc:o + 3 + ne + nc + npc + 2]
        xh = z[o + 3:o + 3 + ne]
        k = 0

        def take(rows: int, cols: int) -> Any:
            nonlocal k
            out = ca.reshape(op[k:k + rows * cols], rows, cols)
            k += rows * cols
            return out

        Phi, Gam, Cm, Mg, K = take(ne, ne), take(ne, 4), take(nm, ne), take(ne, nm), \
            take(2, ne)
        q, r = op[k], op[k + 1]
        a_wash = op[k + 2]
        J_e, k_Dp, k_Ds, k_Ti = op[k + 3], op[k + 4], op[k + 5], op[k + 6]
        ym = ca.vertcat(M["theta_pc"], M["w_mg1"], M["w_mg2"], M["theta_e"], M["w_w"])
        if nm > 5:
            ym = ca.vertcat(ym, M["a_x"])
        xp = ca.mtimes(Phi, xh) + ca.mtimes(Gam, ca.vertcat(u_prev, T_model_prev, w[1]))
        xh_new = xp + ca.mtimes(Mg, ym - ca.mtimes(Cm, xp))
        if full_state:  # the reference: the plant's states, the engine-torque error unknown
            xh_new = ca.vertcat(x_chain, xh_new[_NX:])
        X = {n: xh_new[i] for i, n in enumerate(ESTIMATOR_STATES)}
        w1, w2 = gearset_kinematics()(i01, i02, X["w_pc"], X["w_r"])
        yc.update(theta_e=X["theta_e"], w_e=X["w_e"], w_pc=X["w_pc"], w_r=X["w_r"],
                  w_mg1=w1, w_mg2=w2, w_d=X["w_r"] / eta, w_b=X["w_b"])
        d_est = X["d_eng"]
        c_next = P_next = ca.SX.zeros(0)
        if orders:
            c = z[o + 3 + ne:o + 3 + ne + nc]
            Pv = z[o + 3 + ne + nc:o + 3 + ne + nc + npc]
            c_next, P_next, d_corr = ripple_step(orders)(c, Pv, X["theta_e"], d_est,
                                                         M["crank_synced"], q, r)
            dT_add = d_corr - c_next[0]  # the harmonics: the steady term is the speed loop's
        # the twists the plan implies: the damper carries the controller's engine torque less
        # the crank's planned inertial reaction, the half-shafts and tyres the road load
        x_ref = ca.SX.zeros(ne)
        x_ref[PLANT_STATES.index("phi_Dp")] = (T_model_prev
                                                - J_e * s[SCHEDULE.index("alpha_ref")]) / k_Dp
        x_ref[PLANT_STATES.index("phi_Ds")] = w[1] / k_Ds
        x_ref[PLANT_STATES.index("phi_Ti")] = w[1] / k_Ti
        Kx = ca.mtimes(K, xh_new - x_ref)
        lp_next = wash + a_wash * (Kx - wash)  # the washout (Observer.washout_hz)
        T_add = Kx - lp_next
    else:
        w_pc, w_r = gearset_inverse_kinematics()(i01, i02, M["w_mg1"], M["w_mg2"])
        yc.update(theta_e=M["theta_e"], w_e=M["w_e"], w_mg1=M["w_mg1"], w_mg2=M["w_mg2"],
                  w_pc=w_pc, w_r=w_r, w_d=w_r / eta, w_b=M["w_w"])
    y_ctrl = ca.vertcat(*[yc[k] for k in PLANT_OUTPUTS])
    u_new, integ_next, clog = ctrl(y_ctrl, u_app, integ, s, cp, dT_add, T_add)
    u_used = u_app if delay == 1 else u_new
    if observer:
        L = {k: clog[i] for i, k in enumerate(CONTROLLER_LOG)}
        T_model = L["T_steady_model"] + L["dT_model"] - dT_add
        extra_z = [u_used, T_model, xh_new, c_next, P_next, lp_next]
    x_next = rk4_step(plant, x, [u_used, w, p], Ts / substeps, substeps)
    z_next = ca.vertcat(x_next, u_new, integ_next, s_next, *extra_z)
    obs_log = ca.vertcat(M["theta_e"], M["w_e"], M["w_w"], yc["w_d"] - yc["w_b"], d_est, dT_add,
                         yc["w_pc"])
    # LOG_NAMES first on every plant, the vehicle plant's extra outputs after them
    log = ca.vertcat(y[:ny], u_used, clog, y[ny:], obs_log)
    return ca.Function("observed_period", [z, s, w, p, cp, sp, noise, t, op], [z_next, log],
                       ["z", "sched", "w", "p", "cp", "sp", "noise", "t", "op"],
                       ["z_next", "log"])


@lru_cache(maxsize=64)
def _simulator(n: int, cylinders: int, substeps: int, delay: int, observer: bool,
               orders: tuple[float, ...], ideal: bool, full_state: bool, with_gain: bool,
               plant_config: PlantConfig = DRIVELINE, model: VehicleLinearModel | None = None,
               chain_map: tuple[tuple[float, ...], ...] | None = None, ne: int = _NE,
               nm: int = 5) -> ca.Function:
    return _period(cylinders, substeps, delay, observer, orders, ideal, full_state,
                   with_gain, plant_config, model, chain_map, ne, nm).mapaccum("observed_sim", n)


def _op_size(ne: int = _NE, nm: int = 5) -> int:
    """Length of :meth:`Observer.param_vector`: Phi, Gamma (4 inputs), C and M (``nm``
    measurements), K (2 motors), q and r, the washout's factor, J_e, k_Dp, k_Ds, k_Ti."""
    return ne * ne + 4 * ne + 2 * nm * ne + 2 * ne + 3 + 4


def chain_state_map(plant_config: PlantConfig, v: VehicleParams) -> np.ndarray:
    """``(12, nx)``: the torsional chain's states (:data:`hevopt.plant.PLANT_STATES`) and the
    ABS sensor's wheel speed as linear functions of the vehicle plant's states ``nx``
    (:meth:`hevopt.plant.PlantConfig.states`).

    Crank, carrier and ring turn relative to the housing (the tooth wheel and the resolvers sit
    on it); the damper twist is crank less carrier; the half-shafts' twist is the housing's
    pitch plus the ring's angle over ``eta`` less the wheel's spin; the tyres' is the wheel's
    spin less the front wheel centre's travel over ``r_w`` (``body_x - h_wc body_pitch``); the
    body's wheel-equivalent speed is ``body_x' / r_w``. The ABS sensor on the knuckle reads the
    wheel's spin relative to the body: ``wheel_spin' - body_pitch'`` (the knuckle pitches with
    the body; its own suspension kinematics are left out).
    """
    from .models.vehicle import vehicle_param_names

    names = plant_config.states()
    pv = plant_config.physical_vector(v)
    P = dict(zip(vehicle_param_names(plant_config.n_mounts), pv, strict=True))
    r_w, eta, h = P["r_w"], P["eta"], P["h_wc"]
    T = np.zeros((_NX + 1, len(names)))

    def put(row: int, state: str, c: float) -> None:
        if state in names:  # a held coordinate contributes nothing
            T[row, names.index(state)] += c

    S = {k: i for i, k in enumerate(PLANT_STATES)}
    put(S["theta_e"], "q_crank", 1.0)
    put(S["phi_Dp"], "q_crank", 1.0)
    put(S["phi_Dp"], "q_carrier", -1.0)
    put(S["phi_Ds"], "q_powertrain_ry", 1.0)
    put(S["phi_Ds"], "q_ring", 1.0 / eta)
    put(S["phi_Ds"], "q_wheel_spin", -1.0)
    put(S["phi_Ti"], "q_wheel_spin", 1.0)
    put(S["phi_Ti"], "q_body_x", -1.0 / r_w)
    put(S["phi_Ti"], "q_body_pitch", h / r_w)
    for k, st in (("w_e", "v_crank"), ("w_pc", "v_carrier"), ("w_r", "v_ring"),
                  ("w_w", "v_wheel_spin"), ("T_mg1", "T_mg1"), ("T_mg2", "T_mg2")):
        put(S[k], st, 1.0)
    put(S["w_b"], "v_body_x", 1.0 / r_w)
    put(_NX, "v_wheel_spin", 1.0)
    put(_NX, "v_body_pitch", -1.0)
    return T


def observed_arrays(setup: Any, strategy: Any, perturbation: Any, sensors: SensorSet,
                    args: tuple[np.ndarray, ...], model: VehicleLinearModel | None = None
                    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], float]:
    """Run an event with the sensors (and the strategy's observer) in the loop.

    ``args`` are :func:`hevopt.simulate._sim_inputs`' ``(z0, sched, w, p, cp)`` for the run,
    ``model`` its vehicle plant's linear model (``None`` on the driveline plant).
    Returns the standard log (:func:`hevopt.simulate.log_names`), the final states, the
    :data:`OBSERVED_SIGNALS` and the wall time (s).

    Raises
    ------
    NoSolutionError
        When the simulation diverges.
    """
    spec, v = setup.spec, setup.vehicle
    obs: Observer | None = strategy.observer
    z0p, sched, w, p, cp = args
    n = setup.t_s.size
    Ts = spec.control_period_s
    g = v.gear_set
    cfg = setup.plant_config
    nx = len(cfg.states())
    x0 = z0p[:nx]
    chain_map = None
    if cfg.is_vehicle:
        if model is None:
            raise ValueError("the vehicle plant needs its linear model")
        T = chain_state_map(cfg, perturbation.plant_vehicle(v))
        chain_map = tuple(tuple(float(c) for c in row) for row in T)
        xc0 = T @ x0
        X0 = dict(zip(PLANT_STATES, xc0[:_NX], strict=True))
        w_abs0 = float(xc0[_NX])
    else:
        X0 = dict(zip(PLANT_STATES, x0, strict=True))
        w_abs0 = float(X0["w_w"])
    w1, w2 = (float(val) for val in gearset_kinematics()(g.i01, g.i02, X0["w_pc"], X0["w_r"]))
    y0 = {"theta_e": X0["theta_e"], "w_mg1": w1, "w_mg2": w2, "w_w": w_abs0,
          "w_e": X0["w_e"], "a_x": 0.0}
    s0 = sensor_initial_state(sensors, Ts, float(setup.t_s[0]), y0, g.i01, g.i02,
                              X0["theta_e"] - X0["phi_Dp"], spec.event == "stop")
    parts = [z0p, s0]
    orders: tuple[float, ...] = ()
    ne, nm = _NE, 5
    op = np.zeros(_op_size(ne, nm))
    if obs is not None:
        orders = obs.orders
        ne, nm = obs.estimator.Phi.shape[0], obs.estimator.C.shape[0]
        eng = engine_torque(v.engine.cylinders)
        T0 = float(eng(X0["theta_e"], X0["w_e"], engine_param_vector(v.engine),
                       float(setup.fired[0]))[0])
        prior = np.zeros(ne)  # the controller knows the nominal plant (and no bias)
        prior[:_NX] = setup.x0
        parts += [x0[-2:], [T0], prior]
        if obs.ripple is not None:
            c0, P0 = obs.ripple.initial()
            parts += [c0, P0.reshape(-1, order="F")]
        parts.append(np.zeros(2))  # the washout starts settled (prior = the plan's twists)
        op = obs.param_vector()
        assert op.size == _op_size(ne, nm)
    z0 = np.concatenate(parts)
    sp = sensor_param_vector(sensors, Ts, g.i01, g.i02)
    noise = sensor_noise(sensors, n, Ts)
    key = (n, v.engine.cylinders, spec.substeps, spec.delay_periods, obs is not None,
           orders, sensors.ideal, obs is not None and obs.full_state,
           obs is not None and obs.state_gain is not None)
    sim = _simulator(*key, cfg, model, chain_map, ne, nm)
    t0 = time.perf_counter()
    z, log = sim(z0, sched, w, p, cp, np.tile(sp[:, None], (1, n)), noise,
                 setup.t_s.reshape(1, -1), np.tile(op[:, None], (1, n)))
    wall = time.perf_counter() - t0
    log, z = np.array(log), np.array(z)
    if not np.all(np.isfinite(log)):
        raise NoSolutionError(f"the {spec.event} simulation under '{strategy.name}' "
                              f"({perturbation.label}, {sensors.label}) diverged")
    k = len(OBSERVED_SIGNALS)
    extra = {name: log[-k + i] for i, name in enumerate(OBSERVED_SIGNALS)}
    return log[:-k], z, extra, wall
