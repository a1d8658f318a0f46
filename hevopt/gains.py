"""``gains.json``: tuned controllers as data another runtime can run, with a versioned schema.

A gains file holds, besides its provenance, the three things a runtime (for example generated
C code) needs:

``controller``
    The measured signals ``y`` (name, units, sign), the commanded signals ``u`` and the
    continuous-time gain ``u = gain @ y``. For the paper's relative-speed feedback, ``y`` is
    ``w_rel = theta_d_dot - theta_b_dot`` at the differential (rad/s) and ``u`` is ``T_fb``, the
    torque added at the differential (N m): ``T_fb = -f w_rel`` (Eqs. 31-32, ``T' = T - dT``).
``discrete``
    The difference equation to run every ``sample_time_s``, as a state-space system
    ``u[k] = C x[k] + D y[k]``, ``x[k+1] = A x[k] + B y[k]`` (and, for one input and one output,
    the same as a transfer function in ``z^-1``). The one period of computation delay the design
    was checked with is part of it.
``actuation``
    How ``u`` becomes motor torques: ``[dT_MG1, dT_MG2] = to_motors @ u``. For a torque at the
    differential this is the ring-gear equivalent ``T_r = T / eta`` (Eq. 36) split as a pure ring
    torque (no generalised force on the carrier, so the engine side is left alone):
    ``dT_MG1 = (1 - i02)/(i01 - i02) T_r``, ``dT_MG2 = -(1 - i01)/(i01 - i02) T_r``. The
    engine-ripple split ``k1, k2`` of Eqs. (19)-(20) is carried along for the same runtime.

Schema 2.0 adds ``estimator``: the discrete Kalman filter the controller runs on when it reads
the car's sensors rather than its own inputs (the matrices in predictor/corrector form, the
measurement vector's and the known inputs' names and units, the sensor set, the sample time,
``to_controller`` from the estimate to the controller's inputs, and optionally the harmonic
ripple estimator's orders and tuning); the rest is 1.0's. A controller on measured signals is
written as 1.0, one with an estimator as 2.0 (which requires the block); both are read.

The schemas ship as ``hevopt/schemas/gains.schema.json`` (1.0) and ``gains-2.schema.json``
(2.0); :func:`validate_file` checks a file against its version's schema and then checks what a
schema cannot (matrix shapes, the discrete controller's DC gain against the continuous gain, the
actuation split against the gear ratios, the parameters' hash; the estimator's:
:mod:`hevopt.gainsest`).
:func:`load_gains` returns a frozen :class:`Gains`; ``Gains.to_dict()`` gives back exactly the
file's data, so ``write_gains(p, load_gains(p))`` rewrites a file byte for byte.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import functools
import hashlib
import json
import math
import platform
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from .errors import ProblemError
from .requirements import RegionSpec  # re-exported: hevopt.gains.RegionSpec stays importable
from .strictjson import check_tree, json_path, read_json

__all__ = [
    "ESTIMATOR_SCHEMA_VERSION",
    "SCHEMA_VERSION",
    "SCHEMA_VERSIONS",
    "Actuation",
    "Controller",
    "Discrete",
    "Estimator",
    "EstimatorProblem",
    "Gains",
    "Generator",
    "ModelInfo",
    "ProblemInfo",
    "RegionSpec",
    "RequirementsInfo",
    "RippleLearning",
    "RippleSplit",
    "Signal",
    "StateSpace",
    "TransferFunction",
    "Vertex",
    "check_document",
    "load_gains",
    "parameters_digest",
    "schema",
    "utc_now",
    "validate_file",
    "versions",
    "write_gains",
]

SCHEMA_VERSION = "1.0"
"""Version of the gains format written for a controller on measured signals."""

ESTIMATOR_SCHEMA_VERSION = "2.0"
"""Version written for a controller that runs on a state estimator (the ``estimator`` block)."""

SCHEMA_VERSIONS = (SCHEMA_VERSION, ESTIMATOR_SCHEMA_VERSION)
"""The versions this hevopt reads: 1.0 files are read unchanged, 2.0 adds ``estimator``."""

_SCHEMA_FILES = {"1.0": "gains.schema.json", "2.0": "gains-2.schema.json"}

Matrix = tuple[tuple[float, ...], ...]


# ---------------------------------------------------------------------------------------------
# the format as frozen dataclasses (field order = key order in the file)

@dataclass(frozen=True)
class Signal:
    """A controller input or output: identifier, SI units, what it is, which way is positive."""

    name: str
    units: str
    definition: str
    sign: str


@dataclass(frozen=True)
class Generator:
    """What wrote the file: ``hevopt`` and its version, and the versions of its dependencies."""

    name: str
    version: str
    versions: Mapping[str, str]


@dataclass(frozen=True)
class ProblemInfo:
    """The problem the gains were tuned for."""

    name: str
    file: str
    kind: str
    method: str
    objective: str


@dataclass(frozen=True)
class Vertex:
    """One parameter vertex of a robust design."""

    label: str
    parameters: Mapping[str, float]


@dataclass(frozen=True)
class ModelInfo:
    """The design model, its parameters (SI) and their hash, and the vehicle's hash."""

    name: str
    vehicle: str
    vehicle_digest: str
    parameters: Mapping[str, float]
    parameter_units: Mapping[str, str]
    parameters_digest: str
    vertices: tuple[Vertex, ...]


@dataclass(frozen=True)
class Controller:
    """The continuous-time law ``u = gain @ y`` (``gain``: outputs x inputs)."""

    type: str
    law: str
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    gain: Matrix
    gain_units: tuple[tuple[str, ...], ...]
    f: float | None


@dataclass(frozen=True)
class RippleSplit:
    """Engine-ripple compensation split, Eqs. (19)-(20): ``dT_MG1 = k1 dT_E``, ``dT_MG2 = k2 dT_E``."""

    k1: float
    k2: float
    law: str


@dataclass(frozen=True)
class Actuation:
    """From controller outputs to motor torque corrections: ``dT_motors = to_motors @ u``."""

    output_location: str
    motors: tuple[str, ...]
    to_motors: Matrix
    eta: float
    ring_factor: float
    motor_split_per_ring_torque: tuple[float, ...] | None
    i01: float
    i02: float
    motor_torque_limits_nm: tuple[float, ...]
    ripple_compensation: RippleSplit


@dataclass(frozen=True)
class StateSpace:
    """Discrete controller ``u[k] = C x[k] + D y[k]``, ``x[k+1] = A x[k] + B y[k]``, ``x[0] = x0``."""

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix
    x0: tuple[float, ...]


@dataclass(frozen=True)
class TransferFunction:
    """SISO difference equation in ``z^-1``: ``den(z^-1) u = num(z^-1) y``, ``den[0] = 1``."""

    num: tuple[float, ...]
    den: tuple[float, ...]


@dataclass(frozen=True)
class Discrete:
    """The controller as run at ``sample_time_s`` (s), with ``delay_samples`` of delay.

    ``unstable_ok`` is the file's optional declaration that ``state_space.A`` may have a
    spectral radius >= 1; ``None`` when the key is absent (read as false).
    """

    sample_time_s: float
    delay_samples: int
    method: str
    state_space: StateSpace
    transfer_function: TransferFunction | None
    difference_equation: str
    unstable_ok: bool | None = dataclasses.field(default=None, metadata={"omit_if_none": True})


@dataclass(frozen=True)
class RequirementsInfo:
    """What was asked: the requirement values (``None`` when not given) and their regions."""

    max_overshoot: float | None
    max_settling_time_s: float | None
    min_damping: float | None
    max_natural_hz: float | None
    max_gain: float | None
    regions: tuple[RegionSpec, ...]


@dataclass(frozen=True)
class EstimatorProblem:
    """The observer-design problem the estimator of a 2.0 file was designed by."""

    name: str
    file: str
    kind: str


@dataclass(frozen=True)
class RippleLearning:
    """The harmonic ripple estimator of a 2.0 file's estimator (a recursive least squares in
    crank angle, :mod:`hevopt.estimation.ripple`), run after the filter's correction."""

    type: str
    law: str
    orders: tuple[float, ...]
    angle_state: str
    observation_state: str
    coefficient_std_nm: float
    observation_std_nm: float
    initial_std_nm: float


@dataclass(frozen=True)
class Estimator:
    """The Kalman filter a 2.0 file's controller runs on (predictor/corrector form).

    Every sample ``k``: ``x_hat = x_pred + M (y - C x_pred)`` on the measurements ``y``; the
    controller's inputs are ``to_controller @ x_hat``; ``x_pred = Phi x_hat + Gamma v`` with
    ``v`` the known inputs in force over the period that starts; ``x_pred = x0`` at first.
    """

    type: str
    law: str
    problem: EstimatorProblem
    sample_time_s: float
    states: tuple[Signal, ...]
    measurements: tuple[Signal, ...]
    inputs: tuple[Signal, ...]
    sensors: Mapping[str, Any]
    measurement_variances: tuple[float, ...]
    process_std: tuple[float, ...]
    Phi: Matrix
    Gamma: Matrix
    C: Matrix
    M: Matrix
    x0: tuple[float, ...]
    to_controller: Matrix
    error_spectral_radius: float
    ripple: RippleLearning | None


@dataclass(frozen=True)
class Gains:
    """A gains file (schema version 1.0, or 2.0 with an estimator) as a frozen dataclass.

    ``achieved`` is a read-only mapping of what the design reached (at least
    ``requirements_met``, ``poles``, ``min_damping``, ``settling_time_s`` and the discrete-time
    ``discrete_requirements_met``, ``discrete_poles_z``, ``discrete_poles_s``; complex numbers
    as ``[re, im]``).
    """

    schema_version: str
    format: str
    created_utc: str
    generator: Generator
    problem: ProblemInfo
    model: ModelInfo
    controller: Controller
    actuation: Actuation
    discrete: Discrete
    requirements: RequirementsInfo
    achieved: Mapping[str, Any]
    estimator: Estimator | None = dataclasses.field(default=None,
                                                    metadata={"omit_if_none": True})

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data, exactly what :func:`write_gains` writes."""
        return _thaw(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Gains:
        """Build from JSON data; call :func:`check_document` first for a validated file."""
        return _build(cls, data)


# ---------------------------------------------------------------------------------------------
# generic conversion between the dataclasses and JSON data

def _freeze(v: Any) -> Any:
    if isinstance(v, Mapping):
        return types.MappingProxyType({str(k): _freeze(x) for k, x in v.items()})
    if isinstance(v, list | tuple):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        if isinstance(v, RegionSpec):
            return v.to_dict()
        return {f.name: _thaw(getattr(v, f.name)) for f in dataclasses.fields(v)
                if not (f.metadata.get("omit_if_none") and getattr(v, f.name) is None)}
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_thaw(x) for x in v]
    return v


@functools.lru_cache(maxsize=64)  # one entry per format dataclass (about 15)
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _convert(tp: Any, v: Any) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if v is None:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], v)
    if dataclasses.is_dataclass(tp):
        return _build(tp, v)
    if origin is tuple:
        item = args[0]
        return tuple(_convert(item, x) for x in v)
    if origin is Mapping or tp is Mapping:
        return _freeze(v)
    if tp is float:
        return float(v)
    if tp is int:
        return int(v)
    if tp is bool:
        return bool(v)
    return v


def _build(cls: type, data: Mapping[str, Any]) -> Any:
    hints = _hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in data:
            kwargs[f.name] = _convert(hints[f.name], data[f.name])
    return cls(**kwargs)


# ---------------------------------------------------------------------------------------------
# schema and validation

@functools.lru_cache(maxsize=2)
def schema(version: str = SCHEMA_VERSION) -> dict[str, Any]:
    """The JSON Schema of gains files of ``version`` (one of :data:`SCHEMA_VERSIONS`) shipped
    with the package (``schemas/gains.schema.json``, ``schemas/gains-2.schema.json``)."""
    text = (resources.files("hevopt") / "schemas" / _SCHEMA_FILES[version]).read_text("utf-8")
    return json.loads(text)


def _shape(m: Any) -> tuple[int, int]:
    rows = len(m)
    cols = {len(r) for r in m}
    if len(cols) > 1:
        return rows, -1
    return rows, (cols.pop() if cols else 0)


def parameters_digest(parameters: Mapping[str, float]) -> str:
    """SHA-256 of a parameter mapping (sorted keys, compact separators), as stored in files."""
    text = json.dumps(dict(parameters), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _close(a: float, b: float, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


MAX_CONTROLLER_STATES = 128
"""Most states a gains file's discrete controller may have (bounds the checks' and C's size)."""


def _check_dynamics(dis: Mapping[str, Any], A: Any, B: Any, C: Any, D: Any, K: Any,
                    bad: Any) -> None:
    """The discrete controller is ``u[k] = K y[k - d]``; its transfer function says the same.

    Compared through impulse responses (Markov parameters ``D, CB, CAB, ...``): an ``n``-state
    system whose response is ``K`` at sample ``d`` and zero at the other samples up to ``d + n``
    is zero at all later ones (Cayley-Hamilton), and two rational transfer functions of orders
    ``n`` and ``m`` that agree on ``n + m + 1`` samples are equal. A DC gain alone would let a
    file drop the delay or add a slow filter.
    """
    import numpy as np

    n, d = A.shape[0], int(dis["delay_samples"])
    tol = {"rtol": 1e-9, "atol": 1e-12 * max(1.0, float(np.abs(K).max(initial=0.0)))}
    tf = dis["transfer_function"]
    if tf is not None:
        if K.shape != (1, 1):
            raise bad("discrete.transfer_function", tf, "null for more than one input or output")
        if tf["den"][0] != 1.0:
            raise bad("discrete.transfer_function.den", tf["den"], "den[0] = 1 (normalised)")
        if max(len(tf["num"]), len(tf["den"])) > n + 1:
            raise bad("discrete.transfer_function", tf,
                      f"at most {n + 1} coefficients for a controller of {n} states")
    steps = d + n + 2 + (n + 1 if tf is not None else 0)
    h, M = [D], B
    for _ in range(1, steps):
        h.append(C @ M)
        M = A @ M
    want = [K if k == d else np.zeros_like(K) for k in range(steps)]
    for k in range(d + n + 1):
        if not np.allclose(h[k], want[k], **tol):
            raise bad("discrete.state_space", f"impulse response {h[k].tolist()} at sample {k}",
                      f"u[k] = controller.gain y[k - {d}]: an impulse response of "
                      f"controller.gain at sample delay_samples = {d} and zero at all others")
    if tf is not None:
        num, den = tf["num"], tf["den"]
        g: list[float] = []
        for k in range(steps):
            acc = num[k] if k < len(num) else 0.0
            for i in range(1, min(len(den), k + 1)):
                acc -= den[i] * g[k - i]
            g.append(acc)
        for k in range(steps):
            if not np.allclose(g[k], h[k][0, 0], **tol):
                raise bad("discrete.transfer_function", tf,
                          f"its impulse response ({g[k]!r} at sample {k}) must equal the state "
                          f"space's ({float(h[k][0, 0])!r})")
    if n and not dis.get("unstable_ok", False):
        rho = float(np.abs(np.linalg.eigvals(A)).max())
        if not rho < 1.0:
            raise bad("discrete.state_space.A", f"spectral radius {rho!r}",
                      "a stable controller (spectral radius < 1); a file that means an unstable "
                      "one says discrete.unstable_ok = true")


def check_document(doc: Any, file: str | Path = "<gains>") -> None:
    """Validate gains data against the schema, then check what the schema cannot express.

    Raises
    ------
    ProblemError
        Naming the file, the JSON path of the first offending value, the value and what is
        allowed.
    """
    import jsonschema

    check_tree(doc, file)  # depth, finite numbers of bounded magnitude: before the schema walks it
    # a 2.0 document is checked against the 2.0 schema; anything else against 1.0's, whose
    # schema_version const then names what is wrong
    ver = doc.get("schema_version") if isinstance(doc, dict) else None
    ver = ver if ver in SCHEMA_VERSIONS else SCHEMA_VERSION
    validator = jsonschema.Draft202012Validator(schema(ver))
    err = jsonschema.exceptions.best_match(validator.iter_errors(doc))
    if err is not None:
        raise ProblemError(file, json_path(err.absolute_path), err.instance,
                           f"schema {ver}: {err.message}")

    def bad(key: str, value: Any, allowed: str) -> ProblemError:
        return ProblemError(file, key, value, allowed)

    ctl, dis, act, mod = doc["controller"], doc["discrete"], doc["actuation"], doc["model"]
    n_in, n_out = len(ctl["inputs"]), len(ctl["outputs"])
    names = [s["name"] for s in ctl["inputs"] + ctl["outputs"]]
    if len(set(names)) != len(names):
        raise bad("controller.inputs", names, "signal names must be unique")
    if _shape(ctl["gain"]) != (n_out, n_in):
        raise bad("controller.gain", ctl["gain"], f"a {n_out} x {n_in} matrix (outputs x inputs)")
    if _shape(ctl["gain_units"]) != (n_out, n_in):
        raise bad("controller.gain_units", ctl["gain_units"], f"a {n_out} x {n_in} table")
    if ctl["type"] == "relative-speed-feedback":
        f = ctl["f"]
        if f is None or (n_in, n_out) != (1, 1) or not _close(ctl["gain"][0][0], -f):
            raise bad("controller.f", f, "relative-speed feedback has one input, one output "
                                         "and gain [[-f]]")
    ss = dis["state_space"]
    n = len(ss["A"])
    for key, shape in (("A", (n, n)), ("B", (n, n_in)), ("C", (n_out, n)), ("D", (n_out, n_in))):
        got = _shape(ss[key])
        ok = got == shape or (0 in shape and got[0] == shape[0] and got[1] in (0, -1))
        if n == 0 and key == "B":
            ok = got[0] == 0
        if not ok:
            raise bad(f"discrete.state_space.{key}", ss[key],
                      f"a {shape[0]} x {shape[1]} matrix ({n} controller states, "
                      f"{n_in} inputs, {n_out} outputs)")
    if len(ss["x0"]) != n:
        raise bad("discrete.state_space.x0", ss["x0"], f"{n} initial states")
    delay = dis["delay_samples"]
    if n != n_in * delay:
        fits = f"delay_samples = {n // n_in}" if n % n_in == 0 else "no delay_samples"
        raise bad("discrete.delay_samples", delay,
                  f"the state space has {n} state{'s' if n != 1 else ''}, a delay line of "
                  f"delay_samples x {n_in} input(s): {fits} fits it")
    if n > MAX_CONTROLLER_STATES:
        raise bad("discrete.state_space.A", f"{n} x {n} matrix",
                  f"at most {MAX_CONTROLLER_STATES} controller states")
    # The discrete controller must have the continuous gain as its DC gain.
    import numpy as np

    A = np.array(ss["A"], dtype=float).reshape(n, n)
    B = np.array(ss["B"], dtype=float).reshape(n, n_in)
    C = np.array(ss["C"], dtype=float).reshape(n_out, n)
    D = np.array(ss["D"], dtype=float).reshape(n_out, n_in)
    try:
        dc = D + C @ np.linalg.solve(np.eye(n) - A, B) if n else D
    except np.linalg.LinAlgError:
        raise bad("discrete.state_space.A", ss["A"], "I - A must be invertible") from None
    K = np.array(ctl["gain"], dtype=float)
    if not np.allclose(dc, K, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(K).max()))):
        raise bad("discrete.state_space", dc.tolist(),
                  f"the DC gain D + C (I - A)^-1 B must equal controller.gain {K.tolist()}")
    _check_dynamics(dis, A, B, C, D, K, bad)
    # Actuation: shapes and consistency with the gear ratios.
    n_mot = len(act["motors"])
    if _shape(act["to_motors"]) != (n_mot, n_out):
        raise bad("actuation.to_motors", act["to_motors"], f"a {n_mot} x {n_out} matrix")
    if len(act["motor_torque_limits_nm"]) != n_mot:
        raise bad("actuation.motor_torque_limits_nm", act["motor_torque_limits_nm"],
                  f"{n_mot} limits, one per motor")
    # Relative tolerances only: with an absolute one, eta = 1e12 let ring_factor = 0 and
    # to_motors = 0 pass as "split x ring_factor" (a controller that never reaches the motors).
    if not _close(act["ring_factor"], 1.0 / act["eta"], atol=0.0):
        raise bad("actuation.ring_factor", act["ring_factor"], "1/eta (Eq. 36)")
    i01, i02 = act["i01"], act["i02"]
    if i01 == i02:
        raise bad("actuation.i02", i02, "a ratio different from i01")
    split = act["motor_split_per_ring_torque"]
    if act["output_location"] == "differential":
        want = [(1 - i02) / (i01 - i02), -(1 - i01) / (i01 - i02)]
        if split is None or n_mot != 2 or not all(map(_close, split, want)):
            raise bad("actuation.motor_split_per_ring_torque", split,
                      f"the pure ring-torque split {want} of i01, i02")
        for r in range(2):
            for c in range(n_out):
                if not _close(act["to_motors"][r][c], want[r] * act["ring_factor"], atol=0.0):
                    raise bad(f"actuation.to_motors[{r}][{c}]", act["to_motors"][r][c],
                              "split x ring_factor for a torque at the differential")
    else:  # u are the motor torques themselves
        eye = [[1.0 if r == c else 0.0 for c in range(n_out)] for r in range(n_mot)]
        if ctl["type"] == "relative-speed-feedback" or act["to_motors"] != eye:
            raise bad("actuation.to_motors", act["to_motors"],
                      "the identity for output_location 'motors' (u are the motor torques), "
                      "which a relative-speed feedback (a torque at the differential) is not")
    rc = act["ripple_compensation"]
    if not (_close(rc["k1"], i02 / (i01 - i02)) and _close(rc["k2"], -i01 / (i01 - i02))):
        raise bad("actuation.ripple_compensation", rc,
                  "k1 = i02/(i01 - i02), k2 = -i01/(i01 - i02) of i01, i02")
    if parameters_digest(mod["parameters"]) != mod["parameters_digest"]:
        raise bad("model.parameters_digest", mod["parameters_digest"],
                  "the SHA-256 of model.parameters (they were changed after writing)")
    for key, ok in (("poles", True), ("discrete_poles_z", True), ("discrete_poles_s", True)):
        vals = doc["achieved"][key]
        if ok and not all(all(isinstance(x, int | float) and math.isfinite(x) for x in p)
                          for p in vals):
            raise bad(f"achieved.{key}", vals, "finite [re, im] pairs")
    if "estimator" in doc:
        from .gainsest import check_estimator

        check_estimator(doc, bad)


def validate_file(path: str | Path) -> dict[str, Any]:
    """Read a gains file and validate it; returns its data.

    The file is read by :func:`hevopt.strictjson.read_json`: a regular file of bounded size,
    no duplicate keys, finite numbers of magnitude <= 1e12, no deep nesting.

    Raises
    ------
    ProblemError
        For an unreadable file, invalid JSON, a schema violation or an inconsistency, naming the
        file, the key, the value and what is allowed.
    """
    p = Path(path)
    doc = read_json(p)
    if isinstance(doc, dict) and isinstance(doc.get("schema_version"), str):
        major = doc["schema_version"].split(".")[0]
        if major not in {v.split(".")[0] for v in SCHEMA_VERSIONS}:
            raise ProblemError(p, "schema_version", doc["schema_version"],
                               f"this hevopt reads schema versions {', '.join(SCHEMA_VERSIONS)}")
    check_document(doc, p)
    return doc


def load_gains(path: str | Path) -> Gains:
    """Read, validate and return a gains file as a frozen :class:`Gains`.

    ``load_gains(p).to_dict()`` equals the file's JSON data.
    """
    return Gains.from_dict(validate_file(path))


def write_gains(path: str | Path, gains: Gains | Mapping[str, Any]) -> Path:
    """Validate and write a gains file atomically; returns its path."""
    from .results import write_json

    doc = gains.to_dict() if isinstance(gains, Gains) else _thaw(gains)
    check_document(doc, path)
    return write_json(path, doc)


# ---------------------------------------------------------------------------------------------
# provenance helpers

def utc_now() -> str:
    """The current time in UTC as ``YYYY-MM-DDTHH:MM:SS.ffffffZ``."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def versions(*packages: str) -> dict[str, str]:
    """Versions of python, hevopt, casadi, numpy and ``packages`` (read from metadata)."""
    from .version import __version__

    out = {"python": platform.python_version(), "hevopt": __version__}
    for name in ("casadi", "numpy", *packages):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out
