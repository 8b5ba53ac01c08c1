"""PSD estimate of a measured level file and its nearest library classes (docs/model.md §3,
"Measured profiles"; ``taichi-rail profile``).

Method (each choice stated here is the one the code makes):

* **Resampling.** The level is taken on a uniform grid at the file's median spacing ``h``
  (a uniformly spaced file as it is; otherwise the cubic spline through the samples,
  :class:`taichi_rail.measured.MeasuredProfile`).
* **Welch.** :func:`scipy.signal.welch` with a Hann window of ``n`` points, 50 % overlap and
  a **linear detrend of every segment**; ``n`` is the largest power of two not above
  ``min(N/8, 2048 m / h)`` (at least 8 segments of at most about 2 km, so the 628 m longest
  wavelength of ``fra-fryba`` is resolved), or ``segment / h`` if a segment length is given.
* **Units and convention.** Welch's one-sided density ``P(f)`` [m²/(cycle/m)] at ``f``
  [cycle/m] becomes the project's one-sided ``G(Ω) = P(Ω/2π)/2π`` [m²/(rad/m)] at
  ``Ω = 2πf`` [rad/m], so that ``∫ G dΩ = ∫ P df`` is the variance, as for every PSD of the
  library (docs/model.md §1-§2).
* **Band.** Bins 3 … n/2 − 1, ``Ω_k = 2πk/(n h)``: the segment's linear detrend removes
  most of bins 0 and 1, and the Hann main lobe (± 2 bins) leaks their power into bin 2 (on a
  ``fra-fryba`` profile bin 2 reads 1.6 times the PSD, bin 3 1.08: measured over 6
  realisations); the Nyquist bin is left out.
* **Confidence band.** ``ν Ĝ/G`` is taken as χ² with the equivalent degrees of freedom ``ν``
  of Welch's estimate for the window and overlap used (Percival & Walden 1993, eq 292b,
  computed from the window itself); the ``level`` (95 %) band of ``G`` is
  ``[ν Ĝ/χ²_ν(1 − α/2), ν Ĝ/χ²_ν(α/2)]``.
* **Nearest class.** For every PSD family of the library (``fra-fryba`` classes 1-6, ``fra``
  classes 1-6, the German spectra low / high), the member that minimises the mean squared
  log ratio ``ln Ĝ − E[ln(χ²_ν/ν)] − ln G`` over the bins of the common band, each bin
  weighted by ``ΔΩ/Ω`` (uniform weight per decade, not per bin); with it the variance ratio
  ``Σ Ĝ_k ΔΩ / Σ G(Ω_k) ΔΩ`` over the same bins (the same rule on both sides).
* :class:`EstimatedPSD` tabulates the estimate over its band (a cubic spline of ln Ĝ in
  ln Ω, zero outside), a drop-in for the library's PSDs in the frequency domain
  (``predict`` of a campaign with ``irregularity.file``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_rail.errors import ModelError
from taichi_rail.excitation import CLASSED_PSDS, PSD_NAMES, make_psd
from taichi_rail.measured import MeasuredProfile

CONFIDENCE = 0.95
"""Level of the confidence band of the estimate."""
MAX_SEGMENT = 2048.0
"""Longest default Welch segment [m]."""
MIN_SEGMENTS = 8
"""The default segment leaves at least this many segments (without overlap) in the file."""
MIN_COMMON_BINS = 3
"""Fewest estimate bins a library PSD's band must share with the estimate to be compared."""


def welch_segment(n_samples: int, step: float, segment: float | None = None) -> int:
    """Points per Welch segment for ``n_samples`` samples ``step`` [m] apart (module doc);
    ``segment`` [m] overrides the default."""
    if segment is not None:
        if isinstance(segment, bool) or not math.isfinite(segment) or segment <= 0:
            raise ModelError("--segment", segment, "a finite length > 0 [m]")
        n = int(round(segment / step))
        if not 16 <= n <= n_samples:
            raise ModelError("--segment", segment,
                             f"a length of 16 to {n_samples} samples, [{16 * step:g}, "
                             f"{n_samples * step:g}] m for this file")
        return n
    cap = min(n_samples / MIN_SEGMENTS, MAX_SEGMENT / step)
    return max(16, 2 ** int(math.floor(math.log2(max(cap, 1.0)))))


def equivalent_dof(window: np.ndarray, n_samples: int, shift: int) -> float:
    """Equivalent degrees of freedom of Welch's estimate: ``2 N_B / (1 + 2 Σ_{m=1}^{N_B-1}
    (1 − m/N_B) |Σ_t w_t w_{t+m S}|²)`` with ``w`` normalised to ``Σ w² = 1``, ``N_B``
    segments shifted by ``S`` samples (Percival & Walden 1993, eq 292b)."""
    w = np.asarray(window, dtype=float)
    w = w / math.sqrt(float(np.sum(w**2)))
    n = w.size
    blocks = (n_samples - n) // shift + 1
    total = 0.0
    for m in range(1, blocks):
        lag = m * shift
        if lag >= n:
            break
        total += (1.0 - m / blocks) * float(np.dot(w[:n - lag], w[lag:])) ** 2
    return 2.0 * blocks / (1.0 + 2.0 * total)


@dataclass(frozen=True)
class EstimatedPSD:
    """A tabulated one-sided PSD [m²/(rad/m)] with the interface of the library's PSDs
    (:class:`taichi_rail.excitation.TrackPSD`: ``band``, ``name``, ``__call__``,
    ``variance``, ``describe``): a cubic spline of ``ln G`` in ``ln Ω`` through the table,
    zero outside ``band``.

    Attributes
    ----------
    omega: table frequencies Ω_k [rad/m], increasing, (n,). values: Ĝ(Ω_k) [m²/(rad/m)], (n,).
    name: label (``"measured (FILE)"``). band: ``(Ω_0, Ω_{n-1})`` [rad/m].
    """

    omega: np.ndarray
    values: np.ndarray
    name: str = "measured"
    source: str = "Welch estimate of a measured level file (docs/model.md §3)"
    band: tuple[float, float] = (0.0, 0.0)
    _spline: list = field(default_factory=list, repr=False, compare=False)

    def __post_init__(self) -> None:
        om = np.asarray(self.omega, dtype=float)
        if om.size < 2 or not np.all(np.diff(om) > 0) or om[0] <= 0:
            raise ValueError("EstimatedPSD needs at least 2 increasing frequencies > 0")
        object.__setattr__(self, "band", (float(om[0]), float(om[-1])))

    def _log_spline(self):
        if not self._spline:
            from scipy.interpolate import CubicSpline

            v = np.asarray(self.values, dtype=float)
            floor = max(float(np.max(v)), 1e-300) * 1e-30  # a zero bin: tiny, not -inf
            self._spline.append(CubicSpline(np.log(self.omega), np.log(np.maximum(v, floor))))
        return self._spline[0]

    def __call__(self, omega: np.ndarray | float) -> np.ndarray:
        """``G(omega)`` [m²/(rad/m)] for route frequency ``omega`` [rad/m]; 0 outside the band."""
        om = np.asarray(omega, dtype=float)
        lo, hi = self.band
        inside = (om >= lo) & (om <= hi)
        safe = np.where(inside, om, lo)
        return np.where(inside, np.exp(self._log_spline()(np.log(safe))), 0.0)

    def variance(self) -> float:
        """``∫ G dΩ`` over the band [m²]: 8-point Gauss-Legendre on every table interval (the
        interpolant is a smooth function of Ω there)."""
        x, w = np.polynomial.legendre.leggauss(8)
        a, b = self.omega[:-1], self.omega[1:]
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        nodes = mid[:, None] + half[:, None] * x[None, :]
        return float(np.sum(half[:, None] * w[None, :] * self(nodes)))

    def constants(self) -> dict[str, float]:
        """No constants: a table."""
        return {}

    def describe(self) -> dict:
        """Name, source, band [rad/m] and variance [m²]."""
        return {"name": self.name, "source": self.source, "band": list(self.band),
                "variance": self.variance(), "constants": {}}


@dataclass(frozen=True)
class ProfileEstimate:
    """The Welch estimate of a level file (module docstring).

    Attributes
    ----------
    omega: Ω_k [rad/m] of the band's bins, (n,). psd: Ĝ(Ω_k) [m²/(rad/m)]. lower, upper: the
    confidence band of G [m²/(rad/m)]. d_omega: bin width ΔΩ [rad/m]. dof: ν.
    step: resampling step h [m]. segment: points per segment. segments: segments averaged.
    detrended_variance: variance of the level after one linear fit over the whole file [m²].
    """

    omega: np.ndarray
    psd: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    d_omega: float
    dof: float
    step: float
    segment: int
    segments: int
    detrended_variance: float
    name: str = "measured"

    @property
    def log_bias(self) -> float:
        """``E[ln(χ²_ν/ν)] = ψ(ν/2) − ln(ν/2)``, the mean of ``ln Ĝ − ln G``."""
        from scipy.special import digamma

        return float(digamma(self.dof / 2.0) - math.log(self.dof / 2.0))

    def estimated_psd(self) -> EstimatedPSD:
        """The estimate as a PSD over its band (:class:`EstimatedPSD`)."""
        return EstimatedPSD(self.omega, self.psd, name=self.name)


def estimate_psd(profile: MeasuredProfile, segment: float | None = None,
                 level: float = CONFIDENCE) -> ProfileEstimate:
    """Welch estimate of ``profile``'s PSD with its confidence band (module docstring).

    Parameters
    ----------
    profile: a level file as read. segment: Welch segment length [m] (default: module doc).
    level: confidence level of the band.
    """
    from scipy import signal, stats

    h, z = profile.uniform()
    n = welch_segment(z.size, h, segment)
    shift = n - n // 2
    f, P = signal.welch(z, fs=1.0 / h, window="hann", nperseg=n, noverlap=n // 2,
                        detrend="linear", scaling="density", return_onesided=True)
    keep = slice(3, n // 2)
    omega = 2.0 * math.pi * f[keep]
    G = P[keep] / (2.0 * math.pi)
    nu = equivalent_dof(signal.get_window("hann", n), z.size, shift)
    alpha = 1.0 - level
    lower = nu * G / stats.chi2.ppf(1.0 - alpha / 2.0, nu)
    upper = nu * G / stats.chi2.ppf(alpha / 2.0, nu)
    s = np.arange(z.size) * h
    trend = np.polyval(np.polyfit(s, z, 1), s)
    return ProfileEstimate(omega, G, lower, upper, 2.0 * math.pi / (n * h), nu, h, n,
                           (z.size - n) // shift + 1, float(np.var(z - trend)),
                           name=f"measured ({profile.name})")


def whole_file_periodogram(profile: MeasuredProfile) -> tuple[np.ndarray, np.ndarray]:
    """The one-sided periodogram of the whole file, linearly detrended and Hann-windowed
    (one Welch segment as long as the file): ``(Omega [rad/m] (n,), G [m²/(rad/m)] (n,))``
    from the lowest nonzero bin, ``2 pi / length``. Coarse (2 degrees of freedom per bin),
    but it reaches the wavelengths longer than the Welch estimate's segment, which the
    estimate's band leaves out."""
    from scipy import signal

    h, z = profile.uniform()
    f, P = signal.periodogram(z, fs=1.0 / h, window="hann", detrend="linear",
                              scaling="density", return_onesided=True)
    return 2.0 * math.pi * f[1:], P[1:] / (2.0 * math.pi)


def library_families() -> dict[str, list[tuple[str, int | None]]]:
    """The PSD families of the library: family name -> members ``(psd name, class)``
    (``fra-fryba`` and ``fra`` with classes 1-6; the German spectra as one family of two)."""
    families: dict[str, list[tuple[str, int | None]]] = {}
    for name in PSD_NAMES:
        if name == "none":
            continue
        if name in CLASSED_PSDS:
            families[name] = [(name, c) for c in range(1, 7)]
        else:
            family = type(make_psd(name)).name
            families.setdefault(family, []).append((name, None))
    return families


def compare(estimate: ProfileEstimate, name: str, track_class: int | None) -> dict:
    """The misfit of one library PSD to the estimate over their common band (module doc):
    ``log_rms`` (root of the weighted mean squared log ratio), ``log_mean`` (its weighted
    mean: > 0 when the estimate lies above), ``variance_ratio`` and the common ``band``
    [rad/m]; ``None`` values when fewer than :data:`MIN_COMMON_BINS` bins are shared."""
    psd = make_psd(name, track_class)
    lo, hi = psd.band
    sel = (estimate.omega >= lo) & (estimate.omega <= hi)
    entry: dict = {"psd": name, "class": track_class, "bins": int(np.sum(sel))}
    if entry["bins"] < MIN_COMMON_BINS:
        entry.update({"log_rms": None, "log_mean": None, "variance_ratio": None,
                      "band": None})
        return entry
    om, Gh = estimate.omega[sel], estimate.psd[sel]
    G = psd(om)
    w = 1.0 / om
    w = w / np.sum(w)
    with np.errstate(divide="ignore"):
        r = np.log(np.maximum(Gh, 1e-300)) - estimate.log_bias - np.log(G)
    entry.update({"log_rms": float(math.sqrt(np.sum(w * r**2))),
                  "log_mean": float(np.sum(w * r)),
                  "variance_ratio": float(np.sum(Gh) / np.sum(G)),
                  "band": [float(om[0]), float(om[-1])]})
    return entry


def classify(estimate: ProfileEstimate) -> list[dict]:
    """Per library family: every member's :func:`compare` and the ``nearest`` one (least
    ``log_rms``; ``None`` when no member shares enough of the estimate's band)."""
    out = []
    for family, members in library_families().items():
        rows = [compare(estimate, name, c) for name, c in members]
        fits = [r for r in rows if r["log_rms"] is not None]
        best = min(fits, key=lambda r: r["log_rms"]) if fits else None
        nearest = None if best is None else (best["class"] if best["class"] is not None
                                             else best["psd"])
        out.append({"family": family, "nearest": nearest,
                    "nearest_psd": None if best is None else best["psd"],
                    "criterion": "least weighted mean squared ln(G_est/G) over the common "
                                 "band, weights dOmega/Omega",
                    "members": rows})
    return out


def profile_report(profile: MeasuredProfile, segment: float | None = None) -> dict:
    """The JSON of ``taichi-rail profile`` (docs/campaign.md, "profile")."""
    est = estimate_psd(profile, segment)
    psd = est.estimated_psd()
    return {"file": profile.path, "sha256": profile.sha256, "samples": int(profile.level.size),
            "length": profile.length, "median_spacing": profile.median_spacing,
            "welch": {"step": est.step, "segment_points": est.segment,
                      "segment_length": est.segment * est.step, "segments": est.segments,
                      "overlap": 0.5, "window": "hann", "detrend": "linear per segment",
                      "dof": est.dof, "confidence": CONFIDENCE, "d_omega": est.d_omega},
            "band": list(psd.band), "variance": psd.variance(),
            "detrended_variance": est.detrended_variance,
            "estimate": {"omega": est.omega, "psd": est.psd, "lower": est.lower,
                         "upper": est.upper},
            "families": classify(est)}


def plot_profile_psd(estimate: ProfileEstimate, families: list[dict], path: Path,
                     title: str = "") -> Path:
    """PNG: the estimate Ĝ with its confidence band over every library PSD (the nearest
    member of each family drawn solid, the others faint)."""
    from .figures import _pyplot, _save

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5))
    ax.fill_between(estimate.omega, estimate.lower, estimate.upper, color="0.75",
                    label=f"{CONFIDENCE:.0%} band (nu = {estimate.dof:.0f})")
    ax.loglog(estimate.omega, estimate.psd, "k-", lw=1.0, label="Welch estimate")
    colours = {"fra-fryba": "tab:blue", "fra": "tab:red", "german": "tab:green"}
    for fam in families:
        colour = colours.get(fam["family"], None)
        for m in fam["members"]:
            psd = make_psd(m["psd"], m["class"])
            om = np.geomspace(*psd.band, 200)
            nearest = m["psd"] == fam["nearest_psd"] and (m["class"] == fam["nearest"]
                                                          or m["class"] is None)
            label = m["psd"] + (f" class {m['class']}" if m["class"] is not None else "")
            ax.loglog(om, psd(om), color=colour, lw=1.6 if nearest else 0.7,
                      alpha=1.0 if nearest else 0.35,
                      label=label + " (nearest)" if nearest else None)
    ax.set_xlabel("route frequency Omega [rad/m]")
    ax.set_ylabel("G [m^2/(rad/m)], one-sided")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title or estimate.name)
    return _save(fig, path)
