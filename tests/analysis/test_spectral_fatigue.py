"""Spectral fatigue (analysis.spectral_fatigue) against rainflow counting (the ``rainflow``
package, ASTM E1049) of simulated Gaussian processes with the same PSD.

Each process is a sum of cosines with random phases (FFT synthesis) over 50 km, 8
realisations per case; the comparison allows the MC's standard error (2 or 3 of it) plus a
model error: 2 % for narrow band on a narrow-band process (the Rayleigh law is exact in the
limit), 5 % for Dirlik on one broad peak and 15 % on two well separated peaks, where Dirlik's
empirical fit is known to be weakest (the measured errors are in the project's notes).
Narrow band must bound the broadband damage from above.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.spectral_fatigue import SNCurve, dirlik_damage, moments, narrow_band_damage

rainflow = pytest.importorskip("rainflow")

CURVE = SNCurve(m=4.0, s_ref=1.0, n_ref=1e6)
LENGTH = 50_000.0
SEEDS = 8


def _process(psd_of, omega_max, seed):
    """One realisation over LENGTH [m] by FFT synthesis: cosines at Omega_k = 2 pi k /
    LENGTH with amplitudes sqrt(2 G(Omega_k) dOmega) and random phases, sampled at 32
    points per shortest wavelength (the peaks' sampling error is below 0.5 %)."""
    rng = np.random.default_rng(seed)
    ds = 2.0 * math.pi / omega_max / 32.0
    n = int(LENGTH / ds)
    om = 2.0 * math.pi * np.arange(n // 2) / (n * ds)
    amp = np.sqrt(2.0 * psd_of(om) * (om[1] - om[0]))
    coef = np.zeros(n, dtype=complex)
    coef[: n // 2] = amp * np.exp(1j * rng.uniform(0.0, 2.0 * math.pi, n // 2))
    return np.real(np.fft.ifft(coef) * n)


def _rainflow_damage(x, curve):
    return sum(c * (r / curve.s_ref) ** curve.m / curve.n_ref
               for r, c in rainflow.count_cycles(x))


def _mc(psd_of, omega_max, curve):
    """The mean rainflow damage over SEEDS realisations and its standard error."""
    d = np.array([_rainflow_damage(_process(psd_of, omega_max, s), curve)
                  for s in range(SEEDS)])
    return float(np.mean(d)), float(np.std(d, ddof=1) / math.sqrt(SEEDS))


def test_narrow_band_against_rainflow_of_a_narrow_band_process():
    def psd_of(om):
        return np.where((om >= 0.95) & (om <= 1.05), 10.0, 0.0)  # m0 = 1, +-5 % band

    omega = np.linspace(0.95, 1.05, 4001)
    m0, m1, m2, m4 = moments(omega, psd_of(omega))
    nb = narrow_band_damage(m0, m2, CURVE, LENGTH)
    dk = dirlik_damage(m0, m1, m2, m4, CURVE, LENGTH)
    mc, se = _mc(psd_of, 1.05, CURVE)
    assert abs(mc - nb) < 3.0 * se + 0.02 * nb, (mc, se, nb)
    assert abs(dk / nb - 1.0) < 0.02  # Dirlik's narrow-band limit is the Rayleigh one


@pytest.mark.slow  # 20 s each: the rainflow package counts 1.5 million samples in Python
@pytest.mark.parametrize(("name", "psd_of", "omega_max", "dirlik_error"), [
    # one broad peak: Dirlik within 5 %
    ("broad", lambda om: np.exp(-0.5 * ((om - 2.0) / 0.8) ** 2) * (om > 0.1), 6.0, 0.05),
    # two well separated peaks: Dirlik within 15 % (its hardest case)
    ("two-peak", lambda om: (np.exp(-0.5 * ((om - 0.6) / 0.08) ** 2)
                             + 0.3 * np.exp(-0.5 * ((om - 4.0) / 0.4) ** 2)) * (om > 0.1),
     6.0, 0.15),
])
def test_dirlik_against_rainflow_of_broadband_processes_and_narrow_band_above(
        name, psd_of, omega_max, dirlik_error):
    omega = np.linspace(0.1, omega_max, 20001)
    m0, m1, m2, m4 = moments(omega, psd_of(omega))
    nb = narrow_band_damage(m0, m2, CURVE, LENGTH)
    dk = dirlik_damage(m0, m1, m2, m4, CURVE, LENGTH)
    mc, se = _mc(psd_of, omega_max, CURVE)
    assert nb > mc + 2.0 * se  # narrow band is conservative for a broadband process
    assert abs(dk - mc) < 2.0 * se + dirlik_error * mc, (name, dk, mc, se)


def test_moments_of_a_flat_band_in_closed_form():
    omega = np.linspace(1.0, 2.0, 2001)
    m0, m1, m2, m4 = moments(omega, np.full(omega.size, 3.0))
    assert (m0, m1, m2, m4) == pytest.approx((3.0, 4.5, 7.0, 18.6), rel=1e-6)


@pytest.mark.parametrize("key", ["m", "s_ref", "n_ref"])
def test_an_sn_curve_needs_positive_finite_parameters(key):
    values = {"m": 4.0, "s_ref": 1.0, "n_ref": 1e6, key: -1.0}
    with pytest.raises(ValueError, match=key):
        SNCurve(**values)
