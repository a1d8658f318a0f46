"""The estimators run beside a simulated event: what they get right, measured against the plant.

The event runs under a strategy on ideal measurements (the estimators only watch); its log
gives the plant's signals, the sensors (:func:`hevopt.sensors.measure`) what the controller
would read, the controller's engine model at the measured crank angle the known engine
torque, and the estimators their estimates. Errors are RMS over ``t >= 0``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..plant import PLANT_STATES
from ..sensors import SensorSet, measure
from .chain import ESTIMATOR_STATES, ChainEstimator, run_chain_estimator
from .ripple import RippleEstimator, regressor, run_ripple_estimator

__all__ = ["estimator_traces", "verification_errors"]

_D = ESTIMATOR_STATES.index("d_eng")


def estimator_traces(setup: Any, sensors: SensorSet, est: ChainEstimator,
                     rip: RippleEstimator, strategy: Any, perturbation: Any
                     ) -> dict[str, np.ndarray]:
    """Simulate ``setup`` (a :class:`hevopt.simulate.EventSetup`) under ``strategy`` on the
    perturbed plant and run the sensors and estimators over it. Returns the true states
    ``X`` ``(11, n)``, the signals by name, the measurements ``m_<name>``, the estimates
    ``xh`` ``(12, n)`` (14 with an accelerometer, :attr:`ChainEstimator.states`), the
    controller's engine torque ``T_model`` and the learnt correction
    ``d_ripple`` (N m)."""
    from ..models.engine import engine_torque_numeric
    from ..simulate import _sim_inputs, log_names, simulate_arrays

    v = setup.vehicle
    g = v.gear_set
    log, z, _ = simulate_arrays(setup, strategy, perturbation)
    sig = {k: log[i] for i, k in enumerate(log_names(setup.plant_config))}
    nx = len(PLANT_STATES)
    # the run's own initial state (the perturbed plant's twists), as simulate_arrays starts
    x0 = _sim_inputs(setup, strategy, perturbation)[0][0][:nx]
    X = np.column_stack([x0, z[:nx, :-1]])
    sig["w_w"] = X[PLANT_STATES.index("w_w")]
    theta_pc0 = float(X[0, 0] - X[1, 0])
    m = measure(sensors, setup.t_s, sig, i01=g.i01, i02=g.i02, theta_pc0=theta_pc0,
                engine_running=setup.spec.event == "stop")
    if sensors.ideal:
        m["theta_pc"] = X[0] - X[1]
    T_model = engine_torque_numeric(v.engine, m["theta_e"], m["w_e"], setup.fired)["T"]
    n = setup.t_s.size
    u = np.vstack([sig["T1_applied"], sig["T2_applied"], T_model, np.full(n, setup.T_road_nm)])
    y = np.vstack([m[k] for k in est.measurements])
    xh = run_chain_estimator(est, np.concatenate([setup.x0, [0.0]]), u, y)
    coeff = run_ripple_estimator(rip, m["theta_e"], xh[_D])
    phi = np.array([regressor(rip.orders, th) for th in m["theta_e"]]).T
    d_rip = np.sum(phi * coeff, axis=0)
    out = {"X": X, "xh": xh, "T_model": T_model, "d_ripple": d_rip, "t_s": setup.t_s}
    out.update({f"sig_{k}": val for k, val in sig.items()})
    out.update({f"m_{k}": val for k, val in m.items()})
    return out


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def verification_errors(tr: Mapping[str, np.ndarray], eta: float, learn_time_s: float
                        ) -> dict[str, dict[str, float]]:
    """RMS errors of :func:`estimator_traces`' output over ``t >= 0`` (the learnt ripple's
    after ``learn_time_s``); see :class:`hevopt.kinds.observer_records.EstimateErrors`."""
    t = tr["t_s"]
    sel = t >= 0
    X, xh = tr["X"], tr["xh"]
    idx = {k: PLANT_STATES.index(k) for k in ("theta_e", "w_e", "phi_Dp", "w_w")}
    true = {"theta_e": X[idx["theta_e"]], "w_e": X[idx["w_e"]],
            "theta_pc": X[0] - X[1], "w_mg1": tr["sig_w_mg1"], "w_mg2": tr["sig_w_mg2"],
            "w_w": X[idx["w_w"]], "phi_Dp": X[idx["phi_Dp"]],
            "w_rel": tr["sig_w_d"] - tr["sig_w_b"],
            "d_eng": tr["sig_T_eng"] - tr["T_model"]}
    measured = {k: _rms((tr[f"m_{k}"] - true[k])[sel])
                for k in ("theta_e", "w_e", "theta_pc", "w_mg1", "w_mg2", "w_w")}
    ir, ib = PLANT_STATES.index("w_r"), PLANT_STATES.index("w_b")
    est = {"theta_e": xh[idx["theta_e"]], "w_e": xh[idx["w_e"]],
           "phi_Dp": xh[idx["phi_Dp"]], "w_w": xh[idx["w_w"]],
           "w_rel": xh[ir] / eta - xh[ib], "d_eng": xh[_D]}
    estimated = {k: _rms((val - true[k])[sel]) for k, val in est.items()}
    late = t >= learn_time_s
    ripple = {"model": _rms(true["d_eng"][late]),
              "learnt": _rms((true["d_eng"] - tr["d_ripple"])[late])}
    scale = {k: _rms(val[sel]) for k, val in true.items()}
    return {"measured": measured, "estimated": estimated, "signal_rms": scale,
            "ripple_error_rms_nm": ripple}
