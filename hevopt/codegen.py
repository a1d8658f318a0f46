"""C99 export of a gains file: ``hevopt export c GAINS.json --out DIR``.

A small template writes ``<prefix>.h`` and ``<prefix>.c``: the discrete-time controller of the
file (``discrete.state_space``), its mapping to motor torques (``actuation.to_motors``), the
ripple-compensation split and a saturation helper. For a 2.0 file the estimator runs first in
the same ``<prefix>_step``, which then takes the measurements and the known inputs
(:class:`hevopt.runtime.EstimatedController` is its reference). The coefficients are written with 17
significant digits (exact doubles) inside the functions; the only state is the caller's struct:
no allocation, no globals, no libm. The arithmetic is the same as :class:`hevopt.runtime.GainController`
(sums in index order).

A gains file is untrusted input. Only three things from it reach the generated text: finite
numbers (``repr`` of a double), integers (matrix sizes, the delay) and free text, which goes
into comments through :func:`c_comment_text` only. The prefix, the one identifier the user
chooses, is checked by :func:`check_prefix`.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .errors import ProblemError
from .gains import Actuation, Estimator, Gains, Signal, load_gains

__all__ = ["API_FUNCTIONS", "MAX_PREFIX_LENGTH", "c_comment_text", "check_prefix", "export_c",
           "render_c"]

API_FUNCTIONS = ("init", "step", "ripple_compensation", "saturate")
"""The generated functions, ``<prefix>_<name>``: the only symbols the object file defines."""

MAX_PREFIX_LENGTH = 28
"""Longest ``--prefix``: C99 (5.2.4.1) and MISRA C:2012 Rule 5.1 ask only that external names be
distinct within their first 31 characters; ``<prefix>_step`` and ``<prefix>_saturate`` first
differ at the prefix's length + 3."""

MAX_COMMENT_TEXT = 200
"""Longest piece of free text copied into a comment (characters, after escaping)."""

# C99, C11 and C23 keywords (the ones with a leading underscore are caught as reserved anyway).
_C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while alignas alignof bool constexpr false nullptr
    static_assert thread_local true typeof typeof_unqual
""".split())

# Names the C standard reserves (C99 7.1.3, 7.26 and C11 7.31 future library directions) that
# a generated name could hit: functions/types <prefix>_..., macros <PREFIX>_...
_RESERVED_FUNCTION = re.compile(r"(is|to|str|mem|wcs)[a-z]|(atomic|memory_order|cnd|mtx|thrd|tss)_")
_RESERVED_MACRO = re.compile(r"E[0-9A-Z]|(LC|SIG|FE|ATOMIC|TIME)_[A-Z]|SIG[A-Z]|(PRI|SCN)[a-zX]")
_MACROS = ("H", "NX", "NY", "NU", "NM", "NE", "NV", "NC", "SAMPLE_TIME_S")


def check_prefix(prefix: str) -> str:
    """The ``--prefix`` if every name generated from it is a valid, unreserved C identifier.

    Allowed: an ASCII letter, then letters, digits and ``_``, at most :data:`MAX_PREFIX_LENGTH`
    characters, not a C keyword, and no generated name (``<prefix>_init``, ``<PREFIX>_NX``, ...)
    reserved by the C standard (a leading underscore, ``str...``, ``E...``, ``SIG_...``, ...).

    Raises
    ------
    ProblemError
        Naming ``--prefix``, the value and what is allowed.
    """
    def bad(why: str) -> ProblemError:
        return ProblemError("", "--prefix", prefix, why)

    if not isinstance(prefix, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", prefix):
        raise bad("a C identifier is expected: an ASCII letter, then letters, digits and '_'")
    if len(prefix) > MAX_PREFIX_LENGTH:
        raise bad(f"at most {MAX_PREFIX_LENGTH} characters, so that the generated functions differ "
                  "within C99's 31 significant characters")
    if prefix in _C_KEYWORDS:
        raise bad("a C keyword is not a prefix")
    functions = [f"{prefix}_{f}" for f in (*API_FUNCTIONS, "state")]
    macros = [f"{prefix.upper()}_{m}" for m in _MACROS]
    for name in functions:
        if _RESERVED_FUNCTION.match(name):
            raise bad(f"'{name}' is a name the C standard reserves for its library")
    for name in macros:
        if _RESERVED_MACRO.match(name):
            raise bad(f"'{name}' is a macro name the C standard reserves for its headers")
    return prefix


def c_comment_text(text: str, limit: int = MAX_COMMENT_TEXT) -> str:
    """Free text made inert for a ``/* ... */`` comment of generated C.

    Kept: printable ASCII except the backslash. Every other character (newline, controls,
    non-ASCII, backslash) becomes ``<U+XXXX>``. No two of ``*``, ``/`` and ``?`` stay side by
    side (a space goes between them) and none stays at either end (a space is added), and the
    text is cut at ``limit`` characters with ``...``.

    Why this is enough: the C translation phases act on a comment's text only through trigraphs
    (``??/`` is a backslash under ``-std=c99``; every trigraph starts with ``??``), line splicing
    (backslash-newline), the comment's end ``*/`` and, for ``-Wcomment``, a ``/*`` inside it.
    None of these can form inside the text nor with the template's characters around it. The
    result is one line (the template's `` * `` layout holds) and pure ASCII (no bidirectional
    controls, which gcc warns about, no encoding question).
    """
    out = "".join(ch if " " <= ch <= "~" and ch != "\\" else f"<U+{ord(ch):04X}>"
                  for ch in str(text))
    out = re.sub(r"(?<=[*/?])(?=[*/?])", " ", out)
    if out.startswith(("*", "/", "?")):
        out = " " + out
    if out.endswith(("*", "/", "?")):
        out += " "
    if len(out) > limit:
        out = out[: limit - 3] + "..."  # "..." ends it: nothing can pair across the cut
    return out


def _num(v: float) -> str:
    """A double as a C literal that reads back exactly (``repr``); finite values only."""
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(f"a finite coefficient is expected, got {x!r}")
    text = repr(x)
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def _dot(row: Sequence[float], vec: str) -> str:
    # Accumulate left to right from 0.0, as the Python reference does.
    terms = [f"({_num(a)}) * {vec}[{j}]" for j, a in enumerate(row) if a != 0.0]
    expr = "0.0"
    for t in terms:
        expr = f"{expr} + {t}" if expr != "0.0" else f"0.0 + {t}"
    return expr


def render_c(gains: Gains, prefix: str = "hevopt_ctrl") -> tuple[str, str]:
    """The header and source text for a gains file (pure ASCII).

    Raises
    ------
    ProblemError
        For a bad ``prefix`` (see :func:`check_prefix`).
    """
    check_prefix(prefix)
    if gains.estimator is not None:
        return _render_estimated(gains, prefix)
    t = c_comment_text
    ss = gains.discrete.state_space
    act = gains.actuation
    nx, ny, nu = len(ss.A), len(gains.controller.inputs), len(gains.controller.outputs)
    nm = len(act.to_motors)
    P = prefix.upper()
    inputs = ", ".join(f"{s.name} [{s.units}]" for s in gains.controller.inputs)
    outputs = ", ".join(f"{s.name} [{s.units}]" for s in gains.controller.outputs)
    motors = ", ".join(act.motors)
    ts = _num(gains.discrete.sample_time_s)
    unstable = ("\n * WARNING: the file declares an unstable controller (discrete.unstable_ok);"
                "\n * its state can grow without bound." if gains.discrete.unstable_ok else "")
    header = f"""/* {prefix}.h: generated by hevopt from gains file '{t(gains.problem.name)}'
 * (schema {t(gains.schema_version)}, created {t(gains.created_utc)}). Do not edit.
 *
 * Discrete-time controller, sample time {ts} s,
 * {int(gains.discrete.delay_samples)} sample(s) of delay included in the state.{unstable}
 *   inputs  y: {t(inputs)}
 *   outputs u: {t(outputs)}
 *   motors   : {t(motors)} (torque corrections, N m, added to the motors' references)
 * Law: {t(gains.controller.law)}
 *
 * API: call {prefix}_init() once, then {prefix}_step() every sample. The caller owns the
 * state struct; nothing is allocated and there are no globals.
 */
#ifndef {P}_H
#define {P}_H

#define {P}_NX {nx}
#define {P}_NY {ny}
#define {P}_NU {nu}
#define {P}_NM {nm}
#define {P}_SAMPLE_TIME_S {ts}

typedef struct {{
    double x[{max(nx, 1)}];  /* controller state */
}} {prefix}_state;

/* Reset the state to x0. */
void {prefix}_init({prefix}_state *s);

/* One sample: y[{ny}] measured inputs -> u[{nu}] controller outputs and
 * motor_nm[{nm}] motor torque corrections (N m). Updates the state. */
void {prefix}_step({prefix}_state *s, const double y[{ny}], double u[{nu}], double motor_nm[{nm}]);

/* Ripple compensation of Eqs. (19)-(20): motor torques (N m) that cancel an engine torque
 * ripple dT_E_nm at the carrier: motor_nm[0] = k1 dT_E, motor_nm[1] = k2 dT_E. */
void {prefix}_ripple_compensation(double dT_E_nm, double motor_nm[2]);

/* Clip total motor torque commands to the motors' peak torques (N m), in place. */
void {prefix}_saturate(double motor_nm[{nm}]);

#endif /* {P}_H */
"""
    lines = [f"/* {prefix}.c: generated by hevopt. Do not edit. */",
             f'#include "{prefix}.h"', "",
             f"void {prefix}_init({prefix}_state *s)", "{"]
    if nx:
        lines += [f"    s->x[{i}] = {_num(v)};" for i, v in enumerate(ss.x0)]
    else:
        lines.append("    s->x[0] = 0.0;")
    lines += ["}", "",
              f"void {prefix}_step({prefix}_state *s, const double y[{ny}], double u[{nu}], "
              f"double motor_nm[{nm}])", "{"]
    body = [f"    double xn[{nx}];"] if nx else []
    for i in range(nu):
        cx = _dot(ss.C[i], "s->x") if nx else "0.0"
        dy = _dot(ss.D[i], "y")
        body.append(f"    u[{i}] = ({cx}) + ({dy});" if nx else f"    u[{i}] = {dy};")
    for i in range(nx):
        body.append(f"    xn[{i}] = ({_dot(ss.A[i], 's->x')}) + ({_dot(ss.B[i], 'y')});")
    for i in range(nx):
        body.append(f"    s->x[{i}] = xn[{i}];")
    for m in range(nm):
        body.append(f"    motor_nm[{m}] = {_dot(act.to_motors[m], 'u')};")
    # A static gain without delay has no state, a zero gain reads no input: -Wextra would
    # flag the unused parameter.
    code = "\n".join(body)
    unused = [f"    (void){v};" for v, use in (("s", "s->"), ("y", "y[")) if use not in code]
    lines += [*unused, *body]
    lines += ["}", "", *_compensation_and_saturation(prefix, act, nm)]
    return header, "\n".join(lines)


def _ripple_c(est: Estimator) -> list[str]:
    """The ripple estimator's sample, in the order of operations of
    :meth:`hevopt.runtime.EstimatedController._learn` (sums in index order)."""
    rip = est.ripple
    assert rip is not None
    n = 1 + 2 * len(rip.orders)
    names = [s.name for s in est.states]
    ia, io = names.index(rip.angle_state), names.index(rip.observation_state)
    q = _num(rip.coefficient_std_nm * rip.coefficient_std_nm)
    r = _num(rip.observation_std_nm * rip.observation_std_nm)
    out = ["    {",
           f"        double phi[{n}], Pphi[{n}], phiP[{n}], g[{n}], Pn[{n * n}];",
           f"        double th = s->x_hat[{ia}], den = 0.0, innov = 0.0, dh = 0.0;",
           "        double gate = crank_synced ? 1.0 : 0.0;",
           "        int i, j;",
           "        phi[0] = 1.0;"]
    for k, h in enumerate(rip.orders):
        out += [f"        phi[{1 + 2 * k}] = cos(({_num(h)}) * th);",
                f"        phi[{2 + 2 * k}] = sin(({_num(h)}) * th);"]
    out += [f"        for (i = 0; i < {n}; ++i) s->ripple_P[i * {n} + i] = "
            f"s->ripple_P[i * {n} + i] + {q};",
            f"        for (i = 0; i < {n}; ++i) {{",
            "            Pphi[i] = 0.0;",
            f"            for (j = 0; j < {n}; ++j) Pphi[i] += s->ripple_P[i * {n} + j] * phi[j];",
            "        }",
            f"        for (i = 0; i < {n}; ++i) den += phi[i] * Pphi[i];",
            f"        den = den + {r};",
            f"        for (i = 0; i < {n}; ++i) innov += phi[i] * s->ripple_c[i];",
            f"        innov = s->x_hat[{io}] - innov;",
            f"        for (i = 0; i < {n}; ++i) g[i] = gate * Pphi[i] / den;",
            f"        for (i = 0; i < {n}; ++i) s->ripple_c[i] = s->ripple_c[i] + g[i] * innov;",
            f"        for (j = 0; j < {n}; ++j) {{",
            "            phiP[j] = 0.0;",
            f"            for (i = 0; i < {n}; ++i) phiP[j] += s->ripple_P[i * {n} + j] * phi[i];",
            "        }",
            f"        for (i = 0; i < {n}; ++i)",
            f"            for (j = 0; j < {n}; ++j) Pn[i * {n} + j] = "
            f"s->ripple_P[i * {n} + j] - g[i] * phiP[j];",
            f"        for (i = 0; i < {n}; ++i)",
            f"            for (j = 0; j < {n}; ++j) s->ripple_P[i * {n} + j] = "
            f"0.5 * (Pn[i * {n} + j] + Pn[j * {n} + i]);",
            f"        for (i = 0; i < {n}; ++i) dh += phi[i] * s->ripple_c[i];",
            "        *ripple_nm = dh - s->ripple_c[0];",
            "    }"]
    return out


def _render_estimated(gains: Gains, prefix: str) -> tuple[str, str]:
    """:func:`render_c` for a file with an estimator: the step reads measurements."""
    t = c_comment_text
    est = gains.estimator
    assert est is not None
    ss = gains.discrete.state_space
    act = gains.actuation
    ne, ny, nv = len(est.states), len(est.measurements), len(est.inputs)
    nx, nc, nu = len(ss.A), len(gains.controller.inputs), len(gains.controller.outputs)
    nm = len(act.to_motors)
    P = prefix.upper()

    def names(signals: Sequence[Signal]) -> str:
        return t(", ".join(f"{s.name} [{s.units}]" for s in signals))

    ts = _num(gains.discrete.sample_time_s)
    unstable = ("\n * WARNING: the file declares an unstable controller (discrete.unstable_ok);"
                "\n * its state can grow without bound." if gains.discrete.unstable_ok else "")
    rip = est.ripple
    nr = 0 if rip is None else 1 + 2 * len(rip.orders)
    if rip is None:
        ripple_text, libm, ripple_fields = "none.", "", ""
    else:
        ripple_text = (f"engine orders {t(', '.join(f'{h:g}' for h in rip.orders))} and the "
                       f"steady term, on {t(rip.angle_state)} and {t(rip.observation_state)}.")
        libm = "\n * Uses cos() and sin() of <math.h>: link with -lm."
        ripple_fields = (f"\n    double ripple_c[{nr}];  /* ripple estimator: coefficients */"
                         f"\n    double ripple_P[{nr * nr}];  /* ...and their covariance, "
                         "row by row */")
    header = f"""/* {prefix}.h: generated by hevopt from gains file '{t(gains.problem.name)}'
 * (schema {t(gains.schema_version)}, created {t(gains.created_utc)}), estimator of
 * '{t(est.problem.name)}'. Do not edit.
 *
 * Estimator and controller, sample time {ts} s. Every sample:
 *   x_hat = x_pred + M (y - C x_pred)        (the estimator's correction)
 *   c     = to_controller x_hat               (the controller's inputs)
 *   u     = controller(c), {int(gains.discrete.delay_samples)} sample(s) of delay in its state{unstable}
 *   motor_nm = to_motors u
 *   x_pred = Phi x_hat + Gamma v              (the prediction for the next sample)
 *   measurements y: {names(est.measurements)}
 *   known inputs v: {names(est.inputs)}
 *   estimates x_hat: {names(est.states)}
 *   controller inputs c: {names(gains.controller.inputs)}
 *   outputs u: {names(gains.controller.outputs)}
 *   motors   : {t(", ".join(act.motors))} (torque corrections, N m, added to the motors' references)
 * Law: {t(gains.controller.law)}
 *
 * Ripple estimator: {ripple_text}
 *
 * API: call {prefix}_init() once, then {prefix}_step() every sample with that sample's
 * measurements and the known inputs in force over the period that starts. The caller owns
 * the state struct (it may set x_pred, the prior, after init); nothing is allocated and there
 * are no globals.{libm}
 */
#ifndef {P}_H
#define {P}_H

#define {P}_NE {ne}
#define {P}_NY {ny}
#define {P}_NV {nv}
#define {P}_NC {nc}
#define {P}_NX {nx}
#define {P}_NU {nu}
#define {P}_NM {nm}
#define {P}_SAMPLE_TIME_S {ts}

typedef struct {{
    double x[{max(nx, 1)}];  /* controller state */
    double x_pred[{ne}];  /* estimator: prediction for the next sample */
    double x_hat[{ne}];  /* estimator: the last sample's estimate */{ripple_fields}
}} {prefix}_state;

/* Reset the estimator to its prior x0 and the controller to its x0. */
void {prefix}_init({prefix}_state *s);

/* One sample: y[{ny}] measurements, v[{nv}] known inputs and whether the crank angle is
 * synchronised (nonzero: the ripple estimator learns) -> u[{nu}] controller outputs,
 * motor_nm[{nm}] motor torque corrections (N m) and *ripple_nm, the learnt ripple (N m, 0
 * without a ripple estimator) to add to the engine-ripple model before the ripple
 * compensation. Updates the state. */
void {prefix}_step({prefix}_state *s, const double y[{ny}], const double v[{nv}], int crank_synced,
    double u[{nu}], double motor_nm[{nm}], double *ripple_nm);

/* Ripple compensation of Eqs. (19)-(20): motor torques (N m) that cancel an engine torque
 * ripple dT_E_nm at the carrier: motor_nm[0] = k1 dT_E, motor_nm[1] = k2 dT_E. */
void {prefix}_ripple_compensation(double dT_E_nm, double motor_nm[2]);

/* Clip total motor torque commands to the motors' peak torques (N m), in place. */
void {prefix}_saturate(double motor_nm[{nm}]);

#endif /* {P}_H */
"""
    lines = [f"/* {prefix}.c: generated by hevopt. Do not edit. */",
             *(["#include <math.h>"] if rip is not None else []),
             f'#include "{prefix}.h"', "",
             f"void {prefix}_init({prefix}_state *s)", "{"]
    lines += [f"    s->x[{i}] = {_num(v)};" for i, v in enumerate(ss.x0)] or ["    s->x[0] = 0.0;"]
    lines += [f"    s->x_pred[{i}] = {_num(v)};" for i, v in enumerate(est.x0)]
    lines += [f"    s->x_hat[{i}] = {_num(v)};" for i, v in enumerate(est.x0)]
    if rip is not None:
        p0 = _num(rip.initial_std_nm * rip.initial_std_nm)
        lines += [f"    s->ripple_c[{i}] = 0.0;" for i in range(nr)]
        lines += [f"    s->ripple_P[{i}] = {p0 if i % (nr + 1) == 0 else '0.0'};"
                  for i in range(nr * nr)]
    lines += ["}", "",
              f"void {prefix}_step({prefix}_state *s, const double y[{ny}], const double v[{nv}], "
              "int crank_synced,", f"    double u[{nu}], double motor_nm[{nm}], double *ripple_nm)",
              "{"]
    body = [f"    double e[{ny}];", f"    double c[{nc}];"]
    body += [f"    double xn[{nx}];"] if nx else []
    # the same operations in the same order as hevopt.runtime.EstimatedController
    body += [f"    e[{j}] = y[{j}] - ({_dot(est.C[j], 's->x_pred')});" for j in range(ny)]
    body += [f"    s->x_hat[{i}] = s->x_pred[{i}] + ({_dot(est.M[i], 'e')});" for i in range(ne)]
    body += [f"    c[{i}] = {_dot(est.to_controller[i], 's->x_hat')};" for i in range(nc)]
    ctrl: list[str] = []
    for i in range(nu):
        dy = _dot(ss.D[i], "c")
        ctrl.append(f"    u[{i}] = ({_dot(ss.C[i], 's->x')}) + ({dy});" if nx
                    else f"    u[{i}] = {dy};")
    ctrl += [f"    xn[{i}] = ({_dot(ss.A[i], 's->x')}) + ({_dot(ss.B[i], 'c')});"
             for i in range(nx)]
    ctrl += [f"    s->x[{i}] = xn[{i}];" for i in range(nx)]
    ctrl += [f"    motor_nm[{m}] = {_dot(act.to_motors[m], 'u')};" for m in range(nm)]
    ctrl += _ripple_c(est) if rip is not None else ["    (void)crank_synced;",
                                                    "    *ripple_nm = 0.0;"]
    pred = [f"    s->x_pred[{i}] = ({_dot(est.Phi[i], 's->x_hat')}) + ({_dot(est.Gamma[i], 'v')});"
            for i in range(ne)]
    # a zero controller gain reads no c, a model without inputs no v: -Wextra would flag them
    code = "\n".join(ctrl + pred)
    unused = [f"    (void){name};" for name in ("c", "v") if not re.search(rf"\b{name}\[", code)]
    lines += [*body, *unused, *ctrl, *pred]
    lines += ["}", "", *_compensation_and_saturation(prefix, act, nm)]
    return header, "\n".join(lines)



def _compensation_and_saturation(prefix: str, act: Actuation, nm: int) -> list[str]:
    """The ripple compensation of Eqs. (19)-(20) and the saturation, as every export has them."""
    rc = act.ripple_compensation
    lines = [f"void {prefix}_ripple_compensation(double dT_E_nm, double motor_nm[2])", "{",
             f"    motor_nm[0] = ({_num(rc.k1)}) * dT_E_nm;",
             f"    motor_nm[1] = ({_num(rc.k2)}) * dT_E_nm;", "}", "",
             f"void {prefix}_saturate(double motor_nm[{nm}])", "{"]
    for m, lim in enumerate(act.motor_torque_limits_nm[:nm]):
        lines += [f"    if (motor_nm[{m}] > {_num(lim)}) motor_nm[{m}] = {_num(lim)};",
                  f"    if (motor_nm[{m}] < -{_num(lim)}) motor_nm[{m}] = -{_num(lim)};"]
    return [*lines, "}", ""]

def export_c(gains_path: str | Path, out: str | Path, *, prefix: str = "hevopt_ctrl") -> list[Path]:
    """Validate a gains file and write ``<prefix>.h`` and ``<prefix>.c`` into ``out``.

    Nothing is written unless the prefix and the file are valid; the two files are renamed into
    place together once both are complete.

    Raises
    ------
    ProblemError
        For a bad prefix, an invalid gains file or an output folder that cannot be written.
    """
    check_prefix(prefix)
    gains = load_gains(gains_path)
    header, source = render_c(gains, prefix)
    out = Path(out)
    files = {out / f"{prefix}.h": header, out / f"{prefix}.c": source}
    tmps: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for target, text in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=out)
            tmps.append(Path(tmp))
            with os.fdopen(fd, "w", encoding="ascii", newline="\n") as fh:
                fh.write(text)
        for tmp, target in zip(tmps, files, strict=True):
            os.replace(tmp, target)
    except OSError as exc:
        raise ProblemError(out, "--out", str(out), f"cannot write the C files ({exc.strerror})"
                           ) from None
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
    return list(files)
