"""Discrete defects (thesis Ch. 6, docs/model.md §6): wheel flats, dipped joints, hung sleepers.

All descriptions are frozen dataclasses with SI fields, validated when built (a
:class:`~taichi_rail.errors.ModelError` names the campaign key, e.g. ``defect.length``). The
profiles are evaluated in numpy, vectorised over positions and, through the module-level
functions, over per-realisation parameters too (broadcasting).

Sign convention (docs/model.md §1): a profile value is **positive downward** (it acts like a dip).
A wheel flat's radius reduction ``f`` enters the Hertz compression as
``δ = z_w − u_r − ξ − f``; a dipped joint is a contribution to the irregularity ``ξ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .errors import ModelError, check_finite, check_positive

DEFECT_KINDS = ("wheel-flat", "dipped-joint", "hung-sleeper")
"""Campaign ``defect.kind`` names (docs/campaign.md)."""


def _check_index(key: str, value: object, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ModelError(key, value, f"an integer >= {minimum}")
    return int(value)


# ---------------------------------------------------------------------------- wheel flat
def wheel_flat_depth(x_rolled: np.ndarray | float, length: np.ndarray | float = 0.09,
                     depth: np.ndarray | float = 0.00093, radius: np.ndarray | float = 0.40,
                     phase: np.ndarray | float = 0.0) -> np.ndarray:
    """Haversine wheel-flat radius reduction (eq 6.5), broadcasting over all arguments.

    ``f = d/2 (1 − cos(2π s / L))`` for ``0 <= s < L`` and 0 otherwise, with
    ``s = (x − phase) mod 2π r`` the arc rolled since the flat last began to meet the rail;
    ``f = 0`` before the first impact (``x < phase``).

    Parameters
    ----------
    x_rolled: distance rolled by the wheel since the start of the run [m], ``(...)``.
    length: flat length ``L`` [m]. depth: flat depth ``d`` [m]. radius: wheel radius ``r``
    [m]. phase: rolled distance at which the first impact begins [m]. Each broadcastable
    against ``x_rolled`` (e.g. ``(n_realisations, 1)`` against ``(n_realisations, n_t)``).
    No validation here: use :class:`WheelFlat` for that.

    Returns
    -------
    f: radius reduction [m], >= 0, the broadcast shape.
    """
    x = np.asarray(x_rolled, dtype=float) - phase
    L = np.asarray(length, dtype=float)
    s = np.mod(x, 2.0 * np.pi * np.asarray(radius, dtype=float))
    on = (x >= 0.0) & (s < L)
    return np.where(on, 0.5 * np.asarray(depth, dtype=float) * (1.0 - np.cos(2.0 * np.pi * s / L)),
                    0.0)


def wheel_flat_slope(x_rolled: np.ndarray | float, length: np.ndarray | float = 0.09,
                     depth: np.ndarray | float = 0.00093, radius: np.ndarray | float = 0.40,
                     phase: np.ndarray | float = 0.0) -> np.ndarray:
    """``df/dx`` of :func:`wheel_flat_depth` [-], same arguments and broadcasting."""
    x = np.asarray(x_rolled, dtype=float) - phase
    L = np.asarray(length, dtype=float)
    s = np.mod(x, 2.0 * np.pi * np.asarray(radius, dtype=float))
    on = (x >= 0.0) & (s < L)
    k = 2.0 * np.pi / L
    return np.where(on, 0.5 * np.asarray(depth, dtype=float) * k * np.sin(k * s), 0.0)


@dataclass(frozen=True)
class WheelFlat:
    """A wheel flat, "haversine" model of eq 6.5 (Dong et al. 1994; Tunna 1988).

    The radius reduction at the contact point is ``f(s) = d/2 (1 − cos(2π s/L))`` for
    ``0 <= s < L``, ``s`` the arc rolled since the flat last began to meet the rail, period
    ``2π r``. With a rigid wheel the flat is treated as a depression of the running surface
    (downward positive, docs/model.md §1): the wheel centre is taken to follow the haversine with no
    correction for the wheel's curvature or for the contact leaving the flat's chord (the
    worn-flat approximation; an ideal fresh flat of chord ``L`` would be
    ``r − sqrt(r² − L²/4)`` = 2.5 mm deep for the defaults). ``f`` is C¹ (value and slope
    vanish at both ends of the flat); its curvature jumps by ``d/2 (2π/L)²`` there.

    Attributes
    ----------
    wheel: wheel index from the front of the train [-].
    length: flat length ``L`` [m] (default 0.09). depth: depth ``d`` [m] (0.93e-3).
    radius: wheel radius ``r`` [m] (0.40). phase: rolled distance [m] from the start of the
    run at which the first impact begins (``s = 0``); the deepest point meets the rail
    ``L/2`` later. To put the first impact at a track position ``X`` for a wheel that starts
    at ``X0``, use ``phase = X − X0`` (plus any whole number of circumferences).
    """

    wheel: int = 0
    length: float = 0.09
    depth: float = 0.00093
    radius: float = 0.40
    phase: float = 0.0

    kind: ClassVar[str] = "wheel-flat"

    def __post_init__(self) -> None:
        _check_index("defect.wheel", self.wheel)
        check_positive("defect.length", self.length, "m")
        check_positive("defect.depth", self.depth, "m")
        check_positive("defect.radius", self.radius, "m")
        check_positive("defect.phase", self.phase, "m", allow_zero=True)
        if self.length >= 2.0 * math.pi * self.radius:
            raise ModelError("defect.length", self.length,
                             f"< the wheel circumference 2π r = {2 * math.pi * self.radius:g} m")
        if self.depth >= self.radius:
            raise ModelError("defect.depth", self.depth,
                             f"< the wheel radius {self.radius:g} m")

    @property
    def circumference(self) -> float:
        """Period of the impacts ``2π r`` [m]."""
        return 2.0 * math.pi * self.radius

    def depth_at(self, x_rolled: np.ndarray | float) -> np.ndarray:
        """Radius reduction ``f`` [m] at rolled distances ``x_rolled`` [m], shape ``(...)``."""
        return wheel_flat_depth(x_rolled, self.length, self.depth, self.radius, self.phase)

    def slope_at(self, x_rolled: np.ndarray | float) -> np.ndarray:
        """``df/dx`` [-] at rolled distances ``x_rolled`` [m], shape ``(...)``."""
        return wheel_flat_slope(x_rolled, self.length, self.depth, self.radius, self.phase)

    def impact_starts(self, distance: float) -> np.ndarray:
        """Rolled distances [m] at which impacts begin within ``[0, distance]``, ``(n,)``."""
        check_positive("distance", distance, "m", allow_zero=True)
        if self.phase > distance:
            return np.zeros(0)
        n = int(math.floor((distance - self.phase) / self.circumference)) + 1
        return self.phase + self.circumference * np.arange(n)


# ---------------------------------------------------------------------------- dipped joint
def dipped_joint_profile(x: np.ndarray | float, position: np.ndarray | float,
                         slope: np.ndarray | float = 0.01,
                         half_length: np.ndarray | float = 0.3) -> np.ndarray:
    """Raised-cosine dip ``ξ`` [m] of :class:`DippedJoint`, broadcasting over all arguments.

    ``ξ = D/2 (1 + cos(π (x − position) / half_length))`` for ``|x − position| <=
    half_length``, 0 outside, ``D = slope · half_length``.
    """
    u = (np.asarray(x, dtype=float) - position) / half_length
    D = np.asarray(slope, dtype=float) * half_length
    return np.where(np.abs(u) <= 1.0, 0.5 * D * (1.0 + np.cos(np.pi * u)), 0.0)


def dipped_joint_slope(x: np.ndarray | float, position: np.ndarray | float,
                       slope: np.ndarray | float = 0.01,
                       half_length: np.ndarray | float = 0.3) -> np.ndarray:
    """``dξ/dx`` [-] of :func:`dipped_joint_profile`, same arguments and broadcasting."""
    u = (np.asarray(x, dtype=float) - position) / half_length
    D = np.asarray(slope, dtype=float) * half_length
    return np.where(np.abs(u) <= 1.0, -0.5 * D * np.pi / half_length * np.sin(np.pi * u), 0.0)


@dataclass(frozen=True)
class DippedJoint:
    """A dipped rail joint (thesis §6.5.1, docs/model.md §6).

    "A sinusoidal downward ramp of 1:100 over 0.3 m followed by a symmetric upward ramp"
    (apex 3 mm deep, mid-bay in the thesis). Shape chosen: two half-cosine ramps, i.e. one
    raised cosine of total length ``2 · half_length`` (0.6 m = one sleeper bay),

        ξ(x) = D/2 (1 + cos(π (x − position) / half_length)),  |x − position| <= half_length,

    and 0 outside, with depth ``D = slope · half_length`` (3 mm) at ``position``. Why: it is
    the "sinusoidal" ramp of the thesis; its *mean* slope over each ramp is exactly
    ``slope`` (1:100: 3 mm over 0.3 m) while its steepest slope is ``π/2 · slope`` (1.57 %)
    mid-ramp; it is C¹ everywhere (zero slope where it leaves the level track and at the
    apex, where a real welded or fished joint has a kink), so the wheel does not see an
    infinite acceleration at the ramp ends. A sharp V-shaped joint with linear 1:100 ramps
    (the dip angle 2α = 0.02 rad of the P1/P2 formulas, thesis eq 2.7) is *not* this shape:
    the thesis notes the difference when comparing with eq 2.7 (§6.5.2).

    Attributes
    ----------
    position: track position of the apex (deepest point) [m], measured like the track's
    ``x`` (from the left rail end for ``fe-discrete``). slope: mean ramp slope [-] (0.01).
    half_length: length of each ramp [m] (0.3).
    """

    position: float
    slope: float = 0.01
    half_length: float = 0.3

    kind: ClassVar[str] = "dipped-joint"

    def __post_init__(self) -> None:
        check_finite("defect.position", self.position, "m")
        check_positive("defect.slope", self.slope, "-")
        check_positive("defect.half_length", self.half_length, "m")
        if self.slope > 0.1:
            raise ModelError("defect.slope", self.slope,
                             "a mean ramp slope <= 0.1 (the profile is a small-slope dip)")

    @property
    def depth(self) -> float:
        """Apex depth ``D = slope · half_length`` [m] (3 mm by default)."""
        return self.slope * self.half_length

    @property
    def max_slope(self) -> float:
        """Steepest slope of the ramps ``π/2 · slope`` [-] (mid-ramp)."""
        return 0.5 * math.pi * self.slope

    @property
    def extent(self) -> tuple[float, float]:
        """``(position − half_length, position + half_length)`` [m]: ξ = 0 outside."""
        return self.position - self.half_length, self.position + self.half_length

    def xi(self, x: np.ndarray | float) -> np.ndarray:
        """Dip ``ξ`` [m] (downward positive) at track positions ``x`` [m], shape ``(...)``."""
        return dipped_joint_profile(x, self.position, self.slope, self.half_length)

    def xi_slope(self, x: np.ndarray | float) -> np.ndarray:
        """``dξ/dx`` [-] at track positions ``x`` [m], shape ``(...)``."""
        return dipped_joint_slope(x, self.position, self.slope, self.half_length)


# ---------------------------------------------------------------------------- hung sleepers
def ballast_scale(n_sleepers: int, hung: tuple[int, ...] | list[int] | np.ndarray
                  ) -> np.ndarray:
    """Per-sleeper ballast support factor: 1.0, and 0.0 at the hung sleepers (docs/model.md §6).

    Parameters
    ----------
    n_sleepers: number of sleepers of the track [-].
    hung: indices of the unsupported sleepers (0 = leftmost), any order, no repeats.

    Returns
    -------
    ``(n_sleepers,)`` float array, the ``ballast_scale`` argument of
    ``FEDiscreteTrack.assemble`` (zero ballast stiffness and damping at hung sleepers).
    """
    n = _check_index("track.n_sleepers", n_sleepers, minimum=1)
    idx = np.asarray(hung).reshape(-1)
    if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= n
                     or np.unique(idx).size != idx.size):
        raise ModelError("defect.sleepers", list(np.asarray(hung).reshape(-1)),
                         f"distinct sleeper indices in [0, {n - 1}]")
    out = np.ones(n)
    out[idx.astype(int)] = 0.0
    return out


@dataclass(frozen=True)
class HungSleepers:
    """Unsupported ("hung") sleepers: no ballast stiffness or damping (thesis §6.4).

    Either fixed sleepers (``sleepers``, e.g. ``(35,)`` or ``(35, 36)``) or ``count``
    consecutive sleepers drawn per realisation (:meth:`draw`). With neither given,
    ``sleepers = (35,)``. On the default ``fe-discrete`` track (sleepers at 0.3 + 0.6 k m,
    rail ends mid-bay) sleeper 35 is at 21.3 m, the first right of mid-track; the thesis
    puts its sleepers at multiples of 0.6 m and hangs the one at 21 m, mid-track (§6.4);
    our nearest, 34 and 35, are half a bay either side of mid-track.

    Attributes
    ----------
    sleepers: sleeper indices (0 = leftmost) or ``None`` when drawn at random.
    count: number of consecutive hung sleepers drawn per realisation, or ``None``.
    """

    sleepers: tuple[int, ...] | None = None
    count: int | None = None

    kind: ClassVar[str] = "hung-sleeper"

    def __post_init__(self) -> None:
        if self.sleepers is not None and self.count is not None:
            raise ModelError("defect.count", self.count,
                             "either defect.sleepers or defect.count, not both")
        if self.count is not None:
            _check_index("defect.count", self.count, minimum=1)
            return
        raw = (35,) if self.sleepers is None else self.sleepers
        if isinstance(raw, (str, bytes)) or not hasattr(raw, "__iter__"):
            raise ModelError("defect.sleepers", raw, "a list of sleeper indices >= 0")
        vals = tuple(raw)
        if not vals or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0
                           for v in vals) or len(set(vals)) != len(vals):
            raise ModelError("defect.sleepers", list(vals),
                             "a non-empty list of distinct sleeper indices >= 0")
        object.__setattr__(self, "sleepers", tuple(int(v) for v in vals))

    @property
    def is_random(self) -> bool:
        """Whether the hung sleepers are drawn per realisation (``count`` given)."""
        return self.count is not None

    def draw(self, rng: np.random.Generator, n_sleepers: int, first: int = 0,
             last: int | None = None) -> HungSleepers:
        """Draw ``count`` consecutive hung sleepers, the first uniform in ``[first, last −
        count + 1]`` (``last`` default ``n_sleepers − 1``, e.g. the recording window).

        Returns a fixed :class:`HungSleepers`; a fixed description returns itself.
        """
        if not self.is_random:
            return self
        n = _check_index("track.n_sleepers", n_sleepers, minimum=1)
        last = n - 1 if last is None else last
        lo = _check_index("first", first)
        hi = _check_index("last", last) - self.count + 1
        if hi < lo or last >= n:
            raise ModelError("defect.count", self.count,
                             f"<= the {last - lo + 1} sleepers in [{lo}, {last}] "
                             f"of {n} sleepers")
        start = int(rng.integers(lo, hi + 1))
        return HungSleepers(sleepers=tuple(range(start, start + self.count)))

    def ballast_scale(self, n_sleepers: int) -> np.ndarray:
        """``(n_sleepers,)`` support factors (see :func:`ballast_scale`)."""
        if self.is_random:
            raise ModelError("defect.sleepers", None,
                             "fixed sleepers: call draw(rng, n_sleepers) first (count given)")
        return ballast_scale(n_sleepers, self.sleepers)


# ---------------------------------------------------------------------------- phases
def phase_grid(bay: float, n: int) -> np.ndarray:
    """``n`` deterministic positions uniformly across one sleeper bay [m], ``(n,)``.

    ``k · bay / n`` for ``k = 0 … n − 1`` (0 = over a sleeper; ``bay`` itself is the next
    sleeper and is left out). ``phase_grid(0.6, 6)`` = 0, 0.1, …, 0.5 m: the six impact
    positions of the thesis's wheel-flat study (§6.3.2).
    """
    b = check_positive("track.bay", bay, "m")
    k = _check_index("n", n, minimum=1)
    return b * np.arange(k) / k


def grid_phase(bay: float, k: int, n: int) -> float:
    """Position ``k`` [m] of :func:`phase_grid` ``(bay, n)``: ``k · bay / n``."""
    return check_positive("track.bay", bay, "m") * k / _check_index("n", n, minimum=1)


def sample_phase(rng: np.random.Generator, bay: float,
                 size: int | tuple[int, ...] | None = None) -> np.ndarray | float:
    """Position(s) uniform in ``[0, bay)`` [m] within a sleeper bay, from ``rng``."""
    b = check_positive("track.bay", bay, "m")
    return rng.uniform(0.0, b, size=size)


__all__ = ["DEFECT_KINDS", "DippedJoint", "HungSleepers", "WheelFlat", "ballast_scale",
           "dipped_joint_profile", "dipped_joint_slope", "grid_phase", "phase_grid", "sample_phase",
           "wheel_flat_depth", "wheel_flat_slope"]
