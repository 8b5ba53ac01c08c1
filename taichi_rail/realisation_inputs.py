"""A chunk's per-realisation inputs besides its profiles, and the state it starts from.

Each realisation draws its defects and its supports from streams of its own, keyed by the
campaign seed, the case and the realisation index, so they do not depend on the chunk, the
chunk size or the scheduler, and adding a defect never changes a profile:

* ``default_rng([seed, case, realisation, DEFECT_STREAM])``: the wheel flats' phases
  (``"uniform"`` in the bay or over a revolution, or ``"grid"``: realisation ``r`` of
  ``size`` at ``r / size`` of it), the ``"uniform"`` / ``"grid"`` dipped-joint apex, the
  hung sleepers (:meth:`~taichi_rail.defects.HungSleepers.draw`);
* ``default_rng([seed, case, realisation, SUPPORT_STREAM])``: the ``fe-discrete`` random
  supports (:class:`~taichi_rail.support_field.SupportVariability`), with the start offset
  of a ``"uniform"`` ``start_offset`` in the support array's last column.

The origins the draws are measured from (``flat_origin``, ``joint_origin``,
``joint_stretch``, ``x_lead0``) are the case plan's (:class:`DrawPlan`; the rules are the
tracks', ``TrackModel.defect_sites``, and are written down in
:mod:`ensembles.case_plan`). A dipped joint is added to the profile on a grid of at most
:data:`JOINT_GRID`. :func:`initial_state` is the static equilibrium of every realisation
under its profile and flats at ``t = 0``.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from .co_moving_model import EnsembleState, ProfileGrid, catmull_rom
from .defects import FLAT_COLUMNS, DippedJoint, flat_row, grid_phase, sample_phase
from .errors import ModelError

DEFECT_STREAM = 7919
"""Fourth entry of the defect generator's seed sequence ``[seed, case, realisation, 7919]``."""

SUPPORT_STREAM = 104729
"""Fourth entry of the random supports' seed sequence ``[seed, case, realisation, 104729]``
(``fe-discrete`` support variability, :class:`taichi_rail.support_field.SupportVariability`):
a stream of its own, so switching random supports on never changes a profile or a defect."""

JOINT_GRID = 0.02
"""Largest profile grid step [m] when a dipped joint is added (15 points per 0.3 m ramp)."""


class DrawPlan(Protocol):
    """What the draws read of a case's plan (:class:`ensembles.case_plan.CasePlan`).

    Attributes
    ----------
    model: the time-domain model (``n_w``, ``wheel_x`` [m], ``supports``: the fixed mesh's
        support layout or ``None``). defects: the case's defects (``flats``, ``joints``,
        ``hung``; false when there are none). x_lead0: the leading wheel's mesh coordinate
        at t = 0 [m]. flat_origin, joint_origin: the track positions [m] the flat phases and
        the joint apexes are measured from. joint_stretch: where a random joint apex lies on
        a track without sleepers [m], or ``None``.
    """

    model: Any
    defects: Any
    x_lead0: float | None
    flat_origin: float | None
    joint_origin: float | None
    joint_stretch: tuple[float, float] | None


def draw(plan: DrawPlan, track: Any, seed: int, case_index: int, realisations: range,
         profiles: ProfileGrid, size: int, warmup: float, distance: float
         ) -> tuple[ProfileGrid, np.ndarray | None]:
    """The chunk's profile grid with the defects added (wheel flats, dipped joints) and its
    support array (R, width) (``None`` without hung sleepers or random supports).

    Parameters
    ----------
    plan: the case's plan (:class:`DrawPlan`). track: its track model. seed, case_index:
        the campaign seed and the case. realisations: the chunk's realisation indices.
    profiles: the chunk's profile grid. size: the case's number of realisations (for
        ``"grid"`` phases). warmup, distance: ``run.warmup`` and ``run.distance`` [m].
    """
    d = plan.defects
    model = plan.model
    layout = model.supports
    if not d and layout is None:
        return profiles, None
    R = len(realisations)
    rngs = [np.random.default_rng([int(seed), int(case_index), int(r), DEFECT_STREAM])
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
        starts = _start_offsets(track, layout, seed, case_index, realisations)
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
        lo, hi = track.recorded_stretch(model.wheel_x, plan.x_lead0, warmup, distance)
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
        support = _random_supports(track, layout, seed, case_index, realisations, support)
    grid = ProfileGrid(np.ascontiguousarray(values), dx, x0, flat_phase, flat_shape)
    return grid, support


def initial_state(model: Any, profiles: ProfileGrid,
                  support: np.ndarray | None = None) -> EnsembleState:
    """Static equilibrium of every realisation of a chunk (either kind of model,
    :meth:`~taichi_rail.time_domain_model.TimeDomainModel.initial_state`) for its profile
    grid (irregularity and wheel flats under the wheels at t = 0) and ballast factors
    ``support`` (R, n_s) of a fixed-mesh track."""
    R, nw = profiles.values.shape[0], model.n_w
    X0 = np.broadcast_to(profiles.x0 + model.wheel_x, (R, nw)).copy()
    xi0 = profiles.at(X0) + profiles.flat_depth(0.0)
    return model.initial_state(xi0, support)


def _phase(mode: float | str, r: int, size: int, bay: float, rng: np.random.Generator) -> float:
    """A phase [m] in ``[0, bay)``: drawn (``"uniform"``), realisation ``r`` of ``size`` on
    a grid (``"grid"``) or the given number."""
    if mode == "uniform":
        return float(sample_phase(rng, bay))
    if mode == "grid":
        return grid_phase(bay, r, size)
    return float(mode)


def _joint_position(plan: DrawPlan, track: Any, spec: Any, r: int, size: int,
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


def _start_offsets(track: Any, layout: Any, seed: int, case_index: int, realisations: range
                   ) -> np.ndarray:
    """Each realisation's start offset (R,) [m] drawn per realisation (the support array's
    last column, :func:`_random_supports`), zeros without."""
    if layout is None or not layout.offsets:
        return np.zeros(len(realisations))
    return _random_supports(track, layout, seed, case_index, realisations, None)[:, -1]


def _random_supports(track: Any, layout: Any, seed: int, case_index: int,
                     realisations: range, hung: np.ndarray | None) -> np.ndarray:
    """The support array (R, layout.width) of a chunk (``layout``: the
    :class:`~taichi_rail.fixed_mesh_model.SupportLayout`): per realisation the ballast and
    pad factors of :meth:`~taichi_rail.support_field.SupportVariability.draw` from its own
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
