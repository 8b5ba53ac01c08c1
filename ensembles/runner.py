"""Monte Carlo runs of a campaign: plans -> store -> chunks (here or on Dask) -> statistics.

:func:`run_campaign` orchestrates; each stage is a module of its own:

* the case plans (:func:`ensembles.case_plan.plan_case`: model, time step, recording window,
  stability bound), computed **once per case** at the start (where a case that cannot be
  integrated is refused before anything runs) and reused by the store layout
  (:func:`case_layout`) and by every chunk of the case run in this process;
* the store (:mod:`ensembles.store`): created, or reopened with ``resume``; its chunk is the
  unit of work and of atomic writes;
* the chunks (:mod:`ensembles.chunks`: profiles, static start, kernel segments, flags), run
  in this process or as tasks on a ``dask.distributed`` cluster (:mod:`ensembles.cluster`,
  which plans each case once per worker process); this process writes every result into
  the store;
* progress bars and callbacks (:mod:`ensembles.progress`);
* the statistics (:mod:`ensembles.case_stats`), computed from the store, so a resumed run
  returns what an uninterrupted one does.

The names the callers import from here: :func:`run_campaign`, :func:`case_layout` and,
from the stages, ``run_case``, ``CaseResult``, ``time_step`` (:mod:`ensembles.chunks`),
``case_json``, ``format_result``, ``result_from_store`` (:mod:`ensembles.case_stats`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from taichi_rail import backend

from . import cluster
from .budget import check_budget, check_model_size
from .case import Case
from .case_plan import TRACK_OUTPUTS, CasePlan, plan_case
from .case_stats import case_json, format_result, result_from_store
from .chunks import CaseResult, run_case, time_step
from .prediction import predict_case
from .progress import Bars, CampaignProgress, Progress
from .sleeper_passing import smooth_twin_rms, wants_smooth_twin

__all__ = ["CaseResult", "Progress", "case_json", "case_layout", "format_result", "plan_case",
           "result_from_store", "run_campaign", "run_case", "time_step"]


def case_layout(case: Case, size: int | None = None, *, predict: bool = True,
                plan: CasePlan | None = None, seed: int = 0):
    """The :class:`ensembles.store.CaseLayout` of ``case`` (``size`` overrides
    ``ensemble.size``; ``predict``: run the frequency-domain prediction for the store, and
    where it has a sleeper-passing part the case's smooth twin (:mod:`ensembles.
    sleeper_passing`, with the campaign ``seed``); ``plan``: the case's
    :func:`~ensembles.case_plan.plan_case`, planned here if ``None``)."""
    from .store import CaseLayout

    plan = plan_case(case) if plan is None else plan
    model, dt, steps = plan.model, plan.dt, plan.steps
    c = case.system.speed
    size = case.ensemble.size if size is None else int(size)
    every = case.record.every
    predicted = None
    if predict:
        pred = predict_case(case)
        predicted = None if pred is None else [w.to_json() for w in pred.wheels]
    smooth_rms = smooth_twin_rms(case, plan, seed, run_case) if predict and wants_smooth_twin(
        case, predicted) else None
    return CaseLayout(index=case.index, sweep=dict(case.sweep), size=size, n_w=model.n_w,
                      static=model.static_loads.copy(), dt=dt, speed=c, steps=steps,
                      histories=min(case.record.histories, size),
                      history_time=(np.arange(steps // every) + 1) * every * dt,
                      integrator=case.run.integrator, predicted=predicted,
                      outputs=TRACK_OUTPUTS.get(plan.track_model, ()), smooth_rms=smooth_rms)


def run_campaign(campaign, *, out: str | Path | None = None, arch: str = "auto",
                 threads: int | None = None, size: int | None = None,
                 progress: bool | Progress | None = None, resume: bool = False,
                 scheduler: str | None = None, allow_large: bool = False) -> dict:
    """Run every case of ``campaign`` chunk by chunk into a resumable store; return the
    JSON result computed from the store.

    Parameters
    ----------
    campaign: a parsed campaign (``name``, ``seed``, ``text``, ``cases``).
    out: store path (default ``NAME.zarr`` in the working directory).
    arch, threads: Taichi backend (:func:`taichi_rail.backend.init`, with the campaign's
        ``run.precision``), here or on each Dask worker.
    size: realisations per case, overriding ``ensemble.size``.
    progress: ``True`` for a progress bar per case on stderr (realisations, rate, ETA), or a
        callback ``progress(case_index, done, total)`` in realisation-steps; ``None``/
        ``False``: none.
    resume: continue an existing store of the same campaign (finished chunks are skipped);
        without it an existing store is refused.
    scheduler: address of a running ``dask.distributed`` scheduler: chunks run as tasks on
        its workers (:mod:`ensembles.cluster`); ``None``: in this process.
    allow_large: run beyond the resource budget (:mod:`ensembles.budget`).

    The store chunk (:func:`ensembles.store.store_chunk`) is the unit of work and of atomic
    writes (:mod:`ensembles.store`); chunking, threads, the scheduler and resuming do not
    change a stored number. Each case is planned once (module doc).

    Raises
    ------
    ModelError
        Before anything runs, if a case cannot be integrated (track model, ``run.dt`` above
        the stability bound) or the campaign exceeds the resource budget;
        :class:`ensembles.store.StoreError` if the store exists and ``resume`` is false, or
        was created by another campaign (or size).

    Returns
    -------
    ``{"campaign", "store", "cases": [...]}`` (:func:`ensembles.case_stats.case_json` per
    case: with ``dt`` [s] and ``timing`` [s] per phase, and per wheel
    ``upcrossings_per_m``), from the store, so a
    resumed run returns what an uninterrupted one does (up to ``timing``). Statistics that
    do not exist (no stable realisation) are NaN.
    """
    from . import store

    # every case planned once: a bad case is refused before any runs, and the plans serve
    # the layouts and every chunk run here (dropped as each case's last chunk is stored)
    if not allow_large:
        check_model_size(campaign)
    plans: dict[int, CasePlan] = {pos: plan_case(case)
                                  for pos, case in enumerate(campaign.cases)}
    if not allow_large:
        check_budget(campaign, plans, size)
    path = Path(out) if out is not None else Path(store.default_store_name(campaign.name))
    chunk = store.store_chunk(campaign)
    layouts = [case_layout(case, size, predict=False, plan=plans[pos])
               for pos, case in enumerate(campaign.cases)]
    if not resume:
        store.check_absent(path)
    # the backend first: a new store's layouts may integrate smooth twins (fe-discrete)
    if scheduler is None:
        settings = backend.init(arch, threads, campaign.precision)
        from taichi_rail.kernels import check_supported

        for pos, case in enumerate(campaign.cases):  # refused before the store is made
            check_supported(plans[pos].model, case.run.integrator)
        prov = {"arch": f"{arch} ({settings.resolved})", "threads": threads,
                "scheduler": "local", "device": settings.device,
                "precision": settings.precision}
    else:
        cluster.connect(scheduler).close()  # an unreachable scheduler: refused before the store
        prov = {"arch": arch, "threads": threads, "scheduler": scheduler,
                "device": f"on the workers of {scheduler}", "precision": campaign.precision}
    if not path.exists():
        layouts = [case_layout(case, size, plan=plans[pos], seed=campaign.seed)
                   for pos, case in enumerate(campaign.cases)]
    done = store.prepare(path, campaign, layouts, chunk, resume=resume, provenance=prov)
    todo = [(pos, k, rng) for pos, lay in enumerate(layouts)
            for k, rng in enumerate(store.chunk_ranges(lay.size, chunk)) if not done[pos, k]]
    bars = Bars() if progress is True else None
    tracker = CampaignProgress(layouts, chunk, done, bars,
                               progress if callable(progress) else None)
    if scheduler is not None:
        plans.clear()  # the workers plan their chunks' cases (ensembles.cluster)
    last_chunk = {pos: k for pos, k, _ in todo}

    def finished(pos: int, k: int, res: CaseResult) -> None:
        try:
            store.write_chunk(path, pos, k, chunk, res)
        except OSError as exc:
            if exc.filename is not None:
                raise
            # Zarr's writes report a full disk without the file: name the store
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        tracker.chunk_done(pos, res.unstable.size)

    try:
        if scheduler is None:
            seen: set[str] = set()
            for pos, k, rng in todo:
                case = campaign.cases[pos]
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    res = run_case(case, campaign.seed, size=layouts[pos].size,
                                   realisations=rng, plan=plans[pos],
                                   progress=lambda _c, d, _t, pos=pos: tracker.partial(pos, d))
                if last_chunk[pos] == k:
                    del plans[pos]
                for w in caught:  # a case's warnings once, not once per chunk
                    if str(w.message) not in seen:
                        seen.add(str(w.message))
                        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
                finished(pos, k, res)
        else:
            cluster.run_chunks(scheduler, campaign, [(pos, rng, layouts[pos].size)
                                                     for pos, _, rng in todo],
                               arch=arch, threads=threads,
                               on_result=lambda pos, rng, res: finished(pos, rng.start // chunk,
                                                                        res))
    finally:
        if bars is not None:
            bars.close()
    return {"campaign": campaign.name, "store": str(path), "device": prov.get("device", ""),
            "precision": campaign.precision, "cases": [case_json(result_from_store(path, pos))
                      for pos in range(len(campaign.cases))]}
