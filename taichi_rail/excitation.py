"""Vertical track irregularity: PSDs (docs/model.md §2) and random profiles (docs/model.md §3).

All PSDs are one-sided, ``G(Omega)`` in m²/(rad/m), route frequency ``Omega`` in **rad/m**,
and zero outside their band; the variance is ``∫ G dOmega`` over the band. Profiles are
downward positive (a positive value is a dip).
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy import fft as scipy_fft
from scipy import integrate

from .errors import ModelError, check_positive

FRA_FRYBA_A = {1: 15.53e-8, 2: 8.85e-8, 3: 4.92e-8, 4: 2.75e-8, 5: 1.57e-8, 6: 0.98e-8}
"""Frýba (1996) FRA constant A [m rad] per track class 1…6 (docs/model.md §2)."""

FRA_AV = {1: 1.2107e-4, 2: 1.0181e-4, 3: 0.6816e-4, 4: 0.5376e-4, 5: 0.2095e-4, 6: 0.0339e-4}
"""US FRA/AAR standard roughness A_v [m rad] per class 1…6 (Hamid & Yang; docs/model.md §2)."""

GERMAN_AV = {"german-low": 4.032e-7, "german-high": 1.080e-6}
"""German high-speed spectra A_v [m rad] (low and high irregularity; docs/model.md §2)."""


@dataclass(frozen=True)
class TrackPSD(ABC):
    """One-sided PSD of vertical track irregularity.

    Attributes
    ----------
    band: ``(Omega_l, Omega_u)`` [rad/m]; ``G = 0`` outside. Defaults to the PSD's own band.
    """

    band: tuple[float, float] = field(default=(0.0, 0.0))

    name: ClassVar[str] = "abstract"
    source: ClassVar[str] = ""
    own_band: ClassVar[tuple[float, float]] = (0.0, 0.0)

    def __post_init__(self) -> None:
        band = tuple(float(b) for b in self.band)
        if band == (0.0, 0.0):
            band = self.own_band
        lo, hi = band
        olo, ohi = self.own_band
        if not (olo - 1e-12 <= lo < hi <= ohi + 1e-12):
            raise ModelError("irregularity.band", list(band),
                             f"[lo, hi] with {olo:g} <= lo < hi <= {ohi:g} rad/m "
                             f"(the band where {self.name!r} is defined)")
        object.__setattr__(self, "band", (lo, hi))

    @abstractmethod
    def _formula(self, omega: np.ndarray) -> np.ndarray:
        """The PSD formula [m²/(rad/m)] without band limits."""

    def __call__(self, omega: np.ndarray | float) -> np.ndarray:
        """``G(omega)`` [m²/(rad/m)] for route frequency ``omega`` [rad/m]; 0 outside the band."""
        om = np.asarray(omega, dtype=float)
        lo, hi = self.band
        inside = (om >= lo) & (om <= hi)
        safe = np.where(inside, om, 0.5 * (lo + hi))
        return np.where(inside, self._formula(safe), 0.0)

    def variance(self) -> float:
        """``∫ G dOmega`` over the band [m²] (adaptive quadrature, relative error < 1e-10)."""
        lo, hi = self.band
        val, _ = integrate.quad(lambda w: float(self._formula(np.array(w))), lo, hi,
                                limit=400, epsrel=1e-12, epsabs=0.0)
        return val

    def describe(self) -> dict:
        """Name, source, constants, band [rad/m] and variance [m²] for ``presets``."""
        return {"name": self.name, "source": self.source, "band": list(self.band),
                "variance": self.variance(), "constants": self.constants()}

    def constants(self) -> dict[str, float]:
        """The PSD's constants (SI)."""
        return {}


def _check_class(track_class: int, table: dict) -> int:
    if (isinstance(track_class, bool) or not isinstance(track_class, int)
            or track_class not in table):
        raise ModelError("irregularity.track_class", track_class, f"an integer in {sorted(table)}")
    return track_class


@dataclass(frozen=True)
class FraFrybaPSD(TrackPSD):
    """Thesis eq 3.3 ("FRA" after Frýba 1996): ``A Ω2²(Ω²+Ω1²) / (Ω⁴(Ω²+Ω2²))``.

    Evaluated with Omega in rad/m over [0.01, π/5] as the thesis does (other codes read
    Omega in cycles/m). Ω1 = 0.0233, Ω2 = 0.131 rad/m; A per class in :data:`FRA_FRYBA_A`.
    """

    track_class: int = 4
    name = "fra-fryba"
    source = "Hegarty 2007 eq 3.3; Fryba 1996 (class constants as in docs/model.md §2)"
    own_band = (0.01, np.pi / 5)
    omega_1 = 0.0233
    omega_2 = 0.131

    def __post_init__(self) -> None:
        _check_class(self.track_class, FRA_FRYBA_A)
        super().__post_init__()

    def _formula(self, om):
        A, o1, o2 = FRA_FRYBA_A[self.track_class], self.omega_1, self.omega_2
        return A * o2**2 * (om**2 + o1**2) / (om**4 * (om**2 + o2**2))

    def constants(self):
        return {"A": FRA_FRYBA_A[self.track_class], "Omega_1": self.omega_1,
                "Omega_2": self.omega_2}


@dataclass(frozen=True)
class FraStandardPSD(TrackPSD):
    """US FRA/AAR standard: ``k A_v Ω_c² / (Ω²(Ω²+Ω_c²))``, k = 0.25, Ω_c = 0.8245 rad/m.

    The thesis's "ARS" PSD (eq 5.29) has this form but prints Ω_c = 0.131 and no A_v; the
    standard constants are used instead (docs/model.md §2), so its Ch. 5 ARS numbers differ.
    """

    track_class: int = 4
    name = "fra"
    source = "US FRA/AAR standard (Hamid & Yang); thesis eq 5.29 'ARS' band [0.02, 2.0]"
    own_band = (0.02, 2.0)
    k = 0.25
    omega_c = 0.8245

    def __post_init__(self) -> None:
        _check_class(self.track_class, FRA_AV)
        super().__post_init__()

    def _formula(self, om):
        Av, oc = FRA_AV[self.track_class], self.omega_c
        return self.k * Av * oc**2 / (om**2 * (om**2 + oc**2))

    def constants(self):
        return {"k": self.k, "A_v": FRA_AV[self.track_class], "Omega_c": self.omega_c}


@dataclass(frozen=True)
class GermanPSD(TrackPSD):
    """German high-speed spectrum: ``A_v Ω_c² / ((Ω²+Ω_r²)(Ω²+Ω_c²))``.

    Ω_c = 0.8246, Ω_r = 0.0206 rad/m; wavelengths 2–300 m.
    """

    level: str = "german-low"
    name = "german"
    source = "German track spectra (DB), low / high irregularity"
    own_band = (0.0209, 3.1416)
    omega_c = 0.8246
    omega_r = 0.0206

    def __post_init__(self) -> None:
        if self.level not in GERMAN_AV:
            raise ModelError("irregularity.psd", self.level, f"one of {sorted(GERMAN_AV)}")
        object.__setattr__(self, "name", self.level)
        super().__post_init__()

    def _formula(self, om):
        Av, oc, orr = GERMAN_AV[self.level], self.omega_c, self.omega_r
        return Av * oc**2 / ((om**2 + orr**2) * (om**2 + oc**2))

    def constants(self):
        return {"A_v": GERMAN_AV[self.level], "Omega_c": self.omega_c, "Omega_r": self.omega_r}


PSD_NAMES = ("none", "fra-fryba", "fra", "german-low", "german-high")
CLASSED_PSDS = ("fra-fryba", "fra")


def make_psd(name: str, track_class: int | None = None,
             band: tuple[float, float] | None = None) -> TrackPSD | None:
    """Build a PSD by campaign name; ``"none"`` gives ``None`` (smooth track).

    ``track_class`` (1…6) is required by the classed PSDs and refused by the others.
    """
    b = tuple(band) if band is not None else (0.0, 0.0)
    if name == "none":
        return None
    if name in CLASSED_PSDS:
        cls = FraFrybaPSD if name == "fra-fryba" else FraStandardPSD
        return cls(band=b, track_class=4 if track_class is None else track_class)
    if name in GERMAN_AV:
        if track_class is not None:
            raise ModelError("irregularity.track_class", track_class,
                             f"no track_class: {name!r} has no classes")
        return GermanPSD(band=b, level=name)
    raise ModelError("irregularity.psd", name, f"one of {list(PSD_NAMES)}")


# ----------------------------------------------------------------------------------------
# Random profiles (docs/model.md §3)
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrigSeries:
    """Discretised spectrum ``xi(x) = Σ a_k cos(Ω_k x + φ_k)`` (thesis eq 4.12–4.15, 5.28).

    ``a_k = sqrt(2 G(Ω_k) ΔΩ)`` (eq 5.28; eq 4.13's ``sqrt(4 G ΔΩ)`` doubles the variance of a
    one-sided PSD and is an erratum), ``Ω_k = Ω_l + (k - 1/2) ΔΩ``, ``ΔΩ = (Ω_u - Ω_l)/N``.

    Attributes
    ----------
    omega: Ω_k [rad/m], shape (N,). amplitude: a_k [m], shape (N,). d_omega: ΔΩ [rad/m].
    """

    omega: np.ndarray
    amplitude: np.ndarray
    d_omega: float

    @classmethod
    def from_psd(cls, psd: TrackPSD, terms: int = 2000) -> TrigSeries:
        """Discretise ``psd`` over its band with ``terms`` equally spaced frequencies."""
        if isinstance(terms, bool) or not isinstance(terms, int) or terms < 1:
            raise ModelError("irregularity.terms", terms, "an integer >= 1")
        lo, hi = psd.band
        dw = (hi - lo) / terms
        om = lo + (np.arange(terms) + 0.5) * dw
        return cls(omega=om, amplitude=np.sqrt(2.0 * psd(om) * dw), d_omega=dw)

    @property
    def variance(self) -> float:
        """Variance of every realisation over a period, ``Σ a_k² / 2`` [m²]."""
        return float(0.5 * np.sum(self.amplitude**2))

    @property
    def period(self) -> float:
        """Spatial period of the series ``2π/ΔΩ`` [m]."""
        return 2.0 * np.pi / self.d_omega

    def phases(self, rng: np.random.Generator, count: int | None = None) -> np.ndarray:
        """Draw phases φ_k ~ U[0, 2π), shape (N,) or (count, N)."""
        shape = self.omega.shape if count is None else (count, self.omega.size)
        return rng.uniform(0.0, 2.0 * np.pi, size=shape)

    def evaluate(self, x: np.ndarray, phases: np.ndarray) -> np.ndarray:
        """Direct sum at positions ``x`` [m] (shape (n_x,)) for phases (…, N): (…, n_x) [m]."""
        x = np.asarray(x, dtype=float)
        arg = self.omega[:, None] * x[None, :]
        ph = np.asarray(phases)[..., :, None]
        return np.sum(self.amplitude[:, None] * np.cos(arg + ph), axis=-2)

    def fft_grid_step(self, max_step: float) -> tuple[float, int]:
        """The grid step ``dx <= max_step`` [m] and FFT length ``L`` with ``ΔΩ dx = 2π/L``."""
        check_positive("profile grid step", max_step, "m")
        length = int(np.ceil(2.0 * np.pi / (self.d_omega * max_step)))
        length = max(length, 2 * self.omega.size)
        length = int(2 ** np.ceil(np.log2(length))) if length < 1 << 20 else length
        return 2.0 * np.pi / (self.d_omega * length), length

    def evaluate_grid(self, n_points: int, max_step: float,
                      phases: np.ndarray) -> tuple[float, np.ndarray]:
        """The same series on a uniform grid ``x_n = n dx`` by one inverse FFT per realisation.

        With ``dx = 2π/(L ΔΩ)`` the sum ``Σ a_k e^{iφ_k} e^{i(k + k0) ΔΩ x_n}`` is an inverse DFT
        of length ``L``: identical to :meth:`evaluate` on the grid to round-off, at
        O(L log L) instead of O(N n_points). Beyond one period the profile repeats.

        Returns
        -------
        dx: grid step [m]. values: profile [m], shape (…, n_points).
        """
        dx, L = self.fft_grid_step(max_step)
        ph = np.asarray(phases)
        c = np.zeros(ph.shape[:-1] + (L,), dtype=complex)
        c[..., : self.omega.size] = self.amplitude * np.exp(1j * ph)
        # Ω_k = Ω_0 + k ΔΩ with Ω_0 = Ω_l + ΔΩ/2; e^{i Ω_0 x_n} is a per-point factor.
        series = scipy_fft.ifft(c, axis=-1, workers=-1) * L  # rows are independent
        n = np.arange(n_points)
        idx = n % L
        carrier = np.exp(1j * self.omega[0] * dx * n)
        return dx, np.real(series[..., idx] * carrier)


def generate_profiles(psd: TrackPSD, length: float, step: float, rng: np.random.Generator,
                      count: int = 1, terms: int = 2000,
                      generator: str = "fft") -> tuple[np.ndarray, np.ndarray]:
    """Random irregularity profiles on a uniform grid.

    Parameters
    ----------
    psd: the PSD (its band is used). length: profile length [m]. step: largest grid step [m].
    rng: numpy Generator that draws the phases. count: number of profiles.
    terms: number of cosine terms N. generator: ``"fft"`` (one inverse FFT per profile) or
        ``"trig"`` (direct sum); both give the same numbers for the same phases.

    Returns
    -------
    x: grid [m], shape (n,). profiles: [m], shape (count, n).

    Warns
    -----
    UserWarning
        When ``length`` is shorter than the longest wavelength ``2π/Ω_l``: a single profile
        cannot show the PSD's full variance.
    """
    check_positive("run.distance", length, "m")
    if length < 2.0 * np.pi / psd.band[0]:
        warnings.warn(f"profile length {length:g} m is shorter than the longest wavelength "
                      f"{2 * np.pi / psd.band[0]:.0f} m of {psd.name!r}: a realisation's sample "
                      "variance is biased low", stacklevel=2)
    series = TrigSeries.from_psd(psd, terms)
    phases = series.phases(rng, count)
    if generator == "fft":
        dx, _ = series.fft_grid_step(step)
        n = int(np.floor(length / dx)) + 1
        dx, values = series.evaluate_grid(n, step, phases)
        return np.arange(n) * dx, values
    if generator == "trig":
        n = int(np.ceil(length / step)) + 1
        x = np.linspace(0.0, length, n)
        return x, series.evaluate(x, phases)
    raise ModelError("irregularity.generator", generator, "one of ['trig', 'fft']")
