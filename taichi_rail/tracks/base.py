"""The track-model interface shared by the frequency domain and the time-domain kernels.

A track model is a frozen, validated description with SI fields. Models whose degrees of
freedom travel with the vehicle (``rigid``, ``discrete-masses``) supply their matrices
(:class:`TrackMatrices`); the frequency domain (``analysis.frequency``) and the time-domain
kernels use those same matrices. The receptance at the contact points,
``R[i, j](omega)`` = rail displacement [m] at wheel ``i`` per unit harmonic contact force [N]
at wheel ``j`` (downward positive, response ``e^{i omega t}``), follows from them by
:func:`receptance_from_matrices`; models without such matrices (the infinite beam of
``beam-fd``) get theirs from ``analysis.receptance``.
"""

from __future__ import annotations

from abc import ABC
from dataclasses import dataclass, field, fields, is_dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..defects import check_joint_start
from ..errors import ModelError, check_plausible

if TYPE_CHECKING:
    from ..support_field import SupportVariability

MAX_TRACK_DOFS = 2000
"""Largest track a campaign may build: the stability bound and the static solves use dense
(n, n) matrices of its DOFs (the shipped meshes have 200-500)."""


@dataclass(frozen=True)
class TrackParameter:
    """Default value, unit and meaning of an overridable track parameter."""

    value: float
    unit: str
    meaning: str


def parameter(default: Any, unit: str, meaning: str) -> Any:
    """A track field that is a campaign parameter: its default, unit and meaning, written
    once, feed the dataclass, campaign parsing and ``presets`` (:attr:`TrackModel.PARAMETERS`)."""
    return field(default=default, metadata={"unit": unit, "meaning": meaning})


class _ParameterTable:
    """``TrackModel.PARAMETERS``: the :class:`TrackParameter` of every field declared with
    :func:`parameter`, by name, in field order."""

    def __get__(self, obj, cls) -> dict[str, TrackParameter]:
        if not is_dataclass(cls):
            return {}
        return {f.name: TrackParameter(f.default, f.metadata["unit"], f.metadata["meaning"])
                for f in fields(cls) if "unit" in f.metadata}


@dataclass(frozen=True)
class TrackMatrices:
    """Linear matrices of a track whose DOFs travel with the vehicle.

    Attributes
    ----------
    M, C, K: mass [kg], damping [N s/m], stiffness [N/m] matrices, shape (n_t, n_t).
    contact_dofs: track DOF under each wheel, shape (n_w,); a contact force ``P_j`` acts
        downward on DOF ``contact_dofs[j]`` and the rail displacement at wheel ``j`` is that
        DOF. Empty track (rigid): ``n_t = 0`` and all entries -1. When ``contact_weights`` is
        given, ``contact_dofs[j]`` is the first of the DOFs wheel ``j`` touches.
    dof_labels: a label per track DOF.
    contact_weights: optional (n_t, n_w) matrix S: the rail displacement under wheel ``j`` is
        ``S[:, j] @ u`` and its contact force loads the track DOFs by ``S[:, j] P_j``
        (consistent nodal loads). ``None`` means the unit vectors of ``contact_dofs``.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    contact_dofs: np.ndarray
    dof_labels: tuple[str, ...]
    contact_weights: np.ndarray | None = None

    @property
    def n_dof(self) -> int:
        """Number of track degrees of freedom."""
        return self.M.shape[0]

    @property
    def contact_matrix(self) -> np.ndarray:
        """The (n_t, n_w) contact matrix S (see ``contact_weights``)."""
        if self.contact_weights is not None:
            return self.contact_weights
        n_w = self.contact_dofs.size
        S = np.zeros((self.n_dof, n_w))
        on = self.contact_dofs >= 0
        S[self.contact_dofs[on], np.arange(n_w)[on]] = 1.0
        return S


@dataclass(frozen=True)
class DefectSites:
    """Where a track puts a case's defects (:meth:`TrackModel.defect_sites`).

    Attributes
    ----------
    flat_origin: track position [m] of the sleeper the wheel-flat phases are measured from,
        or ``None``. joint_origin: the same for dipped-joint positions, or ``None``.
    record_end: track position [m] of wheel ``record_wheel`` at which recording ends (just
        before a flat's second impact), or ``None`` (record to the end of the run).
    joint_stretch: ``(lo, hi)`` [m], the track positions a ``"uniform"`` / ``"grid"``
        dipped-joint apex is drawn from on a track without sleepers, or ``None`` (the bay
        after ``joint_origin``).
    """

    flat_origin: float | None = None
    joint_origin: float | None = None
    record_end: float | None = None
    record_wheel: int = 0
    joint_stretch: tuple[float, float] | None = None


class TrackModel(ABC):
    """Base class of track descriptions: everything a case needs from its track.

    Subclasses are frozen dataclasses whose fields are the campaign's ``[track]`` keys
    (SI units) and set ``model`` (the campaign name), ``source`` and ``PARAMETERS`` (defaults
    with units, printed by ``presets``). A track is one of two kinds:

    * **co-moving** (its DOFs travel with the vehicle): implements :meth:`matrices`; the
      frequency domain predicts it from those matrices (or from a closed form named by
      :attr:`RECEPTANCE`), and :meth:`gravity_load` may replace ``M_t g``;
    * **fixed mesh** (the wheels move over it): implements :meth:`fixed_mesh`, and may place
      the vehicle (:meth:`start_position`), check the run against the mesh
      (:meth:`check_run`) and give the static reference of its impact factors
      (:meth:`static_reference`).

    Either kind names the defects it runs (:attr:`DEFECTS`) and places them
    (:meth:`defect_sites`, :meth:`flat_phase_range`; the defaults are those of a track
    without sleepers). :attr:`OUTPUTS` names the per-realisation outputs a case records on
    the track (their values come from ``taichi_rail.track_outputs.track_outputs``). Nothing outside
    ``taichi_rail.tracks`` branches on the track type: a new track is one module here,
    registered in :data:`taichi_rail.tracks.TRACK_MODELS`.
    """

    model: ClassVar[str]
    source: ClassVar[str]
    PARAMETERS: ClassVar[dict[str, TrackParameter]] = _ParameterTable()
    """Default, unit and meaning of every campaign parameter (from the fields)."""
    OUTPUTS: ClassVar[tuple[str, ...]] = ()
    """Per-realisation output names (``rail_displacement_max``, ``impact_factor``, ...)."""
    DEFECTS: ClassVar[tuple[str, ...]] = ()
    """Defect kinds the track runs (``wheel-flat``, ``dipped-joint``, ``hung-sleeper``)."""
    RECEPTANCE: ClassVar[str] = "matrices"
    """How the frequency domain gets the receptance at the contact points: ``"matrices"``
    (from :meth:`matrices`), ``"infinite-beam"`` (the closed form of the infinite beam on a
    Kelvin foundation, ``analysis.receptance``; the matrices stay selectable),
    ``"bay-averaged"`` (a fixed mesh on discrete supports: the mesh's receptances at phases
    across a sleeper bay, ``analysis.bay_average``; ``fe-discrete``) or ``"none"`` (no
    frequency-domain model: the bridge in this version)."""
    BANDED: ClassVar[bool] = False
    """Whether :meth:`matrices` are banded and large (banded solves in the frequency domain)."""
    DEFAULT_INTEGRATOR: ClassVar[str] = "rk4"
    """What ``run.integrator = "auto"`` runs on this track: ``"newmark"`` (the implicit,
    accuracy-stepped method) where the explicit step would be set by a mesh mode that carries
    no physics of interest, ``"rk4"`` where the highest mode is the physics (rigid track,
    discrete masses: their top mode is the wheel's contact resonance)."""

    @classmethod
    def from_parameters(cls, **values) -> TrackModel:
        """Build with campaign overrides, refusing unknown names."""
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        if unknown:
            raise ModelError(f"track.{unknown[0]}", values[unknown[0]],
                             f"a parameter of track {cls.model!r}: {sorted(cls.PARAMETERS)}")
        for key, value in values.items():
            p = cls.PARAMETERS.get(key)
            if p is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
                check_plausible(f"track.{key}", float(value), p.unit, allow_zero=True)
        track = cls(**values)
        if track.n_dof_estimate() > MAX_TRACK_DOFS:
            raise ModelError("track.model", cls.model,
                             f"a track of at most {MAX_TRACK_DOFS} DOFs: these parameters "
                             f"give about {track.n_dof_estimate()} (shorten it or coarsen "
                             "its mesh)")
        track.check_conditioning()
        return track

    def n_dof_estimate(self) -> int:
        """The track's DOF count (co-moving or mesh), for the size limit; 0 by default."""
        return 0

    def check_conditioning(self) -> None:
        """Refuse, when a campaign builds the track, parameters whose static start cannot be
        solved in f64 (:class:`ModelError`); nothing by default."""
        return None

    @classmethod
    def parameter_type(cls, name: str) -> type:
        """The campaign type of parameter ``name``: ``bool``, ``str``, ``int`` (counts such
        as ``nodes``), ``float``, or ``(float, str)`` for a number or a mode name (``float |
        str``, e.g. ``start_offset``), from the field's annotation."""
        annotation = {f.name: f.type for f in fields(cls)}[name]
        annotation = annotation if isinstance(annotation, str) else annotation.__name__
        return {"bool": bool, "str": str, "int": int,
                "float | str": (float, str)}.get(annotation, float)

    def parameters(self) -> dict[str, float]:
        """Current parameter values (SI)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def has_matrices(self) -> bool:
        """Whether the track has co-moving DOFs with matrices (see :meth:`matrices`)."""
        return type(self).matrices is not TrackModel.matrices

    def matrices(self, wheel_x: np.ndarray, speed: float = 0.0) -> TrackMatrices:
        """Matrices of the co-moving track DOFs for wheels at ``wheel_x`` [m] and vehicle
        speed ``speed`` [m/s] (tracks in convected coordinates have speed-dependent terms)."""
        raise ModelError("track.model", self.model,
                         "a track with co-moving degrees of freedom (rigid, discrete-masses)")

    @property
    def discrete_supports(self) -> bool:
        """Whether the rail rests on discrete supports (sleepers): passing them excites the
        contact resonance at every step, which the implicit step's rule resolves finer
        (``ensembles.step_rule``)."""
        return False

    def critical_speed(self) -> float | None:
        """The speed [m/s] at which a moving load resonates with the track, or ``None``."""
        return None

    def gravity_load(self) -> np.ndarray | None:
        """Own-weight load [N] per co-moving track DOF (n_t,), or ``None`` for ``M_t g``."""
        return None

    @property
    def has_fixed_mesh(self) -> bool:
        """Whether the wheels move over a fixed mesh (see :meth:`fixed_mesh`)."""
        return type(self).fixed_mesh is not TrackModel.fixed_mesh

    def fixed_mesh(self):
        """The :class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh` the wheels move
        over (fixed-mesh tracks only)."""
        raise ModelError("track.model", self.model, "a track on a fixed mesh")

    def start_position(self, wheel_x: np.ndarray, warmup: float, distance: float,
                       hung: bool) -> float:
        """The leading wheel's track coordinate [m] at ``t = 0`` on a fixed mesh for wheels
        at ``wheel_x`` [m] (leading at 0), ``warmup`` and ``distance`` [m] of the run, and
        whether it has hung sleepers. Default: ``warmup`` before the mesh's origin."""
        return -float(warmup)

    def check_run(self, mesh, wheel_x: np.ndarray, x_lead0: float, warmup: float,
                  distance: float) -> None:
        """Refuse a run the mesh cannot carry (``ModelError`` naming ``run.*``); default:
        every run."""
        return None

    def flat_phase_range(self, flat) -> tuple[float, str]:
        """The range ``[0, period)`` [m] of a wheel flat's ``phase`` and what it is measured
        from. Default (a track without sleepers): one period of the flat
        (:attr:`~taichi_rail.defects.WheelFlat.period`, ``2π r`` for a worn flat) past
        the track position where the leading wheel is when recording starts."""
        return float(flat.period), ("the first impact's track position past where the "
                                    "leading wheel is when recording starts, within one "
                                    "wheel revolution")

    @property
    def support_variability(self) -> SupportVariability | None:
        """The track's random supports and start offset
        (:class:`~taichi_rail.support_field.SupportVariability`); ``None`` (default): a track
        without sleepers to vary."""
        return None

    def check_flats(self, flats) -> None:
        """Refuse wheel flats this track cannot place, when the campaign loads and again
        when a case is planned; ``flats`` are ``ensembles.case.FlatSpec`` (``flat``,
        ``phase``). Default: a numeric ``phase`` [m] must lie in :meth:`flat_phase_range`.

        Raises
        ------
        ModelError
            Naming ``defect.phase``.
        """
        for f in flats:
            period, meaning = self.flat_phase_range(f.flat)
            if isinstance(f.phase, float) and not 0.0 <= f.phase < period:
                raise ModelError("defect.phase", f.phase,
                                 f"'uniform', 'grid' or a number in [0, {period:g}) [m] "
                                 f"({meaning})")

    def defect_sites(self, wheel_x: np.ndarray, x_lead0: float, warmup: float,
                     distance: float, defects) -> DefectSites:
        """Where the case's defects sit (:class:`DefectSites`); ``defects`` has ``flats``,
        ``joints``, ``hung`` (``ensembles.case.Defects``); ``x_lead0`` [m] is the
        leading wheel's track position at ``t = 0`` (co-moving tracks: ``-warmup``).

        Default, a track without sleepers (docs/campaign.md, "defect"): positions are
        measured from ``origin = x_lead0 + warmup``, where the leading wheel is when
        recording starts (the deck's start on the bridge). A wheel flat's first impact
        begins ``phase`` past ``origin`` (``"uniform"`` over one period,
        :meth:`flat_phase_range`), and the flatted wheel must pass it in any phase within
        the run. A dipped joint's ``"uniform"`` / ``"grid"`` apex lies in the stretch every
        wheel rolls over in full while recording, ``[origin + h, x_lead0 + distance +
        min(wheel_x) − h]`` (``h`` its half length); a numeric apex must be met by some
        wheel while recording, and no wheel may start on its dip
        (:func:`~taichi_rail.defects.check_joint_start`). Recording runs to the end of the
        run (every impact counts).
        """
        wheel_x = np.asarray(wheel_x, dtype=float)
        origin = float(x_lead0 + warmup)
        for spec in defects.flats:
            j = spec.flat.wheel
            if not 0 <= j < wheel_x.size:
                raise ModelError("defect.wheel", j, f"a wheel index < {wheel_x.size}")
            period, _ = self.flat_phase_range(spec.flat)
            latest = period if isinstance(spec.phase, str) else float(spec.phase)
            need = origin + latest + spec.flat.length - x_lead0 - wheel_x[j]
            if distance < need - 1e-9:
                raise ModelError("run.distance", distance,
                                 f">= {need:.4g} m (the flatted wheel {j} must pass its first "
                                 f"impact, phase {spec.phase!r}, within the run)")
        stretch = None
        if defects.joints:
            lo_all, hi_all = origin + float(np.min(wheel_x)), x_lead0 + distance
            lo, hi = origin, x_lead0 + distance + float(np.min(wheel_x))
            for spec in defects.joints:
                h = spec.half_length
                if isinstance(spec.position, str):
                    if hi - lo < 2.0 * h:
                        raise ModelError("run.distance", distance,
                                         f">= {2 * h + warmup - float(np.min(wheel_x)):.4g} m "
                                         f"for a {spec.position!r} dipped joint (every wheel "
                                         "must roll over its whole dip while recording)")
                elif not lo_all - h <= spec.position <= hi_all + h:
                    raise ModelError("defect.position", spec.position,
                                     f"a dipped-joint apex within [{lo_all - h:.4g}, "
                                     f"{hi_all + h:.4g}] m, where the wheels pass during "
                                     "the recording window (track positions from where the "
                                     "leading wheel is when recording starts)")
                else:
                    check_joint_start(spec.position, h, x_lead0 + wheel_x)
            stretch = (lo, hi)
        return DefectSites(flat_origin=origin if defects.flats else None,
                           joint_stretch=stretch)

    def static_reference(self, mesh, wheel_x: np.ndarray, loads: np.ndarray
                         ) -> tuple[float, float] | None:
        """The static maxima its impact factors divide by, or ``None``."""
        return None


def receptance_from_matrices(mats: TrackMatrices, omega: np.ndarray) -> np.ndarray:
    """``S (K - omega² M + i omega C)^{-1} S^T`` for the contact DOFs: (n_omega, n_w, n_w)."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n_w = mats.contact_dofs.size
    out = np.zeros((omega.size, n_w, n_w), dtype=complex)
    if mats.n_dof == 0:
        return out
    D = (mats.K[None] - omega[:, None, None] ** 2 * mats.M[None]
         + 1j * omega[:, None, None] * mats.C[None])
    S = mats.contact_matrix
    sol = np.linalg.solve(D, np.broadcast_to(S, (omega.size,) + S.shape))
    return S.T[None] @ sol
