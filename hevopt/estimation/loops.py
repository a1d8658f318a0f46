"""Loop margins of the loops that close through the chain estimator.

The loop: the driveline plant (the chain and the motors' lags, :func:`estimator_continuous_model`
without ``d``) behind a zero-order hold at ``Ts``; the sensors (the estimator's measurements);
the estimator in its current-estimate form; a gain on the estimated states; one period of
computation delay. In state form, with ``xi`` the estimator's prediction for the sample::

    x_hat = (I - M C) xi + M y            uc = K x_hat
    xi+   = Phi x_hat + Gamma_u ua        ua+ = uc   (the delay)

Broken at each motor's input with the other loop closed (loop at a time), each loop is a SISO
discrete ``control.StateSpace``; its margins are :func:`hevopt.margins.loop_margins`'. The
rigid-body motions (the car rolling, engine and carrier turning against the ring, the crank
angle) are poles at ``z = 1`` that the gains do not feed back and the estimator does not
misread (a rigid motion is a solution of its model): they cancel in the loop's response, and
the closed loop keeps them at ``z = 1``, where the speed loop, not this gain, holds them. So
``closed_loop_stable`` and ``spectral_radius`` are taken over the closed-loop poles other than
those at ``z = 1`` (within 1e-6); the rigid poles found there are counted in
``rigid_poles``.

Gains (``K``, motors x estimator states, ``u = K x_hat`` added to the command):
:func:`relative_speed_gain` (the paper's transfer-path feedback ``f (w_d - w_b)``, split as a
pure ring torque) and :func:`relative_state_gain` (an LMI gain on the chain's twists and twist
rates, :func:`hevopt.lmi.chain_relative`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..margins import (
    InputLoopMargins,
    LoopMargins,
    _broken_at,
    input_loop_margins,
    loop_margins,
)
from ..params import VehicleParams
from ..plant import PLANT_STATES
from .chain import ESTIMATOR_STATES, ChainEstimator, estimator_continuous_model

__all__ = ["observer_loop_margins", "observer_loops", "relative_speed_gain",
           "relative_state_gain", "state_loop_margins"]


def relative_speed_gain(v: VehicleParams, f: float) -> np.ndarray:
    """``K`` (2 x 12) of the transfer-path feedback ``T_r = -f (w_d - w_b) / eta`` on the ring,
    split to the motors as a pure ring torque (as :mod:`hevopt.controller` does)."""
    from ..models.gearset import ring_torque_split

    s1, s2 = (float(x) for x in ring_torque_split()(v.gear_set.i01, v.gear_set.i02))
    eta = v.gear_set.eta
    row = np.zeros(len(ESTIMATOR_STATES))
    row[PLANT_STATES.index("w_r")] = 1.0 / eta
    row[PLANT_STATES.index("w_b")] = -1.0
    return np.vstack([s1, s2]) * (-f / eta) * row[None, :]


def relative_state_gain(v: VehicleParams, K_rel: np.ndarray) -> np.ndarray:
    """``K`` (2 x 12) of a gain on the chain's relative states ``z = P x``
    (:func:`hevopt.lmi.chain_relative`, motors as inputs): ``K_rel P`` on the chain's states."""
    from ..lmi import chain_relative

    rel = chain_relative(v, "motors")
    K = np.zeros((2, len(ESTIMATOR_STATES)))
    K[:, :rel.P.shape[1]] = np.asarray(K_rel, dtype=float) @ rel.P
    return K


def _plant(v: VehicleParams, est: ChainEstimator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop's plant: the chain and the motors' lags (with an accelerometer, its low-pass
    too, the estimator's own sampled row; its bias zero)."""
    from ..discrete import zoh

    A, B, C = estimator_continuous_model(v)
    n = len(PLANT_STATES)
    Phi, Gam = zoh(A[:n, :n], B[:n, :2], est.sample_time_s)
    if not est.has_accelerometer:
        return Phi, Gam, C[:, :n]
    i = est.states.index("acc_lp")
    idx = [*range(n), i]
    Phi2 = np.zeros((n + 1, n + 1))
    Phi2[:n, :n] = Phi
    Phi2[n] = est.Phi[i, idx]
    Gam2 = np.vstack([Gam, est.Gamma[i, :2]])
    return Phi2, Gam2, est.C[:, idx]


def observer_loops(v: VehicleParams, est: ChainEstimator, K: np.ndarray
                   ) -> tuple[Any, ...]:
    """The loop through the estimator broken at each motor input (negative-feedback
    convention of :func:`hevopt.margins.loop_margins`), rigid-body poles removed."""
    import control

    Ts = est.sample_time_s
    Phi_p, Gam_p, C_p = _plant(v, est)
    n_e = est.Phi.shape[0]
    IMC = np.eye(n_e) - est.M @ est.C
    Gu = est.Gamma[:, :2]
    if K.shape[1] < n_e:  # a gain on the twelve states: zero on the accelerometer's
        K = np.hstack([K, np.zeros((K.shape[0], n_e - K.shape[1]))])
    ctrl = control.ss(est.Phi @ IMC, np.hstack([est.Phi @ est.M, Gu]), K @ IMC,
                      np.hstack([K @ est.M, np.zeros((2, 2))]), Ts)
    plant = control.ss(Phi_p, Gam_p, np.vstack([C_p, np.zeros((2, Phi_p.shape[0]))]),
                       np.vstack([np.zeros((C_p.shape[0], 2)), np.eye(2)]), Ts)
    delay = control.ss(np.zeros((2, 2)), np.eye(2), np.eye(2), np.zeros((2, 2)), Ts)
    # ua -> [y; ua] -> uc -> delayed: the command that returns to the motors; u = +G ua, so the
    # negative-feedback loop is -G
    Lo = -control.series(plant, ctrl, delay)
    return tuple(_broken_at(Lo, i) for i in range(2))


def _elastic_margins(L: Any) -> tuple[LoopMargins, int]:
    """The loop's margins with the closed-loop poles at ``z = 1`` (rigid motions) left out of
    its stability verdict, and how many there were."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    lam = np.linalg.eigvals(A - B @ np.linalg.solve(np.eye(D.shape[0]) + D, C))
    rigid = np.abs(lam - 1.0) < 1e-6
    rho = float(np.max(np.abs(lam[~rigid])))
    m = loop_margins(L)
    return replace(m, spectral_radius=rho, closed_loop_stable=rho < 1.0), int(rigid.sum())


def observer_loop_margins(v: VehicleParams, est: ChainEstimator, K: np.ndarray
                          ) -> InputLoopMargins:
    """Loop-at-a-time margins of the gain ``K`` through the estimator (the worst over the
    motors at the top)."""
    loops = tuple(_elastic_margins(L)[0] for L in observer_loops(v, est, K))

    def worst(vals: list[float | None], key: Any = None) -> float | None:
        got = [x for x in vals if x is not None]
        return min(got, key=key) if got else None

    return InputLoopMargins(
        inputs=("T_MG1", "T_MG2"), loops=loops,
        gain_margin_db=worst([lm.gain_margin_db for lm in loops], key=abs),
        phase_margin_deg=worst([lm.phase_margin_deg for lm in loops]),
        delay_margin_s=worst([lm.delay_margin_s for lm in loops]),
        sensitivity_peak=max(lm.sensitivity_peak for lm in loops),
        closed_loop_stable=all(lm.closed_loop_stable for lm in loops), delay_samples=1)


def state_loop_margins(v: VehicleParams, K_rel: np.ndarray, Ts: float) -> InputLoopMargins:
    """The same gain on the exact relative states (no estimator), for comparison:
    :func:`hevopt.margins.input_loop_margins` on :func:`hevopt.lmi.chain_relative`."""
    from ..lmi import chain_relative

    rel = chain_relative(v, "motors")
    return input_loop_margins(rel.A, rel.B, K_rel, Ts, 1, ("T_MG1", "T_MG2"))
