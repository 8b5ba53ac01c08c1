"""Per-realisation random inputs (docs/architecture.md, "Random numbers").

Realisation ``r`` of case ``c`` in a campaign with seed ``s`` draws everything from
``numpy.random.default_rng([s, c, r])`` (a SeedSequence over the entropy list), so its
inputs do not depend on the chunk it runs in, the thread count, the backend or the
scheduler. This stream draws the irregularity phases (docs/model.md §3); defects draw from a stream
of their own, ``[s, c, r, 7919]`` (:data:`taichi_rail.realisation_inputs.DEFECT_STREAM`),
so adding a defect never changes a profile.

Profiles are evaluated on a uniform grid: ``irregularity.generator = "fft"`` (the default)
by :meth:`TrigSeries.evaluate_grid`, one inverse FFT per realisation; ``"trig"`` by the
direct sum of the cosines (:meth:`TrigSeries.evaluate`, in blocks of :data:`TRIG_BLOCK`
points), N times the work of an FFT point. The two are the same series and agree to
round-off (1e-12 of the profile's RMS, tested); ``"trig"`` is the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_rail.co_moving_model import ProfileGrid
from taichi_rail.excitation import TrackPSD, TrigSeries

from .case import Case, MeasuredSpec

POINTS_PER_WAVELENGTH = 32
"""Profile grid points per shortest wavelength ``2π/Omega_u`` of the PSD band. Catmull-Rom's
error for a cosine sampled at 32 points per wavelength is at most 1.2e-4 of its amplitude
(RMS 6e-5; measured), less at the longer wavelengths that carry most of the variance: far
below the Monte Carlo error of any campaign."""

BATCH = 16
"""Realisations per inverse-FFT batch (bounds the complex work array to BATCH x L)."""
TRIG_BLOCK = 2048
"""Grid points per block of the direct sum (bounds its work array to terms x TRIG_BLOCK)."""
GENERATORS = ("trig", "fft")


def realisation_rng(seed: int, case: int, realisation: int) -> np.random.Generator:
    """The generator of realisation ``realisation`` of case ``case`` (see module docstring)."""
    return np.random.default_rng([int(seed), int(case), int(realisation)])


@dataclass(frozen=True)
class ProfileSampler:
    """Draws the profile grids of a case.

    Attributes
    ----------
    series: the discretised spectrum, or ``None`` for a smooth track.
    dx: grid step [m]. x0: the leading wheel's start coordinate [m], chosen so that the
    rear wheel starts two grid steps into the grid. n_points: grid points per realisation
    (the leading wheel's stencil stays on the grid over the whole travel); see
    :class:`~taichi_rail.co_moving_model.ProfileGrid`.
    """

    series: TrigSeries | None
    dx: float
    x0: float
    n_points: int
    generator: str = "fft"

    @classmethod
    def for_case(cls, psd: TrackPSD | None, terms: int, wheel_x: np.ndarray,
                 travel: float, generator: str = "fft") -> ProfileSampler:
        """A sampler covering ``travel`` [m] of the leading wheel for wheels at ``wheel_x`` [m].

        ``travel`` is the distance the integration reaches (steps x c dt); ``generator``:
        ``"fft"`` or ``"trig"`` (module docstring).
        """
        if generator not in GENERATORS:
            raise ValueError(f"generator = {generator!r} is not allowed: expected one of "
                             f"{GENERATORS}")
        span = float(-np.min(wheel_x))
        if psd is None:
            # smooth track: a zero profile on the coarsest grid that covers the run
            dx = travel + span + 1.0
            return cls(None, dx, 2.0 * dx + span, 6, generator)
        series = TrigSeries.from_psd(psd, terms)
        dx, _ = series.fft_grid_step(2.0 * math.pi / psd.band[1] / POINTS_PER_WAVELENGTH)
        x0 = 2.0 * dx + span
        n_points = int(math.floor((x0 + travel) / dx)) + 4
        return cls(series, dx, x0, n_points, generator)

    def sample(self, seed: int, case: int, realisations: range) -> ProfileGrid:
        """Profile grids (len(realisations), n_points) [m] for the given realisation indices."""
        R = len(realisations)
        values = np.zeros((R, self.n_points))
        if self.series is not None:
            phases = np.stack([self.series.phases(realisation_rng(seed, case, r))
                               for r in realisations]) if R else np.zeros((0, 1))
            if self.generator == "trig":
                for lo in range(0, self.n_points, TRIG_BLOCK):
                    x = np.arange(lo, min(lo + TRIG_BLOCK, self.n_points)) * self.dx
                    for i in range(R):
                        values[i, lo:lo + x.size] = self.series.evaluate(x, phases[i])
            else:
                max_step = self.dx * (1.0 + 1e-12)
                for b in range(0, R, BATCH):
                    _, values[b:b + BATCH] = self.series.evaluate_grid(
                        self.n_points, max_step, phases[b:b + BATCH])
        return ProfileGrid(np.ascontiguousarray(values), self.dx, self.x0)


# ----------------------------------------------------------------------------------------
# Measured profiles (docs/model.md §3, "Measured profiles"; campaign key irregularity.file)
# ----------------------------------------------------------------------------------------

OFFSET_STREAM = 8191
"""Fourth entry of the seed sequence ``[seed, case, realisation, 8191]`` from which a
realisation of a measured profile draws its start offset (``offset = "uniform"``): a stream
of its own, so the offsets do not depend on the defects or on anything else drawn."""

MEASURED_REFINE = 4
"""The profile grid of a measured file is this many times finer than the file's median
spacing ``h``, but not finer than :data:`MEASURED_MIN_STEP` (nor coarser than ``h``)."""
MEASURED_MIN_STEP = 0.02
"""Finest grid step [m] a measured profile is resampled to (unless the file is finer)."""


def measured_step(median_spacing: float) -> float:
    """The kernel's grid step [m] for a file of median spacing ``h`` [m]:
    ``min(h, max(h / MEASURED_REFINE, MEASURED_MIN_STEP))``."""
    h = float(median_spacing)
    return min(h, max(h / MEASURED_REFINE, MEASURED_MIN_STEP))


@dataclass(frozen=True)
class MeasuredSampler:
    """Profile grids of a measured file for a case (same interface as
    :class:`ProfileSampler`: ``dx``, ``x0``, ``n_points``, :meth:`sample`).

    Realisation ``r`` starts its rear wheel ``offset_r`` metres past the file's first sample
    (a fixed offset, or drawn uniformly in ``[0, max_offset]`` from
    ``default_rng([seed, case, r, OFFSET_STREAM])``); its grid point ``k`` is the file's
    cubic spline at ``offset_r + (k − 2) dx`` (the two grid points behind the rear wheel and
    the few beyond the leading wheel's end, which only the interpolation stencil reads, come
    from the spline's end polynomials).
    """

    spec: MeasuredSpec
    dx: float
    x0: float
    n_points: int
    max_offset: float

    @classmethod
    def for_case(cls, spec: MeasuredSpec, wheel_x: np.ndarray,
                 travel: float) -> MeasuredSampler:
        """A sampler covering ``travel`` [m] of the leading wheel for wheels at ``wheel_x``
        [m]; raises :class:`~taichi_rail.errors.ModelError` if the file is too short."""
        span = float(-np.min(wheel_x))
        max_offset = spec.check(span, travel)
        dx = measured_step(spec.profile.median_spacing)
        x0 = 2.0 * dx + span
        n_points = int(math.floor((x0 + travel) / dx)) + 4
        return cls(spec, dx, x0, n_points, max_offset)

    def offset(self, seed: int, case: int, realisation: int) -> float:
        """Start offset [m] of the rear wheel of ``realisation`` along the file."""
        if self.spec.offset != "uniform":
            return float(self.spec.offset)
        rng = np.random.default_rng([int(seed), int(case), int(realisation), OFFSET_STREAM])
        return float(rng.uniform(0.0, self.max_offset))

    def sample(self, seed: int, case: int, realisations: range) -> ProfileGrid:
        """Profile grids (len(realisations), n_points) [m] for the given realisation indices."""
        k = (np.arange(self.n_points) - 2.0) * self.dx
        values = np.zeros((len(realisations), self.n_points))
        for i, r in enumerate(realisations):
            values[i] = self.spec.profile.at(self.offset(seed, case, r) + k)
        return ProfileGrid(np.ascontiguousarray(values), self.dx, self.x0)


def sampler_for_case(case: Case, wheel_x: np.ndarray, travel: float
                     ) -> ProfileSampler | MeasuredSampler:
    """The profile sampler of a campaign case: its measured file (``case.measured``) or its
    PSD's random series."""
    if case.measured is not None:
        return MeasuredSampler.for_case(case.measured, wheel_x, travel)
    return ProfileSampler.for_case(case.psd, case.irregularity.terms, wheel_x, travel,
                                   case.irregularity.generator)
