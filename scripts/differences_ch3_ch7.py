"""Reproduce the numbers of docs/differences.md sections 1, 2, 8 and 9 (thesis Ch. 3 and 7).

Rows (docs/differences.md):

1. std of the bridge impact factor, class 181, 60 m/s, FRA (Frýba) class 1, spans 10/35/70 m
   (thesis §7.2.2, Fig 7.3: 0.026 / 0.012 / 0.026 from five profiles per point);
2. the same for the §7.3 case study (class 181 + four Mark 3, 30 m, 40 m/s; thesis 0.003 /
   0.005 for classes 4 / 1 from ten profiles);
8. the Ch. 3 foundation stiffness κ that gives the largest σ_P (thesis: 4e6 N/m² for both
   vehicles; the project's default prediction: 4e5 for the coach);
9. the Ch. 3 absolute σ_P and peak probabilities (thesis: locomotive, class 1, 40 m/s:
   1.97 kN², 22 % of a peak above 120 % of static in 100 m).

Each hypothesis is implemented here, not as a feature of the package: profiles read with Ω
in cycles/m, eq 4.13's amplitude √(4GΔΩ), another band or number of terms (rows 1-2, run
through the production kernel, ``ensembles.chunks.run_case``); the sampling distribution of
a standard deviation from five or ten profiles and of the largest of many (exact, χ²); an
independent modal model of the bridge and the BoBo vehicles (sine modes, linear Hertz, numpy
RK4, its own profiles) that checks the kernel's impact-factor statistics; for
rows 8-9 an independent numpy frequency domain of the thesis's 2-DOF vehicle on four track
receptances: the moving-load receptance of the infinite beam (wavenumber quadrature, as the
project's prediction but not its residue code), the stationary infinite beam (closed form),
and a finite Euler FE beam of length L (free or pinned ends, consistent mass, foundation
κ and γ per metre) loaded at mid-length, by modal summation.

Units: SI (N, m, s); route frequency Ω in rad/m; PSDs in m²/(rad/m).

Usage (from the checkout root)::

    python -m scripts.differences_ch3_ch7 --row 8            # one row, full size
    python -m scripts.differences_ch3_ch7 --row 1 --quick    # fewer realisations
    python -m scripts.differences_ch3_ch7                     # every row
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import warnings
from collections.abc import Callable

import numpy as np
from scipy import linalg, special, stats

from taichi_rail.excitation import FRA_FRYBA_A, FraFrybaPSD, TrackPSD

TWO_PI = 2.0 * math.pi
FRA_BAND = (0.01, math.pi / 5)
"""The thesis's band for eq 3.3 [rad/m]."""

# ----------------------------------------------------------------------------------------
# Sampling distribution of a standard deviation (rows 1-2)
# ----------------------------------------------------------------------------------------


def sample_std_quantile(q: float, n: int) -> float:
    """Quantile ``q`` of ``s/σ`` for the sample std ``s`` (ddof 1) of ``n`` normal values."""
    return math.sqrt(stats.chi2.ppf(q, n - 1) / (n - 1))


def p_sample_std_above(ratio: float, n: int) -> float:
    """``P(s ≥ ratio σ)`` for the sample std of ``n`` normal values (exact, χ²_{n-1})."""
    return float(stats.chi2.sf((n - 1) * ratio**2, n - 1))


def p_sample_std_below(ratio: float, n: int) -> float:
    """``P(s ≤ ratio σ)`` for the sample std of ``n`` normal values (exact, χ²_{n-1})."""
    return float(stats.chi2.cdf((n - 1) * ratio**2, n - 1))


def p_largest_std_above(ratio: float, n: int, count: int) -> float:
    """``P(max of count independent sample stds ≥ ratio σ)``, each from ``n`` values with
    true std at most σ: an upper bound when σ is the largest of the true stds."""
    return float(1.0 - (1.0 - p_sample_std_above(ratio, n)) ** count)


# ----------------------------------------------------------------------------------------
# Profile hypotheses (rows 1-2): a PSD in rad/m whose profiles equal the hypothesis's
# ----------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class HypothesisPSD(TrackPSD):
    """eq 3.3 (Frýba's FRA) under a hypothesis, as an equivalent one-sided PSD in rad/m.

    ``cycles``: the formula and its band read with Ω in cycles/m: a profile
    ``Σ √(2 G(f_k) Δf) cos(2π f_k x + φ_k)`` has in rad/m the PSD ``G(Ω/2π)/2π`` over
    ``2π × [0.01, π/5]``. ``variance_factor``: 2 is eq 4.13's amplitude ``√(4 G ΔΩ)``.
    Only for this script (a cycles/m generator is not a feature of the package).
    """

    track_class: int = 1
    variance_factor: float = 1.0
    cycles: bool = False
    name = "fra-fryba-hypothesis"
    own_band = (0.0, 100.0)

    def _formula(self, om):
        base = FraFrybaPSD(track_class=self.track_class)
        if self.cycles:
            return self.variance_factor * base._formula(om / TWO_PI) / TWO_PI
        return self.variance_factor * base._formula(om)


def hypothesis_psd(name: str, track_class: int) -> TrackPSD | None:
    """The PSD of hypothesis ``name`` (``None``: the case's own ``fra-fryba``)."""
    if name in ("project", "terms100", "warmup-1m", "deck-step", "deck-continuous"):
        return None
    if name == "eq4.13":
        return HypothesisPSD(band=FRA_BAND, track_class=track_class, variance_factor=2.0)
    if name == "cycles":
        return HypothesisPSD(band=(TWO_PI * FRA_BAND[0], TWO_PI * FRA_BAND[1]),
                             track_class=track_class, cycles=True)
    if name == "cycles+eq4.13":
        return HypothesisPSD(band=(TWO_PI * FRA_BAND[0], TWO_PI * FRA_BAND[1]),
                             track_class=track_class, cycles=True, variance_factor=2.0)
    if name == "band-2pi":
        return HypothesisPSD(band=(FRA_BAND[0], TWO_PI), track_class=track_class)
    raise ValueError(f"unknown hypothesis {name!r}")


BRIDGE_SPANS = {10.0: (0.014, 65.0), 35.0: (0.514, 102.5), 70.0: (3.214, 155.0)}
"""span [m] -> (I [m⁴], run.distance [m]) as ensembles/campaigns/ch7_impact_factors.toml."""


def bridge_campaign(span: float, speed: float, track_class: int, size: int,
                    seed: int = 79) -> dict:
    """§7.2 on the Table 7.1 span ``span`` [m]: class 181, FRA class ``track_class``,
    warm-up 40 m on the profile before the deck, as the shipped campaign."""
    inertia, distance = BRIDGE_SPANS[span]
    return {"campaign": {"name": "differences-row1", "seed": seed},
            "vehicle": {"preset": "class-181"},
            "track": {"model": "bridge", "E": 210e9, "mu": 1.2e4, "elements": 24,
                      "damping_ratio": 0.0, "span": span, "I": inertia},
            "contact": {"model": "hertz", "c_H": 1.0e11},
            "irregularity": {"psd": "fra-fryba", "track_class": track_class},
            "run": {"speed": speed, "distance": distance, "warmup": 40.0,
                    "integrator": "auto", "dt": "auto"},
            "ensemble": {"size": size, "chunk": 64}}


def case_study_campaign(track_class: int, size: int, seed: int = 73) -> dict:
    """§7.3: class 181 + four Mark 3 (gap 0) on the 30 m concrete bridge at 40 m/s, as
    ensembles/campaigns/ch7_case_study.toml's random cases."""
    return {"campaign": {"name": "differences-row2", "seed": seed},
            "train": [{"preset": "class-181"}, {"preset": "mark3-coach", "count": 4,
                                                "gap": 0.0}],
            "track": {"model": "bridge", "span": 30.0, "E": 2.943e10, "I": 3.81,
                      "mu": 3.4088e4, "elements": 26, "damping_ratio": 0.0},
            "contact": {"model": "hertz", "c_H": 1.0e11},
            "irregularity": {"psd": "fra-fryba", "track_class": track_class},
            "run": {"speed": 40.0, "distance": 185.0, "warmup": 40.0,
                    "integrator": "auto", "dt": "auto"},
            "ensemble": {"size": size, "chunk": 64}}


@contextlib.contextmanager
def deck_only_profiles(warmup: float, step: bool):
    """Profiles only on the deck (thesis §7.2.2: "applied ... at the wheel-bridge contact
    interface"): zero on the approach, and on the deck ``ξ`` itself (``step``: a jump of
    ``ξ(0)`` at the abutment) or ``ξ − ξ(0)`` (continuous). Patches the sampler while active.

    The deck starts at profile coordinate ``x0 + warmup`` (the leading wheel starts at
    ``x0``, ``warmup`` [m] before the deck; taichi_rail.co_moving_model.ProfileGrid).
    """
    from ensembles.sampling import ProfileSampler

    original = ProfileSampler.sample

    def sample(self, seed, case, realisations):
        grid = original(self, seed, case, realisations)
        x = np.arange(grid.values.shape[1]) * grid.dx
        deck = grid.x0 + warmup
        at_deck = np.array([np.interp(deck, x, v) for v in grid.values])
        values = grid.values - (0.0 if step else at_deck[:, None])
        values = np.where(x[None, :] < deck, 0.0, values)
        return dataclasses.replace(grid, values=np.ascontiguousarray(values))

    ProfileSampler.sample = sample
    try:
        yield
    finally:
        ProfileSampler.sample = original


def impact_factors(campaign: dict, hypothesis: str, seed: int) -> np.ndarray:
    """Impact factors of every stable realisation of the campaign's one case under
    ``hypothesis`` (production kernel, implicit default step)."""
    import ensembles as tr
    from ensembles.chunks import run_case

    if hypothesis == "warmup-1m":
        campaign = dict(campaign, run=dict(campaign["run"], warmup=1.0))
    case = tr.load_campaign(campaign).cases[0]
    psd = hypothesis_psd(hypothesis, campaign["irregularity"]["track_class"])
    if psd is not None:
        case = dataclasses.replace(case, psd=psd)
    if hypothesis == "terms100":
        case = dataclasses.replace(
            case, irregularity=dataclasses.replace(case.irregularity, terms=100))
    patch = (deck_only_profiles(case.run.warmup, hypothesis == "deck-step")
             if hypothesis.startswith("deck-") else contextlib.nullcontext())
    with warnings.catch_warnings(), patch:
        warnings.simplefilter("ignore")  # the 628 m wavelength warning: IF is per passage
        res = run_case(case, seed)
    return res.outputs["impact_factor"][~res.unstable]


def std_with_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Sample std (ddof 1) and its 95 % χ² interval."""
    n = x.size
    s = float(np.std(x, ddof=1))
    return s, s / sample_std_quantile(0.975, n), s / sample_std_quantile(0.025, n)


# ----------------------------------------------------------------------------------------
# An independent modal model of the bridge (rows 1-2)
# ----------------------------------------------------------------------------------------

BOGIE_VEHICLES = {
    "class-181": {"m_c": 40e3, "I_c": 1255.159e3, "m_b": 8.477e3, "I_b": 13.665e3,
                  "m_w": 2e3, "k2": 500e3, "c2": 100e3, "k1": 1600e3, "c1": 200e3,
                  "lc": 3.429, "lb": 1.235},
    "mark3-coach": {"m_c": 33.992e3, "I_c": 2086e3, "m_b": 3e3, "I_b": 3.47e3, "m_w": 2e3,
                    "k2": 1000e3, "c2": 100e3, "k1": 550e3, "c1": 200e3, "lc": 6.7,
                    "lb": 1.3},
}
"""Thesis App. C.1-C.2 (docs/model.md §4): masses [kg], inertias [kg m²], secondary (k2, c2,
per bogie) and primary (k1, c1, per axle) [N/m, N s/m], semi bogie-centre and semi axle
spacings [m]."""


def bogie_vehicle(p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """M, C, K (10 × 10: body z, θ; bogies z, θ; four wheels z; downward positive, θ such
    that a point s ahead moves z + sθ) and the static axle load [N] of a BoBo vehicle."""
    M = np.diag([p["m_c"], p["I_c"], p["m_b"], p["I_b"], p["m_b"], p["I_b"]] + [p["m_w"]] * 4)
    K, C = np.zeros((10, 10)), np.zeros((10, 10))
    for i, s in enumerate((p["lc"], -p["lc"])):
        b = np.zeros(10)
        b[[0, 1, 2 + 2 * i]] = 1.0, s, -1.0
        K += p["k2"] * np.outer(b, b)
        C += p["c2"] * np.outer(b, b)
        for j, t in enumerate((p["lb"], -p["lb"])):
            b = np.zeros(10)
            b[[2 + 2 * i, 3 + 2 * i, 6 + 2 * i + j]] = 1.0, t, -1.0
            K += p["k1"] * np.outer(b, b)
            C += p["c1"] * np.outer(b, b)
    static = (p["m_c"] + 2 * p["m_b"] + 4 * p["m_w"]) * 9.81 / 4
    return M, C, K, static


def static_midspan(a: np.ndarray, span: float, EI: float) -> np.ndarray:
    """Mid-span deflection [m/N] of a simply supported beam under a unit load at ``a``
    [m] (0 off the span), closed form."""
    a = np.asarray(a, dtype=float)
    x, b = 0.5 * span, span - a
    near = b * x * (span**2 - b**2 - x**2) / (6 * EI * span)
    far = a * (span - x) * (span**2 - a**2 - (span - x) ** 2) / (6 * EI * span)
    return np.where((a >= 0) & (a <= span), np.where(a >= x, near, far), 0.0)


def modal_profiles(count: int, seed: int, track_class: int, *, cycles: bool = False,
                   variance_factor: float = 1.0, terms: int = 2000, start: float = -160.0,
                   stop: float = 200.0, step: float = 0.05) -> Callable:
    """Random eq 3.3 profiles by the direct cosine sum on a grid (own phases, numpy
    ``default_rng(seed)``), linearly interpolated: ``xi(x)`` [m] for positions (n,) ->
    (count, n). ``cycles``: Ω_k = 2π f_k with the amplitudes of f_k [cycles/m]."""
    lo, hi = FRA_BAND
    d = (hi - lo) / terms
    f = lo + (np.arange(terms) + 0.5) * d
    amp = np.sqrt(2.0 * variance_factor * fra_fryba(f, track_class) * d)
    om = TWO_PI * f if cycles else f
    ph = np.random.default_rng(seed).uniform(0.0, TWO_PI, (count, terms))
    xg = np.arange(start, stop, step)
    vals = (np.cos(np.outer(xg, om)) @ (amp * np.cos(ph)).T
            - np.sin(np.outer(xg, om)) @ (amp * np.sin(ph)).T).T

    def xi(x):
        u = (x - start) / step
        i = np.floor(u).astype(int)
        fr = u - i
        return vals[:, i] * (1 - fr) + vals[:, i + 1] * fr
    return xi


def modal_impact_factors(vehicles: list[str], wheel_x: np.ndarray, span: float, EI: float,
                         mu: float, speed: float, xi: Callable | None, count: int, *,
                         warmup: float = 40.0, modes: int = 8, c_h: float = 1.0e11,
                         dt: float | None = None) -> np.ndarray:
    """Impact factors from a modal model written for this test, not the package's.

    An undamped simply supported beam (``modes`` sine modes, modal mass μL/2) under
    uncoupled BoBo vehicles (:func:`bogie_vehicle`), wheels at ``wheel_x`` [m] (leading at 0,
    four per vehicle), linearised Hertz about each static load, rigid approaches, the
    profile ``xi`` (``None``: smooth), classical RK4 in numpy. The vehicles start in static
    equilibrium on the profile ``warmup`` [m] before the deck; the run ends with the last
    wheel span/2 past the deck. IF = max mid-span deflection / max static mid-span
    deflection of the static axle loads over all positions.
    """
    blocks = [bogie_vehicle(BOGIE_VEHICLES[v]) for v in vehicles]
    nv = 10 * len(blocks)
    M, C, K = (linalg.block_diag(*(b[i] for b in blocks)) for i in range(3))
    Ps = np.repeat([b[3] for b in blocks], 4)
    kh = hertz_stiffness(Ps, c_h)
    wheel = np.concatenate([10 * i + np.arange(6, 10) for i in range(len(blocks))])
    n = np.arange(1, modes + 1)
    wn = (n * math.pi / span) ** 2 * math.sqrt(EI / mu)
    mn = mu * span / 2
    dt = dt or min(0.3 / wn[-1], 2e-4)
    steps = int(math.ceil((warmup + span - wheel_x.min() + span / 2) / speed / dt))
    Minv = np.linalg.inv(M)
    R = count if xi is not None else 1
    profile = xi if xi is not None else (lambda x: np.zeros((1, x.size)))

    def deriv(t, y):
        q, v, a, av = y
        x = -warmup + speed * t + wheel_x
        on = (x >= 0) & (x <= span)
        phi = np.where(on, np.sin(np.outer(n, np.clip(x, 0, span)) * math.pi / span), 0.0)
        dP = kh * (q[:, wheel] - a @ phi - profile(x))
        F = np.zeros_like(q)
        F[:, wheel] = -dP
        return (v, (F - v @ C.T - q @ K.T) @ Minv.T, av,
                ((Ps + dP) * on) @ phi.T / mn - a * wn**2)

    KT = K.copy()
    KT[wheel, wheel] += kh
    rhs = np.zeros((R, nv))
    rhs[:, wheel] = kh * profile(-warmup + wheel_x)
    y = [np.linalg.solve(KT, rhs.T).T, np.zeros((R, nv)), np.zeros((R, modes)),
         np.zeros((R, modes))]
    mid = np.sin(n * math.pi / 2)
    wmax = np.full(R, -np.inf)
    t = 0.0
    for _ in range(steps):
        k1 = deriv(t, y)
        k2 = deriv(t + dt / 2, [u + dt / 2 * k for u, k in zip(y, k1, strict=True)])
        k3 = deriv(t + dt / 2, [u + dt / 2 * k for u, k in zip(y, k2, strict=True)])
        k4 = deriv(t + dt, [u + dt * k for u, k in zip(y, k3, strict=True)])
        y = [u + dt / 6 * (a + 2 * b + 2 * c + d)
             for u, a, b, c, d in zip(y, k1, k2, k3, k4, strict=True)]
        t += dt
        wmax = np.maximum(wmax, y[2] @ mid)
    pos = np.linspace(-span, span - wheel_x.min(), 20001)
    ws = max(float(Ps @ static_midspan(p + wheel_x, span, EI)) for p in pos)
    return wmax / ws


CLASS181_WHEELS = np.array([0.0, -2.47, -6.858, -9.328])
"""Class 181 wheel positions [m] (leading at 0)."""


def case_study_wheels() -> np.ndarray:
    """The §7.3 train's 20 wheel positions [m]: class 181 then four Mark 3 with gap 0,
    vehicle ends as docs/model.md §4 (the project's geometry, an input here)."""
    import ensembles as tr
    from ensembles.case_plan import plan_case

    case = tr.load_campaign(case_study_campaign(4, 1)).cases[0]
    return np.asarray(plan_case(case).model.wheel_x, dtype=float)


# ----------------------------------------------------------------------------------------
# Chapter 3 frequency domain in numpy (rows 8-9)
# ----------------------------------------------------------------------------------------

CH3_VEHICLES = {
    "loco": {"m_b": 15000.0, "m_w": 2700.0, "k_b": 3.0e7, "c_b": 2.0e3, "P_s": 228e3,
             "level": 4560.0},
    "coach": {"m_b": 3000.0, "m_w": 1700.0, "k_b": 1.5e7, "c_b": 2.0e3, "P_s": 153e3,
              "level": 3060.0},
}
"""Table 3.1 with the static-load erratum (228 / 153 kN); ``level``: the thesis's 120 % of
its printed static load, kept as a margin above static [N] (§3.4.4-3.4.5)."""

CH3_BEAM = {"EI": 4.5e6, "mu": 119.0, "kappa": 4.0e7, "gamma": 1.2e5}
"""Table 3.2 with the EI erratum [N m², kg/m, N/m², N s/m²]."""

Receptance = Callable[[np.ndarray], np.ndarray]


def fra_fryba(om: np.ndarray, track_class: int) -> np.ndarray:
    """eq 3.3 [m²/(rad/m)] for Ω [rad/m] (no band limits)."""
    o1, o2 = 0.0233, 0.131
    return FRA_FRYBA_A[track_class] * o2**2 * (om**2 + o1**2) / (om**4 * (om**2 + o2**2))


def hertz_stiffness(static: float, c_h: float = 1.0e11) -> float:
    """Linearised Hertz ``1.5 c_H^{2/3} P_s^{1/3}`` [N/m] (eq 3.22)."""
    return 1.5 * c_h ** (2.0 / 3.0) * static ** (1.0 / 3.0)


def vehicle_receptance(w: np.ndarray, m_b: float, m_w: float, k_b: float, c_b: float,
                       **_) -> np.ndarray:
    """Wheel driving-point receptance of the 2-DOF vehicle [m/N] at ω [rad/s]."""
    ks = k_b + 1j * w * c_b
    return 1.0 / (-m_w * w**2 + ks - ks**2 / (ks - m_b * w**2))


def stationary_beam(EI: float, mu: float, kappa: float, gamma: float) -> Receptance:
    """Point receptance of the infinite beam on a Kelvin foundation, load not moving:
    ``1/(2√2 EI a³)``, ``a = ((κ − μω² + iγω)/EI)^{1/4}`` (principal root) [m/N]."""
    def r(w):
        a = ((kappa - mu * w**2 + 1j * gamma * w) / EI) ** 0.25
        return 1.0 / (2.0 * math.sqrt(2.0) * EI * a**3)
    return r


def moving_beam(speed: float, EI: float, mu: float, kappa: float, gamma: float,
                nodes: int = 4000) -> Receptance:
    """Moving-load receptance of the infinite beam (docs/model.md §8) by quadrature:
    ``(1/2π)∫ dk / (EIk⁴ − μ(ω−ck)² + iγ(ω−ck) + κ)`` with ``k = s tan θ``, Gauss-Legendre
    in θ (``s = (κ/EI)^{1/4}``) [m/N]."""
    x, wt = special.roots_legendre(nodes)
    th, wt = 0.5 * math.pi * x, 0.5 * math.pi * wt
    s = (kappa / EI) ** 0.25
    k = s * np.tan(th)
    jw = wt * s / np.cos(th) ** 2 / TWO_PI

    def r(w):
        out = np.empty(w.size, complex)
        for i in range(0, w.size, 256):
            wr = w[i:i + 256, None] - speed * k[None, :]
            out[i:i + 256] = (jw / (EI * k**4 - mu * wr**2 + 1j * gamma * wr + kappa)).sum(1)
        return out
    return r


def finite_beam(length: float, EI: float, mu: float, kappa: float, gamma: float,
                ends: str = "free", element: float = 0.25) -> Receptance:
    """Mid-length point receptance of a finite Euler FE beam on a Kelvin foundation [m/N].

    Hermite elements of about ``element`` [m] (an even number), consistent mass; the
    foundation's consistent stiffness and damping are ``κ/μ`` and ``γ/μ`` times the
    translational mass matrix, so the beam's modes (``ends``: ``"free"`` or ``"pinned"``)
    diagonalise all three: ``α = Σ φ_n(mid)² / (ω_n² + κ/μ − ω² + iωγ/μ)``.
    """
    n = max(2, 2 * round(length / element / 2))
    h = length / n
    ke = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    me = mu * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                  [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                  [54, 13 * h, 156, -22 * h],
                                  [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    size = 2 * (n + 1)
    K, M = np.zeros((size, size)), np.zeros((size, size))
    for e in range(n):
        i = slice(2 * e, 2 * e + 4)
        K[i, i] += ke
        M[i, i] += me
    keep = np.arange(size)
    if ends == "pinned":
        keep = np.setdiff1d(keep, [0, 2 * n])
    elif ends != "free":
        raise ValueError(f"ends = {ends!r}: expected 'free' or 'pinned'")
    K, M = K[np.ix_(keep, keep)], M[np.ix_(keep, keep)]
    w2, V = linalg.eigh(K, M)
    w2 = np.maximum(w2, 0.0) + kappa / mu
    phi2 = V[int(np.nonzero(keep == n)[0][0])] ** 2  # the mid-length node's deflection

    def r(w):
        w = np.asarray(w)[:, None]
        return (phi2 / (w2 - w**2 + 1j * w * gamma / mu)).sum(axis=1)
    return r


def rigid_mass_track(mass: float, k: float, c: float) -> Receptance:
    """A single track mass on a spring and damper (thesis Ch. 4's discrete track) [m/N]."""
    return lambda w: 1.0 / (k - mass * w**2 + 1j * w * c)


@dataclasses.dataclass(frozen=True)
class Ch3Stats:
    """Contact-force statistics: σ_P [N], thesis Np = √(m4/m2) [1/m], β (eq 3.21) and the
    probability that the largest of ⌊Np L⌋ peaks in ``L`` = 100 m exceeds the level."""

    std: float
    peaks_per_m: float
    bandwidth: float
    p_exceed: float


def peak_exceedance(alpha: float, beta: float) -> float:
    """eq 3.20 (with √2 β; the thesis prints √(2β), see analysis/peaks.py)."""
    r = math.sqrt(max(0.0, 1 - beta**2))
    d = math.sqrt(2.0) * beta
    return (0.5 * (1 - special.erf(alpha / d))
            + 0.5 * r * math.exp(-0.5 * alpha**2) * (1 + special.erf(alpha * r / d)))


def first_peak_probability(level: float, std: float, peaks_per_m: float, beta: float,
                           distance: float = 100.0) -> float:
    """App. A eq A.5, j = 1: ``1 − (1 − P(level/σ))^⌊Np L⌋``."""
    p = peak_exceedance(level / std, beta)
    return float(-math.expm1(math.floor(peaks_per_m * distance) * math.log1p(-p)))


def ch3_stats(track: Receptance, vehicle: dict, speed: float = 40.0, track_class: int = 4,
              points: int = 6000) -> Ch3Stats:
    """σ_P, Np, β and the 100 m first-peak probability of the 2-DOF vehicle on ``track``
    (``P = −ξ/(1/k_H + R_vehicle + R_track)``), moments by the trapezoid rule on a log grid
    of ``points`` route frequencies over [0.01, π/5] rad/m."""
    om = np.geomspace(*FRA_BAND, points)
    w = speed * om
    H = 1.0 / (1.0 / hertz_stiffness(vehicle["P_s"]) + vehicle_receptance(w, **vehicle)
               + track(w))
    S = np.abs(H) ** 2 * fra_fryba(om, track_class)
    m0, m2, m4 = (float(np.trapezoid(S * om**p, om)) for p in (0, 2, 4))
    Np = math.sqrt(m4 / m2)
    beta = math.sqrt(1.0 - m2**2 / (m0 * m4))
    std = math.sqrt(m0)
    return Ch3Stats(std, Np, beta, first_peak_probability(vehicle["level"], std, Np, beta))


def level_for_probability(p: float, stats_: Ch3Stats) -> float:
    """The margin above static [N] whose 100 m first-peak probability is ``p``."""
    from scipy.optimize import brentq

    return float(brentq(lambda a: first_peak_probability(a, stats_.std, stats_.peaks_per_m,
                                                         stats_.bandwidth) - p,
                        1e-3 * stats_.std, 20 * stats_.std))


def track_models(kappa: float = CH3_BEAM["kappa"], speed: float = 40.0,
                 quick: bool = False) -> dict[str, Receptance]:
    """The track receptances compared in rows 8-9 at foundation stiffness ``kappa``."""
    b = dict(CH3_BEAM, kappa=kappa)
    out = {"moving infinite (project)": moving_beam(speed, **b, nodes=1500 if quick else 3000),
           "stationary infinite": stationary_beam(**b),
           "FE 1 m free": finite_beam(1.0, **b)}
    if not quick:
        out["FE 20 m free"] = finite_beam(20.0, **b)
    return out


# ----------------------------------------------------------------------------------------
# Rows
# ----------------------------------------------------------------------------------------


def row1(quick: bool) -> dict:
    """Bridge IF std at 60 m/s, class 1, under each hypothesis; and the order statistic."""
    out = {}
    plan = ([(10.0, h, 16) for h in ("project", "eq4.13", "cycles")] if quick else
            [(10.0, "project", 128), (10.0, "eq4.13", 128), (10.0, "cycles", 64),
             (10.0, "cycles+eq4.13", 32), (10.0, "band-2pi", 64), (10.0, "terms100", 64),
             (10.0, "warmup-1m", 64), (10.0, "deck-continuous", 64), (10.0, "deck-step", 64),
             (35.0, "project", 64), (35.0, "eq4.13", 64), (35.0, "cycles", 32),
             (70.0, "project", 64), (70.0, "eq4.13", 64), (70.0, "cycles", 32)])
    for span, hyp, size in plan:
        x = impact_factors(bridge_campaign(span, 60.0, 1, size), hyp, 79)
        s, lo, hi = std_with_ci(x)
        out[(span, hyp)] = {"mean": float(x.mean()), "std": s, "ci": (lo, hi), "n": x.size}
        print(f"row 1  span {span:4.0f} m  {hyp:14s} R={x.size:3d}  mean IF {x.mean():.5f}"
              f"  std {s:.5f} [{lo:.5f}, {hi:.5f}]", flush=True)
    modal_plan = ([(10.0, "project", 16)] if quick else
                  [(10.0, "project", 128), (10.0, "eq4.13", 128), (10.0, "cycles", 64),
                   (35.0, "project", 64), (70.0, "project", 64)])
    for span in sorted({p[0] for p in modal_plan}):
        EI = 210e9 * BRIDGE_SPANS[span][0]
        smooth = modal_impact_factors(["class-181"], CLASS181_WHEELS, span, EI, 1.2e4, 60.0,
                                      None, 1)[0]
        out[(span, "modal smooth")] = {"mean": float(smooth)}
        print(f"row 1  modal model  span {span:4.0f} m  smooth IF {smooth:.5f}", flush=True)
    for span, hyp, size in modal_plan:
        xi = modal_profiles(size, 5, 1, cycles=hyp == "cycles",
                            variance_factor=2.0 if hyp == "eq4.13" else 1.0)
        x = modal_impact_factors(["class-181"], CLASS181_WHEELS, span,
                                 210e9 * BRIDGE_SPANS[span][0], 1.2e4, 60.0, xi, size)
        s_, lo, hi = std_with_ci(x)
        out[(span, "modal " + hyp)] = {"mean": float(x.mean()), "std": s_, "ci": (lo, hi),
                                       "n": x.size}
        print(f"row 1  modal model  span {span:4.0f} m  {hyp:14s} R={x.size:3d}  mean IF "
              f"{x.mean():.5f}  std {s_:.5f} [{lo:.5f}, {hi:.5f}]", flush=True)
    if quick:
        return out
    sigma = out[(10.0, "eq4.13")]["std"]
    for span, thesis in ((10.0, 0.026), (35.0, 0.012), (70.0, 0.026)):
        if (span, "eq4.13") not in out:
            continue
        ratio = thesis / out[(span, "eq4.13")]["std"]
        print(f"row 1  span {span:.0f} m: thesis {thesis} = {ratio:.2f} x our std with eq 4.13;"
              f" P(one 5-profile std >= that) = {p_sample_std_above(ratio, 5):.2e};"
              f" P(largest of 36 >= that) <= {p_largest_std_above(ratio, 5, 36):.2e}")
    for span, thesis in ((10.0, 0.026), (35.0, 0.012), (70.0, 0.026)):
        if (span, "cycles") in out:
            ratio = thesis / out[(span, "cycles")]["std"]
            print(f"row 1  span {span:.0f} m: thesis {thesis} = {ratio:.2f} x our std with "
                  f"cycles/m; P(a 5-profile std <= that) = {p_sample_std_below(ratio, 5):.3f}")
    print(f"row 1  95 % range of a 5-profile std: [{sample_std_quantile(0.025, 5):.2f}, "
          f"{sample_std_quantile(0.975, 5):.2f}] sigma; eq 4.13 sigma (10 m) {sigma:.5f}")
    return out


def row2(quick: bool) -> dict:
    """Case-study IF std (classes 4 and 1) under each hypothesis; the order statistic."""
    out = {}
    size = 16 if quick else 32
    hyps = ("project", "eq4.13") if quick else ("project", "eq4.13", "cycles", "deck-step")
    for cls in (4, 1):
        for hyp in hyps:
            x = impact_factors(case_study_campaign(cls, size), hyp, 73)
            s, lo, hi = std_with_ci(x)
            out[(cls, hyp)] = {"mean": float(x.mean()), "std": s, "ci": (lo, hi), "n": x.size}
            print(f"row 2  class {cls}  {hyp:8s} R={x.size:3d}  mean IF {x.mean():.5f}  std "
                  f"{s:.5f} [{lo:.5f}, {hi:.5f}]", flush=True)
    wheels = case_study_wheels()
    train = ["class-181"] + ["mark3-coach"] * 4
    bridge = (30.0, 2.943e10 * 3.81, 3.4088e4, 40.0)
    smooth = modal_impact_factors(train, wheels, *bridge, None, 1)[0]
    out["modal smooth"] = float(smooth)
    print(f"row 2  modal model  smooth IF {smooth:.5f}", flush=True)
    for cls in (4, 1):
        x = modal_impact_factors(train, wheels, *bridge, modal_profiles(size, 5, cls), size)
        s_, lo, hi = std_with_ci(x)
        out[(cls, "modal project")] = {"mean": float(x.mean()), "std": s_, "ci": (lo, hi),
                                       "n": x.size}
        print(f"row 2  modal model  class {cls}  R={x.size:3d}  mean IF {x.mean():.5f}  std "
              f"{s_:.5f} [{lo:.5f}, {hi:.5f}]", flush=True)
    for cls, thesis in ((4, 0.003), (1, 0.005)):
        ratio = thesis / out[(cls, "eq4.13")]["std"]
        print(f"row 2  class {cls}: thesis {thesis} = {ratio:.2f} x our std with eq 4.13; "
              f"P(a 10-profile std >= that) = {p_sample_std_above(ratio, 10):.2e}")
        for hyp in ("cycles", "deck-step"):
            if (cls, hyp) in out:
                r = thesis / out[(cls, hyp)]["std"]
                print(f"row 2  class {cls}: thesis {thesis} = {r:.2f} x our std with {hyp}; "
                      f"P(a 10-profile std <= that) = {p_sample_std_below(r, 10):.3f}, "
                      f">= that: {p_sample_std_above(r, 10):.3f}")
    return out


def row8(quick: bool) -> dict:
    """σ_P against κ for both vehicles on each track receptance; the κ of the largest."""
    kappas = (4e5, 4e6, 4e7, 4e8, 4e9)
    out: dict = {}
    for veh in ("coach",) if quick else ("coach", "loco"):
        table: dict[str, list[float]] = {}
        for kap in kappas[:2] if quick else kappas:
            for name, r in track_models(kap, quick=quick).items():
                table.setdefault(name, []).append(ch3_stats(r, CH3_VEHICLES[veh],
                                                            points=1500 if quick else 4000).std)
        for name, row in table.items():
            best = kappas[int(np.argmax(row))]  # quick: 4e5 and 4e6 only
            out[(veh, name)] = {"std": row, "kappa_max": best}
            print(f"row 8  {veh:5s} {name:26s} sigma_P [N] at kappa 4e5, 4e6, ...: "
                  + " ".join(f"{v:7.1f}" for v in row) + f"   largest at {best:.0e}")
    return out


def order_level_probability(j: int, margin: float, st: Ch3Stats,
                            distance: float = 100.0) -> float:
    """Probability that at least ``j`` of the ⌊Np L⌋ peaks exceed ``margin`` [N] above
    static (App. A eq A.5)."""
    p = peak_exceedance(margin / st.std, st.bandwidth)
    return float(stats.binom.sf(j - 1, math.floor(st.peaks_per_m * distance), p))


THESIS_CH3 = {"class 1: sigma_P [N]": math.sqrt(1.97e6), "class 1: P first peak": 0.22,
              "class 1: 0.1 % margin [N]": 29.3e3 - 22.8e3,
              "60 m/s: sigma_P [N]": 6.0e3, "60 m/s: 0.1 % margin [N]": 48.15e3 - 22.8e3,
              "k_b 3e6: 0.1 % margin [N]": 38.75e3 - 22.8e3}
"""Thesis §3.4.4 and §3.5.1 (locomotive, 40 m/s, class 4 unless named; the thesis's forces
less its printed static 22.8 kN are margins above static; "approximately 6 kN" at 60 m/s)."""


def row9(quick: bool) -> dict:
    """Locomotive σ_P, 100 m peak probability and 0.1 % levels on each track receptance."""
    out: dict = {}
    loco = CH3_VEHICLES["loco"]
    pts = 1500 if quick else 4000
    thesis_std = THESIS_CH3["class 1: sigma_P [N]"]
    ref = ch3_stats(stationary_beam(**CH3_BEAM), loco, track_class=1, points=pts)
    p_thesis_std = first_peak_probability(loco["level"], thesis_std, 0.53, ref.bandwidth)
    print(f"row 9  thesis sigma_P {thesis_std:.1f} N (1.97 kN^2), Np 0.53, our beta "
          f"{ref.bandwidth:.3f}: P(first peak > static + 4.56 kN in 100 m) = {p_thesis_std:.3f}")
    print("row 9  thesis: " + "; ".join(f"{k} {v:.4g}" for k, v in THESIS_CH3.items()))
    out["thesis_std_probability"] = p_thesis_std
    models = {} if quick else dict(track_models(quick=quick))
    models["stationary infinite"] = stationary_beam(**CH3_BEAM)
    lengths = (1.0, 5.0) if quick else (0.8, 1.0, 1.2, 2.0, 5.0, 10.0, 40.0)
    for L in lengths:
        models[f"FE {L:g} m free"] = finite_beam(L, **CH3_BEAM)
        if not quick:
            models[f"FE {L:g} m pinned"] = finite_beam(L, **CH3_BEAM, ends="pinned")
    models["one mass 119 kg, 4e7 N/m, 1.2e5 N s/m"] = rigid_mass_track(119.0, 4.0e7, 1.2e5)
    soft = dict(loco, k_b=3.0e6)
    for name, r in models.items():
        s1 = ch3_stats(r, loco, track_class=1, points=pts)
        s60 = ch3_stats(r, loco, speed=60.0, points=pts)
        skb = ch3_stats(r, soft, points=pts)
        res = {"class 1: sigma_P [N]": s1.std, "class 1: P first peak": s1.p_exceed,
               "class 1: 0.1 % margin [N]": level_for_probability(1e-3, s1),
               "60 m/s: sigma_P [N]": s60.std,
               "60 m/s: 0.1 % margin [N]": level_for_probability(1e-3, s60),
               "k_b 3e6: 0.1 % margin [N]": level_for_probability(1e-3, skb),
               "60 m/s: P(>= 49 peaks above +4.56 kN)": order_level_probability(
                   49, loco["level"], s60),
               "class 1: Np [1/m]": s1.peaks_per_m}
        out[name] = res
        print(f"row 9  {name:38s} class 1: sigma_P {s1.std:7.1f} N  Np {s1.peaks_per_m:.3f}"
              f"  P {s1.p_exceed:.3f}  0.1 % margin {res['class 1: 0.1 % margin [N]']:6.0f} N"
              f" | 60 m/s: sigma_P {s60.std:7.1f} N  0.1 % margin "
              f"{res['60 m/s: 0.1 % margin [N]']:6.0f} N  P(>=49 peaks) "
              f"{res['60 m/s: P(>= 49 peaks above +4.56 kN)']:.1e}"
              f" | k_b 3e6: 0.1 % margin {res['k_b 3e6: 0.1 % margin [N]']:6.0f} N")
    return out


ROWS = {1: row1, 2: row2, 8: row8, 9: row9}


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--row N`` (1, 2, 8 or 9; default all), ``--quick``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--row", type=int, choices=sorted(ROWS), action="append",
                    help="row of docs/differences.md (repeatable; default: all)")
    ap.add_argument("--quick", action="store_true", help="fewer realisations and grid points")
    args = ap.parse_args(argv)
    for row in args.row or sorted(ROWS):
        ROWS[row](args.quick)


if __name__ == "__main__":
    main()
