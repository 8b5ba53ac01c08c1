"""Self-tests of the periodic Timoshenko rail oracle (tests/exact/periodic_timoshenko.py),
against calculations written here that share nothing with it (nor with the project):

* a long finite rail of two-node Timoshenko elements (linear ``w`` and ``θ``, one-point
  shear, consistent mass) with explicit pad, sleeper and ballast DOFs, solved by a sparse
  LU and Richardson-extrapolated in the element size;
* the continuous Timoshenko beam on a smeared (per-length) support, closed form by the
  residues of its wavenumber integral, as the limit of ever denser sleepers;
* the structure of the exact solution: symmetry about mid-bay, passivity, the wavenumbers
  of the Timoshenko dispersion relation, Floquet pairs ``λ, 1/λ``, the pinned-pinned
  eigenvalue and the expected resonances.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.linalg import expm
from scipy.sparse.linalg import spsolve

from tests.exact.periodic_timoshenko import (
    PeriodicTrack,
    cell_transfer,
    expm_batch,
    pinned_pinned_frequency,
    pinned_pinned_peak,
    point_receptance,
    propagation_constants,
    rail_on_pad_resonance,
    scaled_system,
    segment_transfer,
    support_stiffness,
)

TRACK = PeriodicTrack()


def _finite_track_receptance(track: PeriodicTrack, frequency_hz: float, x_in_bay: float,
                             elements_per_bay: int, n_bays: int) -> complex:
    """Point receptance [m/N] of a free-ended rail of ``n_bays`` bays (sleepers at
    ``bay (k + 1/2)``) of linear Timoshenko elements (one-point shear: no locking, nodal
    error O(h²)), load and response at a node ``x_in_bay`` past the middle sleeper.

    DOFs: ``w, θ`` per rail node, then one per sleeper; pads and ballast as springs and
    dashpots, the sleeper mass as a point mass.
    """
    h = track.bay / elements_per_bay
    n_el = n_bays * elements_per_bay
    n_nodes = n_el + 1
    n_rail = 2 * n_nodes
    n = n_rail + n_bays
    om = 2.0 * math.pi * frequency_hz
    EI, kGA, mu, rI = track.EI, track.kGA, track.mu, track.rho_I
    kb = EI / h * np.array([[0, 0, 0, 0], [0, 1, 0, -1], [0, 0, 0, 0], [0, -1, 0, 1]])
    bs = np.array([-1.0 / h, -0.5, 1.0 / h, -0.5])
    ke = kb + kGA * h * np.outer(bs, bs)
    m2 = h / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    me = np.zeros((4, 4))
    me[np.ix_([0, 2], [0, 2])] = mu * m2
    me[np.ix_([1, 3], [1, 3])] = rI * m2
    de = ke - om**2 * me
    rows, cols, vals = [], [], []
    for e in range(n_el):
        d = np.array([2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3])
        rows.append(np.repeat(d, 4))
        cols.append(np.tile(d, 4))
        vals.append(de.ravel().astype(complex))
    zp = track.k_pad + 1j * om * track.c_pad
    zb = track.k_ballast + 1j * om * track.c_ballast - om**2 * track.m_sleeper
    half = elements_per_bay // 2
    for k in range(n_bays):
        r = 2 * (half + k * elements_per_bay)  # w of the rail node above sleeper k
        s = n_rail + k
        rows.append(np.array([r, r, s, s]))
        cols.append(np.array([r, s, r, s]))
        vals.append(np.array([zp, -zp, -zp, zp + zb]))
    D = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    j = half + (n_bays // 2) * elements_per_bay + round(x_in_bay / h)
    assert abs((j - half - (n_bays // 2) * elements_per_bay) * h - x_in_bay) < 1e-12
    f = np.zeros(n, dtype=complex)
    f[2 * j] = 1.0
    return complex(spsolve(D, f)[2 * j])


@pytest.mark.parametrize("x_in_bay", [0.0, 0.15, 0.3])
def test_against_finite_element_rail(x_in_bay: float) -> None:
    """Static and dynamic receptance against an independent FE rail, 1e-5 relative.

    The FE rail: 120 bays (reflections from the free ends come back below 2e-7 of the
    direct field at 800 Hz, where waves decay least of these frequencies: |λ| = 0.88 per
    bay), 24 and 48 elements per bay, Richardson-extrapolated (O(h²) nodal error).
    Measured: 48 elements per bay are within 4.8e-4 of the oracle (checked < 1e-3), the
    extrapolation within 2.6e-6 (checked < 1e-5; with 48 and 96 elements 3.5e-7, the
    O(h⁴) remainder, so the two calculations agree to the FE's own accuracy).
    """
    for f in (0.0, 50.0, 461.4, 800.0):
        a = point_receptance(TRACK, np.array([f]), x_in_bay)[0]
        r1 = _finite_track_receptance(TRACK, f, x_in_bay, 24, 120)
        r2 = _finite_track_receptance(TRACK, f, x_in_bay, 48, 120)
        r_ext = (4.0 * r2 - r1) / 3.0
        assert abs(r2 / a - 1.0) < 1e-3, (f, x_in_bay, r2, a)
        assert abs(r_ext / a - 1.0) < 1e-5, (f, x_in_bay, r_ext, a)


def _smeared_receptance(track: PeriodicTrack, frequency_hz: np.ndarray) -> np.ndarray:
    """Point receptance [m/N] of an infinite Timoshenko beam on a continuous support of
    dynamic stiffness ``k_s(ω) / bay`` per length, by residues.

    With ``w = (1/2π) ∫ W(k) e^{ikx} dk`` the Timoshenko equations give
    ``W = F D₂(k) / N(k²)``, ``D₂ = EI k² + κGA − ρI ω²``,
    ``N(s) = EI κGA s² + ((k_f − μω²) EI − κGA ρI ω²) s + (k_f − μω²)(κGA − ρI ω²)``; with
    ``N = EI κGA (k² − s₁)(k² − s₂)`` and ``k_j = √s_j`` in the upper half plane,
    ``α = i Σ_j D₂(k_j) / (2 k_j EI κGA (s_j − s_other))``.
    """
    om = 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)
    EI, kGA, mu, rI = track.EI, track.kGA, track.mu, track.rho_I
    kf = support_stiffness(track, om) / track.bay
    q = kf - mu * om**2
    a2 = EI * kGA
    a1 = q * EI - kGA * rI * om**2
    a0 = q * (kGA - rI * om**2)
    disc = np.sqrt(a1 * a1 - 4.0 * a2 * a0 + 0j)
    s1, s2 = (-a1 + disc) / (2.0 * a2), (-a1 - disc) / (2.0 * a2)
    out = np.zeros(om.shape, dtype=complex)
    for sj, so in ((s1, s2), (s2, s1)):
        kj = np.sqrt(sj + 0j)
        kj = np.where(kj.imag > 0, kj, -kj)
        out += 1j * (EI * sj + kGA - rI * om**2) / (2.0 * kj * a2 * (sj - so))
    return out


def test_smeared_supports_tend_to_continuous_foundation() -> None:
    """Sleepers ever closer with the support per length fixed: the periodic receptance tends
    to the continuous beam on the smeared support, error O(bay²).

    Measured (largest over 0–800 Hz at s/bay = 0, 1/4, 1/2): 0.37 with the real 0.6 m bay,
    3.6e-3 at 0.6/8 m, 8.8e-4 at 0.6/16 m (tolerance 1.5e-3), 2.2e-4 at 0.6/32 m; each
    halving of the bay divides the error by 4.0 (checked > 3.5).
    """
    f = np.array([0.0, 30.0, 100.0, 300.0, 461.4, 800.0])
    errors = []
    for n in (16, 32):
        scale = 1.0 / n
        dense = replace(TRACK, bay=TRACK.bay * scale, k_pad=TRACK.k_pad * scale,
                        c_pad=TRACK.c_pad * scale, m_sleeper=TRACK.m_sleeper * scale,
                        k_ballast=TRACK.k_ballast * scale,
                        c_ballast=TRACK.c_ballast * scale)
        ref = _smeared_receptance(dense, f)
        err = max(np.max(np.abs(point_receptance(dense, f, s * dense.bay) / ref - 1.0))
                  for s in (0.0, 0.25, 0.5))
        errors.append(err)
    assert errors[0] < 1.5e-3
    assert errors[0] / errors[1] > 3.5


def test_symmetry_about_mid_bay() -> None:
    """``α(s) = α(bay − s)``: mirror symmetry of the track about mid-bay. The cell
    matrices for ``s`` and ``bay − s`` differ; only the solution is symmetric. Round-off
    level (1e-9 relative)."""
    f = np.geomspace(1.0, 3000.0, 60)
    for s in (0.03, 0.1, 0.2, 0.29):
        np.testing.assert_allclose(point_receptance(TRACK, f, s),
                                   point_receptance(TRACK, f, TRACK.bay - s), rtol=1e-9)


def test_passivity() -> None:
    """``Im α < 0`` at every ``ω > 0`` (``exp(+iωt)``: the power a harmonic point force puts
    in is ``−ω Im α |F|² / 2 ≥ 0``), at any position; ``Im α = 0`` at ``ω = 0``."""
    f = np.geomspace(0.5, 5000.0, 300)
    for s in np.linspace(0.0, TRACK.bay, 9, endpoint=False):
        a = point_receptance(TRACK, f, float(s))
        assert np.all(a.imag < 0.0), s
        a0 = point_receptance(TRACK, np.zeros(1), float(s))[0]
        assert abs(a0.imag) < 1e-12 * abs(a0) and a0.real > 0.0


def test_transfer_matrix_structure() -> None:
    """The segment transfer matrix's exponents are the roots of the Timoshenko dispersion
    relation, and a support cell has ``det T = 1`` with Floquet pairs ``λ₁ λ₄ = λ₂ λ₃ = 1``
    (reciprocity), to 1e-9."""
    om = 2.0 * np.pi * np.array([10.0, 300.0, 977.0, 2000.0])
    L = 0.2  # k L < π for every wave here: the logarithm needs no branch choice
    T = segment_transfer(TRACK, om, L)
    EI, kGA, mu, rI = TRACK.EI, TRACK.kGA, TRACK.mu, TRACK.rho_I
    for Tk, w in zip(T, om, strict=True):
        lam = np.log(np.linalg.eigvals(Tk).astype(complex)) / L  # exponents γ, w ∝ e^{γx}
        s = -(lam**2)  # k² with γ = ik
        residual = EI * kGA * s**2 - (kGA * rI + mu * EI) * w**2 * s - mu * w**2 * (
            kGA - rI * w**2)
        scale = EI * kGA * np.abs(s) ** 2 + mu * w**2 * kGA
        assert np.max(np.abs(residual) / scale) < 1e-9
    lam, _ = propagation_constants(TRACK, om, 0.1)
    np.testing.assert_allclose(lam[:, 0] * lam[:, 3], 1.0, rtol=1e-9)
    np.testing.assert_allclose(lam[:, 1] * lam[:, 2], 1.0, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.det(cell_transfer(TRACK, om, 0.1)), 1.0, rtol=1e-9)


def test_matrix_exponential_against_scipy() -> None:
    """The oracle's own matrix exponential equals ``scipy.linalg.expm`` on the scaled
    segment matrices from 0 to 5 kHz and on random matrices with ∞-norms up to 400: 1e-11
    relative to the largest entry (measured 5e-13; 6e-14 on the segment matrices), and
    ``exp(X) exp(−X) = I`` to 1e-13 of ``|exp(X)| |exp(−X)|`` (measured 2e-15)."""
    rng = np.random.default_rng(3)
    om = 2.0 * np.pi * np.array([0.0, 1.0, 100.0, 800.0, 2000.0, 5000.0])
    X = np.concatenate([scaled_system(TRACK, om) * 0.7,
                        rng.normal(size=(20, 4, 4)) * np.geomspace(1e-3, 100.0, 20)[:, None,
                                                                                      None]])
    E, Einv = expm_batch(X), expm_batch(-X)
    for Xk, Ek, Fk in zip(X, E, Einv, strict=True):
        ref = expm(Xk)
        assert np.max(np.abs(Ek - ref)) <= 1e-11 * np.max(np.abs(ref))
        size = np.max(np.abs(Ek)) * np.max(np.abs(Fk))
        assert np.max(np.abs(Ek @ Fk - np.eye(4))) <= 1e-13 * size


def test_pinned_pinned_and_rail_on_pad() -> None:
    """The undamped pinned-pinned frequency is an eigenvalue of the periodic structure with
    ``λ = −1`` (any supports), the damped mid-bay peak lies at it (1e-4 Hz), and both
    resonances match the earlier independent calculation: 977.7 Hz and 461.4 Hz (to
    0.05 Hz)."""
    fpp = pinned_pinned_frequency(TRACK)
    assert fpp == pytest.approx(977.7, abs=0.05)
    for track in (TRACK.undamped(), replace(TRACK.undamped(), k_pad=1e9, m_sleeper=100.0)):
        lam = np.linalg.eigvals(cell_transfer(track, 2.0 * np.pi * np.array([fpp]), 0.0)[0])
        assert np.min(np.abs(lam + 1.0)) < 1e-6
    assert pinned_pinned_peak(TRACK) == pytest.approx(fpp, abs=1e-4)
    assert rail_on_pad_resonance(TRACK) == pytest.approx(461.4, abs=0.05)
