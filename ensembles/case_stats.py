"""Statistics of a case over its stable realisations: the ``cases[]`` entries of a run's
JSON result and the plain-text table of ``taichi-rail run``.

Per wheel, over the stable realisations (unstable ones, :mod:`ensembles.chunks`, are
excluded from every statistic):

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

Each entry of ``outputs`` also has ``mean_ci95``, the normal 95 % interval on its mean
(:func:`mean_ci95`; an added key), e.g. of the maximum pad force over random supports.

Per case, ``outputs``: the peak contact force over the wheels (``contact_force_peak`` [N])
and the track model's per-realisation outputs (:func:`taichi_rail.track_outputs.track_outputs`),
each as mean, quantiles, max and standard deviation. Everything is computed from a
:class:`~ensembles.chunks.CaseResult`, which a run reads back from its store
(:func:`result_from_store`), so a resumed run gives what an uninterrupted one does.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .chunks import CaseResult


def _quantiles(x: np.ndarray, extreme: str) -> dict[str, float]:
    """mean, q05, q50, q95 and the ``extreme`` ("max" or "min") of ``x`` (R,), NaN if empty."""
    if x.size == 0:
        return {"mean": math.nan, "q05": math.nan, "q50": math.nan, "q95": math.nan,
                extreme: math.nan}
    q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
    ext = float(np.max(x) if extreme == "max" else np.min(x))
    return {"mean": float(np.mean(x)), "q05": float(q05), "q50": float(q50), "q95": float(q95),
            extreme: ext}


def pooled_std(rms: np.ndarray, less: float = 0.0) -> tuple[float, tuple[float, float]]:
    """Pooled standard deviation [N] and its 95 % CI from per-realisation RMS values (R,):
    the root of the mean of ``rms²`` minus ``less`` [N²] (a deterministic part's mean square,
    :mod:`ensembles.sleeper_passing`; 0: the whole), with the normal interval
    ``± 1.96 s/√R`` on the mean square mapped through the root (clamped at 0)."""
    ms = rms**2
    R = ms.size
    if R == 0:
        return math.nan, (math.nan, math.nan)
    mean = float(np.mean(ms)) - less
    half = 1.96 * float(np.std(ms, ddof=1)) / math.sqrt(R) if R > 1 else math.inf
    return math.sqrt(max(mean, 0.0)), (math.sqrt(max(mean - half, 0.0)),
                                       math.sqrt(max(mean + half, 0.0)))


def mean_ci95(x: np.ndarray) -> list[float]:
    """A normal 95 % interval ``mean ± 1.96 s / sqrt(R)`` on the mean of the independent
    per-realisation values ``x`` (R,) (NaN for fewer than two)."""
    if x.size < 2:
        return [math.nan, math.nan]
    m, half = float(np.mean(x)), 1.96 * float(np.std(x, ddof=1)) / math.sqrt(x.size)
    return [m - half, m + half]


def case_json(res: CaseResult) -> dict:
    """The ``cases[]`` entry of a run's JSON result for a case result (module doc)."""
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
        if res.smooth_rms is not None:  # the random part apart (ensembles.sleeper_passing)
            r_est, r_ci = pooled_std(s["rms"][ok, j], less=res.smooth_rms[j] ** 2)
            entry["std_random"] = {"estimate": r_est, "ci95": [r_ci[0], r_ci[1]]}
            entry["sleeper_passing_rms"] = float(res.smooth_rms[j])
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
        outputs[name]["mean_ci95"] = mean_ci95(x)
    return {"index": res.index, "sweep": res.sweep, "realisations": int(ok.sum()),
            "unstable": int(res.unstable.sum()), "wheels": wheels,
            "outputs": outputs, "dt": res.dt, "timing": res.timing}


def result_from_store(path: str | Path, case_pos: int) -> CaseResult:
    """The :class:`~ensembles.chunks.CaseResult` of the case at position ``case_pos`` read
    back from a store (``timing``: seconds per phase summed over its finished chunks)."""
    from dataclasses import fields

    from .store import read_case

    d = read_case(path, case_pos)
    values = {"index": d["index"], "sweep": d["sweep"], "static": d["static"], "dt": d["dt"],
              "speed": d["speed"], "steps": d["steps"], "summaries": d["summaries"],
              "unstable": d["unstable"], "history": d["history"],
              "history_time": d["history_time"], "predicted": d["predicted"],
              "timing": d["timing"], "outputs": d["outputs"], "smooth_rms": d["smooth_rms"]}
    return CaseResult(**{f.name: values[f.name] for f in fields(CaseResult)
                         if f.name in values})


def compared(w: dict) -> tuple[str, float, tuple[float, float], float | None]:
    """What a wheel's σ_P row compares: ``(part, estimate, ci95, predicted)`` [N]. Where the
    run has the time domain's sleeper passing apart (``std_random``, fe-discrete,
    :mod:`ensembles.sleeper_passing`) the random part against ``sigma_P_random``, else the
    whole σ_P against the predicted ``std``."""
    pred = w.get("predicted", {})
    if "std_random" in w and "sigma_P_random" in pred:
        r = w["std_random"]
        return "random part", r["estimate"], tuple(r["ci95"]), pred["sigma_P_random"]
    return "", w["std"]["estimate"], tuple(w["std"]["ci95"]), pred.get("std")


def z_score(estimate: float, ci: tuple[float, float], predicted: float | None) -> float:
    """``(estimate - predicted) / s``, ``s = (hi - lo) / (2 x 1.96)`` the CI's standard error
    [-]; NaN without a prediction (as in ``runner.format_result``)."""
    lo, hi = ci
    if predicted is None or not (hi > lo):
        return math.nan
    return (estimate - predicted) / ((hi - lo) / (2 * 1.96))


def format_result(result: dict) -> str:
    """A plain-text table of a :func:`ensembles.runner.run_campaign` result: per case and
    wheel the pooled sigma_P [N] with its 95 % CI, the prediction and the z-score (what
    :func:`compared` compares: the random part where the run has it), max/min medians [N]."""
    lines = [f"campaign {result['campaign']} -> {result['store']}",
             f"{'case':>4} {'sweep':<28} {'wheel':>5} {'static [N]':>11} {'sigma_P [N]':>12} "
             f"{'95 % CI':>21} {'predicted':>10} {'z':>6} {'max q50':>10} {'min q50':>10} "
             f"{'R':>6} {'unst.':>5}"]
    random_parts = False
    for case in result["cases"]:
        sweep = ", ".join(f"{k}={v}" for k, v in case["sweep"].items()) or "-"
        for w in case["wheels"]:
            part, est, (lo, hi), pred = compared(w)
            z = z_score(est, (lo, hi), pred)
            random_parts |= bool(part)
            wheel = f"{w['wheel']}{'*' if part else ''}"
            pred_s = f"{pred:10.1f}" if pred is not None else f"{'-':>10}"
            lines.append(f"{case['index']:>4} {sweep:<28.28} {wheel:>5} "
                         f"{w['static']:>11.1f} {est:>12.1f} [{lo:>9.1f}, {hi:>9.1f}] "
                         f"{pred_s} {z:>6.2f} {w['max']['q50']:>10.1f} "
                         f"{w['min']['q50']:>10.1f} {case['realisations']:>6} "
                         f"{case['unstable']:>5}")
    if random_parts:
        lines.append("* the random part (fe-discrete): the Monte Carlo's mean square less the "
                     "smooth twin's sleeper passing, against the predicted sigma_P_random")
    return "\n".join(lines)
