#!/usr/bin/env bash
# The checks kept out of the test suite: tests marked slow, then every benchmark script
# (each prints its figures against its targets, with baselines measured in the same run).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
export MPLBACKEND=Agg
"$PY" -m pytest -q -m slow
for b in benchmarks/bench_*.py; do
    echo "== $b"
    "$PY" "$b"
done
