"""The catalogue's results as recorded before a restructuring, and the rule that compares them.

``tests/data/baseline/<problem>.json`` holds each catalogue problem's ``result.json`` as hevopt
wrote it when the baseline was recorded, less what changes from run to run (wall times, hashes
of the output files, versions, absolute paths). :func:`differences` compares a new result with
it: every number to 1e-9 relative (1e-12 absolute), strings and booleans exactly, every key of
the baseline present. A torque OCP's numbers depend on the solver's path, so for those results
(and for the optimal-control strategies of a comparison) only the objectives and the peak
accelerations are compared, to IPOPT's tolerance.

Record anew (only when a change of numbers is intended, and say why in the commit), with the
BLAS settings the suite runs on (tests/conftest.py)::

    OPENBLAS_CORETYPE=Haswell OPENBLAS_NUM_THREADS=1 hevopt solve problems/X.toml --out OUT_DIR
    python tests/catalogue_baseline.py OUT_DIR...   # folders written by `hevopt solve`
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

DATA = Path(__file__).resolve().parent / "data" / "baseline"

RTOL, ATOL = 1e-9, 1e-12
OCP_RTOL = 1e-6
"""IPOPT's ``tol`` is 1e-8 on a scaled objective; 1e-6 relative is within what it promises."""

VOLATILE = re.compile(r"(^|_)(wall|real_time_factor|created_utc)"
                      r"|^(outputs|generator|versions|vehicle_digest)$")
"""Keys whose values change from run to run (timings, file hashes, versions; the vehicle's
digest, a hash of its parameters, which gained the vehicle plant's tables after the baseline);
and below a ``stats`` table, every key in seconds (``*_s``: how long a phase took) and where work ran
(``prepare``, ``sweep``: which process solved which OCP, or none when an earlier solve in the
same process was re-used)."""

PLACEMENT = {"prepare", "sweep"}

KEPT_S = {"crank_time_s", "free_crank_time_s"}
"""Keys in seconds below a ``stats`` table that are results, not timings (a cranking time)."""

LMI_RTOL = 2e-2
"""An LMI gain is the solution of a semidefinite program that is flat near its optimum: Clarabel
reaches it to its tolerance along a path that depends on the CPU's floating point (on one
machine the chain's LMIs stall and are solved again with other settings, see
``hevopt.lmi._CLARABEL_RETRIES``). Across machines the gain bound moved by 1e-4 relative, the
poles by 7e-4 and the regions' worst margin by 0.9 %: an LMI result's numbers are compared to
2 %; its verdicts (booleans, statuses) exactly."""

OCP_PATH = re.compile(r"(^|\.)(ocp|ocp_feedback)(\.|$)")
OCP_COMPARED = re.compile(r"(objective|peak_abs_accel)")

RENAMED: dict[str, tuple[tuple[str, str], ...]] = {
    # a gain-tuning result's "zeta" meant the elastic mode's damping ratio (root locus) and the
    # least damping of all poles (LMI): each now says which
    "root-locus": ((r"(^|\.)zeta$", r"\1elastic_zeta"),),
    "lmi": ((r"^(open_loop|closed_loop)\.zeta$", r"\1.pole_damping_min"),),
}
"""Per ``method``: (pattern, replacement) of key paths a restructuring renamed (same meaning)."""

REWORDED = {"chain_check.note"}
"""Free-text notes whose wording was changed on purpose (they named another vehicle's modes)."""

SOLVER_STATUS = re.compile(r"^(ocp|ocp\.phases\[\d+\](\.points\[\d+\])?|pareto\[\d+\]|gain\.nlp)"
                           r"\.status$")
"""Where a torque-OCP result (or a gain-tuning result's NLP) had the solver's own word under
``status`` (``Solve_Succeeded``; the sweep phase's ``k of n points solved``): that word is now
``solver_status`` beside it, and ``status`` is the :class:`hevopt.records.Status` word."""

SOLVER_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _status_word(old: str) -> str:
    """The :class:`hevopt.records.Status` word for an old ``status`` of :data:`SOLVER_STATUS`."""
    if old in SOLVER_SUCCESS:
        return "solved"
    if old == "no solution":
        return old
    m = re.fullmatch(r"(\d+) of (\d+) points solved", old)
    if m:
        return "solved" if m[1] == m[2] else "no solution"
    return "infeasible" if "infeasib" in old.lower() else "failed"


def upgraded(baseline: dict[str, Any]) -> dict[str, Any]:
    """``baseline`` with the statuses of :data:`SOLVER_STATUS` moved as today's results have
    them (the old word in ``solver_status``, the :class:`hevopt.records.Status` word in
    ``status``); a result that has ``solver_status`` already is returned as it is."""
    if baseline.get("kind") != "torque-ocp":
        return baseline

    def move(d: dict[str, Any]) -> dict[str, Any]:
        if "solver_status" in d and d["status"] == "no solution":
            return d  # a pareto point without a solution had both already
        old = d["status"]
        out = dict(d, status=_status_word(old))
        out["solver_status"] = None if old == "no solution" else old
        return out

    doc = json.loads(json.dumps(baseline))
    if "solver_status" in doc["ocp"]:
        return doc
    doc["ocp"] = move(doc["ocp"])
    phases = []
    for ph in doc["ocp"].get("phases", []):
        ph = move(ph)
        if "points" in ph:
            ph["points"] = [move(q) for q in ph["points"]]
        phases.append(ph)
    doc["ocp"]["phases"] = phases
    doc["pareto"] = [move(r) for r in doc.get("pareto", [])]
    return doc


def _status_differences(baseline: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """The old solver words of :data:`SOLVER_STATUS` against today's ``solver_status``, and
    today's ``status`` where the old word was a success."""
    out = []
    flat = dict(_leaves(strip(baseline)))
    for path, old in flat.items():
        if not SOLVER_STATUS.match(path):
            continue
        where = path[: -len(".status")]
        new_word = got.get(f"{where}.solver_status")
        if f"{where}.solver_status" in flat:  # recorded as results have them now: both words
            want = flat[f"{where}.solver_status"]
            if new_word != want:
                out.append(f"{where}.solver_status: {new_word!r} against the baseline's {want!r}")
            if got.get(path) != old:
                out.append(f"{path}: {got.get(path)!r} against the baseline's {old!r}")
            continue
        if old == "no solution":
            if got.get(path) != "no solution":
                out.append(f"{path}: {got.get(path)!r} against the baseline's 'no solution'")
            continue
        if new_word != old:
            out.append(f"{where}.solver_status: {new_word!r} against the baseline's status {old!r}")
        if _status_word(old) == "solved" and got.get(path) != "solved":
            out.append(f"{path}: {got.get(path)!r}, 'solved' expected (the baseline's {old!r})")
    return out


def strip(doc: Any, in_stats: bool = False) -> Any:
    """``doc`` without its volatile keys and absolute paths."""
    if isinstance(doc, dict):
        return {k: strip(v, k == "stats" or in_stats) for k, v in doc.items()
                if not (VOLATILE.search(k) or (in_stats and ((k.endswith("_s") and k not in KEPT_S)
                                                            or k in PLACEMENT)))}
    if isinstance(doc, list):
        return [strip(v, in_stats) for v in doc]
    if isinstance(doc, str) and doc.startswith("/"):
        return "<path>"
    return doc


def _pole_sets(doc: Any, key: str = "") -> Any:
    """``doc`` with every list of poles (``[re, im]`` pairs under a key naming poles) in one
    order: eigenvalues come out of LAPACK in an order that differs between CPUs, and a set of
    poles is the same set in any order."""
    if isinstance(doc, dict):
        return {k: _pole_sets(v, k) for k, v in doc.items()}
    if isinstance(doc, list):
        if "poles" in key and doc and all(
                isinstance(p, list) and len(p) == 2 and all(isinstance(x, int | float) for x in p)
                for p in doc):
            return sorted(doc, key=lambda p: (round(p[0], 6), round(p[1], 6)))
        return [_pole_sets(v, key) for v in doc]
    return doc


def _leaves(doc: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, doc


def _close(a: Any, b: Any, rtol: float) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, int | float):
        return a == b
    if not isinstance(b, int | float):
        return False
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= ATOL + rtol * max(abs(a), abs(b))


def differences(baseline: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between a recorded result and a new one (empty: the same)."""
    ocp_kind = baseline.get("kind") == "torque-ocp"
    lmi_kind = baseline.get("method") == "lmi"
    renames = RENAMED.get(str(baseline.get("method")), ())
    got = dict(_leaves(_pole_sets(strip(new))))
    out = _status_differences(baseline, got)
    for path, want in _leaves(_pole_sets(strip(baseline))):
        is_ocp = ocp_kind or bool(OCP_PATH.search(path))
        if (is_ocp and not OCP_COMPARED.search(path)) or path in REWORDED \
                or SOLVER_STATUS.match(path):
            continue
        key = path
        for pattern, replacement in renames:
            key = re.sub(pattern, replacement, key)
        if key not in got:
            out.append(f"{path}: missing (baseline {want!r})")
        elif not _close(want, got[key],
                        OCP_RTOL if is_ocp else LMI_RTOL if lmi_kind else RTOL):
            out.append(f"{path}: {got[key]!r} against the baseline's {want!r}")
    return out


RECORDED = ("crank-ocp", "engine-start-event", "fixed-gain-evaluation", "lmi-chain", "lmi-two-mass",
            "paper-gain-tuning", "paper-start-stop", "paper-two-mass", "robust-gain-tuning",
            "robust-lmi-chain", "stop-ocp")
"""The catalogue problems recorded before the restructuring: each must keep its numbers (a
missing file is a failure, not a skip). Problems added since have none."""


def load(stem: str) -> dict[str, Any] | None:
    """The recorded result of ``problems/<stem>.toml``, if there is one."""
    path = DATA / f"{stem}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def main(folders: list[str]) -> int:
    DATA.mkdir(parents=True, exist_ok=True)
    for folder in map(Path, folders):
        raw = json.loads((folder / "result.json").read_text())
        doc = strip(raw)
        # the digest is left out of comparisons, not out of the record: a result needs it
        if "vehicle_digest" in raw.get("problem", {}):
            doc["problem"]["vehicle_digest"] = raw["problem"]["vehicle_digest"]
        stem = Path(doc["problem"]["file"]).stem
        (DATA / f"{stem}.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
        print(f"recorded {stem}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
