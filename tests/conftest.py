"""Shared fixtures. Matplotlib runs headless in tests."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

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
