"""Exact point receptance of an infinite, periodically supported Timoshenko rail.

An independent test oracle (numpy, scipy and the standard library only) for discretely
supported track models. Model:

* Rail: Timoshenko beam, bending stiffness ``EI = E I`` [N m²], shear stiffness
  ``κGA = shear_coefficient · G · area`` [N], translational mass ``mu`` [kg/m] and rotary
  inertia ``ρI = rho · I`` [kg m]. Deflection ``w`` positive downward [m], section
  rotation ``θ`` [rad] with ``θ = dw/dx − γ`` (``γ`` the shear strain), bending moment
  ``m = EI dθ/dx`` [N m] and shear force ``V = κGA (dw/dx − θ)`` [N].
* Supports at ``x = bay (k + 1/2)``: a pad (``k_pad``, ``c_pad``) in series with a sleeper
  mass ``m_sleeper`` on ballast (``k_ballast``, ``c_ballast``). With time dependence
  ``exp(+iωt)`` the support's dynamic stiffness is
  ``k_s(ω) = z_p z_b / (z_p + z_b)``, ``z_p = k_pad + iω c_pad``,
  ``z_b = k_ballast + iω c_ballast − ω² m_sleeper`` [N/m].

Method (state vector and transfer matrices, Floquet waves):

1. Between supports the harmonic Timoshenko equations are the first-order system
   ``y' = A(ω) y`` for ``y = (w, θ, m, V)``::

       w' = θ + V / κGA,   θ' = m / EI,   m' = −V − ω² ρI θ,   V' = −ω² μ w.

   The exact transfer matrix of a segment of length ``L`` is ``expm(A L)`` (the matrix
   exponential to machine precision, by scaling and squaring: no discretisation of the
   beam; :func:`expm_batch`). Its exponents are the
   wavenumbers of the Timoshenko dispersion relation (``±λ₁, ±λ₂``, the eigenvalues of
   ``A``); ``expm`` stays valid where they coalesce (``ω → 0``).
2. A support at ``x_s`` adds ``V(x_s⁺) − V(x_s⁻) = k_s w(x_s)`` (the support pushes the
   rail up); a downward point force ``F`` at ``x`` adds ``V(x⁺) − V(x⁻) = −F``.
3. The cell transfer matrix from a point ``x`` (distance ``s`` past a sleeper) to
   ``x + bay`` is ``T_c = T(s) S T(bay − s)``, ``S`` the support jump. Its eigenvalues
   (propagation constants) come in pairs ``λ, 1/λ``; with any damping none has
   ``|λ| = 1``. The two eigenvectors with ``|λ| < 1`` span the waves that decay to the
   right of the load, the two with ``|λ| > 1`` those that decay to its left.
4. The point-load problem at ``x``: ``y(x⁺) = Φ_R a``, ``y(x⁻) = Φ_L b`` with
   ``y(x⁺) − y(x⁻) = (0, 0, 0, −F)`` (four equations, four amplitudes); the receptance is
   ``α = w(x) / F`` [m/N]. For ``s = 0`` the sleeper under the load is part of the cell on
   the left (its jump depends on ``w``, continuous, so the order of the two jumps does not
   matter).

Conditioning: the state is scaled with ``L_c = bay``:
``ỹ = (w / L_c, θ, m L_c / EI, V L_c² / EI)`` and lengths by ``L_c``, so that every entry
of the scaled ``A`` and of the jumps is O(1) to O(100) for the default track up to several
kHz (``ω² μ L_c⁴ / EI`` = 38 at 800 Hz). The propagation constants stay well apart: the
near field keeps ``|λ|`` = 0.1–0.46 per bay up to 1.2 kHz, so the cell matrix's entries
span at most a factor of about 100 and its eigenvectors are well conditioned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize_scalar

_TAYLOR_ORDER = 14
"""Taylor terms of the matrix exponential after scaling to a norm <= 1/4 (remainder
< 1e-21 relative)."""


@dataclass(frozen=True)
class PeriodicTrack:
    """An infinite Timoshenko rail on equally spaced discrete supports.

    Defaults: CEN 56 E 1 rail on the default pads, sleepers and ballast.

    Attributes
    ----------
    E: Young's modulus [N/m²]. G: shear modulus [N/m²]. area: section area [m²].
    I: second moment of area [m⁴]. shear_coefficient: Timoshenko κ [-].
    rho: density [kg/m³] (rotary inertia ``ρI`` only). mu: mass per length [kg/m].
    k_pad: pad stiffness [N/m]. c_pad: pad damping [N s/m]. m_sleeper: sleeper mass per
    rail [kg]. k_ballast: ballast stiffness per sleeper [N/m]. c_ballast: ballast damping
    per sleeper [N s/m]. bay: sleeper spacing [m].
    """

    E: float = 2.07e11
    G: float = 81.0e9
    area: float = 7.17e-3
    I: float = 2.35e-5
    shear_coefficient: float = 0.34
    rho: float = 7810.0
    mu: float = 56.0
    k_pad: float = 2.8e8
    c_pad: float = 3.0e4
    m_sleeper: float = 250.0
    k_ballast: float = 4.66e7
    c_ballast: float = 4.0e4
    bay: float = 0.6

    @property
    def EI(self) -> float:
        """Bending stiffness ``E I`` [N m²]."""
        return self.E * self.I

    @property
    def kGA(self) -> float:
        """Shear stiffness ``κ G A`` [N]."""
        return self.shear_coefficient * self.G * self.area

    @property
    def rho_I(self) -> float:
        """Rotary inertia per length ``ρ I`` [kg m]."""
        return self.rho * self.I

    def undamped(self) -> PeriodicTrack:
        """The same track with ``c_pad = c_ballast = 0``."""
        return replace(self, c_pad=0.0, c_ballast=0.0)


def support_stiffness(track: PeriodicTrack, omega: np.ndarray) -> np.ndarray:
    """Dynamic stiffness of one support seen from the rail [N/m], complex, like ``omega``.

    Parameters
    ----------
    track: the track. omega: circular frequencies [rad/s].
    """
    om = np.asarray(omega, dtype=float)
    zp = track.k_pad + 1j * om * track.c_pad
    zb = track.k_ballast + 1j * om * track.c_ballast - om**2 * track.m_sleeper
    return zp * zb / (zp + zb)


def expm_batch(X: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a stack of small real or complex matrices, ``(n, k, k)``.

    Scaling and squaring: each ``X`` is divided by ``2^j`` until its ∞-norm is <= 1/4, the
    exponential of that summed to :data:`_TAYLOR_ORDER` terms and squared ``j`` times. Only
    ``numpy.matmul`` on small stacks: no threaded BLAS call, whose start-up dominates for
    4×4 matrices on a loaded machine (``scipy.linalg.expm`` agrees to 1e-13, see the
    tests).
    """
    X = np.asarray(X)
    norm = np.max(np.sum(np.abs(X), axis=-1), axis=-1)
    with np.errstate(divide="ignore"):
        j = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.25))).astype(int)
    Y = X / (2.0 ** j)[:, None, None]
    eye = np.broadcast_to(np.eye(X.shape[-1]), X.shape)
    E = eye + Y
    term = Y
    for k in range(2, _TAYLOR_ORDER + 1):
        term = term @ Y / k
        E = E + term
    for step in range(int(j.max(initial=0))):
        on = j > step
        E[on] = E[on] @ E[on]
    return E


def scaled_system(track: PeriodicTrack, omega: np.ndarray) -> np.ndarray:
    """Scaled state matrices ``Ã`` [-] with ``dỹ/dξ = Ã ỹ``, ``ξ = x / bay``,
    ``(n, 4, 4)``, at circular frequencies ``omega`` [rad/s]."""
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    Lc, EI = track.bay, track.EI
    A = np.zeros((om.size, 4, 4))
    A[:, 0, 1] = 1.0
    A[:, 0, 3] = EI / (Lc**2 * track.kGA)
    A[:, 1, 2] = 1.0
    A[:, 2, 1] = -om**2 * track.rho_I * Lc**2 / EI
    A[:, 2, 3] = -1.0
    A[:, 3, 0] = -om**2 * track.mu * Lc**4 / EI
    return A


def segment_transfer(track: PeriodicTrack, omega: np.ndarray, length: float) -> np.ndarray:
    """Exact transfer matrices of a free rail segment in the scaled state, ``(n, 4, 4)``.

    ``ỹ(x + length) = T ỹ(x)``, ``ỹ = (w / bay, θ, m bay / EI, V bay² / EI)``.

    Parameters
    ----------
    track: the track (rail properties; ``bay`` sets the scaling).
    omega: ``(n,)`` circular frequencies [rad/s]. length: segment length [m], >= 0.
    """
    A = scaled_system(track, omega)
    return expm_batch(A * (float(length) / track.bay))


def scale_matrix(track: PeriodicTrack) -> np.ndarray:
    """``D`` with ``y = D ỹ``: ``diag(bay, 1, EI / bay, EI / bay²)`` [m, -, N m, N]."""
    Lc, EI = track.bay, track.EI
    return np.diag([Lc, 1.0, EI / Lc, EI / Lc**2])


def cell_transfer(track: PeriodicTrack, omega: np.ndarray, x_in_bay: float) -> np.ndarray:
    """Scaled transfer matrix of one bay from ``s = x_in_bay`` past a sleeper to ``s + bay``,
    ``(n, 4, 4)``: segment ``bay − s``, the next sleeper, segment ``s``."""
    s = float(x_in_bay)
    if not 0.0 <= s < track.bay:
        raise ValueError(f"x_in_bay = {s} m must lie in [0, bay) = [0, {track.bay})")
    om = np.atleast_1d(np.asarray(omega, dtype=float))
    S = np.broadcast_to(np.eye(4, dtype=complex), (om.size, 4, 4)).copy()
    S[:, 3, 0] = support_stiffness(track, om) * track.bay**3 / track.EI
    return segment_transfer(track, om, s) @ S @ segment_transfer(track, om, track.bay - s)


def propagation_constants(track: PeriodicTrack, omega: np.ndarray,
                          x_in_bay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Floquet propagation constants and wave shapes, sorted by ``|λ|`` (ascending).

    Returns
    -------
    lam: ``(n, 4)`` complex [-], the factor a wave takes over one bay to the right; the
    first two decay to the right (``|λ| < 1``), the last two to the left.
    vecs: ``(n, 4, 4)`` the matching scaled state vectors (columns) at ``x_in_bay``.
    """
    lam, vecs = np.linalg.eig(cell_transfer(track, omega, x_in_bay))
    order = np.argsort(np.abs(lam), axis=-1)
    lam = np.take_along_axis(lam, order, axis=-1)
    vecs = np.take_along_axis(vecs, order[:, None, :], axis=-1)
    return lam, vecs


def point_receptance(track: PeriodicTrack, frequency_hz: np.ndarray,
                     x_in_bay: float) -> np.ndarray:
    """Point receptance ``α(ω, x) = w(x) / F(x)`` [m/N] of the infinite periodic rail.

    Parameters
    ----------
    track: the track.
    frequency_hz: frequencies [Hz], any shape; ``ω = 2π f`` (``f = 0``: the static
        flexibility).
    x_in_bay: position of load and response past a sleeper [m], in ``[0, bay)``
        (0 = over a sleeper, ``bay / 2`` = mid-bay).

    Returns
    -------
    Complex receptance [m/N], shape of ``frequency_hz``; time dependence ``exp(+iωt)``, so
    ``Im α < 0`` for a passive track at ``ω > 0``.
    """
    f = np.asarray(frequency_hz, dtype=float)
    om = 2.0 * np.pi * f.ravel()
    lam, vecs = propagation_constants(track, om, x_in_bay)
    mod = np.abs(lam)
    if np.any(mod[:, 1] >= 1.0) or np.any(mod[:, 2] <= 1.0):
        raise ValueError("waves on the unit circle (an undamped track in a pass band): "
                         "no unique decaying solution")
    # y(x+) = Φ_R a, y(x-) = Φ_L b, y(x+) - y(x-) = (0, 0, 0, -F bay² / EI), F = 1 N
    system = np.concatenate([vecs[:, :, :2], -vecs[:, :, 2:]], axis=-1)
    rhs = np.zeros((om.size, 4, 1), dtype=complex)
    rhs[:, 3, 0] = -track.bay**2 / track.EI
    amp = np.linalg.solve(system, rhs)[:, :, 0]
    w_scaled = np.einsum("nj,nj->n", vecs[:, 0, :2], amp[:, :2])
    return (track.bay * w_scaled).reshape(f.shape)


def pinned_pinned_frequency(track: PeriodicTrack) -> float:
    """Undamped pinned-pinned frequency [Hz]: the periodic structure's eigenvalue at the
    edge of the first stop band where the Floquet wave has ``λ = −1`` and ``w = 0`` at
    every sleeper, so the supports do not move and do not matter.

    Its shape is ``sin(π s / bay)`` in every bay with alternating sign (moment zero at the
    sleepers): the lower root of the Timoshenko dispersion relation at ``k = π / bay``,
    ``(κGA k² − μ ω²)(EI k² + κGA − ρI ω²) = (κGA k)²``.
    """
    k2 = (math.pi / track.bay) ** 2
    EI, kGA, mu, rI = track.EI, track.kGA, track.mu, track.rho_I
    a = mu * rI
    b = mu * (EI * k2 + kGA) + rI * kGA * k2
    c = EI * kGA * k2 * k2
    w2 = 2.0 * c / (b + math.sqrt(b * b - 4.0 * a * c))  # lower root, no cancellation
    return math.sqrt(w2) / (2.0 * math.pi)


def receptance_peak(track: PeriodicTrack, x_in_bay: float, f_lo: float, f_hi: float,
                    n_grid: int = 241) -> float:
    """Frequency [Hz] of the largest ``|α(f, x_in_bay)|`` in ``[f_lo, f_hi]`` [Hz]: the
    maximum on a log-spaced grid of ``n_grid`` points, refined to 1e-6 Hz by a bounded
    scalar search between its neighbours."""
    f = np.geomspace(f_lo, f_hi, n_grid)
    j = int(np.argmax(np.abs(point_receptance(track, f, x_in_bay))))
    lo, hi = f[max(j - 1, 0)], f[min(j + 1, f.size - 1)]
    res = minimize_scalar(lambda v: -abs(point_receptance(track, np.array([v]), x_in_bay)[0]),
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    return float(res.x)


def pinned_pinned_peak(track: PeriodicTrack) -> float:
    """Frequency [Hz] of the peak of ``|α|`` at mid-bay near the pinned-pinned frequency
    (searched within ±30 % of :func:`pinned_pinned_frequency`)."""
    f0 = pinned_pinned_frequency(track)
    return receptance_peak(track, 0.5 * track.bay, 0.7 * f0, 1.3 * f0)


def rail_on_pad_resonance(track: PeriodicTrack, f_lo: float = 200.0,
                          f_hi: float = 800.0) -> float:
    """Frequency [Hz] of the peak of ``|α|`` over a sleeper (``x_in_bay = 0``) in
    ``[f_lo, f_hi]`` [Hz]: the rail mass bouncing on the pads (sleepers nearly at rest)."""
    return receptance_peak(track, 0.0, f_lo, f_hi)
