"""Receptances of the fe-discrete track across a sleeper bay (:mod:`analysis.bay_average`)
and the bay-averaged prediction built on them (:mod:`analysis.frequency`), against
independent references: the static FE solution (a separate Cholesky solve of K), a dense
complex solve, the Hetényi beam, convergence in mesh length, element size and quadrature.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.bay_average import BayReceptance, bay_phases, bay_receptance, prediction_mesh
from analysis.frequency import predict, sleeper_passing
from ensembles.spec import load_campaign
from taichi_rail.system import assemble
from taichi_rail.tracks import THESIS_MESH, FEDiscreteTrack

WHEELS = np.array([0.0, -3.0])  # bogie-ch6
OMEGA = 2.0 * np.pi * np.array([0.0, 5.0, 30.0, 100.0, 300.0])  # [rad/s]

CASE = """
[campaign]
name = "bay"
seed = 1
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
moving_window = true
[contact]
model = "hertz-linear"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = {speed}
distance = 1500.0
warmup = 800.0
"""


def _at(track: FEDiscreteTrack, points: np.ndarray) -> BayReceptance:
    """A receptance object at arbitrary contact points (n_s, n_w) [m] of ``track``."""
    pts = np.atleast_2d(points)
    return BayReceptance(track, np.zeros(pts.shape[0]), np.full(pts.shape[0], 1 / pts.shape[0]),
                         pts)


def test_static_limit_is_the_static_fe_flexibility():
    """R(0; s) = the deflection of FEDiscreteTrack.static_response (solveh_banded on K, a
    separate code path) per unit load, at a sleeper, mid-bay and between, for the point and
    the cross receptance 3 m apart: to round-off (1e-10 relative)."""
    track = FEDiscreteTrack()
    x0 = float(track.assemble().sleeper_x[35])
    for s in (0.0, 0.07, 0.15, 0.3, 0.41):
        pts = np.array([x0 + s, x0 + s - 3.0])
        R = _at(track, pts)(np.zeros(1))[0, 0]
        assert np.max(np.abs(R.imag)) == 0.0
        for j in range(2):
            loads = np.zeros(2)
            loads[j] = 1.0e5
            res = track.static_response(pts, loads)
            np.testing.assert_allclose(R[:, j].real * 1.0e5, res.deflection_at_loads,
                                       rtol=1e-10)


def test_dynamic_receptance_matches_a_dense_complex_solve():
    """On a 6 m track, S^T (K - w² M + i w C)^-1 S by the banded LU equals numpy's dense
    solve at 0-300 Hz (1e-9 relative: round-off of two LU factorisations), with the default
    interior flexibility g(x) on the diagonal."""
    track = FEDiscreteTrack(length=6.0, record_margin=1.0)
    asm = track.assemble()
    pts = np.array([[2.85, 1.1], [3.0, 4.4]])
    br = _at(track, pts)
    got = br(OMEGA)
    for k, w in enumerate(OMEGA):
        D = asm.K - w**2 * asm.M + 1j * w * asm.C
        for q in range(2):
            S = track.contact_matrix(pts[q])
            ref = S.T @ np.linalg.solve(D, S.astype(complex))
            ref += np.diag(track.local_flexibility(pts[q]))  # the default's interior part
            np.testing.assert_allclose(got[k, q], ref, rtol=1e-9, atol=1e-9 * abs(ref[0, 0]))


def test_mid_bay_is_softer_than_over_a_sleeper_and_the_mean_is_near_hetenyi():
    """Static point flexibility: mid-bay 4.4 % above over a sleeper (the rail bends between
    supports), and the bay mean 1.073e-8 m/N, 5.1 % above Hetényi's lambda/(2 kappa) for an
    Euler beam on the smeared foundation kappa = (k_pad k_ballast/(k_pad + k_ballast))/bay
    (1.021e-8 m/N): the FE rail also shears and rests on discrete supports, which the
    closed form does not have; a 10 % tolerance covers that and catches a wrong factor."""
    track = FEDiscreteTrack()
    x0 = float(track.assemble().sleeper_x[35])
    R = _at(track, np.array([[x0], [x0 + 0.3]]))(np.zeros(1))[0, :, 0, 0].real
    assert R[1] / R[0] - 1.0 == pytest.approx(0.0441, abs=0.002)
    mean = bay_receptance(track, np.zeros(1)).mean(np.zeros(1))[0, 0, 0].real
    kappa = track.k_pad * track.k_ballast / (track.k_pad + track.k_ballast) / track.bay
    lam = (kappa / (4.0 * track.EI)) ** 0.25
    assert mean / (lam / (2.0 * kappa)) - 1.0 == pytest.approx(0.05, abs=0.05)


def test_receptance_converges_in_mesh_length():
    """42 m (the time domain's mesh) against 84 m: equal to 1e-5 up to 300 Hz (the deflection
    basin and the damped waves die out within the 19.5 m to either end)."""
    base = FEDiscreteTrack()
    ref = bay_receptance(base, WHEELS).mean(OMEGA)
    long = bay_receptance(dataclasses.replace(base, length=84.0), WHEELS).mean(OMEGA)
    err = np.max(np.abs(long - ref), axis=(1, 2)) / np.abs(ref[:, 0, 0])
    assert np.all(err < 1e-5), err


def test_receptance_converges_in_element_size():
    """2, 4, 8 and 16 elements per bay without the interior flexibility: the bay-mean
    static flexibility rises 1.3, 1.9 and 2.2 % above 2 elements (the coarse shape
    functions miss the in-element flexibility, docs/model.md §5.4), each refinement's step
    at most 0.6 of the previous one."""
    base = FEDiscreteTrack(**THESIS_MESH)
    f = [bay_receptance(dataclasses.replace(base, elements_per_bay=e), WHEELS)
         .mean(np.zeros(1))[0, 0, 0].real for e in (2, 4, 8, 16)]
    steps = np.abs(np.diff(f))
    assert np.all(steps[1:] <= 0.6 * steps[:-1]), f
    assert f[-1] / f[0] - 1.0 == pytest.approx(0.022, abs=0.003)


def test_bay_phases_split_at_every_wheels_element_boundaries():
    """Pieces end where any wheel meets a node; the weights sum to 1, and the bay average of
    R(0; s) by 4 Gauss points per piece equals a 600-point trapezoid rule to 1e-6 (the
    trapezoid's O(h²) error at the kinks)."""
    s, w = bay_phases(0.6, 2, np.array([0.0, -2.5]))
    assert s.size == 4 * 4 and np.sum(w) == pytest.approx(1.0, abs=1e-15)
    assert np.all((s > 0) & (s < 0.6))
    s2, _ = bay_phases(0.6, 2, np.array([0.0, -3.0]))
    assert s2.size == 2 * 4  # 3 m = 5 bays: both wheels meet nodes together
    br = bay_receptance(FEDiscreteTrack(), np.array([0.0, -2.5]))
    gauss = br.mean(np.zeros(1))[0].real
    x0 = br.points[0, 0] - br.phases[0]
    grid = np.arange(600) * 0.6 / 600
    trap = _at(br.track, x0 + grid[:, None] + np.array([0.0, -2.5])[None, :])(np.zeros(1))[0]
    np.testing.assert_allclose(gauss, trap.mean(axis=0).real, rtol=1e-6)


def test_prediction_mesh_fits_a_long_train():
    """A 40 m wheel group gets a mesh >= 40 + 2 x 15 m; the default bogie keeps 42 m."""
    track = FEDiscreteTrack(moving_window=True)
    assert prediction_mesh(track, WHEELS).length == 42.0
    long = prediction_mesh(track, np.array([0.0, -40.0]))
    assert long.length >= 70.6 and not long.moving_window


@pytest.mark.parametrize("speed", [20.0, 60.0])
def test_sleeper_passing_converges_in_harmonics(speed):
    """The sleeper-passing RMS summed to 1, 2 and 4 kHz: within 1 % and 0.15 %."""
    lin = assemble(load_campaign(CASE.format(speed=speed)).cases[0].system)
    track = load_campaign(CASE.format(speed=speed)).cases[0].system.track
    rms = [sleeper_passing(lin, track, int(f * 0.6 / speed))[0].rms for f in (1e3, 2e3, 4e3)]
    assert abs(rms[1] / rms[0] - 1) < 1e-2 and abs(rms[2] / rms[1] - 1) < 1.5e-3, rms


def test_sleeper_passing_equivalent_irregularity_is_the_static_deflection_variation():
    """The harmonics' irregularity amplitudes come from the static rail deflection under the
    two static loads over a bay; their RMS equals that of the deflection itself (Parseval)
    to 1e-6."""
    case = load_campaign(CASE.format(speed=40.0)).cases[0]
    lin = assemble(case.system)
    sp = sleeper_passing(lin, case.system.track, harmonics=200)
    br = bay_receptance(case.system.track, WHEELS, points=256)
    w = br.static_deflection(lin.static_loads)[:, 0]
    mean = np.sum(br.weights * w)
    rms = np.sqrt(np.sum(br.weights * (w - mean) ** 2))
    assert np.sqrt(0.5 * np.sum(np.square(sp[0].irregularity))) == pytest.approx(rms, rel=1e-6)


def test_prediction_keys_and_total():
    """predict on fe-discrete: std = sqrt(m0 + sleeper_passing_rms²), sigma_P_random =
    sqrt(m0), first harmonic = the first of the harmonics, frequency c/bay."""
    case = load_campaign(CASE.format(speed=40.0)).cases[0]
    pred = predict(case.system, case.psd)
    for w in pred.wheels:
        j = w.to_json()
        assert j["sigma_P_random"] == pytest.approx(np.sqrt(j["m0"]), rel=1e-15)
        assert j["std"] == pytest.approx(np.hypot(j["sigma_P_random"],
                                                  j["sleeper_passing_rms"]), rel=1e-12)
        assert j["sleeper_passing_first_harmonic"] == j["sleeper_passing_harmonics"][0]
        assert j["sleeper_passing_frequency"] == pytest.approx(40.0 / 0.6)
    assert pred.psd.shape == (pred.route_frequency.size, 2)
