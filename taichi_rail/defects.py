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


# ---------------------------------------------------------------------------- new (chord) flat
FLAT_SHAPES = ("worn", "new")
"""Campaign ``defect.shape`` names of a wheel flat: ``"worn"`` (haversine, eq 6.5) and
``"new"`` (a freshly formed chord flat, docs/model.md §6)."""

FLAT_SHAPE_CODES = {"worn": 0.0, "new": 1.0}
"""The per-wheel shape code of the kernel's flat array (column 3 of ``ProfileGrid.flat_shape``)."""

WHEEL_RADIUS_RANGE = (0.15, 1.1)
"""Wheel radii ``r`` [m] a flat may have: railway wheels run from about 0.35 m in diameter
(the small wheels of low-floor and rolling-highway wagons) to about 2.1 m (the largest
driving wheels of steam locomotives); beyond, the value is a typo or a unit slip and the
flat's period ``2π r`` puts its second impact off any run (docs/campaign.md, "defect")."""

NEW_FLAT_DEPTH_TOLERANCE = 0.01
"""Relative difference up to which a given ``depth`` of a new flat is accepted as the
geometric ``r − sqrt(r² − L²/4)`` (a check of the input, e.g. of its units; the geometric value
is used)."""


def new_flat_chord_depth(length: np.ndarray | float, radius: np.ndarray | float) -> np.ndarray:
    """Depth ``d = r − sqrt(r² − L²/4)`` [m] of a chord of length ``L`` [m] across a wheel
    of radius ``r`` [m] (the chord's distance below the circle at its middle), computed as
    ``(L/2)² / (r + sqrt(r² − L²/4))`` (no cancellation)."""
    h = 0.5 * np.asarray(length, dtype=float)
    r = np.asarray(radius, dtype=float)
    return h * h / (r + np.sqrt(r * r - h * h))


def new_flat_period(length: np.ndarray | float, radius: np.ndarray | float) -> np.ndarray:
    """Distance [m] the wheel centre travels per revolution of a wheel with a new flat,
    ``2π r − 2 r asin(L/(2r)) + L``: rolling without slip, the round part (arc
    ``2π r − 2 r asin(L/2r)``) advances the centre by its arc length, the pivoting over the
    flat by the chord ``L`` (0.2 mm less than ``2π r`` for L = 0.09 m, r = 0.40 m)."""
    L = np.asarray(length, dtype=float)
    r = np.asarray(radius, dtype=float)
    return 2.0 * np.pi * r - 2.0 * r * np.arcsin(0.5 * L / r) + L


def _new_flat_lever(x_rolled, length, radius, phase, period):
    """``(on, u, r)``: whether the flat is at the rail, the horizontal distance ``u`` [m] of
    the wheel centre from the corner it pivots about (``min(s, L − s)``) and ``r``."""
    x = np.asarray(x_rolled, dtype=float) - phase
    L = np.asarray(length, dtype=float)
    r = np.asarray(radius, dtype=float)
    P = new_flat_period(L, r) if period is None else np.asarray(period, dtype=float)
    s = np.mod(x, P)
    on = (x >= 0.0) & (s < L)
    u = np.clip(np.minimum(s, L - s), 0.0, None)
    return on, u, r, s < 0.5 * L


def new_flat_depth(x_rolled: np.ndarray | float, length: np.ndarray | float = 0.09,
                   radius: np.ndarray | float = 0.40, phase: np.ndarray | float = 0.0,
                   period: np.ndarray | float | None = None) -> np.ndarray:
    """Wheel-centre drop ``f`` [m] of a newly formed (chord) flat, broadcasting over all
    arguments (docs/model.md §6).

    A rigid wheel with a flat chord of length ``L`` rolls without slip on a straight rail:
    once the flat's first corner reaches the rail (``s = 0``) the wheel pivots about it, its
    centre on a circle of radius ``r`` about the corner, until the flat lies on the rail
    (``s = L/2``); then it pivots about the second corner until its centre is above it
    (``s = L``) and the round part rolls on. With ``s`` the distance the centre has travelled
    since the first corner touched and ``u = min(s, L − s)`` its horizontal distance from the
    pivot,

        f(s) = r − sqrt(r² − u²) = u² / (r + sqrt(r² − u²)),  0 <= s < L,

    0 elsewhere; the deepest ``f(L/2) = r − sqrt(r² − L²/4)`` is the chord's depth. ``f`` and
    ``df/ds`` vanish at both corners (the wheel leaves the circle tangentially); at
    ``s = L/2`` the slope jumps from ``+L/(2 sqrt(r² − L²/4))`` to its negative (the wheel
    lands on the second corner). This is not the chord's depth below the circle at the contact
    angle, ``r − r cos θ0 / cos ψ``: the lowest point of the outline is a corner, not the
    point of the chord under the centre.

    Parameters
    ----------
    x_rolled: distance travelled by the wheel centre since the start of the run [m].
    length: chord length ``L`` [m] (< 2 r). radius: wheel radius ``r`` [m]. phase: travelled
    distance at which the first impact begins [m]. period: distance per revolution [m]
    (default :func:`new_flat_period`). Each broadcastable against ``x_rolled``.

    Returns
    -------
    f: [m], >= 0, the broadcast shape.
    """
    on, u, r, _ = _new_flat_lever(x_rolled, length, radius, phase, period)
    return np.where(on, u * u / (r + np.sqrt(np.maximum(r * r - u * u, 0.0))), 0.0)


def new_flat_slope(x_rolled: np.ndarray | float, length: np.ndarray | float = 0.09,
                   radius: np.ndarray | float = 0.40, phase: np.ndarray | float = 0.0,
                   period: np.ndarray | float | None = None) -> np.ndarray:
    """``df/dx`` [-] of :func:`new_flat_depth` (``± u / sqrt(r² − u²)``: + while pivoting
    about the first corner, − about the second), same arguments and broadcasting."""
    on, u, r, first = _new_flat_lever(x_rolled, length, radius, phase, period)
    g = u / np.sqrt(np.maximum(r * r - u * u, 1e-300))
    return np.where(on, np.where(first, g, -g), 0.0)


@dataclass(frozen=True)
class WheelFlat:
    """A wheel flat: the worn "haversine" flat of eq 6.5 (Dong et al. 1994; Tunna 1988) or a
    newly formed chord flat (docs/model.md §6).

    ``shape = "worn"``: the radius reduction at the contact point is
    ``f(s) = d/2 (1 − cos(2π s/L))`` for ``0 <= s < L``, ``s`` the arc rolled since the flat
    last began to meet the rail, period ``2π r``. With a rigid wheel the flat is treated as
    a depression of the running surface (downward positive, docs/model.md §1): the wheel
    centre is taken to follow the haversine with no correction for the wheel's curvature or
    for the contact leaving the flat's chord (the worn-flat approximation). ``f`` is C¹
    (value and slope vanish at both ends of the flat); its curvature jumps by
    ``d/2 (2π/L)²`` there.

    ``shape = "new"``: a chord of length ``L`` across the wheel, the wheel pivoting about
    the flat's corners (:func:`new_flat_depth`); its depth follows from ``L`` and ``r``,
    ``d = r − sqrt(r² − L²/4)`` (2.54 mm for the defaults): ``depth`` may be left out, and
    when given must agree within :data:`NEW_FLAT_DEPTH_TOLERANCE` (the geometric value is
    kept). Its period is :func:`new_flat_period`.

    Attributes
    ----------
    wheel: wheel index from the front of the train [-].
    length: flat length ``L`` [m] (default 0.09; < 2 r). depth: depth ``d`` [m] (worn:
    0.93e-3, at most the chord's ``r − sqrt(r² − L²/4)``; new: from the geometry). radius:
    wheel radius ``r`` [m] (0.40; in :data:`WHEEL_RADIUS_RANGE`). phase: rolled distance
    [m] from the start of the run at which the first impact begins (``s = 0``); the deepest
    point meets the rail ``L/2`` later. To put the first impact at a track position ``X``
    for a wheel that starts at ``X0``, use ``phase = X − X0`` (plus any whole number of
    periods). shape: ``"worn"`` (default) or ``"new"``.
    """

    wheel: int = 0
    length: float = 0.09
    depth: float | None = None
    radius: float = 0.40
    phase: float = 0.0
    shape: str = "worn"

    kind: ClassVar[str] = "wheel-flat"

    def __post_init__(self) -> None:
        _check_index("defect.wheel", self.wheel)
        if self.shape not in FLAT_SHAPES:
            raise ModelError("defect.shape", self.shape, f"one of {list(FLAT_SHAPES)}")
        check_positive("defect.length", self.length, "m")
        check_positive("defect.radius", self.radius, "m")
        check_positive("defect.phase", self.phase, "m", allow_zero=True)
        lo, hi = WHEEL_RADIUS_RANGE
        if not lo <= self.radius <= hi:
            raise ModelError("defect.radius", self.radius,
                             f"a wheel radius in [{lo:g}, {hi:g}] [m] (railway wheels are "
                             "about 0.35 m to 2.1 m in diameter)")
        if self.length >= 2.0 * self.radius:
            raise ModelError("defect.length", self.length,
                             f"< the wheel diameter 2 r = {2 * self.radius:g} m (a flat, worn "
                             "or new, spans at most a chord of the wheel)")
        if self.shape == "new":
            self._resolve_new_depth()
            return
        if self.depth is None:
            object.__setattr__(self, "depth", 0.00093)
        check_positive("defect.depth", self.depth, "m")
        sagitta = float(new_flat_chord_depth(self.length, self.radius))
        if self.depth > sagitta:
            raise ModelError("defect.depth", self.depth,
                             f"<= r − sqrt(r² − L²/4) = {sagitta:.6g} m, the depth of the "
                             f"chord of length L = {self.length:g} m across a wheel of radius "
                             f"r = {self.radius:g} m (a worn flat lies between the wheel's "
                             "circle and that chord: the wheel rests on the chord's ends, "
                             "so no flat of length L is deeper)")

    def _resolve_new_depth(self) -> None:
        geometric = float(new_flat_chord_depth(self.length, self.radius))
        if self.depth is not None:
            check_positive("defect.depth", self.depth, "m")
            if abs(self.depth - geometric) > NEW_FLAT_DEPTH_TOLERANCE * geometric:
                raise ModelError("defect.depth", self.depth,
                                 f"left out or r − sqrt(r² − L²/4) = {geometric:.6g} m "
                                 f"(within {NEW_FLAT_DEPTH_TOLERANCE:.0%}): a new flat's "
                                 "depth follows from its length and the wheel radius")
        object.__setattr__(self, "depth", geometric)

    @property
    def circumference(self) -> float:
        """The wheel's circumference ``2π r`` [m]."""
        return 2.0 * math.pi * self.radius

    @property
    def period(self) -> float:
        """Distance [m] between the starts of consecutive impacts: ``2π r`` (worn) or
        :func:`new_flat_period` (new)."""
        if self.shape == "new":
            return float(new_flat_period(self.length, self.radius))
        return self.circumference

    @property
    def code(self) -> float:
        """The shape's code in the kernel's flat array (:data:`FLAT_SHAPE_CODES`)."""
        return FLAT_SHAPE_CODES[self.shape]

    def depth_at(self, x_rolled: np.ndarray | float) -> np.ndarray:
        """Radius reduction ``f`` [m] at rolled distances ``x_rolled`` [m], shape ``(...)``."""
        if self.shape == "new":
            return new_flat_depth(x_rolled, self.length, self.radius, self.phase, self.period)
        return wheel_flat_depth(x_rolled, self.length, self.depth, self.radius, self.phase)

    def slope_at(self, x_rolled: np.ndarray | float) -> np.ndarray:
        """``df/dx`` [-] at rolled distances ``x_rolled`` [m], shape ``(...)``."""
        if self.shape == "new":
            return new_flat_slope(x_rolled, self.length, self.radius, self.phase, self.period)
        return wheel_flat_slope(x_rolled, self.length, self.depth, self.radius, self.phase)

    def impact_starts(self, distance: float) -> np.ndarray:
        """Rolled distances [m] at which impacts begin within ``[0, distance]``, ``(n,)``."""
        check_positive("distance", distance, "m", allow_zero=True)
        if self.phase > distance:
            return np.zeros(0)
        n = int(math.floor((distance - self.phase) / self.period)) + 1
        return self.phase + self.period * np.arange(n)


FLAT_COLUMNS = 5
"""Columns of a per-wheel flat row (``ProfileGrid.flat_shape``, the kernel's
``excitation.flat_shape``): ``(L [m], d [m], period [m], shape code, r [m])``; a row of zeros:
no flat. Three-column rows ``(L, d, 2π r)`` are worn flats."""


def flat_row(flat: WheelFlat) -> tuple[float, float, float, float, float]:
    """The flat's row of :data:`FLAT_COLUMNS`."""
    return (flat.length, flat.depth, flat.period, flat.code, flat.radius)


def flat_rows(shape: np.ndarray) -> np.ndarray:
    """Per-wheel flat rows ``(n_w, 3)`` or ``(n_w, 5)`` as ``(n_w, 5)`` float64 (a 3-column
    row ``(L, d, 2π r)`` is a worn flat of radius ``2π r / 2π``)."""
    a = np.asarray(shape, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (3, FLAT_COLUMNS):
        raise ValueError(f"flat rows must have shape (n_w, 3) or (n_w, {FLAT_COLUMNS}), "
                         f"not {a.shape}")
    if a.shape[1] == FLAT_COLUMNS:
        return np.ascontiguousarray(a)
    out = np.zeros((a.shape[0], FLAT_COLUMNS))
    out[:, :3] = a
    out[:, 4] = a[:, 2] / (2.0 * np.pi)
    return out


def flat_depth_of_rows(distance: float, shape: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Radius reductions (R, n_w) [m] after the wheels have rolled ``distance`` [m], for
    per-wheel flat rows ``shape`` (:func:`flat_rows`) and phases ``phase`` (R, n_w) [m]; 0 on
    the wheels without a flat. The numpy twin of the kernel's ``flat_depth``."""
    rows = flat_rows(shape)
    L, d, period, code, r = rows.T
    on = L > 0
    f = wheel_flat_depth(distance, np.where(on, L, 1.0), d,
                         np.where(on, period, 1.0) / (2.0 * np.pi), phase)
    new = on & (code == FLAT_SHAPE_CODES["new"])
    if np.any(new):
        g = new_flat_depth(distance, np.where(new, L, 1.0), np.where(new, r, 1.0), phase,
                           np.where(new, period, 1.0))
        f = np.where(new, g, f)
    return np.where(on, f, 0.0)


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


JOINT_HALF_LENGTH_MAX = 3.0
"""Longest ramp ``half_length`` [m] of a dipped joint: ten times the thesis's 0.3 m, five
sleeper bays of 0.6 m. A joint dips the two rail ends over the joint's bay and about a bay
either side; a dip longer than 3 m each side (a 6 m wavelength) is a level defect of the
track bed, which belongs in the irregularity (e.g. a measured ``irregularity.file``), and at
the largest slope it is already 0.3 m deep (docs/campaign.md, "defect")."""


def check_joint_start(position: float, half_length: float, starts: np.ndarray) -> None:
    """Refuse a dipped joint whose dip ``|x − position| < half_length`` [m] holds a wheel's
    start position (``starts`` [m], track coordinates): the wheels start at rest, and at rest
    on a ramp of the dip the first step meets the ramp at ``c ·`` its slope, an impact no
    joint gives (docs/campaign.md, "defect").

    Raises
    ------
    ModelError
        Naming ``defect.position``.
    """
    starts = np.asarray(starts, dtype=float)
    inside = starts[np.abs(starts - position) < half_length]
    if inside.size:
        raise ModelError("defect.position", position,
                         f"a dipped-joint apex whose dip [{position - half_length:.4g}, "
                         f"{position + half_length:.4g}] m holds no wheel's start (a wheel "
                         f"starts at {inside[0]:.4g} m; the wheels start at rest on level "
                         "rail): an apex further ahead, or a shorter defect.half_length")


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
    half_length: length of each ramp [m] (0.3; at most :data:`JOINT_HALF_LENGTH_MAX`).
    """

    position: float
    slope: float = 0.01
    half_length: float = 0.3

    kind: ClassVar[str] = "dipped-joint"

    def __post_init__(self) -> None:
        check_finite("defect.position", self.position, "m")
        check_positive("defect.slope", self.slope, "-")
        check_positive("defect.half_length", self.half_length, "m")
        if self.half_length > JOINT_HALF_LENGTH_MAX:
            raise ModelError("defect.half_length", self.half_length,
                             f"a ramp length in (0, {JOINT_HALF_LENGTH_MAX:g}] [m] (a joint's "
                             "dip spans a few sleeper bays; a longer dip is a level defect "
                             "of the track, for the irregularity, e.g. irregularity.file)")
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


__all__ = ["DEFECT_KINDS", "FLAT_COLUMNS", "FLAT_SHAPES", "FLAT_SHAPE_CODES", "DippedJoint",
           "HungSleepers", "WheelFlat", "ballast_scale", "dipped_joint_profile",
           "dipped_joint_slope", "flat_depth_of_rows", "flat_row", "flat_rows", "grid_phase",
           "new_flat_chord_depth", "new_flat_depth", "new_flat_period", "new_flat_slope",
           "phase_grid", "sample_phase", "wheel_flat_depth", "wheel_flat_slope"]
