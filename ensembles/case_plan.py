"""From a campaign case to what the integrators run: the model, the time step, the recording
window, the per-realisation defect inputs and the track outputs.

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
  DEFECT_STREAM])`` (a stream of their own, so adding a defect never changes a profile). On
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
  ``default_rng([seed, case, realisation, SUPPORT_STREAM])``; a fixed ``start_offset`` moves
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
from taichi_rail.co_moving_model import ProfileGrid, build_model, catmull_rom
from taichi_rail.defects import (
    FLAT_COLUMNS,
    DippedJoint,
    flat_row,
    grid_phase,
    sample_phase,
)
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

from .case import Case, Defects, JointSpec
from .step_rule import DT_MAX, StepChoice, accuracy_dt, defect_dt

DEFECT_STREAM = 7919
"""Fourth entry of the defect generator's seed sequence ``[seed, case, realisation, 7919]``."""

SUPPORT_STREAM = 104729
"""Fourth entry of the random supports' seed sequence ``[seed, case, realisation, 104729]``
(``fe-discrete`` support variability, :class:`taichi_rail.support_field.SupportVariability`):
a stream of its own, so switching random supports on never changes a profile or a defect."""

JOINT_GRID = 0.02
"""Largest profile grid step [m] when a dipped joint is added (15 points per 0.3 m ramp)."""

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


def _phase(mode: float | str, r: int, size: int, bay: float, rng: np.random.Generator) -> float:
    if mode == "uniform":
        return float(sample_phase(rng, bay))
    if mode == "grid":
        return grid_phase(bay, r, size)
    return float(mode)


def _joint_position(plan: CasePlan, track, spec: JointSpec, r: int, size: int,
                    rng: np.random.Generator) -> float:
    """A dipped joint's apex [m] in realisation ``r``: the given number, or ``"uniform"`` /
    ``"grid"`` in the bay after ``plan.joint_origin`` (tracks with sleepers) or in
    ``plan.joint_stretch`` shrunk by the half length at each end (tracks without)."""
    if isinstance(spec.position, float):
        return spec.position
    if plan.joint_stretch is None:
        return plan.joint_origin + _phase(spec.position, r, size, track.bay, rng)
    lo = plan.joint_stretch[0] + spec.half_length
    hi = plan.joint_stretch[1] - spec.half_length
    if spec.position == "uniform":
        return float(rng.uniform(lo, hi))
    return lo + (hi - lo) * r / size


def realisation_inputs(plan: CasePlan, case: Case, seed: int, realisations: range,
                       profiles: ProfileGrid, size: int
                       ) -> tuple[ProfileGrid, np.ndarray | None]:
    """The chunk's profile grid with the defects added (wheel flats, dipped joints) and its
    ballast factors (R, n_s) (``None`` without hung sleepers); ``size`` is the case's number
    of realisations (for ``"grid"`` phases)."""
    d = plan.defects
    layout = plan.model.supports
    if not d and layout is None:
        return profiles, None
    track = case.system.track
    model = plan.model
    R = len(realisations)
    rngs = [np.random.default_rng([int(seed), int(case.index), int(r), DEFECT_STREAM])
            for r in realisations]
    flat_phase = flat_shape = None
    if d.flats:
        flat_phase = np.zeros((R, model.n_w))
        flat_shape = np.zeros((model.n_w, FLAT_COLUMNS))
        for spec in d.flats:
            f = spec.flat
            if f.wheel >= model.n_w:
                raise ModelError("defect.wheel", f.wheel, f"a wheel index < {model.n_w}")
            flat_shape[f.wheel] = flat_row(f)
            x_wheel0 = plan.x_lead0 + model.wheel_x[f.wheel]
            period, _ = track.flat_phase_range(f)
            for i, r in enumerate(realisations):
                off = _phase(spec.phase, r, size, period, rngs[i])
                flat_phase[i, f.wheel] = plan.flat_origin + off - x_wheel0
    values, dx, x0 = profiles.values, profiles.dx, profiles.x0
    if d.joints:
        dxf = min(dx, JOINT_GRID)
        span = float(-np.min(model.wheel_x))
        x0f = 2.0 * dxf + span
        travel = (profiles.values.shape[1] - 1) * dx - x0
        nf = int(math.floor((x0f + travel) / dxf)) + 1
        Xf = np.arange(nf) * dxf  # new profile coordinates
        old = Xf - x0f + x0
        values = catmull_rom(values, np.broadcast_to(old / dx, (R, nf)))
        mesh_x = Xf - x0f + plan.x_lead0
        starts = _start_offsets(track, layout, seed, case.index, realisations)
        for spec in d.joints:
            for i, r in enumerate(realisations):
                pos = _joint_position(plan, track, spec, r, size, rngs[i])
                # the joint stays on the track: a realisation that starts further along
                # meets it that much sooner in its profile grid
                values[i] += DippedJoint(pos, spec.slope, spec.half_length).xi(
                    mesh_x + starts[i])
        dx, x0 = dxf, x0f
    support = None
    if d.hung:  # fe-discrete only
        n_seq = track.n_sleepers if layout is None else layout.sequence
        bay = track.bay
        lo, hi = track.recorded_stretch(model.wheel_x, plan.x_lead0, case.run.warmup,
                                        case.run.distance)
        sx = bay * (0.5 + np.arange(n_seq))
        inside = np.flatnonzero((sx >= lo) & (sx <= hi))
        support = np.ones((R, n_seq))
        for h in d.hung:
            for i in range(R):
                drawn = h.draw(rngs[i], n_seq, int(inside[0]), int(inside[-1]))
                bad = [s for s in drawn.sleepers if s >= n_seq]
                if bad:
                    raise ModelError("defect.sleepers", list(drawn.sleepers),
                                     f"sleeper indices < {n_seq} (the sleepers the run meets)")
                support[i, list(drawn.sleepers)] = 0.0
    if layout is not None:
        support = _random_supports(track, layout, seed, case.index, realisations, support)
    grid = ProfileGrid(np.ascontiguousarray(values), dx, x0, flat_phase, flat_shape)
    return grid, support


def _start_offsets(track, layout, seed: int, case_index: int, realisations: range
                   ) -> np.ndarray:
    """Each realisation's start offset (R,) [m] drawn per realisation (the support array's
    last column, :func:`_random_supports`), zeros without."""
    if layout is None or not layout.offsets:
        return np.zeros(len(realisations))
    return _random_supports(track, layout, seed, case_index, realisations, None)[:, -1]


def _random_supports(track, layout: fixed_mesh_model.SupportLayout, seed: int, case_index: int,
                     realisations: range, hung: np.ndarray | None) -> np.ndarray:
    """The support array (R, layout.width) of a chunk: per realisation the ballast and pad
    factors of :meth:`~taichi_rail.support_field.SupportVariability.draw` from its own
    stream ``[seed, case, realisation, SUPPORT_STREAM]``, the hung-sleeper defects'
    factors ``hung`` (R, sequence) (or ``None``) multiplied into the ballast, and with
    ``layout.offsets`` the start offset [m] in the last column."""
    var = track.support_variability
    q = layout.sequence
    out = np.ones((len(realisations), layout.width))
    for i, r in enumerate(realisations):
        rng = np.random.default_rng([int(seed), int(case_index), int(r), SUPPORT_STREAM])
        ballast, pad, offset = var.draw(rng, q, track.bay)
        out[i, :q] = ballast if hung is None else ballast * hung[i]
        if layout.pads:
            out[i, q:2 * q] = pad
        if layout.offsets:
            out[i, -1] = offset
    return out


TRACK_OUTPUTS: dict[str, tuple[str, ...]] = {
    name: cls.OUTPUTS for name, cls in TRACK_MODELS.items() if cls.OUTPUTS}
"""The per-realisation outputs per track model (``TrackModel.OUTPUTS``; the store creates
their arrays up front, so each chunk's checksum covers a fixed set)."""


def _rail_max(plan, summaries, track_stats):
    rail = summaries.get("rail_max")
    if rail is None:
        return None
    return np.max(rail, axis=1) if rail.size else np.zeros(rail.shape[0])


def _probe(k: int, reference: int | None = None):
    def value(plan, summaries, track_stats):
        v = track_stats[:, fixed_mesh_model.N_TRACK_STATS_BASE + k]
        return v if reference is None else v / plan.static_max[reference]
    return value


def _column(k: int):
    return lambda plan, summaries, track_stats: track_stats[:, k]


OUTPUT_VALUES = {
    "rail_displacement_max": _rail_max,
    "pad_force_max": _column(fixed_mesh_model.PAD_MAX),
    "ballast_force_max": _column(fixed_mesh_model.BALLAST_MAX),
    "rail_moment_max": _column(fixed_mesh_model.RAIL_MOMENT_MAX),
    "bridge_deflection_max": _probe(0),
    "bridge_moment_max": _probe(1),
    "impact_factor": _probe(0, 0),
    "impact_factor_moment": _probe(1, 1),
}
"""How each output name is computed from the per-realisation summaries (R, n_w) and the
track statistics (R, n_track_stats): the largest rail displacement under any wheel, a
support or rail-moment column, a probe's maximum (the bridge's mid-span deflection and
moment, probes 0 and 1), or a probe over the static maximum of the same loads."""


def track_outputs(plan: CasePlan, summaries: dict[str, np.ndarray],
                  track_stats: np.ndarray) -> dict[str, np.ndarray]:
    """The per-realisation outputs (R,) the track declares (``plan.outputs``)."""
    out: dict[str, np.ndarray] = {}
    for name in plan.outputs:
        value = OUTPUT_VALUES[name](plan, summaries, track_stats)
        if value is not None:
            out[name] = value
    return out
