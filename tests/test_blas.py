"""The suite runs on one OpenBLAS kernel and one thread (tests/conftest.py), so that its
numbers do not depend on the CPU it runs on."""

from __future__ import annotations

import platform

import pytest

import conftest


def test_the_blas_settings_came_before_any_blas_loaded():
    assert conftest.BLAS_LOADED_BEFORE == []


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 kernels only")
def test_numpy_and_casadi_run_the_fixed_kernel():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import casadi  # noqa: F401  (its OpenBLAS loads with it)
    import numpy as np

    np.ones((4, 4)) @ np.ones((4, 4))
    libs = [d for d in threadpoolctl.threadpool_info() if d["internal_api"] == "openblas"]
    assert libs, "no OpenBLAS loaded"
    for d in libs:
        assert d["num_threads"] == 1, d
        if "avx2" in open("/proc/cpuinfo").read():
            assert d["architecture"] == "Haswell", d
