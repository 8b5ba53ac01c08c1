"""The pieces both sleeper-passing models share (docs/model.md §8): the result of one wheel,
the band its RMS sums, and the vehicle's receptance at the wheels.

:func:`analysis.frequency.sleeper_passing` (first order, equivalent irregularity) and
:func:`analysis.periodic_passing.periodic_sleeper_passing` (the exact periodic steady state
that ``predict`` uses) both return :class:`SleeperPassingWheel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_rail.system import LinearSystem

SLEEPER_PASSING_MAX_FREQUENCY = 2000.0
"""Highest harmonic [Hz] of the sleeper-passing frequency summed in its RMS: past the
contact resonance (1.45 kHz for bogie-ch6 on the default track). On that case the RMS
changes by < 1 % from 1 kHz to 2 kHz and by < 0.15 % from 2 kHz to 4 kHz at 20-60 m/s
(tests/analysis/test_bay_average.py)."""


@dataclass(frozen=True)
class SleeperPassingWheel:
    """The sleeper-passing harmonic of one wheel's contact force.

    Attributes
    ----------
    rms: RMS of the periodic part about its mean [N]. amplitudes: amplitude (half the peak
    to peak of each sinusoid) of harmonics 1, 2, ... of the sleeper-passing frequency [N].
    frequency: the sleeper-passing frequency ``c / bay`` [Hz]. irregularity: amplitudes of
    the rail deflection under this wheel from the moving static loads alone (the first-order
    model's equivalent irregularity), harmonics 1, 2, ... [m].
    """

    rms: float
    amplitudes: tuple[float, ...]
    frequency: float
    irregularity: tuple[float, ...]


def vehicle_receptance(lin: LinearSystem, omega: np.ndarray) -> np.ndarray:
    """``R_vehicle = Wᵀ (K - omega² M + i omega C)⁻¹ W`` at the wheels [m/N],
    (n_omega, n_w, n_w), for ``omega`` [rad/s] (> 0 for a vehicle without ground springs)."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    v = lin.vehicle
    nw = lin.n_wheels
    D = v.K[None] - w[:, None, None] ** 2 * v.M[None] + 1j * w[:, None, None] * v.C[None]
    W = np.zeros((v.n_dof, nw))
    W[v.wheel_dofs, np.arange(nw)] = 1.0
    return W.T[None] @ np.linalg.solve(D, np.broadcast_to(W, (w.size,) + W.shape))
