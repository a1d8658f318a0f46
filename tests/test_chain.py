"""The torsional chain of Fig. 18: mass matrix, modes, and how they relate to the two-mass model."""

from __future__ import annotations

import numpy as np
import pytest

from hevopt.analysis import chain_modes, resonance_peak
from hevopt.models.driveline import chain_matrices, chain_model, chain_param_vector


def test_mass_matrix_symmetric_positive_definite(vehicle):
    m = chain_matrices(chain_param_vector(vehicle))
    assert np.allclose(m.M, m.M.T)
    assert np.all(np.linalg.eigvalsh(m.M) > 0)
    assert np.allclose(m.K, m.K.T) and np.all(np.linalg.eigvalsh(m.K) > -1e-9)


def test_two_rigid_modes_with_torque_controlled_motors(vehicle):
    """Engine + carrier and ring + wheels + body are tied only by inertia: two rigid modes."""
    assert chain_modes(chain_param_vector(vehicle)).rigid_modes == 2


def test_carrier_held_chain_reproduces_the_two_mass_mode(vehicle, two_mass):
    held = chain_modes(chain_param_vector(vehicle), carrier_held=True)
    peak = resonance_peak(two_mass).freq_hz
    assert held.freq_hz[0] == pytest.approx(peak, rel=0.01)


def test_free_carrier_raises_the_shuffle_mode(vehicle, two_mass):
    free = chain_modes(chain_param_vector(vehicle))
    peak = resonance_peak(two_mass).freq_hz
    assert free.freq_hz[0] > 1.1 * peak
    # the mode shape moves the carrier against the ring
    shape = free.shapes[:, 0]
    assert shape[1] * shape[2] > 0 or abs(shape[1]) > 0.1


def test_mode_shapes_are_mass_orthogonal(vehicle):
    p = chain_param_vector(vehicle)
    modes = chain_modes(p)
    M = chain_matrices(p).M
    G = modes.shapes.T @ M @ modes.shapes
    off = G - np.diag(np.diag(G))
    assert np.max(np.abs(off)) < 1e-9 * np.max(np.abs(np.diag(G)))


def test_linear_model_matches_second_order_form(vehicle):
    """chain_model's accelerations equal M^-1 (F u - C q' - K q) for random states."""
    p = chain_param_vector(vehicle)
    m = chain_matrices(p)
    f = chain_model()
    rng = np.random.default_rng(3)
    eta = vehicle.gear_set.eta
    for _ in range(10):
        q = rng.normal(size=5) * 0.01
        wq = rng.normal(size=5) * 10
        u = rng.normal(size=4) * 50
        x = np.concatenate([[q[0]], [q[0] - q[1], q[2] / eta - q[3], q[3] - q[4]], wq])
        xdot = np.array(f(x, u, p)[0]).ravel()
        acc = np.linalg.solve(m.M, m.F @ u - m.C @ wq - m.K @ q)
        assert np.allclose(xdot[4:], acc, rtol=1e-9, atol=1e-9)


def test_linearization_eigenvalues_match_modes(vehicle):
    from hevopt.analysis import chain_linearization

    p = chain_param_vector(vehicle)
    A, B, C, D = chain_linearization(p)
    assert A.shape == (9, 9) and B.shape == (9, 4) and C.shape[0] == 6
    lam = np.linalg.eigvals(A)
    osc = lam[lam.imag > 1e-6]
    modes = chain_modes(p)
    for wd in modes.damped_freq_hz:
        if wd > 0:
            assert np.min(np.abs(osc.imag / (2 * np.pi) - wd)) < 1e-6
