"""Finite-difference quasi-infinite beam (thesis Ch. 5) against closed forms of the infinite
beam: Hetényi (static), the steady moving load and the moving-load receptance (both by the
residue theorem in ``analysis.receptance``)."""

import numpy as np
import pytest

from analysis.receptance import (
    hetenyi_deflection,
    hetenyi_moment,
    moving_load_receptance,
    receptance_matrix,
)
from taichi_rail.errors import ModelError
from taichi_rail.tracks import BeamFDTrack, receptance_from_matrices

LOAD = 100e3


def _static(beam):
    x = beam.node_positions(np.array([0.0]))
    i0 = int(np.argmin(np.abs(x)))
    f = np.zeros(beam.nodes)
    f[i0] = LOAD
    return x, i0, np.linalg.solve(beam.static_stiffness(), f)


@pytest.mark.parametrize(("EI", "kappa"), [(4.5e6, 4.0e7), (6.4e6, 1.0e8)])
def test_static_deflection_and_moment_hetenyi(EI, kappa):
    # docs/model.md §9, §5.3: within 0.5 % near the load. The FD error, O((lambda h)^2): 0.37 % for
    # the default beam (lambda h = 0.12), 0.49 % for the stiffer pair (lambda h = 0.14).
    beam = BeamFDTrack(EI=EI, kappa=kappa)
    x, i0, u = _static(beam)
    near = np.abs(x) <= 1.0
    w = hetenyi_deflection(x, load=LOAD, EI=EI, kappa=kappa)
    assert np.max(np.abs(u[near] - w[near])) <= 0.005 * w[i0]
    _, D2 = beam.difference_operators()
    M = -EI * D2 @ u
    Mref = hetenyi_moment(x, load=LOAD, EI=EI, kappa=kappa)
    assert np.max(np.abs(M[near] - Mref[near])) <= 0.005 * abs(Mref[i0])


def test_static_error_converges_second_order():
    errs = []
    for nodes in (101, 201, 401):
        beam = BeamFDTrack(nodes=nodes)
        x, i0, u = _static(beam)
        errs.append(abs(u[i0] / hetenyi_deflection(0.0, load=LOAD, EI=beam.EI,
                                                   kappa=beam.kappa) - 1))
    order = np.polyfit(np.log([0.2, 0.1, 0.05]), np.log(errs), 1)[0]
    assert order == pytest.approx(2.0, abs=0.15)


@pytest.mark.parametrize("speed", [20.0, 60.0, 120.0])
def test_moving_constant_force_steady_state(speed):
    # In the moving frame the steady state is static: K(c) u = P. Against P * alpha(0, x) of
    # the damped infinite beam (wavenumber integral by residues): 0.5 % of the peak over the
    # whole beam (FD error 0.37-0.41 %).
    beam = BeamFDTrack()
    mats = beam.matrices(np.array([0.0]), speed)
    x = beam.node_positions(np.array([0.0]))
    u = np.linalg.solve(mats.K, mats.contact_matrix[:, 0] * LOAD)
    ref = LOAD * moving_load_receptance(0.0, x, speed=speed, EI=beam.EI, mu=beam.mu,
                                        kappa=beam.kappa, gamma=beam.gamma).real
    assert np.max(np.abs(u - ref)) <= 0.005 * np.max(np.abs(ref))
    i0 = int(np.argmin(np.abs(x)))
    assert u[i0 - 1] > u[i0 + 1]  # the bowl lags behind the load (damping)


def test_high_speed_steady_state_20_vs_40_m():
    # §5.3 asks for 40 m / 401 nodes at 250 m/s. For the steady state of the default (heavily
    # damped, beta = 0.87) beam the two lengths agree to 1e-8: the boundary rows see a
    # deflection of e^{-lambda 10 m} ~ 5e-6 of the peak. Both are within 0.6 % of the closed form.
    out = []
    for length, nodes in ((20.0, 201), (40.0, 401)):
        beam = BeamFDTrack(length=length, nodes=nodes)
        mats = beam.matrices(np.array([0.0]), 250.0)
        x = beam.node_positions(np.array([0.0]))
        u = np.linalg.solve(mats.K, mats.contact_matrix[:, 0] * LOAD)
        ref = LOAD * moving_load_receptance(0.0, x, speed=250.0, EI=beam.EI, mu=beam.mu,
                                            kappa=beam.kappa, gamma=beam.gamma).real
        assert np.max(np.abs(u - ref)) <= 0.006 * np.max(np.abs(ref))
        out.append(u[np.argmin(np.abs(x))])
    assert out[0] == pytest.approx(out[1], rel=1e-8)


def test_fd_receptance_close_to_infinite_beam():
    # Harmonic receptance of the FD beam vs the infinite beam at the wheels of bogie-ch5:
    # 0.4 % below 300 rad/s, 0.8 % at 1000 rad/s (Hertz resonances), growing with frequency as
    # (k h)^2 since the FD stencil shortens waves.
    beam = BeamFDTrack()
    wx = np.array([0.0, -2.47])
    mats = beam.matrices(wx, 40.0)
    for w, tol in ((1.0, 0.005), (300.0, 0.005), (1000.0, 0.008)):
        R1 = receptance_from_matrices(mats, np.array([w]))[0]
        R2 = receptance_matrix(w, wx, speed=40.0, EI=beam.EI, mu=beam.mu, kappa=beam.kappa,
                               gamma=beam.gamma)
        assert np.max(np.abs(R1 - R2)) <= tol * np.max(np.abs(R2))


def test_wheels_between_nodes_interpolate():
    beam = BeamFDTrack()
    mats = beam.matrices(np.array([0.0, -2.47]), 10.0)
    S = mats.contact_matrix
    np.testing.assert_allclose(S.sum(axis=0), 1.0)
    assert np.count_nonzero(S[:, 0]) == 1 and np.count_nonzero(S[:, 1]) == 2


def test_matrices_at_rest_are_symmetric():
    mats = BeamFDTrack().matrices(np.array([0.0]), 0.0)
    np.testing.assert_allclose(mats.K, mats.K.T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(mats.C, mats.C.T, atol=0)


def test_beam_too_short_for_wheels():
    with pytest.raises(ModelError, match="track.length"):
        BeamFDTrack(length=5.0, nodes=51).matrices(np.array([0.0, -13.0]), 10.0)
