"""One case of a campaign, parsed, typed and validated (docs/campaign.md): the
:class:`Case` and its parts, frozen dataclasses in SI units.

:mod:`ensembles.spec` builds them from a campaign's TOML (and checks every key on the way);
:mod:`ensembles.case_plan` turns a case into what the integrators run. A :class:`Case`
always has its :class:`Defects` (none: ``Defects()``), its :class:`RunSettings` with the
integrator resolved, and ``measured`` (``None`` without a measured profile).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from taichi_rail.errors import ModelError
from taichi_rail.tracks import check_defects
from taichi_rail.vehicles import MovingForces

if TYPE_CHECKING:
    from taichi_rail.defects import HungSleepers, WheelFlat
    from taichi_rail.excitation import TrackPSD
    from taichi_rail.measured import MeasuredProfile
    from taichi_rail.system import System
    from taichi_rail.tracks.base import TrackModel
    from taichi_rail.vehicles import Train

PHASE_MODES = ("uniform", "grid")
"""The words a wheel flat's ``phase`` and a dipped joint's ``position`` take besides a
number [m]: drawn per realisation, or spread over the ensemble."""


@dataclass(frozen=True)
class FlatSpec:
    """A ``wheel-flat`` table: the :class:`~taichi_rail.defects.WheelFlat` shape and its
    ``phase``: a number [m] in ``[0, period)`` of the track's
    :meth:`~taichi_rail.tracks.base.TrackModel.flat_phase_range` (past a sleeper on
    ``fe-discrete``), ``"uniform"`` or ``"grid"``."""

    flat: WheelFlat
    phase: float | str = "uniform"


@dataclass(frozen=True)
class JointSpec:
    """A ``dipped-joint`` table: apex ``position`` [m] (or ``"uniform"``/``"grid"``), ramp
    ``slope`` [-] and ``half_length`` [m] (:class:`~taichi_rail.defects.DippedJoint`)."""

    position: float | str
    slope: float = 0.01
    half_length: float = 0.3


@dataclass(frozen=True)
class Defects:
    """The defects of a case (any number of each kind): wheel flats, dipped joints and hung
    sleepers (:class:`~taichi_rail.defects.HungSleepers`, ``fe-discrete`` only)."""

    flats: tuple[FlatSpec, ...] = ()
    joints: tuple[JointSpec, ...] = ()
    hung: tuple[HungSleepers, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.flats or self.joints or self.hung)

    @property
    def kinds(self) -> tuple[str, ...]:
        """The ``defect.kind`` names present, in table order of kind."""
        return (("wheel-flat",) * bool(self.flats) + ("dipped-joint",) * bool(self.joints)
                + ("hung-sleeper",) * bool(self.hung))

    def check(self, train: Train | MovingForces, track: TrackModel) -> None:
        """Refuse the defects no model runs with ``train`` on ``track``, when the campaign
        loads (``predict`` too) and again when a case is planned:

        * a kind the track does not run (:func:`taichi_rail.tracks.check_defects`);
        * wheel flats and dipped joints under moving forces: they enter the contact law,
          which moving forces do not have (they would be ignored);
        * wheel flats the track cannot place
          (:meth:`~taichi_rail.tracks.base.TrackModel.check_flats`: a phase outside its
          range; on ``fe-discrete`` also a ``track.start_offset = "uniform"``, since the
          flat's ``defect.phase`` already places its impact in the bay).

        Raises
        ------
        ModelError
            Naming ``defect.kind``, ``defect.phase`` or ``track.start_offset``.
        """
        check_defects(track, self.kinds)
        if isinstance(train, MovingForces) and (self.flats or self.joints):
            kind = "wheel-flat" if self.flats else "dipped-joint"
            raise ModelError("defect.kind", kind, "a vehicle with wheels on a contact law: "
                             "moving forces (vehicle.preset = 'moving-force') do not feel "
                             "flats or joints")
        track.check_flats(self.flats)


@dataclass(frozen=True)
class Irregularity:
    """Profile generation settings: ``generator`` ('trig' | 'fft'), ``terms`` (cosines N)."""

    generator: str = "fft"
    terms: int = 2000


@dataclass(frozen=True)
class MeasuredSpec:
    """A case's measured profile (``irregularity.file``): the file as read, ``offset``
    (``"uniform"`` or a number [m]: where the **rear** wheel starts, from the file's first
    sample) and the file's estimated PSD (``psd``, :class:`analysis.profile_psd.EstimatedPSD`)
    that the frequency domain uses."""

    profile: MeasuredProfile
    offset: float | str
    psd: object

    def needed(self, span: float, travel: float) -> float:
        """Length [m] of file the run needs from the file's start: the wheels cover
        ``[offset, offset + span + travel]`` (a ``"uniform"`` offset from 0)."""
        start = 0.0 if self.offset == "uniform" else float(self.offset)
        return start + span + travel

    def check(self, span: float, travel: float) -> float:
        """Raise :class:`~taichi_rail.errors.ModelError` on ``irregularity.file`` unless the
        file covers the run; return the largest start offset [m] (``"uniform"`` draws in
        ``[0, that]``)."""
        need = self.needed(span, travel)
        what = (f"run.distance travelled {travel:.6g} m + {span:.6g} m between the first "
                f"and the last wheel")
        if self.offset != "uniform":
            what += f" + offset {float(self.offset):g} m"
        self.profile.check_covers(need, what)
        return self.profile.length - span - travel


@dataclass(frozen=True)
class RunSettings:
    """Time-domain settings: ``distance`` travelled [m], ``warmup`` [m] discarded before
    statistics, ``integrator`` ('rk4' | 'zhai' | 'newmark': the campaign's 'auto' resolved
    to the track's :attr:`~taichi_rail.tracks.base.TrackModel.DEFAULT_INTEGRATOR`), ``dt``
    [s] or 'auto' (the speed is the system's, ``Case.system.speed`` [m/s]), ``precision``
    the kernels' float precision ('f64' | 'f32', :mod:`taichi_rail.precision`)."""

    distance: float
    warmup: float
    integrator: str = "rk4"
    dt: float | str = "auto"
    precision: str = "f64"


@dataclass(frozen=True)
class EnsembleSettings:
    """``size`` realisations per case, ``chunk`` realisations per kernel launch."""

    size: int = 100
    chunk: int = 256


@dataclass(frozen=True)
class RecordSettings:
    """``histories`` realisations whose time histories are kept, every ``every``-th step."""

    histories: int = 0
    every: int = 10


@dataclass(frozen=True)
class Case:
    """One case of a campaign: a system plus its excitation and run settings.

    Attributes
    ----------
    index: case number. sweep: the swept values of this case by dotted key.
    system: vehicle(s), track, contact and speed [m/s]. psd: irregularity PSD or ``None``
    (smooth). exceedance: ``(above_static [N], distance [m])`` or ``None``.
    raw: the case's campaign tables with its swept values applied.
    defects: the case's defects (``Defects()``: none).
    """

    index: int
    sweep: dict[str, Any]
    system: System
    psd: TrackPSD | None
    irregularity: Irregularity
    run: RunSettings
    ensemble: EnsembleSettings
    exceedance: tuple[float, float] | None
    record: RecordSettings
    raw: dict[str, Any] = field(repr=False, compare=False, default_factory=dict)
    defects: Defects = field(default_factory=Defects)
    measured: MeasuredSpec | None = field(default=None, compare=False)
    """The measured profile (``irregularity.file``) or ``None``; then ``psd`` is its
    estimate (:class:`analysis.profile_psd.EstimatedPSD`)."""
