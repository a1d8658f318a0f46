"""The checks of a 2.0 gains file's ``estimator`` block that its JSON schema cannot express.

A 2.0 file (:mod:`hevopt.gains`) carries, beside the controller, the Kalman filter the
controller runs on. Its schema fixes the keys and types; :func:`check_estimator` checks the
rest: the matrices' shapes against the signal lists, the sample time against the controller's,
the error dynamics ``(I - M C) Phi`` strictly stable (recomputed, and equal to the declared
spectral radius), and ``to_controller`` giving each controller input by its definition from
the estimated states (``w_rel = w_r / eta - w_b``, the twists, the twist rates).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .errors import ProblemError

__all__ = ["CONTROLLER_INPUT_ROWS", "MAX_ESTIMATOR_STATES", "check_estimator",
           "controller_input_row"]

MAX_ESTIMATOR_STATES = 64
"""Most states, measurements or known inputs an estimator block may have (bounds the checks'
and the generated C's size)."""

CONTROLLER_INPUT_ROWS: Mapping[str, Mapping[str, str | float]] = {
    "w_rel": {"w_r": "1/eta", "w_b": -1.0},
    "phi_Dp": {"phi_Dp": 1.0},
    "phi_Ds": {"phi_Ds": 1.0},
    "phi_Ti": {"phi_Ti": 1.0},
    "dphi_Dp": {"w_e": 1.0, "w_pc": -1.0},
    "dphi_Ds": {"w_r": "1/eta", "w_w": -1.0},
    "dphi_Ti": {"w_w": 1.0, "w_b": -1.0},
}
"""Each controller input an estimator can give, as coefficients on the estimated states
(``"1/eta"``: the ring-to-differential ratio's inverse, ``actuation.eta``)."""


def controller_input_row(name: str, states: tuple[str, ...] | list[str], eta: float
                         ) -> list[float] | None:
    """The row of ``to_controller`` that gives controller input ``name`` from ``states``;
    ``None`` when the name is not one of :data:`CONTROLLER_INPUT_ROWS` or a state it needs is
    missing."""
    coeffs = CONTROLLER_INPUT_ROWS.get(name)
    if coeffs is None or not all(k in states for k in coeffs):
        return None
    row = [0.0] * len(states)
    for k, c in coeffs.items():
        row[list(states).index(k)] = 1.0 / eta if c == "1/eta" else float(c)
    return row


def _shape(m: Any) -> tuple[int, int]:
    cols = {len(r) for r in m}
    return len(m), (cols.pop() if len(cols) == 1 else (0 if not cols else -1))


def check_estimator(doc: Mapping[str, Any], bad: Callable[[str, Any, str], ProblemError]
                    ) -> None:
    """Check a schema-valid 2.0 document's ``estimator`` against itself and the controller.

    Raises
    ------
    ProblemError
        Built by ``bad(key, value, allowed)``, for the first inconsistency.
    """
    import numpy as np

    est = doc["estimator"]
    ctl, dis, act = doc["controller"], doc["discrete"], doc["actuation"]
    names = {k: [s["name"] for s in est[k]] for k in ("states", "measurements", "inputs")}
    for k, got in names.items():
        if len(got) > MAX_ESTIMATOR_STATES:
            raise bad(f"estimator.{k}", f"{len(got)} signals",
                      f"at most {MAX_ESTIMATOR_STATES}")
        if len(set(got)) != len(got):
            raise bad(f"estimator.{k}", got, "signal names must be unique")
    n, ny, nv = (len(names[k]) for k in ("states", "measurements", "inputs"))
    nc = len(ctl["inputs"])
    for key, shape in (("Phi", (n, n)), ("Gamma", (n, nv)), ("C", (ny, n)), ("M", (n, ny)),
                       ("to_controller", (nc, n))):
        if _shape(est[key]) != shape:
            raise bad(f"estimator.{key}", f"a {_shape(est[key])[0]}-row matrix",
                      f"a {shape[0]} x {shape[1]} matrix ({n} states, {ny} measurements, "
                      f"{nv} inputs, {nc} controller inputs)")
    for key, size in (("x0", n), ("process_std", n), ("measurement_variances", ny)):
        if len(est[key]) != size:
            raise bad(f"estimator.{key}", est[key], f"{size} values, one per "
                      f"{'measurement' if key == 'measurement_variances' else 'state'}")
    ts, tc = est["sample_time_s"], dis["sample_time_s"]
    if abs(ts - tc) > 1e-12 * tc:
        raise bad("estimator.sample_time_s", ts,
                  f"discrete.sample_time_s = {tc!r}: estimator and controller run at the same "
                  "samples")
    Phi, C, M = (np.array(est[k], dtype=float) for k in ("Phi", "C", "M"))
    rho = float(np.abs(np.linalg.eigvals((np.eye(n) - M @ C) @ Phi)).max(initial=0.0))
    if not rho < 1.0:
        raise bad("estimator.M", f"error dynamics of spectral radius {rho!r}",
                  "a gain whose error dynamics (I - M C) Phi are stable (spectral radius < 1)")
    if abs(rho - est["error_spectral_radius"]) > 1e-9 * max(rho, 1e-300):
        raise bad("estimator.error_spectral_radius", est["error_spectral_radius"],
                  f"the spectral radius of (I - M C) Phi, {rho!r}")
    rip = est["ripple"]
    if rip is not None:
        for key in ("angle_state", "observation_state"):
            if rip[key] not in names["states"]:
                raise bad(f"estimator.ripple.{key}", rip[key], "one of estimator.states")
        if rip["angle_state"] == rip["observation_state"]:
            raise bad("estimator.ripple.observation_state", rip["observation_state"],
                      "a state other than the crank angle")
    # Each controller input by its definition: a file cannot feed the controller another
    # estimate than the signal its gain was designed for.
    for i, s in enumerate(ctl["inputs"]):
        want = controller_input_row(s["name"], names["states"], act["eta"])
        if want is None:
            raise bad(f"controller.inputs[{i}].name", s["name"],
                      "an input the estimator gives: one of "
                      f"{', '.join(CONTROLLER_INPUT_ROWS)} (from the states it names)")
        got = est["to_controller"][i]
        if not all(abs(a - b) <= 1e-12 * max(1.0, abs(b)) for a, b in zip(got, want,
                                                                           strict=True)):
            raise bad(f"estimator.to_controller[{i}]", got,
                      f"the row {want} that gives {s['name']} from the estimated states")
