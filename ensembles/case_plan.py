"""From a campaign case to what the integrators run: the model, the time step, the recording
window and the origins of the per-realisation defect inputs.

Co-moving tracks (rigid, discrete-masses, beam-fd) keep their step rules (docs/campaign.md,
"run"): the profile starts under the wheels, statistics from ``run.warmup`` to
``run.distance``.

Fixed-mesh tracks (choices written down where the thesis is silent; each rule is a method
of its track, :class:`taichi_rail.tracks.base.TrackModel`, and this module only calls them):

* ``fe-discrete``: the wheels start on the rail and the recording window begins when the
  **rear wheel reaches** ``record_margin`` (15 m), i.e. the leading wheel starts at
  ``record_margin − run.warmup − wheel_x.min()``; ``run.warmup`` must leave the rear wheel
  on the rail (``<= record_margin``) and the run must end before the leading wheel passes
  ``length − record_margin``. Pad and ballast maxima cover the sleepers inside the margins.
* ``bridge``: the leading wheel starts ``run.warmup`` before the deck (on the rigid
  approach, where the vehicle settles on the irregular profile); the deck starts at 0.
  ``impact_factor`` = max mid-span deflection over the run / the maximum static mid-span
  deflection of the same axle loads at all positions (docs/model.md §5.5); ``impact_factor_moment``
  the same for the mid-span moment (an added output name). With ``with_track`` (§7.4) the
  static maxima are those of the same rail–sleeper–bridge model (the rail spreads the load),
  and the wheels must stay on the rail (``run.warmup`` and ``run.distance`` are checked):
  beyond its free ends the rigid ground is a step of the loaded rail's deflection.
* Defects, drawn per realisation from ``default_rng([seed, case, realisation,
  DEFECT_STREAM])`` (a stream of their own, so adding a defect never changes a profile;
  the draws are :mod:`taichi_rail.realisation_inputs`', from this plan's origins). On
  ``fe-discrete``:

  - ``wheel-flat``: the first impact (the flat's first contact, ``s = 0``) falls ``phase``
    [m] past sleeper ``k0``, the first sleeper at least half a bay ahead of the flatted
    wheel when recording starts; ``phase`` = a number in ``[0, bay)``, ``"uniform"`` (random
    in the bay) or ``"grid"`` (realisation ``r`` of ``size`` at ``r · bay / size``: a phase
    study in one ensemble; an added value). The recording window then ends just before the
    second impact (one circumference later), so the statistics are those of one impact at
    a known position in the bay.
  - ``dipped-joint``: apex ``position`` [m] from the left rail end, or ``"uniform"`` /
    ``"grid"`` within the bay that starts at the sleeper nearest mid-track. The dip is added
    to the profile on a grid of at most 2 cm.
  - ``hung-sleeper``: ``sleepers = [...]`` (indices from the left), or ``count`` consecutive
    sleepers drawn uniformly among those inside the recording margins.

* ``fe-discrete`` with ``moving_window = true`` (long runs on discrete track, beyond the
  thesis): the mesh follows the vehicle by whole bays (:class:`taichi_rail.fixed_mesh_model.
  FixedMesh`), the vehicle rides mid-window (rear wheel at least ``record_margin`` from the
  window's start), and ``run.warmup``/``run.distance`` are free as on co-moving tracks.
  Wheel flats, dipped joints, hung sleepers and random supports keep their track
  positions (the support factors move with the window, :func:`support_layout`).
* ``fe-discrete`` random supports (``pad_cov``, ``ballast_cov``, ``support_correlation``,
  ``hung_probability``; docs/model.md §6): drawn per realisation from
  ``default_rng([seed, case, realisation, SUPPORT_STREAM])``
  (:mod:`taichi_rail.realisation_inputs`); a fixed ``start_offset`` moves
  ``x_lead0`` (:meth:`~taichi_rail.tracks.fe_discrete.FEDiscreteTrack.start_position`),
  ``"uniform"`` puts each realisation's offset in the support array's last column (the
  kernel moves that realisation's wheels; dipped joints stay on the track).
* Defects on the other tracks (rigid, discrete-masses, beam-fd, bridge; hung sleepers are
  ``fe-discrete``'s alone): track positions are measured from where the leading wheel is
  when recording starts (``x_lead0 + warmup``; co-moving tracks take ``x_lead0 =
  -warmup``, so it is 0, as the bridge's deck start). A flat's first impact begins
  ``phase`` past it (``"uniform"``: over one revolution of the wheel); a ``"uniform"`` /
  ``"grid"`` joint apex lies where every wheel rolls over the whole dip while recording
  (``TrackModel.defect_sites``); the recording runs to the end. Flats and joints under
  moving forces are refused (no contact law to feel them).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from taichi_rail import fixed_mesh_model
from taichi_rail.co_moving_model import build_model
from taichi_rail.errors import ModelError
from taichi_rail.integrators import (
    DEFAULT_SAFETY,
    check_dt_against,
    get_integrator,
    system_step_bound,
)
from taichi_rail.precision import f32_steps_refusal
from taichi_rail.records import RECORD_FOREVER
from taichi_rail.system import LinearSystem, assemble, wheel_positions
from taichi_rail.tracks import TRACK_MODELS

from .case import Case, Defects
from .step_rule import DT_MAX, StepChoice, accuracy_dt, defect_dt

CRITICAL_FRACTION = 0.9
"""A case at or above this fraction of its track's critical speed is warned about."""

HERTZ_FACTOR_CAP = 100.0 ** (1.0 / 3.0)
"""Largest Hertz stiffening factor :func:`hertz_limit` looks at: ``k_H ∝ P^(1/3)``, so this is
a contact force of 100 P_s, where the runner's runaway test flags a realisation anyway."""


@dataclass(frozen=True)
class CasePlan:
    """What the runner integrates for one case.

    Attributes
    ----------
    model: an ``EnsembleModel`` (co-moving tracks) or a ``MeshEnsembleModel``.
    lin: the linearised system (co-moving tracks; ``None`` on a fixed mesh).
    dt [s], steps, record_from, record_to: the step, the number of steps and the recording
    window (step indices whose end state is recorded: ``record_from <= s < record_to``).
    track_model: ``track.model``. x_lead0: the leading wheel's mesh coordinate at t = 0 [m]
    (fixed mesh; ``-run.warmup`` on a co-moving track, the convention its defects are placed
    by). flat_origin, joint_origin: track positions [m] the wheel-flat phases and the
    dipped-joint positions are measured from (a sleeper on ``fe-discrete``, where the
    leading wheel is when recording starts elsewhere). joint_stretch: the track positions
    [m] a random dipped-joint apex is drawn from on a track without sleepers
    (``TrackModel.defect_sites``).
    static_max: maximum static mid-span deflection [m] and moment [N m] (bridge).
    hertz_limit: the Hertz stiffening factor up to which ``dt`` is stable
    (:func:`hertz_limit`): a realisation whose peak force exceeds ``P_s hertz_limit³`` is
    flagged unstable.
    outputs: the track's per-realisation output names (``TrackModel.OUTPUTS``).
    step_choice: the accuracy rule's candidates (implicit integrators,
    :func:`ensembles.step_rule.accuracy_dt`; ``None`` for the explicit ones).
    """

    model: Any
    lin: LinearSystem | None
    dt: float
    steps: int
    record_from: int
    record_to: int
    track_model: str
    x_lead0: float | None = None
    flat_origin: float | None = None
    joint_origin: float | None = None
    static_max: tuple[float, float] | None = None
    defects: Defects = field(default_factory=Defects)
    hertz_limit: float = HERTZ_FACTOR_CAP
    outputs: tuple[str, ...] = ()
    step_choice: StepChoice | None = None
    joint_stretch: tuple[float, float] | None = None

    @property
    def n_track_stats(self) -> int:
        """Columns of the track statistics."""
        return self.model.n_track_stats


def step_bound(plan_model: Any, lin: LinearSystem | None, integrator,
               hertz_factor: float = 1.0) -> float:
    """The stability bound [s] of ``integrator`` for either kind of model, with the Hertz
    springs scaled by ``hertz_factor`` (the damped linearised system; see
    :func:`taichi_rail.integrators.system_step_bound`); ``inf`` without any DOF (moving
    forces on the rigid track)."""
    if plan_model.n == 0:
        return math.inf
    if lin is not None:
        return system_step_bound(lin, integrator, hertz_factor)
    return fixed_mesh_model.step_bound(plan_model, integrator, hertz_factor)


def hertz_limit(plan_model: Any, lin: LinearSystem | None, integrator, dt: float) -> float:
    """The largest factor ``s`` on every Hertz spring ``k_H`` for which ``dt`` [s] is still
    inside the stability bound, at most :data:`HERTZ_FACTOR_CAP` (found to 0.5 %).

    A nonlinear Hertz spring stiffens as ``k_H (P/P_s)^(1/3)``: a realisation whose peak
    contact force exceeds ``P_s s³`` was integrated outside the stability region of its own
    linearisation, so its numbers cannot be trusted (the runner flags it unstable). Linear
    contact and moving forces do not stiffen: the cap.
    """
    if plan_model.linear or plan_model.prescribed or get_integrator(integrator).implicit:
        return HERTZ_FACTOR_CAP
    if step_bound(plan_model, lin, integrator, HERTZ_FACTOR_CAP) >= dt:
        return HERTZ_FACTOR_CAP
    lo, hi = 1.0, HERTZ_FACTOR_CAP
    while hi / lo > 1.005:
        mid = math.sqrt(lo * hi)
        if step_bound(plan_model, lin, integrator, mid) >= dt:
            lo = mid
        else:
            hi = mid
    return lo


def plan_case(case: Case) -> CasePlan:
    """The :class:`CasePlan` of a campaign case (see the module docstring).

    Raises
    ------
    ModelError
        For a track that cannot be integrated, a ``run.dt`` above the stability bound,
        ``run.warmup``/``run.distance`` that put a wheel off an ``fe-discrete`` rail, a
        defect kind the track does not run or a combination no model runs
        (:meth:`ensembles.case.Defects.check`).
    """
    system, run = case.system, case.run
    defects = case.defects
    track = system.track
    c = system.speed
    defects.check(system.train, track)
    c_cr = track.critical_speed()
    if c_cr is not None and c >= CRITICAL_FRACTION * c_cr:
        warnings.warn(f"case {case.index}: run.speed = {c:g} m/s is {c / c_cr:.0%} of the "
                      f"critical speed {c_cr:.4g} m/s of track {track.model!r}: the response "
                      "resonates there, and the convected beam's finite length matters",
                      stacklevel=2)
    if not track.has_fixed_mesh:
        lin = assemble(system)
        model = build_model(system)
        sites = track.defect_sites(model.wheel_x, -run.warmup, run.warmup, run.distance,
                                   defects)
        dt, choice = _time_step(case, model, lin)
        steps = math.ceil(run.distance / (c * dt) - 1e-9)
        _check_measured(case, model.wheel_x, steps * c * dt)
        _check_precision(case, steps)
        record_from, record_to = recording_window(
            case, dt, steps, math.ceil(run.warmup / (c * dt) - 1e-9), RECORD_FOREVER)
        return CasePlan(model, lin, dt, steps, record_from,
                        record_to, track.model, -float(run.warmup), sites.flat_origin,
                        sites.joint_origin, defects=defects,
                        hertz_limit=hertz_limit(model, lin, run.integrator, dt),
                        outputs=track.OUTPUTS, step_choice=choice,
                        joint_stretch=sites.joint_stretch)
    wx = wheel_positions(system)
    x_lead0 = track.start_position(wx, run.warmup, run.distance, bool(defects.hung))
    model = fixed_mesh_model.build_mesh_model(system, x_lead0=x_lead0)
    layout = support_layout(track, model.mesh, run.distance, defects)
    if layout is not None:
        model = replace(model, supports=layout)
    track.check_run(model.mesh, wx, x_lead0, run.warmup, run.distance)
    dt, choice = _time_step(case, model, None)
    steps = math.ceil(run.distance / (c * dt) - 1e-9)
    _check_measured(case, wx, steps * c * dt)
    _check_precision(case, steps)
    record_from = math.ceil(run.warmup / (c * dt) - 1e-9)
    record_to = RECORD_FOREVER
    sites = track.defect_sites(wx, x_lead0, run.warmup, run.distance, defects)
    if sites.record_end is not None:
        record_to = math.ceil((sites.record_end - x_lead0 - wx[sites.record_wheel]) / (c * dt)
                              - 1e-9)
    record_from, record_to = recording_window(case, dt, steps, record_from, record_to)
    static_max = track.static_reference(model.mesh, wx, model.static_loads)
    return CasePlan(model, None, dt, steps, record_from, record_to, track.model, x_lead0,
                    sites.flat_origin, sites.joint_origin, static_max, defects,
                    hertz_limit(model, None, run.integrator, dt), track.OUTPUTS, choice,
                    sites.joint_stretch)


def recording_window(case: Case, dt: float, steps: int, record_from: int, record_to: int
                     ) -> tuple[int, int]:
    """The planned recording window ``(record_from, record_to)`` (step indices; the kernels
    record the end state of step ``s`` when ``record_from <= s + 1 < record_to``) with
    ``record_to`` capped at :data:`~taichi_rail.records.RECORD_FOREVER`, the kernels' largest
    step index (a window that ends after the run records to its end), checked to record at
    least one of the ``steps`` steps of ``dt`` [s].

    Raises
    ------
    ModelError
        Naming ``run.distance`` for more steps than the kernels count, ``run.warmup`` for a
        window that records nothing (docs/campaign.md, "Fixed-mesh tracks": a case whose
        statistics would all be empty).
    """
    if steps >= RECORD_FOREVER:
        raise ModelError("run.distance", case.run.distance,
                         f"a run of fewer than {RECORD_FOREVER} time steps (this one has "
                         f"{steps} of {dt:.3g} s)")
    record_to = min(int(record_to), RECORD_FOREVER)
    first, last = max(int(record_from), 1), min(record_to, steps + 1)
    if last <= first:
        raise ModelError("run.warmup", case.run.warmup,
                         f"a recording window of at least one time step: this case would "
                         f"record steps [{first}, {last}) of its {steps} (dt = {dt:.3g} s), "
                         "nothing (docs/campaign.md, \"Fixed-mesh tracks\")")
    return int(record_from), record_to


def _check_precision(case: Case, steps: int) -> None:
    """``run.precision = "f32"`` only over the steps measured within 1e-3 of f64
    (:func:`taichi_rail.precision.f32_steps_refusal`; ModelError otherwise)."""
    if case.run.precision != "f32":
        return
    reason = f32_steps_refusal(steps)
    if reason is not None:
        raise ModelError("run.precision", "f32",
                         f"'f64' for this case: {reason} (docs/architecture.md, "
                         "\"Single precision\")")


def _check_measured(case: Case, wheel_x: np.ndarray, travel: float) -> None:
    """A measured profile (``case.measured``) must cover the exact travel [m] of the run and
    the wheels (:meth:`ensembles.case.MeasuredSpec.check`; ModelError otherwise)."""
    if case.measured is not None:
        case.measured.check(float(-np.min(wheel_x)), travel)


def support_layout(track, mesh, distance: float, defects: Defects
                   ) -> fixed_mesh_model.SupportLayout | None:
    """The per-realisation support array's layout of a case (``None``: ballast factors
    (R, n_s) of hung-sleeper defects or nothing, as without random supports).

    Random supports (``track.pad_cov``, ``ballast_cov``, ``hung_probability``), a start
    offset drawn per realisation (``start_offset = "uniform"``: the last column) or hung
    sleepers on a moving window need one; on a moving window its sequence covers the
    ``n_s + floor(distance / bay) + 2`` sleepers the window meets, in track order.

    (``start_offset = "uniform"`` with a wheel flat is refused by
    :meth:`ensembles.case.Defects.check`.)
    """
    var = track.support_variability
    if var is None:
        return None
    windowed = mesh.window_bay > 0
    if not (var.random_supports or var.random_offset or (windowed and defects.hung)):
        return None
    n_s = mesh.n_s
    sequence = n_s + (int(distance / track.bay) + 2 if windowed else 0)
    return fixed_mesh_model.SupportLayout(n_s, sequence, pads=var.varied_pads,
                                    offsets=var.random_offset)


COARSE_FACTOR = 2.0
"""A user's implicit step above this multiple of the accuracy rule's is warned about."""


def _time_step(case: Case, model, lin: LinearSystem | None) -> tuple[float, StepChoice | None]:
    """The case's ``dt`` [s]: explicit integrators :data:`DEFAULT_SAFETY` of the stability
    bound (``"auto"``) or the user's, checked against it; implicit ones the accuracy rule
    (``"auto"``) or the user's, warned about when much coarser."""
    run = case.run
    if not get_integrator(run.integrator).implicit:
        bound = step_bound(model, lin, run.integrator)
        if run.dt == "auto":
            if math.isinf(bound):  # nothing to integrate (moving forces on a rigid track)
                return DT_MAX, None
            if case.system.track.discrete_supports:  # a rail mesh's bound (~3e-5 s): as before
                return DEFAULT_SAFETY * bound, None
            return min(DEFAULT_SAFETY * bound, defect_dt(case)), None
        return check_dt_against(run.dt, bound, run.integrator), None
    choice = accuracy_dt(case, model, lin)
    if run.dt == "auto":
        return choice.dt, choice
    dt = run.dt
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
        raise ModelError("run.dt", dt, f"'auto' or a time step > 0 [s] ({run.integrator} has "
                         "no stability bound; its accuracy step here is "
                         f"{choice.dt:.3g} s)")
    dt = float(dt)
    if dt > COARSE_FACTOR * choice.dt:
        warnings.warn(f"case {case.index}: run.dt = {dt:g} s is {dt / choice.dt:.1f} times the "
                      f"accuracy step {choice.dt:.3g} s of {run.integrator} (set by the "
                      f"{choice.reason} rule; docs/model.md §7)", stacklevel=3)
    return dt, choice


TRACK_OUTPUTS: dict[str, tuple[str, ...]] = {
    name: cls.OUTPUTS for name, cls in TRACK_MODELS.items() if cls.OUTPUTS}
"""The per-realisation outputs per track model (``TrackModel.OUTPUTS``; the store creates
their arrays up front, so each chunk's checksum covers a fixed set)."""
