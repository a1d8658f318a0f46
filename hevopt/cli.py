"""``hevopt``: solve design problems, validate and export gains.

Kept thin and light: only argparse and the standard library at start-up; each command imports
what it needs. Exit status 0 on success, 2 on bad input, 3 when a problem has no solution.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hevopt",
        description="Controller design workbench for engine start-stop vibration of dual-motor "
                    "power-split hybrids.",
        epilog="Exit status: 0 success, 2 bad input, 3 no solution (infeasible or failed solve).")
    ap.add_argument("--version", action="version", version=f"hevopt {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("solve", help="solve a problem file and write result.json and figures")
    s.add_argument("problem", type=Path, help="problem file (TOML) with a top-level 'kind'")
    s.add_argument("--out", type=Path, default=None,
                   help="output folder (default: results/<problem name>/)")
    s.add_argument("--quiet", action="store_true", help="no progress display or summary")
    s.add_argument("--no-figures", action="store_true", help="write result files only")
    s.add_argument("--workers", type=_workers, default=None, metavar="N",
                   help="a study's local Dask cluster: N single-threaded worker processes "
                        "(default: one per core; 0 runs in this process)")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run a study on an existing Dask cluster (tcp://HOST:8786)")
    s.add_argument("--resume", action="store_true",
                   help="continue a stopped study from the samples it stored")

    st = sub.add_parser("study", help="work with a study's results")
    stsub = st.add_subparsers(dest="study_command", metavar="COMMAND")
    x = stsub.add_parser("extract", help="write one sample of a study as its own problem file")
    x.add_argument("result", type=Path, help="the study's result.json (or its folder)")
    x.add_argument("sample", type=int, help="the sample's number (samples.csv, worst_sample)")
    x.add_argument("--out", type=Path, default=None,
                   help="folder for the problem file (default: results/<study>-sample-<N>/)")

    i = sub.add_parser("init", help="write a complete, commented problem file of a kind to start from",
                       description="Write a problem file of KIND that solves as written, every key "
                                   "explained, and the vehicle file it names beside it.")
    i.add_argument("kind", metavar="KIND", help="analysis, gain-tuning, event, compare, torque-ocp, "
                                                "study, observer-design, ...")
    i.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="the problem file (default: KIND.toml in the current folder)")
    i.add_argument("--vehicle", nargs="?", const="vehicle.toml", default=None, metavar="FILE",
                   help="name of the vehicle file written beside it, a copy of the reference vehicle "
                        "to edit (default without this option: reference-vehicle.toml; with it "
                        "and no name: vehicle.toml)")
    i.add_argument("--force", action="store_true", help="overwrite existing files")

    k = sub.add_parser("keys", help="print the keys a problem file of a kind (or a vehicle file) "
                                    "accepts: type, unit, default, allowed values",
                       description="The key reference: every key of KIND's problem files, or of "
                                   "every kind and the vehicle file without KIND.")
    k.add_argument("kind", nargs="?", default=None, metavar="KIND",
                   help="analysis, gain-tuning, event, compare, torque-ocp, study, observer-design "
                        "or vehicle (default: all)")
    k.add_argument("--markdown", action="store_true",
                   help="print docs/reference.md (every kind) instead")

    v = sub.add_parser("validate", help="check a gains.json against its schema, or a problem file")
    v.add_argument("file", type=Path)

    e = sub.add_parser("export", help="export tuned gains to another runtime")
    esub = e.add_subparsers(dest="target", metavar="TARGET")
    c = esub.add_parser("c", help="C99 source and header of the discrete-time controller")
    c.add_argument("gains", type=Path, help="a gains.json written by 'hevopt solve'")
    c.add_argument("--out", type=Path, required=True, help="output folder")
    c.add_argument("--prefix", default="hevopt_ctrl", help="C identifier prefix")
    return ap


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"an integer >= 0 is expected, got {text!r}") from None
    if n < 0 or n > 4096:
        raise argparse.ArgumentTypeError(f"an integer from 0 to 4096 is expected, got {n}")
    return n


def _fail(exc: BaseException) -> int:
    status = getattr(exc, "exit_status", 1)
    print(f"hevopt: error: {exc}", file=sys.stderr)
    return status


def _on_sigterm(signum: int, frame: object) -> None:
    """Kill the local Dask clusters' workers (a sweep's, a study's), remove their scratch
    folders and delete the staged outputs, then die of SIGTERM.

    Python runs this between bytecodes of the main thread, and also within a CasADi solve
    (its IPOPT iterations check for signals). The workers would die with this process anyway
    (see :mod:`hevopt.study.execute`), and a run killed outright leaves staged outputs that
    the next run deletes; this just leaves nothing behind now.
    """
    import os
    import signal

    for name in ("hevopt.study.execute", "hevopt.outputs"):
        mod = sys.modules.get(name)
        if mod is not None:
            mod.abandon_all()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def _solve(args: argparse.Namespace) -> int:
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return _solve_locked(args)
    finally:
        if main_thread:  # None: a handler not set from Python; put the default back
            signal.signal(signal.SIGTERM, signal.SIG_DFL if before is None else before)


def _solve_locked(args: argparse.Namespace) -> int:
    from .outputs import default_out, reserve
    from .problem import kind_module, load_problem

    problem = load_problem(args.problem)
    mod = kind_module(problem.kind)
    out = args.out if args.out is not None else default_out(problem.name, problem.file)
    extra = _execution(args, problem)
    with reserve(out) as folder:  # checked and locked before solving (a minute, for an OCP)
        result = mod.solve(problem, progress=not args.quiet, **extra)
        written = mod.write_outputs(result, out, figures=not args.no_figures)
        if extra:  # the outputs hold every sample now
            from .study.store import SampleStore

            SampleStore.discard(extra["execution"].store)
    if not args.quiet:
        print(mod.summary(result))
        print("wrote: " + ", ".join(str(p) for p in written))
        if folder.removed:
            print(f"removed from {out} (an earlier run's, not written by this one): "
                  + ", ".join(folder.removed))
    return 0


def _execution(args: argparse.Namespace, problem: object) -> dict[str, object]:
    """A study's executor and record store from ``--workers``, ``--scheduler``, ``--resume``."""
    from .errors import ProblemError

    given = [o for o, v in (("--workers", args.workers), ("--scheduler", args.scheduler),
                            ("--resume", args.resume or None)) if v is not None]
    if getattr(problem, "kind", None) != "study":
        if given:
            raise ProblemError(args.problem, given[0], getattr(args, given[0][2:]),
                               "only a study (kind = \"study\") runs on an executor")
        return {}
    from .kinds.study import Execution
    from .outputs import default_out
    from .study.store import store_dir

    out = args.out if args.out is not None else default_out(problem.name, problem.file)  # type: ignore[attr-defined]
    return {"execution": Execution(workers=args.workers, scheduler=args.scheduler,
                                   resume=args.resume, store=store_dir(out))}


def _study(args: argparse.Namespace) -> int:
    if args.study_command != "extract":
        print("hevopt: error: study needs a command, e.g. 'hevopt study extract RESULT SAMPLE'",
              file=sys.stderr)
        return 2
    from .study.extract import extract_sample

    written = extract_sample(args.result, args.sample, args.out)
    print("wrote: " + ", ".join(str(p) for p in written))
    return 0


def _init(args: argparse.Namespace) -> int:
    from .templates import write_template

    written = write_template(args.kind, args.out, vehicle=args.vehicle, force=args.force)
    print("wrote: " + ", ".join(str(p) for p in written))
    problem = args.out if args.out is not None else Path(f"{args.kind}.toml")
    print(f"solve it with: hevopt solve {problem}")
    return 0


def _keys(args: argparse.Namespace) -> int:
    from .keyref import KIND_NAMES
    from .keyref.render import markdown, text

    kinds = (*KIND_NAMES, "vehicle")
    if args.kind is not None and args.kind not in kinds:
        from .errors import ProblemError

        raise ProblemError("", "KIND", args.kind, "one of " + ", ".join(kinds) + " is expected")
    if args.markdown:
        if args.kind is not None:
            print("hevopt: error: --markdown prints every kind: give no KIND", file=sys.stderr)
            return 2
        sys.stdout.write(markdown())
    else:
        sys.stdout.write(text(args.kind))
    return 0


def _validate(args: argparse.Namespace) -> int:
    path: Path = args.file
    if path.suffix == ".toml":
        from .problem import validate_input

        print(validate_input(path))  # a problem with all it includes, or a vehicle file
        return 0
    from .gains import validate_file

    doc = validate_file(path)
    print(f"{path}: valid gains file (schema version {doc['schema_version']})")
    return 0


def _export(args: argparse.Namespace) -> int:
    if args.target != "c":
        print("hevopt: error: export needs a target, e.g. 'hevopt export c GAINS.json --out DIR'",
              file=sys.stderr)
        return 2
    from .codegen import export_c

    written = export_c(args.gains, args.out, prefix=args.prefix)
    print("wrote: " + ", ".join(str(p) for p in written))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hevopt`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return 2
    from .errors import HevoptError

    handlers = {"solve": _solve, "validate": _validate, "export": _export, "study": _study,
                "init": _init, "keys": _keys}
    try:
        return handlers[args.command](args)
    except HevoptError as exc:
        return _fail(exc)
    except KeyboardInterrupt:
        print("hevopt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
