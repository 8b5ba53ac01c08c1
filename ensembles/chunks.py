"""One chunk of realisations of a case: profiles, static start, kernel segments, flags.

This is the unit of work of a campaign run, the same in this process
(:func:`ensembles.runner.run_campaign`) and on a Dask worker
(:func:`ensembles.cluster.run_chunk_task`). A chunk draws its profiles
(:mod:`ensembles.sampling`) and its defect inputs (:func:`taichi_rail.realisation_inputs.
draw`), starts from static equilibrium (:func:`taichi_rail.realisation_inputs.
initial_state`) and is advanced
by the Taichi kernel in segments (for progress; segments do not change results). Its
per-realisation, per-wheel summaries form a :class:`CaseResult`; the statistics over
realisations are :mod:`ensembles.case_stats`.

A realisation is **unstable** when its final state or its sums are not finite, its force
left ``[-100 P_s, 100 P_s]`` (no physical case comes near: a wheel flat gives ~4 P_s), or its
peak force stiffened the Hertz springs (``k_H ∝ P^(1/3)``) beyond the factor up to which the
step is inside the damped stability bound (:func:`ensembles.case_plan.hertz_limit`: with
``dt = "auto"``, half the bound, that is beyond 100 P_s; a user ``dt`` near the bound is
caught here even when loss of contact keeps the force from running away); it is counted in
``unstable`` (:func:`taichi_rail.records.unstable_realisations`), stored with its flag and
excluded from every statistic.

The case's :class:`~ensembles.case_plan.CasePlan` (model, time step, recording window,
stability bound) depends on the case only: a caller running several chunks of a case plans
it once and passes it as ``plan`` (:func:`run_case`); without it the chunk plans its case.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from taichi_rail import kernels, realisation_inputs
from taichi_rail.integrators import get_integrator
from taichi_rail.records import N_STATS, Records, per_realisation, unstable_realisations
from taichi_rail.track_outputs import track_outputs

from .case import Case
from .case_plan import CasePlan, plan_case
from .prediction import predict_case
from .progress import Progress
from .sampling import sampler_for_case
from .sleeper_passing import smooth_twin_rms, wants_smooth_twin

SEGMENTS = 20
"""Kernel calls per chunk (at least 1000 steps each): the progress granularity."""


class Timer:
    """Accumulates wall time [s] per named phase (``with timer("sampling"): ...``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._name = ""
        self._t0 = 0.0

    def __call__(self, name: str) -> Timer:
        self._name = name
        return self

    def __enter__(self) -> Timer:
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.seconds[self._name] = self.seconds.get(self._name, 0.0) + (
            time.perf_counter() - self._t0)

    def share(self, name: str) -> float:
        """Fraction of the total recorded time spent in ``name``."""
        total = sum(self.seconds.values())
        return self.seconds.get(name, 0.0) / total if total > 0 else 0.0


@dataclass
class CaseResult:
    """Per-realisation results of one case (or of one chunk of it).

    Attributes
    ----------
    index: case index. sweep: swept values. static: P_s [N], (n_w,). dt: time step [s].
    speed: c [m/s]. steps: steps per realisation.
    summaries: ``records.per_realisation`` arrays, each (R, n_w).
    unstable: (R,) bool. history: (H, n_hist, n_w) [N]; history_time: (n_hist,) [s].
    predicted: per-wheel ``predicted`` mappings or ``None``. timing: seconds per phase.
    outputs: per-realisation scalars the track model records (the campaign ``outputs``
        names, e.g. ``rail_displacement_max`` [m] on ``beam-fd``), each (R,); see
        :func:`taichi_rail.track_outputs.track_outputs`.
    smooth_rms: RMS of ``P - P_s`` [N] per wheel of the case's smooth twin (the time
        domain's sleeper passing, :mod:`ensembles.sleeper_passing`) or ``None``.
    """

    index: int
    sweep: dict[str, Any]
    static: np.ndarray
    dt: float
    speed: float
    steps: int
    summaries: dict[str, np.ndarray]
    unstable: np.ndarray
    history: np.ndarray
    history_time: np.ndarray
    predicted: list[dict] | None
    timing: dict[str, float] = field(default_factory=dict)
    outputs: dict[str, np.ndarray] = field(default_factory=dict)
    smooth_rms: list[float] | None = None


def time_step(case: Case) -> float:
    """The case's time step [s]: ``stable_dt`` for ``"auto"``, else the checked user value
    (:func:`ensembles.case_plan.plan_case`)."""
    return plan_case(case).dt


def run_case(case: Case, seed: int, *, size: int | None = None, progress: Progress | None = None,
             advance: Callable = kernels.advance, realisations: range | None = None,
             plan: CasePlan | None = None) -> CaseResult:
    """Run the realisations of ``case`` in chunks of ``case.ensemble.chunk`` (module doc).

    Parameters
    ----------
    case: a campaign case (``index, sweep, system, psd, irregularity, run, ensemble,
        exceedance, record``). seed: the campaign seed. size: realisations (default
        ``case.ensemble.size``). progress: optional callback ``progress(case_index, done,
        total)`` in realisation-steps. advance: the integrator implementation (the Taichi
        kernel; the numpy reference in tests and benchmarks).
    realisations: only these realisation indices (a step-1 range within ``size``: one chunk
        of a resumable or distributed run); the result's arrays then cover just them (its
        ``history`` the kept histories among them) and ``predicted`` is ``None``.
    plan: the case's :func:`ensembles.case_plan.plan_case` (``None``: planned here); a
        caller running several chunks of one case passes the same plan to each.
    """
    timer = Timer()
    plan = plan_case(case) if plan is None else plan
    model = plan.model
    integ = get_integrator(case.run.integrator)
    dt, steps, record_from = plan.dt, plan.steps, plan.record_from
    c = case.system.speed
    size = case.ensemble.size if size is None else int(size)
    chunk = case.ensemble.chunk
    level = case.exceedance[0] if case.exceedance is not None else 0.0
    every, n_hist = case.record.every, steps // case.record.every
    histories = min(case.record.histories, size)
    sampler = sampler_for_case(case, model.wheel_x, steps * c * dt)
    window = (min(case.run.distance, plan.record_to * c * dt) - case.run.warmup)
    if (case.psd is not None and case.measured is None
            and window < 2.0 * math.pi / case.psd.band[0]):
        warnings.warn(f"case {case.index}: the recording window {window:g} m is shorter than "
                      f"the longest wavelength {2.0 * math.pi / case.psd.band[0]:.0f} m of "
                      f"{case.psd.name!r}: each realisation's own sample variance is biased "
                      "low (the pooled mean square about the static load is not)",
                      stacklevel=2)
    # what the case says besides its realisations, before they run: the prediction and the
    # smooth twin (planning first, then the per-realisation work below, which is the
    # solver's: taichi_rail.realisation_inputs, the kernel, taichi_rail.records)
    predicted = None
    if realisations is None:
        with timer("prediction"):
            pred = predict_case(case)
            predicted = None if pred is None else [w.to_json() for w in pred.wheels]
    smooth_rms = None
    if wants_smooth_twin(case, predicted):
        with timer("prediction"):
            smooth_rms = smooth_twin_rms(case, plan, seed, run_case)
    static = model.static_loads.copy()
    history_time = (np.arange(n_hist) + 1) * every * dt
    nw = model.n_w
    first, last = (0, size) if realisations is None else (realisations.start, realisations.stop)
    stats = np.zeros((last - first, nw, N_STATS))
    track_stats = np.zeros((last - first, plan.n_track_stats))
    unstable = np.zeros(last - first, dtype=bool)
    history = np.full((max(0, min(histories, last) - first), n_hist, nw), np.nan)
    seg = max(1000, math.ceil(steps / SEGMENTS))
    done = 0
    for start in range(first, last, chunk):
        stop = min(last, start + chunk)
        with timer("sampling"):
            profiles = sampler.sample(seed, case.index, range(start, stop))
            profiles, support = realisation_inputs.draw(
                plan, case.system.track, seed, case.index, range(start, stop), profiles,
                size, case.run.warmup, case.run.distance)
            state = realisation_inputs.initial_state(model, profiles, support)
        records = Records.empty(stop - start, nw, histories=max(0, histories - start),
                                n_hist=n_hist, every=every, level=level,
                                record_from=record_from, n_track=plan.n_track_stats,
                                record_to=plan.record_to)
        with timer("integration"):
            while state.step < steps:
                n = min(seg, steps - state.step)
                advance(model, integ, state, records, profiles, steps=n, dt=dt)
                done += n * (stop - start)
                if progress is not None:
                    progress(case.index, done, steps * (last - first))
        stats[start - first:stop - first] = records.stats
        track_stats[start - first:stop - first] = records.track
        unstable[start - first:stop - first] = unstable_realisations(
            state.y, state.v, records.stats, static, plan.hertz_limit)
        if records.history.shape[0]:
            history[start - first:start - first + records.history.shape[0]] = records.history
    summaries = per_realisation(stats)
    return CaseResult(index=case.index, sweep=dict(case.sweep), static=static,
                      dt=dt, speed=c, steps=steps,
                      summaries=summaries, unstable=unstable, history=history,
                      history_time=history_time, predicted=predicted,
                      timing=dict(timer.seconds),
                      outputs=track_outputs(plan.outputs, plan.static_max, summaries,
                                            track_stats),
                      smooth_rms=smooth_rms)
