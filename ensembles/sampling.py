"""Per-realisation random inputs (docs/architecture.md, "Random numbers").

Realisation ``r`` of case ``c`` in a campaign with seed ``s`` draws everything from
``numpy.random.default_rng([s, c, r])`` (a SeedSequence over the entropy list), so its
inputs do not depend on the chunk it runs in, the thread count, the backend or the
scheduler. This stream draws the irregularity phases (docs/model.md §3); defects draw from a stream
of their own, ``[s, c, r, 7919]`` (:data:`ensembles.case_plan.DEFECT_STREAM`), so adding a
defect never changes a profile.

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

from taichi_rail.excitation import TrackPSD, TrigSeries
from taichi_rail.initial_state import ProfileGrid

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
    :class:`~taichi_rail.initial_state.ProfileGrid`.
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
