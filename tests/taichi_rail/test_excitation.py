"""PSDs integrate back to their variances; profiles have the PSD's statistics."""

import numpy as np
import pytest
from scipy import signal

from taichi_rail.errors import ModelError
from taichi_rail.excitation import (
    FRA_AV,
    FRA_FRYBA_A,
    GERMAN_AV,
    TrigSeries,
    generate_profiles,
    make_psd,
)


def _fra_fryba_closed_form(A, lo, hi):
    # Partial fractions in u = Omega^2: (u + O1²)/(u²(u + O2²)) = a/u² + b/u + c/(u + O2²)
    o1, o2 = 0.0233, 0.131
    a = o1**2 / o2**2
    c = (o1**2 - o2**2) / o2**4
    b = -c

    def F(w):
        return A * o2**2 * (-a / (3 * w**3) - b / w + c / o2 * np.arctan(w / o2))

    return F(hi) - F(lo)


def _fra_closed_form(Av, lo, hi):
    k, oc = 0.25, 0.8245

    def F(w):
        return k * Av * (-1.0 / w - np.arctan(w / oc) / oc)

    return F(hi) - F(lo)


def _german_closed_form(Av, lo, hi):
    oc, orr = 0.8246, 0.0206

    def F(w):
        return Av * oc**2 / (oc**2 - orr**2) * (np.arctan(w / orr) / orr - np.arctan(w / oc) / oc)

    return F(hi) - F(lo)


@pytest.mark.parametrize("cls", range(1, 7))
def test_fra_fryba_variance_closed_form(cls):
    psd = make_psd("fra-fryba", cls)
    ref = _fra_fryba_closed_form(FRA_FRYBA_A[cls], *psd.band)
    assert psd.variance() == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("cls", range(1, 7))
def test_fra_standard_variance_closed_form(cls):
    # Pins the convention: G in m²/(rad/m), one-sided, A_v in m rad, band [0.02, 2] rad/m.
    psd = make_psd("fra", cls)
    assert psd.variance() == pytest.approx(_fra_closed_form(FRA_AV[cls], 0.02, 2.0), rel=1e-9)


@pytest.mark.parametrize("name", sorted(GERMAN_AV))
def test_german_variance_closed_form(name):
    psd = make_psd(name)
    assert psd.variance() == pytest.approx(_german_closed_form(GERMAN_AV[name], *psd.band),
                                           rel=1e-9)


def test_fra_fryba_class4_thesis_variance():
    # docs/model.md §9: 7.35e-6 m² within 0.5 % (the formula gives 7.335e-6).
    assert make_psd("fra-fryba", 4).variance() == pytest.approx(7.35e-6, rel=0.005)


def test_class_ratio_is_the_A_ratio():
    r = make_psd("fra-fryba", 1).variance() / make_psd("fra-fryba", 6).variance()
    assert r == pytest.approx(15.53 / 0.98, rel=1e-12)


def test_zero_outside_band():
    psd = make_psd("fra-fryba", 4, band=(0.05, 0.5))
    assert np.all(psd(np.array([0.01, 0.049, 0.51, 3.0])) == 0.0)
    assert psd(0.1) > 0


@pytest.mark.parametrize(("args", "key"), [
    (("fra-fryba", 7), "irregularity.track_class"),
    (("fra-fryba", 4, (0.001, 0.5)), "irregularity.band"),
    (("german-low", 2), "irregularity.track_class"),
    (("sncf",), "irregularity.psd"),
])
def test_bad_psd(args, key):
    with pytest.raises(ModelError) as err:
        make_psd(*args)
    assert err.value.key == key


def test_amplitudes_use_corrected_sqrt2():
    psd = make_psd("fra-fryba", 4)
    series = TrigSeries.from_psd(psd, 4000)
    # midpoint rule of the smooth PSD with 4000 panels: 1e-3 (the Omega^-4 end dominates)
    assert series.variance == pytest.approx(psd.variance(), rel=1e-3)


def test_fft_equals_trig_sum():
    psd = make_psd("fra", 3)
    series = TrigSeries.from_psd(psd, 500)
    phases = series.phases(np.random.default_rng(0), 3)
    dx, grid = series.evaluate_grid(3000, 0.2, phases)
    direct = series.evaluate(np.arange(3000) * dx, phases)
    np.testing.assert_allclose(grid, direct, rtol=0, atol=1e-12 * np.abs(direct).max())


def test_ensemble_mean_square_is_the_variance():
    # E[mean square over any window] = sum a_k²/2 exactly; 300 profiles of 1000 m give a
    # standard error of the ensemble mean we estimate from the sample itself: |z| < 4.
    psd = make_psd("fra-fryba", 4)
    rng = np.random.default_rng(42)
    x, prof = generate_profiles(psd, 1000.0, 0.5, rng, count=300, terms=1000)
    ms = np.mean(prof**2, axis=1)
    series = TrigSeries.from_psd(psd, 1000)
    z = (ms.mean() - series.variance) / (ms.std(ddof=1) / np.sqrt(ms.size))
    assert abs(z) < 4


def test_welch_psd_matches_inside_band():
    psd = make_psd("fra", 4)
    rng = np.random.default_rng(7)
    x, prof = generate_profiles(psd, 4000.0, 0.25, rng, count=20, terms=2000)
    dx = x[1] - x[0]
    f, S = signal.welch(prof, fs=1.0 / dx, nperseg=4096, axis=-1)
    S = S.mean(axis=0)
    omega = 2 * np.pi * f
    G_welch = S / (2 * np.pi)  # per cycle/m -> per rad/m (one-sided both)
    sel = (omega > 0.1) & (omega < 1.8)
    ratio = G_welch[sel] / psd(omega[sel])
    # 20 profiles x ~7 segments: each Welch bin has ~2.6 % relative sampling error and
    # leakage at the steep low end; the band-averaged ratio is within 5 % of 1 and every
    # bin within 35 %.
    assert abs(np.mean(ratio) - 1) < 0.05
    assert np.all(np.abs(ratio - 1) < 0.35)


def test_short_profile_warns():
    with pytest.warns(UserWarning, match="longest wavelength"):
        generate_profiles(make_psd("fra-fryba", 4), 100.0, 0.5, np.random.default_rng(1))


def test_generators_agree():
    psd = make_psd("fra-fryba", 4)
    xa, pa = generate_profiles(psd, 700.0, 0.5, np.random.default_rng(3), generator="fft",
                               terms=300)
    series = TrigSeries.from_psd(psd, 300)
    pb = series.evaluate(xa, series.phases(np.random.default_rng(3), 1))
    np.testing.assert_allclose(pa, pb, atol=1e-12)
