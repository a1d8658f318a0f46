"""Shared fixtures. Matplotlib runs headless in tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# One BLAS kernel and one thread in every process of the suite (Dask workers and CLI
# subprocesses inherit them), whatever the CPU: OpenBLAS picks its kernels by CPU, and IPOPT's
# path through a torque OCP (MUMPS on that BLAS) then differs between CPUs enough to end in
# another local optimum. The catalogue baselines (tests/catalogue_baseline.py) were recorded
# with these settings; set before numpy or casadi load their BLAS (checked in test_blas.py).
os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
BLAS_LOADED_BEFORE = sorted(m for m in ("numpy", "scipy", "casadi") if m in sys.modules)
"""Libraries that had loaded their BLAS before this file set the kernel (should be none)."""

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# Compiled OCP functions go to a cache of the checkout's, never to the user's home; it is kept
# between runs of the suite (the first compile takes seconds).
os.environ["HEVOPT_JIT_CACHE"] = str(ROOT / ".pytest_cache" / "hevopt-jit")
PROBLEMS = ROOT / "problems"


@pytest.fixture(scope="session")
def vehicle():
    from hevopt.params import load_vehicle

    return load_vehicle(PROBLEMS / "reference-vehicle.toml")


@pytest.fixture(scope="session")
def two_mass(vehicle):
    from hevopt.params import TwoMassParams

    return TwoMassParams.from_vehicle(vehicle)


@pytest.fixture(scope="session")
def tm(two_mass):
    """Short name for the reference two-mass parameters."""
    return two_mass
