"""Crank-angle-resolved excitation of a four-stroke, evenly fired engine, as CasADi functions.

The torque the engine puts on its crank (N m, positive in the direction of rotation) is

``T = T_gas + T_inertia + T_friction + fired (T_comb_mean + T_comb_ripple)``

with, for each cylinder ``k`` at cycle angle ``phi_k = theta - 4 pi k / N`` (``phi = 0`` is its
firing TDC, ``theta`` the crank angle from cylinder 1's firing TDC):

* slider-crank kinematics: piston travel from TDC
  ``x = r (1 - cos phi) + l (1 - sqrt(1 - lambda^2 sin^2 phi))``, ``lambda = r / l``,
  cylinder volume ``V = V_c + A x`` with ``V_c = V_d / (CR - 1)``;
* gas torque ``(p - p_amb) dV/dtheta`` (the crankcase is at ambient pressure). The pressure is
  ``p - p_amb = (p_in - p_amb) s_in(phi) + p_in sigma_c(phi) smax((V_ivc / V)^n - 1)``: the intake
  manifold's pressure ``p_in`` (ambient while cranking, pumped down toward its idle value as the
  speed rises: :func:`manifold_pressure`) from the gas-exchange TDC to the firing TDC
  (``s_in``), and, while the valves
  are closed around the firing TDC (``sigma_c``), a polytropic ``p V^n = const`` rise from the
  trapped state at intake valve closing (volume ``V_ivc``), symmetric in expansion;
* the inertia torque of the oscillating masses, ``-m x' x'' omega^2`` per cylinder (the part
  ``-m x'^2 d(omega)/dt`` is a crank-angle-dependent inertia of at most ``m r^2`` per cylinder,
  about 1 % of the crank's, and is left out);
* friction ``-(T_c + (T_b - T_c) exp(-(omega / omega_s)^2)) tanh(omega / omega_eps) - c_v omega``:
  breakaway ``T_b`` decaying to Coulomb ``T_c`` over the Stribeck speed ``omega_s``, a smooth
  sign (``omega_eps``) so that the model is C-infinity, and viscous ``c_v``;
* after ignition (``fired`` in [0, 1]) a mean indicated torque and a firing-order ripple
  ``A cos(N/2 (theta - theta_pk))`` peaking ``theta_pk`` after each firing TDC.

Steady term and ripple (the paper's Eq. 16). ``T_steady(omega)`` is the cycle mean of ``T`` at
constant speed ``omega``. The gas torque has zero cycle mean exactly: its closed-valve term is
symmetric in ``phi`` while ``dV/dphi`` is antisymmetric about the firing TDC, and its
gas-exchange term is symmetric about BDC while ``dV/dphi`` is antisymmetric there. The inertia
torque is an exact derivative of a periodic function and the firing ripple is a pure harmonic,
so ``T_steady = T_friction(omega) + fired T_comb_mean`` in closed form and
``dT = T - T_steady`` is the ripple. Pumping work (a mean loss when the throttle is
part-closed) is therefore not in the gas torque; it belongs to the friction parameters (the
friction estimate of the vehicle file is a total, FMEP about 1 bar).

Every smoothing constant below is numerical regularisation (it keeps the model differentiable
for an NLP), not physics; each is narrow enough to change the torque by far less than the
uncertainty of the physical parameters.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ..params import EngineParams

__all__ = [
    "ENGINE_PARAMS",
    "P_AMBIENT_PA",
    "cylinder_kinematics",
    "engine_param_vector",
    "engine_torque",
    "engine_torque_numeric",
    "manifold_pressure",
]

P_AMBIENT_PA = 101325.0
"""Crankcase (ambient) pressure: the ISO 2533 standard atmosphere at sea level (Pa)."""

ENGINE_PARAMS = (
    "bore_m",                 # m
    "stroke_m",               # m
    "conrod_m",               # m
    "compression_ratio",      # -
    "ivc_rad_abdc",           # rad after BDC
    "intake_pressure_pa",     # Pa absolute
    "polytropic_exponent",    # -
    "reciprocating_mass_kg",  # kg per cylinder
    "friction_breakaway_nm",  # N m
    "friction_coulomb_nm",    # N m
    "friction_viscous_nms",   # N m s/rad
    "friction_stribeck_rad_s",   # rad/s
    "friction_smoothing_rad_s",  # rad/s
    "combustion_mean_nm",     # N m
    "firing_ripple_nm",       # N m
    "firing_peak_rad_atdc",   # rad after firing TDC
    "manifold_throttled",     # 1: the manifold follows the idle throttle balance; 0: constant
    "idle_manifold_pressure_pa",  # Pa absolute at idle speed
    "idle_speed_rad_s",       # rad/s
)
"""Order of the engine's parameter vector (SI units; angles in rad)."""

# Numerical regularisation (see the module docstring).
_STEP_WIDTH = 0.05
"""Width of the smooth valve steps, in units of cos(phi/2) and sin(phi/2): about 6 deg of crank
around a TDC, where dV/dtheta vanishes, so the torque barely notices it."""
_SMAX_WIDTH = 0.02
"""Width of the smooth max(0, (V_ivc/V)^n - 1) at valve closing (2 % of the intake pressure)."""
_MANIFOLD_SHARPNESS = 8.0
"""Exponent k of the smooth min(1, r) = r / (1 + r^k)^(1/k) of the manifold balance: within 1 %
of the sharp minimum for r < 0.6 or r > 1.7, 8 % below it at the corner (r = 1)."""


def manifold_pressure(omega: ca.SX, P: dict[str, ca.SX]) -> ca.SX:
    """Intake manifold pressure (Pa, absolute) at crank speed ``omega`` (rad/s), quasi-steady.

    With the throttle at its idle opening the air flow through it is choked (constant) while
    the engine draws air in proportion to manifold pressure times speed, so at steady state
    ``p = p_idle * omega_idle / |omega|``, capped by the cranking pressure ``p_crank`` (the
    slowly turning engine cannot pump the manifold down): smoothly,
    ``p = p_crank / (1 + (p_crank |omega| / (p_idle omega_idle))^k)^(1/k)``, which is
    ``p_crank`` at rest and ``p_idle`` (within 1e-4 relative) at idle. The manifold's filling
    lag (about 0.17 s at idle for a plenum of the engine's displacement) is left out. With
    ``manifold_throttled = 0`` the pressure is ``p_crank`` at every speed.
    """
    p_crank = P["intake_pressure_pa"]
    k = _MANIFOLD_SHARPNESS
    w = ca.sqrt(omega * omega + 1.0)   # |omega| smoothed within 1 rad/s of rest
    ratio = p_crank * w / (P["idle_manifold_pressure_pa"] * P["idle_speed_rad_s"])
    throttled = p_crank / (1.0 + ratio ** k) ** (1.0 / k)
    return p_crank + P["manifold_throttled"] * (throttled - p_crank)


def engine_param_vector(e: EngineParams) -> np.ndarray:
    """The engine's parameter vector in the order of :data:`ENGINE_PARAMS`."""
    values = dict(
        bore_m=e.bore_m, stroke_m=e.stroke_m, conrod_m=e.conrod_m,
        compression_ratio=e.compression_ratio, ivc_rad_abdc=math.radians(e.ivc_deg_abdc),
        intake_pressure_pa=e.intake_pressure_pa, polytropic_exponent=e.polytropic_exponent,
        reciprocating_mass_kg=e.reciprocating_mass_kg,
        friction_breakaway_nm=e.friction_breakaway_nm,
        friction_coulomb_nm=e.friction_coulomb_nm,
        friction_viscous_nms=e.friction_viscous_nms,
        friction_stribeck_rad_s=e.friction_stribeck_rad_s,
        friction_smoothing_rad_s=e.friction_smoothing_rad_s,
        combustion_mean_nm=e.combustion_mean_nm, firing_ripple_nm=e.firing_ripple_nm,
        firing_peak_rad_atdc=math.radians(e.firing_peak_deg_atdc),
        manifold_throttled=0.0 if e.idle_manifold_pressure_pa is None else 1.0,
        idle_manifold_pressure_pa=(e.intake_pressure_pa if e.idle_manifold_pressure_pa is None
                                   else e.idle_manifold_pressure_pa),
        idle_speed_rad_s=e.idle_speed_rad_s)
    return np.array([values[k] for k in ENGINE_PARAMS], dtype=float)


def _smooth_step(z: ca.SX, width: float) -> ca.SX:
    """0 for z << -width, 1 for z >> width, C-infinity."""
    return 0.5 * (1.0 + ca.tanh(z / width))


def _smooth_pos(z: ca.SX, width: float) -> ca.SX:
    """A C-infinity max(0, z): 0.5 (z + sqrt(z^2 + width^2)), off by at most width/2."""
    return 0.5 * (z + ca.sqrt(z * z + width * width))


@lru_cache(maxsize=1)
def cylinder_kinematics() -> ca.Function:
    """Slider-crank of one cylinder.

    ``(phi [rad], p) -> (V [m^3], dV [m^3/rad], x [m], dx [m/rad], ddx [m/rad^2])`` with ``phi``
    the crank angle from the cylinder's TDC and ``p`` as in :data:`ENGINE_PARAMS`.
    """
    phi = ca.SX.sym("phi")
    p = ca.SX.sym("p", len(ENGINE_PARAMS))
    P = {n: p[i] for i, n in enumerate(ENGINE_PARAMS)}
    r = P["stroke_m"] / 2
    lam = r / P["conrod_m"]
    area = math.pi / 4 * P["bore_m"] ** 2
    v_d = area * P["stroke_m"]
    v_c = v_d / (P["compression_ratio"] - 1)
    x = r * (1 - ca.cos(phi)) + P["conrod_m"] * (1 - ca.sqrt(1 - lam**2 * ca.sin(phi) ** 2))
    dx = ca.jacobian(x, phi)
    ddx = ca.jacobian(dx, phi)
    V = v_c + area * x
    return ca.Function("cylinder_kinematics", [phi, p], [V, area * dx, x, dx, ddx],
                       ["phi", "p"], ["V", "dV", "x", "dx", "ddx"])


def _cylinder_terms(phi: ca.SX, omega: ca.SX, P: dict[str, ca.SX], p: ca.SX,
                    kin: ca.Function) -> tuple[ca.SX, ca.SX]:
    """Gas and inertia torque of one cylinder at cycle angle phi (N m)."""
    V, dV, _, dx, ddx = kin(phi, p)
    ivc = P["ivc_rad_abdc"]
    p_in = manifold_pressure(omega, P)
    # Trapped volume at intake valve closing (IVC at phi = pi + ivc, before the firing TDC;
    # the crank's volume curve is 2 pi periodic).
    V_ivc = kin(math.pi + ivc, p)[0]
    # Valves closed around the firing TDC: cos(phi/2) > 0 there and < 0 around the
    # gas-exchange TDC, where the volume is small too.
    sigma_c = _smooth_step(ca.cos(phi / 2), _STEP_WIDTH)
    over = p_in * sigma_c * _smooth_pos((V_ivc / V) ** P["polytropic_exponent"] - 1,
                                        _SMAX_WIDTH)
    # Intake pressure from the gas-exchange TDC (phi = 2 pi) to the firing TDC: sin(phi/2) < 0.
    s_in = _smooth_step(-ca.sin(phi / 2), _STEP_WIDTH)
    gauge = (p_in - P_AMBIENT_PA) * s_in + over
    t_gas = gauge * dV
    t_inertia = -P["reciprocating_mass_kg"] * dx * ddx * omega**2
    return t_gas, t_inertia


@lru_cache(maxsize=8)
def engine_torque(cylinders: int = 4) -> ca.Function:
    """The engine's torque on its crank, its steady term and its ripple (Eq. 16).

    Parameters
    ----------
    cylinders
        Number of evenly fired cylinders (structural, so not part of ``p``).

    Returns
    -------
    casadi.Function
        ``engine_torque(theta, omega, p, fired) -> (T, T_steady, dT)`` with inputs ``theta``
        crank angle from cylinder 1's firing TDC (rad), ``omega`` crank speed (rad/s), ``p``
        the vector of :data:`ENGINE_PARAMS` and ``fired`` in [0, 1] (0 motoring, 1 fired); and
        outputs ``T`` total torque on the crank (N m), ``T_steady`` its cycle mean at this
        speed and ``dT = T - T_steady`` (N m). Also outputs ``T_gas``, ``T_inertia``,
        ``T_friction`` and ``T_comb`` (N m) for plots and tests. Scalar symbolic inputs, so
        ``.map(n)`` evaluates many crank angles at once.
    """
    if cylinders < 1:
        raise ValueError("an engine needs at least one cylinder")
    theta = ca.SX.sym("theta")
    omega = ca.SX.sym("omega")
    fired = ca.SX.sym("fired")
    p = ca.SX.sym("p", len(ENGINE_PARAMS))
    P = {n: p[i] for i, n in enumerate(ENGINE_PARAMS)}
    kin = cylinder_kinematics()
    t_gas = ca.SX(0)
    t_inertia = ca.SX(0)
    for k in range(cylinders):
        phi = theta - 4 * math.pi * k / cylinders
        g, m = _cylinder_terms(phi, omega, P, p, kin)
        t_gas += g
        t_inertia += m
    running = (P["friction_coulomb_nm"] + (P["friction_breakaway_nm"] - P["friction_coulomb_nm"])
               * ca.exp(-(omega / P["friction_stribeck_rad_s"]) ** 2))
    t_friction = (-running * ca.tanh(omega / P["friction_smoothing_rad_s"])
                  - P["friction_viscous_nms"] * omega)
    order = cylinders / 2
    ripple_comb = P["firing_ripple_nm"] * ca.cos(order * (theta - P["firing_peak_rad_atdc"]))
    t_comb = fired * (P["combustion_mean_nm"] + ripple_comb)
    total = t_gas + t_inertia + t_friction + t_comb
    steady = t_friction + fired * P["combustion_mean_nm"]
    ripple = total - steady
    return ca.Function(
        "engine_torque", [theta, omega, p, fired],
        [total, steady, ripple, t_gas, t_inertia, t_friction, t_comb],
        ["theta", "omega", "p", "fired"],
        ["T", "T_steady", "dT", "T_gas", "T_inertia", "T_friction", "T_comb"])


def engine_torque_numeric(e: EngineParams, theta: np.ndarray, omega: np.ndarray | float,
                          fired: np.ndarray | float = 0.0) -> dict[str, np.ndarray]:
    """Evaluate :func:`engine_torque` on arrays (broadcast), for plots and checks.

    Returns a dict of the function's outputs (N m), each shaped like the broadcast inputs.
    """
    th, om, fi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(omega, float),
                                     np.asarray(fired, float))
    fn = engine_torque(e.cylinders)
    n = th.size
    out = fn.map(n)(th.reshape(1, -1), om.reshape(1, -1), engine_param_vector(e),
                    fi.reshape(1, -1))
    names = fn.name_out()
    return {name: np.array(val).reshape(th.shape) for name, val in zip(names, out, strict=True)}
