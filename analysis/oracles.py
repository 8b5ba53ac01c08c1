"""Closed-form oracles for validating the bridge model and for design-code comparisons.

Pure numpy/scipy. Every formula names its source; SI units throughout (m, s, kg, N, rad)
unless a docstring says otherwise. Displacements are downward positive (docs/model.md §1).

Contents
--------
* Frýba's series for a constant force crossing an undamped simply supported beam, with the
  free vibration after the force has left (:func:`fryba_series_deflection`), its first
  term (Warburton, :func:`warburton_deflection`) and the resulting impact factor
  (:func:`fryba_impact_factor`). Sources: L. Frýba, *Vibration of Solids and Structures
  under Moving Loads*, 3rd ed., Thomas Telford 1999, §1.3 (constant force, undamped beam);
  G. B. Warburton, *The Dynamical Behaviour of Structures*, 2nd ed., Pergamon 1976;
  docs/model.md §10; thesis §7.2.1.
* EN 1991-2:2003 Annex C dynamic factor for real trains (:func:`en1991_phi_prime`,
  :func:`en1991_phi_double_prime`, :func:`en1991_dynamic_factor`).
* The HSLM-A table of docs/model.md §10 (:data:`HSLM_A`) and the regular (intermediate-coach) axle
  pattern of the universal trains (:func:`hslm_axle_positions`).
* Jenkins et al. (1974) P1/P2 dipped-joint forces as printed in the thesis, eq 2.7
  (:func:`jenkins_p1_p2`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

# ---------------------------------------------------------------------------------------
# Frýba series
# ---------------------------------------------------------------------------------------


def _modal_terms(theta: np.ndarray, alpha: float, j: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Normalised modal amplitudes of the forced phase and their θ-derivatives.

    For mode ``j`` the forced response (force on the span, zero initial conditions) is
    ``q_j / v0 = [sin(jθ) − (α/j) sin(j²θ/α)] / (j²(j² − α²))`` with ``θ = ωt = πvt/L`` and
    ``ω_j t = j²θ/α``. The difference ``sin A − sin B`` (A = jθ, B = j²θ/α) is rewritten as
    ``2 cos((A+B)/2) sin((A−B)/2)`` so that the factor ``(j − α)`` cancels analytically;
    the result is exact for every α including the resonances α = j, where it reduces to
    the limit ``(sin jθ − jθ cos jθ)/(2j⁴)`` (docs/model.md §10), free of cancellation near them.

    Parameters
    ----------
    theta: dimensionless time θ = πvt/L [rad], shape (..., 1) or broadcastable to ``j``.
    alpha: speed parameter α = v/(2 f1 L) [-], > 0.
    j: mode numbers, shape (n,).

    Returns
    -------
    a, da: ``q_j/v0`` and ``d(q_j/v0)/dθ``, broadcast shape of ``theta`` and ``j``.
    """
    A = j * theta
    B = j * j * theta / alpha
    delta = alpha - j
    half_diff = j * theta * delta / (2.0 * alpha)  # (A − B)/2
    s = np.sinc(half_diff / np.pi)  # sin(x)/x, = 1 at x = 0
    mid = 0.5 * (A + B)
    den = j * j * (j + alpha)
    # sin A − (α/j) sin B = [sin A − sin B] − (δ/j) sin B, sin A − sin B = 2 cos(mid) sin(x)
    # and sin(x) = x·sinc(x) with x = jθδ/(2α): the δ in the denominator cancels.
    a = (np.sin(B) / j - np.cos(mid) * (j * theta / alpha) * s) / den
    # d/dθ: j[cos A − cos B] / (j²(j² − α²)), cos A − cos B = −2 sin(mid) sin(x)
    da = j * np.sin(mid) * (j * theta / alpha) * s / den
    return a, da


def _normalised_modal_response(theta: np.ndarray, alpha: float, j: np.ndarray) -> np.ndarray:
    """``q_j(θ)/v0`` over the whole passage: forced for 0 <= θ <= π, free after.

    After departure (θ > π, i.e. t > L/v) each mode vibrates freely from its displacement
    and velocity at θ = π: ``q = q(π) cos(ω_j τ) + q̇(π)/ω_j sin(ω_j τ)``, τ = t − L/v. In θ,
    ``ω_j τ = (j²/α)(θ − π)`` and ``q̇/ω_j = (dq/dθ)(α/j²)``. Zero before arrival (θ < 0).
    """
    theta = np.asarray(theta, dtype=float)[..., None]
    forced = np.clip(theta, 0.0, np.pi)
    a, da = _modal_terms(forced, alpha, j)
    after = theta > np.pi
    if np.any(after):
        a_end, da_end = _modal_terms(np.array([np.pi]), alpha, j)
        phase = (j * j / alpha) * (theta - np.pi)
        free = a_end * np.cos(phase) + da_end * (alpha / (j * j)) * np.sin(phase)
        a = np.where(after, free, a)
    return np.where(theta < 0.0, 0.0, a)


def fryba_parameters(*, speed: float, span: float, EI: float, mu: float
                     ) -> dict[str, float]:
    """Parameters of the Frýba solution.

    Parameters
    ----------
    speed: force speed v [m/s]. span: L [m]. EI: bending stiffness [N m²]. mu: mass per
    length μ [kg/m].

    Returns
    -------
    dict with ``omega`` = πv/L [rad/s] (forcing circular frequency), ``omega1`` =
    (π/L)²√(EI/μ) [rad/s], ``f1`` = ω1/2π [Hz], ``alpha`` = v/(2 f1 L) = ω/ω1 [-] and
    ``crossing_time`` = L/v [s].
    """
    for name, val in (("speed", speed), ("span", span), ("EI", EI), ("mu", mu)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} = {val!r}: expected a finite number > 0")
    omega = np.pi * speed / span
    omega1 = (np.pi / span) ** 2 * np.sqrt(EI / mu)
    f1 = omega1 / (2 * np.pi)
    return {"omega": omega, "omega1": omega1, "f1": f1, "alpha": speed / (2 * f1 * span),
            "crossing_time": span / speed}


def fryba_series_deflection(x, t, *, load: float, speed: float, span: float, EI: float,
                            mu: float, terms: int = 200) -> np.ndarray:
    """Deflection of an undamped simply supported beam under a constant moving force.

    Frýba (1999, §1.3; docs/model.md §10): a constant force ``P`` enters the beam at ``x = 0`` at
    ``t = 0`` and moves at speed ``v``; while it is on the span (0 <= vt <= L)

        w(x, t) = v0 Σ_j [sin(jωt) − (α/j) sin(ω_j t)] sin(jπx/L) / (j²(j² − α²)),

    v0 = 2PL³/(π⁴EI), ω = πv/L, ω_j = j²(π/L)²√(EI/μ), α = v/(2 f1 L) = ω/ω1. At α = j
    the j-th term takes its limit ``(sin jωt − jωt cos jωt)/(2j⁴)`` (the evaluation is
    analytically regularised, see :func:`_modal_terms`, so near-resonant α are accurate
    too). After the force has left (t > L/v) every mode continues in free vibration from
    its displacement and velocity at t = L/v; before it arrives (t < 0) w = 0.

    Parameters
    ----------
    x: position(s) along the span [m], 0 <= x <= L.
    t: time(s) [s] since the force entered the span.
    load: force P [N] (downward positive). speed: v [m/s]. span: L [m].
    EI: bending stiffness [N m²]. mu: mass per length μ [kg/m].
    terms: number of modes j = 1 … terms.

    Returns
    -------
    w [m], downward positive, shape ``np.broadcast(x, t).shape``.
    """
    x = np.asarray(x, dtype=float)
    if np.any(x < 0) or np.any(x > span):
        raise ValueError(f"x must lie in [0, span = {span}] m")
    if int(terms) < 1:
        raise ValueError(f"terms = {terms!r}: expected an integer >= 1")
    p = fryba_parameters(speed=speed, span=span, EI=EI, mu=mu)
    v0 = 2.0 * load * span**3 / (np.pi**4 * EI)
    j = np.arange(1, int(terms) + 1, dtype=float)
    xb, tb = np.broadcast_arrays(x, np.asarray(t, dtype=float))
    theta = p["omega"] * tb
    q = _normalised_modal_response(theta, p["alpha"], j)
    return v0 * np.sum(q * np.sin(j * np.pi * xb[..., None] / span), axis=-1)


def warburton_deflection(x, t, *, load: float, speed: float, span: float, EI: float,
                         mu: float) -> np.ndarray:
    """First-mode (Warburton 1976) approximation: the j = 1 term of
    :func:`fryba_series_deflection` [m], including the free vibration after departure.

    Check (docs/model.md §10, verified analytically and in the tests): at α = 0.5 the mid-span
    value is ``w/v0 = (4/3)(sin θ − ½ sin 2θ)``, whose maximum is exactly √3 at θ = 2π/3,
    i.e. at vt/L = 2/3. Normalised by the true static deflection PL³/(48EI) instead of v0
    this is √3·96/π⁴ = 1.7071.
    """
    return fryba_series_deflection(x, t, load=load, speed=speed, span=span, EI=EI, mu=mu,
                                   terms=1)


def midspan_normalised(theta, alpha: float, *, terms: int = 200) -> np.ndarray:
    """Mid-span deflection divided by the static central deflection PL³/(48EI) [-].

    ``theta`` = πvt/L [rad] (θ = π when the force leaves); ``alpha`` as in
    :func:`fryba_series_deflection`. Only odd modes contribute at mid-span; v0/w_static =
    96/π⁴. Shape of ``theta``.
    """
    if not (np.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha = {alpha!r}: expected a finite number > 0")
    j = np.arange(1, int(terms) + 1, 2, dtype=float)
    q = _normalised_modal_response(theta, float(alpha), j)
    return (96.0 / np.pi**4) * np.sum(q * np.sin(j * np.pi / 2), axis=-1)


@dataclass(frozen=True)
class ImpactFactor:
    """Maximum mid-span deflection of a passage.

    Attributes
    ----------
    value: max mid-span deflection / (PL³/48EI) [-].
    theta: θ = πvt/L at the first maximum [rad]; π is the instant the force leaves the
        beam, θ > π is during the free vibration (within its first fundamental period; it
        recurs every period after).
    after_departure: whether the maximum is only reached after the force has left
        (θ > π); False when it occurs while the force is on the span or at the instant it
        leaves.
    """

    value: float
    theta: float
    after_departure: bool


def fryba_impact_factor_detail(alpha: float, *, terms: int = 200,
                               samples: int = 20001) -> ImpactFactor:
    """Impact factor of a single constant force with where its maximum occurs.

    The mid-span deflection is sampled densely over the forced phase θ ∈ [0, π] and over
    one fundamental period of the free vibration after departure, θ ∈ [π, π + 2πα]: every
    ω_j = j²ω1 is a multiple of ω1, so the free vibration is periodic with the fundamental
    period and one period contains its maximum. The best sampled maxima are refined with
    a bounded scalar optimisation (scipy.optimize.minimize_scalar) between their sampled
    neighbours.

    Parameters
    ----------
    alpha: speed parameter α = v/(2 f1 L) [-]. terms: modes in the series (j = 1 …
    terms; ``terms = 1`` gives Warburton). samples: samples per phase.
    """
    if int(samples) < 101:
        raise ValueError(f"samples = {samples!r}: expected an integer >= 101")

    def f(th):
        return midspan_normalised(th, alpha, terms=terms)

    forced = np.linspace(0.0, np.pi, int(samples))
    free = np.linspace(np.pi, np.pi + 2 * np.pi * alpha, int(samples))
    grid = np.concatenate([forced, free[1:]])
    w = f(grid)
    # local maxima of the samples (the end points count as candidates)
    inner = np.flatnonzero((w[1:-1] >= w[:-2]) & (w[1:-1] >= w[2:])) + 1
    cand = np.concatenate([inner, [0, grid.size - 1]])
    cand = cand[np.argsort(w[cand])[::-1][:8]]
    best_v, best_th = -np.inf, 0.0
    for i in cand:
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        if hi > lo:
            res = optimize.minimize_scalar(lambda s: -float(f(np.array(s))),
                                           bounds=(lo, hi), method="bounded",
                                           options={"xatol": 1e-12 * max(1.0, hi)})
            v, th = -res.fun, float(res.x)
            if w[i] > v:
                v, th = float(w[i]), float(grid[i])
        else:
            v, th = float(w[i]), float(grid[i])
        if v > best_v:
            best_v, best_th = v, th
    # the free vibration is periodic, so a maximum that equals the value at departure is
    # reported at departure (its first occurrence)
    at_departure = float(f(np.array(np.pi)))
    if best_th > np.pi and at_departure >= best_v - 1e-12 * abs(best_v):
        best_th = np.pi
    return ImpactFactor(float(best_v), best_th, bool(best_th > np.pi * (1 + 1e-9)))


def fryba_impact_factor(alpha, *, terms: int = 200) -> np.ndarray | float:
    """Impact factor of a constant force crossing an undamped simply supported beam.

    Maximum over the whole passage (forced phase and free vibration after departure) of
    the mid-span deflection of :func:`fryba_series_deflection`, divided by the static
    maximum PL³/(48EI) (force at mid-span). A function of α = v/(2 f1 L) alone.
    ``terms = 1`` gives the Warburton (single-mode) value on the same normalisation.

    Parameters
    ----------
    alpha: speed parameter(s) [-], > 0; scalar or array.
    terms: modes in the series.

    Returns
    -------
    IF [-], float for a scalar α, else an array of α's shape.
    """
    a = np.asarray(alpha, dtype=float)
    out = np.array([fryba_impact_factor_detail(float(v), terms=terms).value
                    for v in a.ravel()]).reshape(a.shape)
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------
# EN 1991-2:2003 Annex C
# ---------------------------------------------------------------------------------------

EN1991_K_LIMIT = 0.76
"""K at which φ′ switches to the constant 1.325 (EN 1991-2:2003 Annex C, eq C.2)."""


def _check_positive_array(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} = {value!r}: expected finite numbers > 0")
    return arr


def en1991_phi_prime(speed, L_phi, n0):
    """EN 1991-2:2003 Annex C (eq C.2): φ′ = K/(1 − K + K⁴) for K < 0.76, else 1.325,
    with K = v/(2 L_Φ n0).

    Parameters
    ----------
    speed: maximum permitted vehicle speed v [m/s]. L_phi: determinant length L_Φ [m]
    (EN 1991-2 §6.4.5.3). n0: first natural bending frequency of the unloaded bridge
    [Hz].

    Returns
    -------
    φ′ [-], broadcast shape of the inputs (float for scalars).

    Notes
    -----
    The two branches do not meet exactly: at K = 0.76 the rational branch gives
    0.76/0.573620 = 1.324915, 8.5e-5 below the constant 1.325 (tested).
    """
    v = _check_positive_array("speed", speed)
    L = _check_positive_array("L_phi", L_phi)
    n = _check_positive_array("n0", n0)
    K = v / (2.0 * L * n)
    out = np.where(K < EN1991_K_LIMIT, K / (1.0 - K + K**4), 1.325)
    return float(out) if out.ndim == 0 else out


def en1991_phi_double_prime(speed, L_phi, n0):
    """EN 1991-2:2003 Annex C (eq C.3-C.4): track irregularity part

        φ″ = (α/100)[56 e^{−(L_Φ/10)²} + 50(L_Φ n0/80 − 1) e^{−(L_Φ/20)²}], φ″ >= 0,

    α = v/22 for v <= 22 m/s, else 1 (L_Φ in m, n0 in Hz, v in m/s as the code writes
    them). Negative values are set to 0.

    Returns
    -------
    φ″ [-], broadcast shape of the inputs (float for scalars).
    """
    v = _check_positive_array("speed", speed)
    L = _check_positive_array("L_phi", L_phi)
    n = _check_positive_array("n0", n0)
    a = np.where(v <= 22.0, v / 22.0, 1.0)
    val = (a / 100.0) * (56.0 * np.exp(-(L / 10.0) ** 2)
                         + 50.0 * (L * n / 80.0 - 1.0) * np.exp(-(L / 20.0) ** 2))
    out = np.maximum(val, 0.0)
    return float(out) if out.ndim == 0 else out


def en1991_dynamic_factor(speed, L_phi, n0, maintenance: str = "careful"):
    """EN 1991-2:2003 Annex C (eq C.1): dynamic factor for real trains,
    ``1 + φ′ + ½φ″`` for carefully maintained track (``"careful"``) or ``1 + φ′ + φ″``
    for track with standard maintenance (``"standard"``).

    Parameters
    ----------
    speed: v [m/s]. L_phi: determinant length L_Φ [m]. n0: first natural frequency [Hz].
    maintenance: ``"careful"`` or ``"standard"``.

    Returns
    -------
    1 + φ [-], broadcast shape of the inputs (float for scalars).
    """
    if maintenance not in ("careful", "standard"):
        raise ValueError(f"maintenance = {maintenance!r}: expected 'careful' or 'standard'")
    share = 0.5 if maintenance == "careful" else 1.0
    out = (1.0 + np.asarray(en1991_phi_prime(speed, L_phi, n0))
           + share * np.asarray(en1991_phi_double_prime(speed, L_phi, n0)))
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------
# HSLM-A
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HSLMTrain:
    """One universal train of HSLM-A.

    Attributes
    ----------
    coaches: number of intermediate coaches N [-]. coach_length: coach length D [m].
    bogie_axle_spacing: axle spacing within a bogie d [m]. axle_force: P [N].
    """

    coaches: int
    coach_length: float
    bogie_axle_spacing: float
    axle_force: float


HSLM_A: dict[str, HSLMTrain] = {
    name: HSLMTrain(N, D, d, P_kN * 1e3)
    for name, (N, D, d, P_kN) in {
        "A1": (18, 18.0, 2.0, 170.0), "A2": (17, 19.0, 3.5, 200.0),
        "A3": (16, 20.0, 2.0, 180.0), "A4": (15, 21.0, 3.0, 190.0),
        "A5": (14, 22.0, 2.0, 170.0), "A6": (13, 23.0, 2.0, 180.0),
        "A7": (13, 24.0, 2.0, 190.0), "A8": (12, 25.0, 2.5, 190.0),
        "A9": (11, 26.0, 2.0, 210.0), "A10": (11, 27.0, 2.0, 210.0),
    }.items()
}
"""HSLM-A1 … A10 as tabulated in docs/model.md §10 (intermediate coaches N, coach length D [m],
bogie axle spacing d [m], axle force P; the table gives P in kN, stored here in N). The standard
defines them in EN 1991-2:2003 §6.4.6.1.1, Table 6.3 / Figure 6.12 (Annex E gives their
limits of validity and the choice of the critical universal train). The table has not been
checked here against the text of the standard."""


def hslm_axle_positions(name: str, *, intermediate_only: bool = False
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Axle positions [m] and forces [N] of an HSLM-A universal train.

    Only the regular part is available: the N intermediate coaches of the articulated
    train, whose N + 1 bogies (each shared by two adjacent coaches) are D apart and carry
    two axles d apart, every axle force P (docs/model.md §10 table). Positions: leading axle at 0,
    the others negative (behind it), so ``2(N + 1)`` axles at ``−(k D + {0, d})``,
    k = 0 … N.

    The power cars and end coaches (EN 1991-2 Figure 6.12) are **not** implemented: their
    axle spacings could not be confirmed from the text of the standard or another
    authoritative source in this version, and no number is guessed. The only public
    description found was a third-party implementation, which is not an authoritative
    source for a design load.

    Parameters
    ----------
    name: ``"A1"`` … ``"A10"``.
    intermediate_only: must be True (acknowledging that only the intermediate coaches
        are returned).

    Returns
    -------
    positions [m], shape (2(N+1),), descending from 0; forces [N], same shape.

    Raises
    ------
    KeyError: unknown train name. NotImplementedError: ``intermediate_only`` is False.
    """
    if name not in HSLM_A:
        raise KeyError(f"HSLM train {name!r}: expected one of {sorted(HSLM_A)}")
    if not intermediate_only:
        raise NotImplementedError(
            f"HSLM-{name}: the power-car and end-coach axle geometry of EN 1991-2 Figure "
            "6.12 is not available in this version (not confirmed from a source); call "
            "with intermediate_only=True for the N intermediate coaches of docs/model.md §10")
    tr = HSLM_A[name]
    k = np.arange(tr.coaches + 1, dtype=float)
    pos = -np.stack([k * tr.coach_length, k * tr.coach_length + tr.bogie_axle_spacing],
                    axis=1).ravel()
    return pos, np.full(pos.size, tr.axle_force)


# ---------------------------------------------------------------------------------------
# Jenkins P1/P2
# ---------------------------------------------------------------------------------------

JENKINS_TRACK_P2 = {"M_T2": 245.0, "K_T2": 150.0e6, "C_T": 55.4e3}
"""Track constants for the P2 force as commonly quoted (docs/model.md §10; Harvey, Gosling & Cope
1993, after Jenkins et al. 1974, British Rail data for CWR on concrete sleepers): effective
track mass M_T2 = 245 kg, track stiffness K_T2 = 150 MN/m, track damping C_T = 55.4 kN s/m,
per wheel. Not checked here against the primary source."""


def jenkins_p1_p2(*, static_load: float, speed: float, joint_angle_total: float,
                  unsprung_mass: float, hertz_stiffness: float, track_mass_p1: float,
                  track_mass_p2: float = JENKINS_TRACK_P2["M_T2"],
                  track_stiffness: float = JENKINS_TRACK_P2["K_T2"],
                  track_damping: float = JENKINS_TRACK_P2["C_T"]) -> tuple[float, float]:
    """Jenkins et al. (1974) P1 and P2 wheel forces at a dipped joint (thesis eq 2.7, after
    Harvey et al. 1993), as printed:

        P1 = P0 + 2αc √( h M_T1 / (1 + M_T1/M_u) )
        P2 = P0 + 2αc √(M_u/(M_u + M_T2)) [1 − π C_T / (4√(K_T2 (M_u + M_T2)))] √(K_T2 M_u)

    with ``2α`` the total joint angle (the sum of the running-on and running-off ramp
    angles, thesis §2.3.2), c the speed. The thesis states the inputs in kN, MN/m and
    kN s/m; the formulas are dimensionally homogeneous (√(N/m · kg) · m/s = N, and
    C_T/√(K M) is dimensionless), so they hold unchanged in SI, which is what this function
    takes. Per wheel.

    Parameters
    ----------
    static_load: P0, static wheel load [N]. speed: c [m/s]. joint_angle_total: 2α [rad].
    unsprung_mass: M_u per wheel [kg]. hertz_stiffness: h, linearised contact stiffness
        [N/m] (e.g. eq 2.16). track_mass_p1: M_T1, effective track mass for P1 [kg] (no
        default: the thesis gives none).
    track_mass_p2, track_stiffness, track_damping: M_T2 [kg], K_T2 [N/m], C_T [N s/m];
        defaults :data:`JENKINS_TRACK_P2`.

    Returns
    -------
    (P1, P2) [N].
    """
    positive = {"static_load": static_load, "unsprung_mass": unsprung_mass,
                "hertz_stiffness": hertz_stiffness, "track_mass_p1": track_mass_p1,
                "track_mass_p2": track_mass_p2, "track_stiffness": track_stiffness}
    non_negative = {"speed": speed, "joint_angle_total": joint_angle_total,
                    "track_damping": track_damping}
    for key, val in positive.items():
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{key} = {val!r}: expected a finite number > 0")
    for key, val in non_negative.items():
        if not (np.isfinite(val) and val >= 0):
            raise ValueError(f"{key} = {val!r}: expected a finite number >= 0")
    Mu, MT1, MT2 = unsprung_mass, track_mass_p1, track_mass_p2
    K, C = track_stiffness, track_damping
    drive = joint_angle_total * speed
    P1 = static_load + drive * np.sqrt(hertz_stiffness * MT1 / (1.0 + MT1 / Mu))
    damp = 1.0 - np.pi * C / (4.0 * np.sqrt(K * (Mu + MT2)))
    P2 = static_load + drive * np.sqrt(Mu / (Mu + MT2)) * damp * np.sqrt(K * Mu)
    return float(P1), float(P2)
