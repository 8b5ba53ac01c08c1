"""Monte Carlo runs of a campaign (CONTRACT ``run``): chunks -> kernel -> statistics -> store.

Each case's realisations are split into chunks of ``ensemble.chunk``; a chunk draws its
profiles (:mod:`ensembles.sampling`), starts from static equilibrium and is advanced by the
Taichi kernel in segments (for progress; segments do not change results). Per-realisation
per-wheel summaries go to the store (:mod:`ensembles.store`) and into the JSON summary.

Statistics (per wheel, over the stable realisations):

* ``std.estimate``: pooled ``sqrt(Σ_r Σ_t (P - P_s)² / Σ_r n_r)`` over the recording window,
  i.e. the root of the mean of the per-realisation mean squares ``ms_r`` about the **static
  load** (all realisations have the same ``n_r``). Each ``ms_r`` is an unbiased estimate of
  ``sigma_P²`` (the dynamic force has zero mean), unlike a sample variance about the
  realisation's own mean, which is biased low by the wavelengths longer than the window.
* ``std.ci95``: a normal 95 % interval on the mean of the ``ms_r``,
  ``mean ± 1.96 s/sqrt(R)`` (``s`` their sample standard deviation), mapped through ``sqrt``
  (lower end clamped at 0); it accounts for the correlation within a realisation because the
  ``ms_r`` are independent.
* ``max``/``min``: distribution over realisations of each realisation's extreme ``P`` [N].
* ``loss_of_contact_fraction``: time with ``P <= 0`` over the recording time of all.

A realisation is **unstable** when its final state or its sums are not finite, its force
left ``[-100 P_s, 100 P_s]`` (no physical case comes near: a wheel flat gives ~4 P_s), or its
peak force stiffened the Hertz springs (``k_H ∝ P^(1/3)``) beyond the factor up to which the
step is inside the damped stability bound (:func:`ensembles.case_plan.hertz_limit`: with
``dt = "auto"``, half the bound, that is beyond 100 P_s; a user ``dt`` near the bound is
caught here even when loss of contact keeps the force from running away); it is counted in
``unstable``, stored with its flag and excluded from every statistic.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from taichi_rail import backend, fixed_mesh, kernels
from taichi_rail.initial_state import EnsembleState
from taichi_rail.integrators import get_integrator
from taichi_rail.records import COUNT, MAX, MIN, N_STATS, SUMSQ, Records, per_realisation

from .case_plan import TRACK_OUTPUTS, plan_case, realisation_inputs, track_outputs
from .sampling import ProfileSampler

Progress = Callable[[int, int, int], None]
"""``progress(case_index, done, total)`` with ``done``/``total`` in realisation-steps."""

RUNAWAY = 100.0
"""A realisation whose |P - P_s| exceeds RUNAWAY x P_s is flagged unstable."""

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
    """Per-realisation results of one case.

    Attributes
    ----------
    index: case index. sweep: swept values. static: P_s [N], (n_w,). dt: time step [s].
    speed: c [m/s]. steps: steps per realisation.
    summaries: ``records.per_realisation`` arrays, each (R, n_w).
    unstable: (R,) bool. history: (H, n_hist, n_w) [N]; history_time: (n_hist,) [s].
    predicted: per-wheel ``predicted`` mappings or ``None``. timing: seconds per phase.
    outputs: per-realisation scalars the track model records (CONTRACT ``outputs`` names,
        e.g. ``rail_displacement_max`` [m] on ``beam-fd``), each (R,); see
        :func:`track_outputs`.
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


def time_step(case) -> float:
    """The case's time step [s]: ``stable_dt`` for ``"auto"``, else the checked user value
    (:func:`ensembles.case_plan.plan_case`)."""
    return plan_case(case).dt


def _flag_unstable(state: EnsembleState, records: Records, static: np.ndarray,
                   hertz_limit: float) -> np.ndarray:
    """(R,) bool: non-finite state or sums, a force beyond RUNAWAY x P_s, or a peak force
    beyond ``P_s hertz_limit³``, where the stiffened Hertz springs put ``dt`` outside the
    stability bound (module doc)."""
    s = records.stats
    bad = ~np.all(np.isfinite(state.y), axis=1) | ~np.all(np.isfinite(state.v), axis=1)
    bad |= ~np.all(np.isfinite(s[..., SUMSQ]), axis=1)
    with np.errstate(invalid="ignore"):
        recorded = s[..., COUNT] > 0
        swing = np.maximum(np.abs(s[..., MAX] - static), np.abs(s[..., MIN] - static))
        runaway = recorded & ((swing > RUNAWAY * static)
                              | (s[..., SUMSQ] > (RUNAWAY * static) ** 2 * s[..., COUNT])
                              | (s[..., MAX] > hertz_limit ** 3 * static))
    return bad | np.any(runaway, axis=1)


def run_case(case, seed: int, *, size: int | None = None, progress: Progress | None = None,
             advance: Callable = kernels.advance,
             realisations: range | None = None) -> CaseResult:
    """Run all realisations of ``case`` (see the module docstring).

    Parameters
    ----------
    case: a campaign case (``index, sweep, system, psd, irregularity, run, ensemble,
        exceedance, record``). seed: the campaign seed. size: realisations (default
        ``case.ensemble.size``). progress: optional callback. advance: the integrator
        implementation (the Taichi kernel; the numpy reference in tests and benchmarks).
    realisations: only these realisation indices (a step-1 range within ``size``: one chunk
        of a resumable or distributed run); the result's arrays then cover just them (its
        ``history`` the kept histories among them) and ``predicted`` is ``None``.
    """
    timer = Timer()
    plan = plan_case(case)
    model = plan.model
    integ = get_integrator(case.run.integrator)
    dt, steps, record_from = plan.dt, plan.steps, plan.record_from
    c = case.system.speed
    size = case.ensemble.size if size is None else int(size)
    chunk = case.ensemble.chunk
    level = case.exceedance[0] if case.exceedance is not None else 0.0
    every, n_hist = case.record.every, steps // case.record.every
    histories = min(case.record.histories, size)
    sampler = ProfileSampler.for_case(case.psd, case.irregularity.terms, model.wheel_x,
                                      steps * c * dt)
    window = (min(case.run.distance, plan.record_to * c * dt) - case.run.warmup)
    if case.psd is not None and window < 2.0 * math.pi / case.psd.band[0]:
        warnings.warn(f"case {case.index}: the recording window {window:g} m is shorter than "
                      f"the longest wavelength {2.0 * math.pi / case.psd.band[0]:.0f} m of "
                      f"{case.psd.name!r}: each realisation's own sample variance is biased "
                      "low (the pooled mean square about the static load is not)",
                      stacklevel=2)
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
            profiles, support = realisation_inputs(plan, case, seed, range(start, stop),
                                                   profiles, size)
            state = initial_state(model, profiles, support)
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
        unstable[start - first:stop - first] = _flag_unstable(
            state, records, model.static_loads, plan.hertz_limit)
        if records.history.shape[0]:
            history[start - first:start - first + records.history.shape[0]] = records.history
    predicted = None
    if case.psd is not None and realisations is None and plan.lin is not None:
        with timer("prediction"):
            from analysis.frequency import predict

            pred = predict(case.system, case.psd, exceedance=case.exceedance)
            predicted = [w.to_json() for w in pred.wheels]
    return CaseResult(index=case.index, sweep=dict(case.sweep), static=model.static_loads.copy(),
                      dt=dt, speed=c, steps=steps,
                      summaries=per_realisation(stats), unstable=unstable, history=history,
                      history_time=(np.arange(n_hist) + 1) * every * dt,
                      predicted=predicted, timing=dict(timer.seconds),
                      outputs=track_outputs(plan, per_realisation(stats), track_stats))


def initial_state(model, profiles, support: np.ndarray | None = None) -> EnsembleState:
    """Static equilibrium of every realisation of a chunk (either kind of model) for its
    profile grid (irregularity and wheel flats under the wheels at t = 0) and ballast
    factors ``support`` (R, n_s) of a fixed-mesh track."""
    R, nw = profiles.values.shape[0], model.n_w
    X0 = np.broadcast_to(profiles.x0 + model.wheel_x, (R, nw)).copy()
    xi0 = profiles.at(X0) + profiles.flat_depth(0.0)
    if not hasattr(model, "mesh"):
        return EnsembleState.at_rest(model, xi0)
    y = np.ascontiguousarray(fixed_mesh.static_equilibrium(model, xi0, support))
    force = np.ascontiguousarray(model.contact_force(model.compression(y, xi0, 0.0)))
    sup = None if support is None else np.ascontiguousarray(support, dtype=np.float64)
    return EnsembleState(y=y, v=np.zeros_like(y), a_prev=np.zeros_like(y), force=force,
                         support=sup)


def _quantiles(x: np.ndarray, extreme: str) -> dict[str, float]:
    """mean, q05, q50, q95 and the ``extreme`` ("max" or "min") of ``x`` (R,), NaN if empty."""
    if x.size == 0:
        return {"mean": math.nan, "q05": math.nan, "q50": math.nan, "q95": math.nan,
                extreme: math.nan}
    q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
    ext = float(np.max(x) if extreme == "max" else np.min(x))
    return {"mean": float(np.mean(x)), "q05": float(q05), "q50": float(q50), "q95": float(q95),
            extreme: ext}


def pooled_std(rms: np.ndarray) -> tuple[float, tuple[float, float]]:
    """Pooled standard deviation [N] and its 95 % CI from per-realisation RMS values (R,)."""
    ms = rms**2
    R = ms.size
    if R == 0:
        return math.nan, (math.nan, math.nan)
    mean = float(np.mean(ms))
    half = 1.96 * float(np.std(ms, ddof=1)) / math.sqrt(R) if R > 1 else math.inf
    return math.sqrt(mean), (math.sqrt(max(mean - half, 0.0)), math.sqrt(mean + half))


def case_json(res: CaseResult) -> dict:
    """The CONTRACT ``cases[]`` entry of a case result."""
    ok = ~res.unstable
    s = res.summaries
    wheels = []
    for j, static in enumerate(res.static):
        est, ci = pooled_std(s["rms"][ok, j])
        count = s["count"][ok, j]
        loss = s["loss_of_contact_time"][ok, j]
        total_time = float(np.sum(count)) * res.dt
        entry = {"wheel": j, "static": float(static),
                 "std": {"estimate": est, "ci95": [ci[0], ci[1]]},
                 "max": _quantiles(s["max"][ok, j], "max"),
                 "min": _quantiles(s["min"][ok, j], "min"),
                 "loss_of_contact_fraction": float(np.sum(loss)) / total_time
                 if total_time > 0 else math.nan,
                 "upcrossings_per_m": float(np.sum(s["upcrossings"][ok, j]))
                 / (total_time * res.speed) if total_time > 0 else math.nan}
        if res.predicted is not None:
            entry["predicted"] = res.predicted[j]
        wheels.append(entry)
    peak = np.max(s["max"][ok], axis=1) if ok.any() else np.zeros(0)
    peak_stats = _quantiles(peak, "max")
    peak_stats["std"] = float(np.std(peak, ddof=1)) if peak.size > 1 else math.nan
    outputs = {"contact_force_peak": peak_stats}
    for name, values in (getattr(res, "outputs", None) or {}).items():
        x = np.asarray(values)[ok]
        outputs[name] = _quantiles(x, "max")
        outputs[name]["std"] = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
    return {"index": res.index, "sweep": res.sweep, "realisations": int(ok.sum()),
            "unstable": int(res.unstable.sum()), "wheels": wheels,
            "outputs": outputs, "dt": res.dt, "timing": res.timing}


class _Bars:
    """Progress per case on stderr (tqdm): realisations done of the case's total, their rate
    [realisations/s] and the ETA; a resumed case starts at its finished realisations."""

    def __init__(self) -> None:
        self.bars: dict[int, Any] = {}

    def start(self, pos: int, index: int, total: int, done: int) -> None:
        from tqdm import tqdm

        if pos not in self.bars:
            self.bars[pos] = tqdm(total=total, initial=done, desc=f"case {index}",
                                  unit="real", position=len(self.bars), leave=True,
                                  bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/"
                                             "{total_fmt} real. [{elapsed}<{remaining}, "
                                             "{rate_fmt}]")

    def set(self, pos: int, done: float) -> None:
        bar = self.bars.get(pos)
        if bar is not None:
            bar.update(done - bar.n)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()
        self.bars = {}


class _CampaignProgress:
    """Per-case progress of a campaign: drives :class:`_Bars` and/or a :data:`Progress`
    callback (``progress(case_index, done, total)`` in realisation-steps, counting the
    steps of chunks finished before a resume as done)."""

    def __init__(self, layouts: list, chunk: int, done: np.ndarray,
                 bars: _Bars | None, callback: Progress | None) -> None:
        from .store import chunk_ranges

        self.layouts, self.bars, self.callback = layouts, bars, callback
        self.finished = [sum(len(r) for r, d in zip(chunk_ranges(lay.size, chunk), row,
                                                    strict=False) if d)
                         for lay, row in zip(layouts, done, strict=True)]

    def partial(self, pos: int, steps_done: int) -> None:
        """``steps_done`` realisation-steps of the running chunk of case ``pos``."""
        lay = self.layouts[pos]
        done = self.finished[pos] * lay.steps + steps_done
        if self.bars is not None:  # a bar starts with its case's first work (rate, ETA)
            self.bars.start(pos, lay.index, lay.size, self.finished[pos])
            self.bars.set(pos, done / lay.steps)
        if self.callback is not None:
            self.callback(lay.index, done, lay.steps * lay.size)

    def chunk_done(self, pos: int, n: int) -> None:
        """A chunk of ``n`` realisations of case ``pos`` is in the store."""
        self.finished[pos] += n
        self.partial(pos, 0)


def case_layout(case, size: int | None = None, *, predict: bool = True):
    """The :class:`ensembles.store.CaseLayout` of ``case`` (``size`` overrides
    ``ensemble.size``; ``predict``: run the frequency-domain prediction for the store)."""
    from .store import CaseLayout

    plan = plan_case(case)
    model, dt, steps = plan.model, plan.dt, plan.steps
    c = case.system.speed
    size = case.ensemble.size if size is None else int(size)
    every = case.record.every
    predicted = None
    if predict and case.psd is not None and plan.lin is not None:
        from analysis.frequency import predict as frequency_predict

        pred = frequency_predict(case.system, case.psd, exceedance=case.exceedance)
        predicted = [w.to_json() for w in pred.wheels]
    return CaseLayout(index=case.index, sweep=dict(case.sweep), size=size, n_w=model.n_w,
                      static=model.static_loads.copy(), dt=dt, speed=c, steps=steps,
                      histories=min(case.record.histories, size),
                      history_time=(np.arange(steps // every) + 1) * every * dt,
                      integrator=case.run.integrator, predicted=predicted,
                      outputs=TRACK_OUTPUTS.get(plan.track_model, ()))


def result_from_store(path: str | Path, case_pos: int) -> CaseResult:
    """The :class:`CaseResult` of the case at position ``case_pos`` read back from a store
    (``timing``: seconds per phase summed over its finished chunks)."""
    from dataclasses import fields

    from .store import read_case

    d = read_case(path, case_pos)
    values = {"index": d["index"], "sweep": d["sweep"], "static": d["static"], "dt": d["dt"],
              "speed": d["speed"], "steps": d["steps"], "summaries": d["summaries"],
              "unstable": d["unstable"], "history": d["history"],
              "history_time": d["history_time"], "predicted": d["predicted"],
              "timing": d["timing"], "outputs": d["outputs"]}
    return CaseResult(**{f.name: values[f.name] for f in fields(CaseResult)
                         if f.name in values})


def run_campaign(campaign, *, out: str | Path | None = None, arch: str = "auto",
                 threads: int | None = None, size: int | None = None,
                 progress: bool | Progress | None = None, resume: bool = False,
                 scheduler: str | None = None) -> dict:
    """Run every case of ``campaign`` chunk by chunk into a resumable store; return the
    CONTRACT JSON computed from the store.

    Parameters
    ----------
    campaign: a parsed campaign (``name``, ``seed``, ``text``, ``cases``).
    out: store path (default ``NAME.zarr`` in the working directory).
    arch, threads: Taichi backend (:func:`taichi_rail.backend.init`), here or on each Dask
        worker.
    size: realisations per case, overriding ``ensemble.size``.
    progress: ``True`` for a progress bar per case on stderr (realisations, rate, ETA), or a
        callback ``progress(case_index, done, total)`` in realisation-steps; ``None``/
        ``False``: none.
    resume: continue an existing store of the same campaign (finished chunks are skipped);
        without it an existing store is refused.
    scheduler: address of a running ``dask.distributed`` scheduler: chunks run as tasks on
        its workers (:mod:`ensembles.cluster`); ``None``: in this process.

    The store chunk (:func:`ensembles.store.store_chunk`) is the unit of work and of atomic
    writes (:mod:`ensembles.store`); chunking, threads, the scheduler and resuming do not
    change a stored number.

    Raises
    ------
    ModelError
        Before anything runs, if a case cannot be integrated (track model, ``run.dt`` above
        the stability bound); :class:`ensembles.store.StoreError` if the store exists and
        ``resume`` is false, or was created by another campaign (or size).

    Returns
    -------
    ``{"campaign", "store", "cases": [...]}`` as in CONTRACT.md (plus per case ``dt`` [s]
    and ``timing`` [s] per phase, and per wheel ``upcrossings_per_m``), from the store, so a
    resumed run returns what an uninterrupted one does (up to ``timing``). Statistics that
    do not exist (no stable realisation) are NaN.
    """
    from . import store

    for case in campaign.cases:  # refuse a bad case before running any
        plan_case(case)
    path = Path(out) if out is not None else Path(store.default_store_name(campaign.name))
    chunk = store.store_chunk(campaign)
    layouts = [case_layout(case, size, predict=False) for case in campaign.cases]
    if not resume:
        store.check_absent(path)
    if not path.exists():
        layouts = [case_layout(case, size) for case in campaign.cases]
    if scheduler is None:
        settings = backend.init(arch, threads)
        prov = {"arch": f"{arch} ({settings.resolved})", "threads": threads,
                "scheduler": "local"}
    else:
        from .cluster import connect

        connect(scheduler).close()  # an unreachable scheduler is refused before the store
        prov = {"arch": arch, "threads": threads, "scheduler": scheduler}
    done = store.prepare(path, campaign, layouts, chunk, resume=resume, provenance=prov)
    todo = [(pos, k, rng) for pos, lay in enumerate(layouts)
            for k, rng in enumerate(store.chunk_ranges(lay.size, chunk)) if not done[pos, k]]
    bars = _Bars() if progress is True else None
    tracker = _CampaignProgress(layouts, chunk, done, bars,
                                progress if callable(progress) else None)

    def finished(pos: int, k: int, res: CaseResult) -> None:
        store.write_chunk(path, pos, k, chunk, res)
        tracker.chunk_done(pos, res.unstable.size)

    try:
        if scheduler is None:
            seen: set[str] = set()
            for pos, k, rng in todo:
                case = campaign.cases[pos]
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    res = run_case(case, campaign.seed, size=layouts[pos].size,
                                   realisations=rng,
                                   progress=lambda _c, d, _t, pos=pos: tracker.partial(pos, d))
                for w in caught:  # a case's warnings once, not once per chunk
                    if str(w.message) not in seen:
                        seen.add(str(w.message))
                        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                finished(pos, k, res)
        else:
            from .cluster import run_chunks

            run_chunks(scheduler, campaign, [(pos, rng, layouts[pos].size)
                                             for pos, _, rng in todo],
                       arch=arch, threads=threads,
                       on_result=lambda pos, rng, res: finished(pos, rng.start // chunk, res))
    finally:
        if bars is not None:
            bars.close()
    return {"campaign": campaign.name, "store": str(path),
            "cases": [case_json(result_from_store(path, pos))
                      for pos in range(len(campaign.cases))]}


def format_result(result: dict) -> str:
    """A plain-text table of a :func:`run_campaign` result: per case and wheel the pooled
    sigma_P [N] with its 95 % CI, the prediction and the z-score, max/min medians [N]."""
    lines = [f"campaign {result['campaign']} -> {result['store']}",
             f"{'case':>4} {'sweep':<28} {'wheel':>5} {'static [N]':>11} {'sigma_P [N]':>12} "
             f"{'95 % CI':>21} {'predicted':>10} {'z':>6} {'max q50':>10} {'min q50':>10} "
             f"{'R':>6} {'unst.':>5}"]
    for case in result["cases"]:
        sweep = ", ".join(f"{k}={v}" for k, v in case["sweep"].items()) or "-"
        for w in case["wheels"]:
            est, (lo, hi) = w["std"]["estimate"], w["std"]["ci95"]
            pred = w.get("predicted", {}).get("std")
            half = (hi - lo) / (2 * 1.96)
            z = (est - pred) / half if pred is not None and half > 0 else math.nan
            pred_s = f"{pred:10.1f}" if pred is not None else f"{'-':>10}"
            lines.append(f"{case['index']:>4} {sweep:<28.28} {w['wheel']:>5} "
                         f"{w['static']:>11.1f} {est:>12.1f} [{lo:>9.1f}, {hi:>9.1f}] "
                         f"{pred_s} {z:>6.2f} {w['max']['q50']:>10.1f} "
                         f"{w['min']['q50']:>10.1f} {case['realisations']:>6} "
                         f"{case['unstable']:>5}")
    return "\n".join(lines)
