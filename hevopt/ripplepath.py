"""Linear analysis of the path from the engine's torque ripple to the body acceleration.

The event plant linearised with the engine torque as an input, optionally in closed loop with
the transfer-path feedback, kept as the dominant modes of its partial-fraction expansion
(:func:`ripple_path`). The torque OCP's robustness terms evaluate its gain at the firing
frequency (:mod:`hevopt.ocp.objective`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .plant import PLANT_OUTPUTS, PLANT_STATES, event_plant

if TYPE_CHECKING:
    from .simulate import EventSetup

__all__ = ["RipplePath", "ripple_path"]


@dataclass(frozen=True)
class RipplePath:
    """The linear path from the engine's torque ripple to the body acceleration.

    The event plant with the engine torque as an input (the chain is linear; the engine's
    dependence on crank angle and speed left out), the motors torque-controlled through their
    lags and, when ``f`` is given, the transfer-path feedback ``u = (s1, s2) (-f/eta)
    (w_d - w_b)`` closed around it (continuous time, without the controller's sample delay).
    Kept as the dominant modes of its partial-fraction expansion
    ``G(s) = sum r_i / (s - p_i)`` (modal truncation: modes by ``|r_i| / |Re p_i|``, as many as
    keep ``|G(j w)|`` within ``fit_tol`` of the full model over 0.2-50 Hz).

    Attributes
    ----------
    poles, residues
        Kept poles (1/s) and residues ((m/s^2)/(N m s)); complex ones come in conjugate pairs.
    orders
        Firing frequency per crank speed (cylinders / 2 for a four-stroke engine).
    feedback_gain
        ``f`` of the closed loop (N m s/rad), ``None`` for the open loop.
    dc_gain, fit_error
        ``|G(0)|`` ((m/s^2)/(N m)) of the kept modes and their largest relative error on the
        grid.
    """

    poles: tuple[complex, ...]
    residues: tuple[complex, ...]
    orders: float
    feedback_gain: float | None
    dc_gain: float
    fit_error: float

    def gain(self, w: np.ndarray) -> np.ndarray:
        """``|G(j w)|`` of the kept modes at angular frequencies ``w`` (rad/s)."""
        jw = 1j * np.asarray(w, dtype=float)[..., None]
        return np.abs(np.sum(np.array(self.residues) / (jw - np.array(self.poles)), axis=-1))

    def to_dict(self) -> dict[str, Any]:
        return {"modes_hz": sorted({round(abs(p) / (2 * math.pi), 3) for p in self.poles}),
                "n_poles": len(self.poles), "feedback_gain": self.feedback_gain,
                "dc_gain_m_s2_per_nm": self.dc_gain, "fit_error": self.fit_error}


def ripple_path(setup: EventSetup, f: float | None, *, fit_tol: float = 0.02) -> RipplePath:
    """The ripple-to-body-acceleration path of the nominal plant (:class:`RipplePath`)."""
    from .models.gearset import ring_torque_split

    v = setup.vehicle
    xs = ca.SX.sym("x", len(PLANT_STATES))
    us = ca.SX.sym("u", 2)
    ws = ca.SX.sym("w", 2)
    # the ripple scale (the plant's last parameter) symbolic: xdot depends on theta_e and w_e
    # only through T_eng, and its sensitivity to the scale is b_e dT, b_e = d xdot / d T_eng
    scale = ca.SX.sym("scale")
    xdot, y, _ = event_plant(v.engine.cylinders)(xs, us, ws, ca.vertcat(setup.p[:-1], scale))
    Y = {n: y[i] for i, n in enumerate(PLANT_OUTPUTS)}
    jac = ca.Function("ripple_jac", [xs, us, ws, scale], [
        ca.jacobian(xdot, xs), ca.jacobian(xdot, us), ca.jacobian(Y["T_eng"], xs),
        ca.jacobian(xdot, scale), Y["dT_eng"], ca.jacobian(Y["a_x"], xs),
        ca.jacobian(Y["w_d"] - Y["w_b"], xs)])
    x0 = np.asarray(setup.x0, dtype=float).copy()
    x0[0] = 0.3  # a crank angle with ripple, so that b_e = (d xdot/d scale) / dT is defined
    A, B, dTe_dx, dx_ds, dT, c_a, c_db = (np.array(m, dtype=float) for m in jac(
        x0, x0[-2:], [0.0, setup.T_road_nm], 1.0))
    b_e = dx_ds.ravel() / dT.item()
    A0 = A - np.outer(b_e, dTe_dx.ravel())
    if f is not None:
        g = v.gear_set
        s1, s2 = (float(s) for s in ring_torque_split()(g.i01, g.i02))
        A0 = A0 + B @ np.outer([s1, s2], -f / g.eta * c_db.ravel())
    lam, V = np.linalg.eig(A0)
    r = (c_a.ravel() @ V) * np.linalg.solve(V, b_e)
    w = 2 * math.pi * np.geomspace(0.2, 50.0, 200)
    full = np.abs(np.sum(r / (1j * w[:, None] - lam), axis=1))
    order = np.argsort(-np.abs(r) / np.maximum(np.abs(lam.real), 1e-9))
    keep: list[int] = []
    err = np.inf
    for i in order:
        if i in keep or abs(lam[i]) < 1e-9 or abs(r[i]) < 1e-12 * np.max(np.abs(r)):
            continue  # kept with its conjugate, or a rigid-body mode a_x does not see
        keep.append(int(i))
        if lam[i].imag != 0:  # its conjugate
            j = int(np.argmin(np.abs(lam - np.conj(lam[i])) + (np.arange(lam.size) == i)))
            keep.append(j)
        part = np.abs(np.sum(r[keep] / (1j * w[:, None] - lam[keep]), axis=1))
        err = float(np.max(np.abs(part - full) / np.maximum(full, 1e-30)))
        if err <= fit_tol:
            break
    kp, kr = lam[keep], r[keep]
    dc = float(abs(np.sum(-kr / kp)))
    return RipplePath(poles=tuple(complex(z) for z in kp), residues=tuple(complex(z) for z in kr),
                      orders=v.engine.cylinders / 2, feedback_gain=f, dc_gain=dc,
                      fit_error=err)
