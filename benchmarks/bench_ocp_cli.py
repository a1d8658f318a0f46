"""End-to-end time of ``hevopt solve`` on the torque-OCP problems, printed, never asserted.

Run: ``python benchmarks/bench_ocp_cli.py [--problems crank-ocp.toml stop-ocp.toml
paper-start-stop.toml]``

What a user waits for: the OCP (free-time solve and polish, or the given-time solve), the
strategies on the nominal and perturbed plants, the CVODES re-simulation, the Pareto sweep and
the outputs; for the comparison (``paper-start-stop.toml``), the start's and the stop's OCPs
and every strategy on every plant. Each problem is run twice in the same session: with the
second process (the sweep's solves, or the comparison's second event, beside the main solve;
the default on two or more cores), and with ``HEVOPT_WORKERS=0`` (everything in one process,
the baseline). The compiled stage functions come from the cache (a first run fills it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(problem: str, workers: str | None) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    if workers is None:
        env.pop("HEVOPT_WORKERS", None)
    else:
        env["HEVOPT_WORKERS"] = workers
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hevopt.cli", "solve", str(ROOT / "problems" /
                                                                         problem),
                        "--out", tmp, "--quiet"], check=True, env=env, cwd=ROOT)
        wall = time.perf_counter() - t0
        r = json.loads((Path(tmp) / "result.json").read_text())
    if r["kind"] == "compare":
        return {"wall_s": wall, "prepare": r["stats"].get("prepare"),
                "peaks": {f"{ev}.{st}.{lb}": m["peak_abs_accel"]
                          for ev, by in r["robustness"].items() for st, bl in by.items()
                          for lb, m in bl.items()},
                "targets_met": all(t["met"] for by in r["targets"].values()
                                   for t in by.values())}
    st = r["ocp"]["stats"]
    return {"wall_s": wall, "objective": r["ocp"]["objective"],
            "first_solve_iterations": st["first_solve"]["iterations"],
            "polish_iterations": st.get("polish", {}).get("iterations"),
            "sweep": r["stats"].get("sweep"),
            "pareto": [(p["crank_time_s"], p.get("iterations"), p.get("objective"))
                       for p in r["pareto"]],
            "targets_met": all(t["met"] for t in r["targets"].values())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--problems", nargs="+",
                    default=["crank-ocp.toml", "stop-ocp.toml", "paper-start-stop.toml"])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    out = {}
    for prob in args.problems:
        run(prob, "0")  # fills the compiled-function cache if it is cold
        two = run(prob, None)
        one = run(prob, "0")
        if "peaks" in two:
            same = two["peaks"] == one["peaks"]
            out[prob] = {"default": two, "one_process": one, "same_results": same}
            print(f"{prob}: {two['wall_s']:.1f} s with an event's OCP in a second process "
                  f"({two['prepare']}), {one['wall_s']:.1f} s in one process (baseline, same "
                  f"run): {one['wall_s'] / two['wall_s']:.2f}x; same results: {same}; targets "
                  f"met: {two['targets_met']}", flush=True)
            continue
        same = two["pareto"] == one["pareto"] and two["objective"] == one["objective"]
        out[prob] = {"default": two, "one_process": one, "same_results": same}
        print(f"{prob}: {two['wall_s']:.1f} s with the sweep in a second process "
              f"({two['sweep']}), {one['wall_s']:.1f} s in one process (baseline, same run): "
              f"{one['wall_s'] / two['wall_s']:.2f}x; same results: {same}; OCP "
              f"{two['first_solve_iterations']} iterations, polish {two['polish_iterations']}; "
              f"targets met: {two['targets_met']}", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
