"""``taichi-rail report STORE --out DIR``: a Markdown report with PNG figures of a result store.

Everything comes from the store: the statistics are :func:`ensembles.runner.case_json` of
the stored per-realisation numbers (exactly what ``run --json`` printed), the campaign (for
exceedance levels, window lengths and the prediction of PSDs) is re-parsed from the stored
campaign text, and the frequency-domain PSDs are recomputed with
:func:`analysis.frequency.predict`. A store that is not complete (a run killed and not yet
resumed) is reported over its finished chunks, and says so.

Written to ``DIR``: ``report.md`` and

* ``sweep_<key>.png``: sigma_P against each study variable (a numeric physical swept key;
  bookkeeping keys such as ``ensemble.*`` or ``run.distance`` only when nothing physical is
  swept), one line per combination of the other swept keys, Monte Carlo with its 95 % CI
  as a band and the prediction dashed (:mod:`ensembles.sweep_figures`);
* ``outputs_<key>.png``: the per-realisation track outputs (impact factors, bridge
  deflection and moment, ...) against each study variable, per group of cases sharing
  the other swept values: mean, 5-95 % quantile band and min-max band (thesis Figs 7.2-7.3);
* ``impact_factor_distributions.png`` (bridge): histograms of the impact factor of each
  random-profile case with their normal fit and the smooth-track value (thesis Fig 7.7),
  beside a table of the irregularity increment (mean and 99th percentile of the random
  cases minus the smooth case) and EN 1991-2 Annex C φ′ and φ″ for the same span and speed;
* ``caseNNN_extremes.png``: PDFs (histograms) of each realisation's max and min of P;
* ``caseNNN_outputs.png``: PDFs of the per-realisation outputs (``contact_force_peak``
  and whatever the track model records, e.g. impact factors);
* ``caseNNN_histories.png``, ``caseNNN_force_pdf.png`` and ``caseNNN_psd.png`` when the
  store keeps time histories: the histories, the PDF of P over their recording window with
  the Gaussians of the measured and predicted sigma_P, and their Welch PSD in route
  frequency with the predicted PSD over it.

Tables per case: measured vs predicted sigma_P with the CI and ``z = (sigma - sigma_pred) /
half-width(CI) x 1.96``; max/min quantiles; the up-crossing rate of ``P_s + a`` (``a`` the
campaign's ``analysis.exceedance.above_static``, else 0) against Rice's ``nu0+ exp(-a²/2m0)``;
the fraction of realisations whose max over the recording window ``L`` exceeds ``P_s + a``
against the Poisson estimate ``1 - exp(-nu+(a) L)``; outputs' quantiles; unstable count.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import runner, store
from .case_stats import compared, z_score
from .sweep_figures import axis_label, sigma_figures, slug, study_keys

if TYPE_CHECKING:
    from .case import Case


def _fmt(x: Any, digits: int = 1) -> str:
    if x is None:
        return "–"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return "–"
    if x != 0 and (abs(x) < 10 ** (-digits) or abs(x) >= 1e7):
        return f"{x:.3e}"
    return f"{x:.{digits}f}"


def _sig(x: Any) -> str:
    """Three significant digits (rates, probabilities); "–" for None or NaN."""
    if x is None or not math.isfinite(float(x)):
        return "–"
    return f"{float(x):.3g}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"] + [
        "| " + " | ".join(r) + " |" for r in rows]


def history_psd(time: np.ndarray, force: np.ndarray, static: np.ndarray, speed: float,
                warmup: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of kept histories over the recording window, in route frequency.

    Parameters: ``time`` (n,) [s]; ``force`` (H, n, n_w) [N]; ``static`` (n_w,) [N];
    ``speed`` [m/s]; ``warmup`` [m].

    Returns ``(Omega [rad/m], S_P [N²/(rad/m)] (m, n_w))``, one-sided, averaged over the
    histories: ``S_Omega = S_f c / 2π`` so that its integral over Omega is the variance.
    """
    from scipy.signal import welch

    rec = speed * time >= warmup * (1 - 1e-12)
    t = time[rec]
    if t.size < 16 or force.shape[0] == 0:
        return np.zeros(0), np.zeros((0, force.shape[2]))
    fs = 1.0 / float(np.median(np.diff(t)))
    x = force[:, rec, :] - static[None, None, :]
    nper = max(16, 2 * (t.size // 8))  # four segments (even length: ends at Nyquist)
    f, S = welch(x, fs=fs, nperseg=nper, axis=1, detrend=False)
    S = np.nanmean(S, axis=0)  # over histories: (m, n_w)
    return 2.0 * math.pi * f / speed, S * speed / (2.0 * math.pi)




def write_report(path: str | Path, out: str | Path, *, unverified: bool = False) -> Path:
    """Write ``report.md`` and the figures of the store at ``path`` into ``out``; returns
    the path of ``report.md``. A store without digests (``store.verified``) is refused
    unless ``unverified``: then it is reported with a warning and a banner saying so
    (docs/campaign.md, "Result store", "Integrity")."""
    from analysis import figures

    path, out = Path(path), Path(out)
    verified = store.check_integrity(path, unverified=unverified)
    if not verified:
        warnings.warn(f"store {str(path)!r} is UNVERIFIED: it has no digests over its small "
                      "arrays and attributes, so edits or damage cannot be found; the report "
                      "says so at the top", stacklevel=2)
    if (out / "report.md").exists():
        warnings.warn(f"report: {str(out / 'report.md')!r} exists and is overwritten, with "
                      "its figures (pass --out for another folder)", stacklevel=2)
    out.mkdir(parents=True, exist_ok=True)
    campaign = store.campaign_of(path)
    attrs = store.attributes(path)  # the attributes the digests were checked over
    n_cases = len(campaign.cases)
    reads = [store.read_case(path, pos) for pos in range(n_cases)]
    cases = [runner.case_json(runner.result_from_store(path, pos)) for pos in range(n_cases)]
    done = sum(int(r["done"].sum()) for r in reads)
    total = sum(r["done"].size for r in reads)
    lines = [f"# Campaign `{campaign.name}`", "",
             f"Store `{path}`; taichi-rail {attrs.get('version')}; seed {attrs.get('seed')}; "
             f"campaign SHA-256 `{attrs.get('campaign_sha256')}`.", "",
             f"Created with arch `{attrs.get('arch')}`, precision "
             f"`{attrs.get('precision', 'f64')}`, threads "
             f"{'default' if attrs.get('threads') in (None, -1) else attrs.get('threads')}, "
             f"scheduler `{attrs.get('scheduler')}`; "
             f"{len(store.json_attr(attrs, 'runs', [], path, list))}"
             f" run(s) (create + resumes); store chunk {attrs.get('chunk')} realisations.", ""]
    if not verified:
        lines += ["**UNVERIFIED store**: it has no digests over its small arrays and "
                  "attributes, or none bound to each chunk's position (written before "
                  "taichi-rail had them, or they were removed), so an edit or damage of its "
                  "contents cannot be found; a run into a new `--out` gives a verified "
                  "store.", ""]
    if done < total:
        lines += [f"**Incomplete store: {done} of {total} chunks finished** — statistics "
                  "below cover the finished chunks only; `taichi-rail run CAMPAIGN --out "
                  f"{path} --resume` completes it.", ""]
    lines += ["σ_P: pooled RMS of P − P_s over the recording window of the stable "
              "realisations, 95 % CI; prediction: linearised-Hertz frequency domain of the "
              "same matrices; z = (σ_MC − σ_pred) / standard error. Forces in N.", ""]
    lines += ["## Summary", ""]
    rows = []
    by_index = {c.index: c for c in campaign.cases}
    for case, rd in zip(cases, reads, strict=True):
        sweep = ", ".join(f"{k} = {v}" for k, v in case["sweep"].items()) or "–"
        for w in case["wheels"]:
            part, est, ci, pred = compared(w)
            rows.append([str(case["index"]), sweep, str(w["wheel"]) + (f" ({part})" if part
                                                                       else ""),
                         _fmt(est), _ci_text(ci, case, by_index.get(case["index"])),
                         _fmt(pred), _fmt(z_score(est, ci, pred), 2),
                         f"{case['realisations']} / {rd['size']}", str(case["unstable"])])
    lines += _table(["case", "sweep", "wheel", "σ_P MC", "95 % CI", "σ_P predicted", "z",
                     "stable R / asked", "unstable"], rows) + [""]

    figs: list[tuple[str, str]] = []
    figs += _sweep_figures(campaign, cases, out, figures)
    if figs:
        lines += ["## σ_P against the swept values", ""]
        lines += [f"![{title}]({name})" for name, title in figs] + [""]

    figs = _output_sweep_figures(campaign, reads, out, figures)
    if figs:
        lines += ["## Outputs against the swept values", "",
                  "Each per-realisation output of the track model against each numeric swept "
                  "key, one line per group of cases sharing the other swept values: the mean "
                  "(points), the 5-95 % quantile band and the min-max band of the stable "
                  "realisations.", ""]
        lines += [f"![{title}]({name})" for name, title in figs] + [""]
    lines += _bridge_section(campaign, reads, out, figures)
    lines += _defect_section(campaign, reads, out, figures)

    for pos, (case, rd) in enumerate(zip(cases, reads, strict=True)):
        lines += _case_section(campaign.cases[pos], case, rd, out, figures)
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _sweep_figures(campaign, cases: list[dict], out: Path, figures) -> list[tuple[str, str]]:
    """σ_P against each study variable (:mod:`ensembles.sweep_figures`)."""
    made = []
    for fig in sigma_figures(campaign.name, cases):
        figures.plot_sigma_series(fig.xlabel, fig.series, out / fig.name, title=fig.title,
                                  ylabel=fig.ylabel)
        made.append((fig.name, fig.title.replace("\n", " ")))
    return made


def _ci_text(ci, case: dict, spec_case: Case | None) -> str:
    """The 95 % CI cell: ``[low, high]``, or what stands for it with one stable realisation:
    ``deterministic (1 realisation)`` on a smooth track (every realisation would be the
    same), ``none (1 realisation)`` otherwise (it was shown as "[0.0, –]")."""
    if case.get("realisations") == 1:
        smooth = spec_case is not None and spec_case.psd is None
        return f"{'deterministic' if smooth else 'none'} (1 realisation)"
    return f"[{_fmt(ci[0])}, {_fmt(ci[1])}]"


def _case_section(spec_case: Case, case: dict, rd: dict, out: Path, figures) -> list[str]:
    idx = case["index"]
    sweep = ", ".join(f"{k} = {v}" for k, v in case["sweep"].items()) or "no sweep"
    L = spec_case.run.distance - spec_case.run.warmup
    lines = [f"## Case {idx}: {sweep}", "",
             f"{case['realisations']} stable realisations of {rd['size']} asked, "
             f"{case['unstable']} unstable; speed {_fmt(rd['speed'])} m/s, dt "
             f"{rd['dt']:.4g} s ({spec_case.run.integrator}), recording window {_fmt(L)} m "
             f"after {_fmt(spec_case.run.warmup)} m warm-up; contact "
             f"`{spec_case.system.contact.model}`.", ""]
    rows = []
    for w in case["wheels"]:
        part, est, ci, pred = compared(w)
        rows.append([str(w["wheel"]) + (f" ({part})" if part else ""), _fmt(w["static"]),
                     _fmt(est), _ci_text(ci, case, spec_case), _fmt(pred),
                     _fmt(z_score(est, ci, pred), 2),
                     _fmt(100 * w["loss_of_contact_fraction"], 3)])
    lines += _table(["wheel", "P_s", "σ_P MC", "95 % CI", "σ_P predicted", "z",
                     "loss of contact [% of time]"], rows) + [""]
    sp = [w["predicted"] for w in case["wheels"] if "sleeper_passing_rms" in
          w.get("predicted", {})]
    if sp:
        split = all("std_random" in w for w in case["wheels"])
        lines += ["σ_P predicted = random part (bay-averaged) ⊕ sleeper passing: "
                  + "; ".join(f"wheel {j}: {_fmt(p['sigma_P_random'])} ⊕ "
                              f"{_fmt(p['sleeper_passing_rms'])}" for j, p in enumerate(sp))
                  + f" (first harmonic at {_fmt(sp[0]['sleeper_passing_frequency'])} Hz). "
                  + ("The rows compare the random part: the Monte Carlo's mean square less "
                     "that of the time domain's own sleeper passing (a smooth run of the "
                     "case: " + "; ".join(f"wheel {w['wheel']}: "
                                          f"{_fmt(w['sleeper_passing_rms'])}"
                                          for w in case["wheels"])
                     + " against the predicted sleeper passing above; docs/model.md §8)."
                     if split else
                     "The sleeper-passing part is deterministic and predicted to first order "
                     "(docs/model.md §8), so where it dominates z measures that model error, "
                     "not sampling (this store has no smooth twin of the case to take it "
                     "apart: written before it was run, or its twin could not be)."), ""]
    rows = []
    for w in case["wheels"]:
        for kind in ("max", "min"):
            q = w[kind]
            rows.append([str(w["wheel"]), kind, _fmt(q["mean"]), _fmt(q["q05"]), _fmt(q["q50"]),
                         _fmt(q["q95"]), _fmt(q[kind])])
    lines += ["Per-realisation extremes of P [N] over the recording window:", ""]
    lines += _table(["wheel", "extreme", "mean", "q05", "q50", "q95", "max / min"], rows) + [""]
    lines += _exceedance(spec_case, case, rd, L)
    lines += _outputs(case, rd)
    lines += _support_forces(spec_case, case)

    ok = ~rd["unstable"]
    s = rd["summaries"]
    made = []
    tag = f"case{idx:03d}"
    if ok.any():
        name = f"{tag}_extremes.png"
        figures.plot_extremes_pdf(s["max"][ok], s["min"][ok], rd["static"], out / name,
                                  title=f"case {idx} ({sweep}): per-realisation max / min of P")
        made.append((name, "PDFs of the per-realisation extremes"))
        outs = {"contact_force_peak": np.max(s["max"][ok], axis=1)}
        if "rail_max" in s and np.isfinite(s["rail_max"][ok]).any():
            outs["rail_displacement_max"] = np.max(s["rail_max"][ok], axis=1)
        outs.update({k: v[ok] for k, v in rd["outputs"].items()})
        name = f"{tag}_outputs.png"
        figures.plot_output_pdfs(outs, store.OUTPUT_UNITS, out / name,
                                 title=f"case {idx} ({sweep}): per-realisation outputs")
        made.append((name, "PDFs of the outputs"))
    hist = rd["history"]
    if hist.shape[0] and hist.shape[1]:
        name = f"{tag}_histories.png"
        figures.plot_histories(rd["history_time"], hist, rd["static"],
                               spec_case.run.warmup / rd["speed"], out / name,
                               title=f"case {idx} ({sweep}): kept contact-force histories")
        made.append((name, "kept time histories"))
        rec = rd["speed"] * rd["history_time"] >= spec_case.run.warmup * (1 - 1e-12)
        sig = np.array([w["std"]["estimate"] for w in case["wheels"]], dtype=float)
        pred_std = np.array([w.get("predicted", {}).get("std", math.nan)
                             for w in case["wheels"]], dtype=float)
        name = f"{tag}_force_pdf.png"
        figures.plot_force_pdf([hist[:, rec, j].ravel() for j in range(hist.shape[2])],
                               rd["static"], sig,
                               pred_std if np.isfinite(pred_std).any() else None, out / name,
                               title=f"case {idx} ({sweep}): PDF of P over the recording "
                                     "window")
        made.append((name, "PDF of the contact force (kept histories)"))
        Om, S = history_psd(rd["history_time"], hist, rd["static"], rd["speed"],
                            spec_case.run.warmup)
        if Om.size:
            pf = pp = None
            band = None
            from analysis.frequency import has_prediction, predict

            if spec_case.psd is not None and has_prediction(spec_case.system):
                pred = predict(spec_case.system, spec_case.psd)
                pf, pp, band = pred.route_frequency, pred.psd, spec_case.psd.band
            name = f"{tag}_psd.png"
            figures.plot_history_psd(Om, S, pf, pp, out / name, band=band,
                                     title=f"case {idx} ({sweep}): PSD of {hist.shape[0]} "
                                           "kept histories vs prediction")
            made.append((name, "PSD of the kept histories with the prediction"))
    lines += [f"![{title}]({name})" for name, title in made] + [""]
    return lines


def _exceedance(spec_case: Case, case: dict, rd: dict, L: float) -> list[str]:
    level = spec_case.exceedance[0] if spec_case.exceedance is not None else 0.0
    ok = ~rd["unstable"]
    rows = []
    for w in case["wheels"]:
        j = w["wheel"]
        p = w.get("predicted")
        nu = (p["zero_upcrossings_per_m_rice"] * math.exp(-level**2 / (2 * p["m0"]))
              if p else None)
        above = rd["summaries"]["max"][ok, j] > w["static"] + level
        frac = float(np.mean(above)) if above.size else math.nan
        rows.append([str(j), _sig(w.get("upcrossings_per_m")), _sig(nu), _sig(frac),
                     _sig(1 - math.exp(-nu * L) if nu is not None else None),
                     _sig(p.get("p_first_peak_exceeds") if p else None)])
    head = [f"Up-crossings of P_s + {_fmt(level)} N and exceedances:", ""]
    cols = ["wheel", "up-crossings per m (MC)", "Rice ν+ per m", f"P(max over {_fmt(L)} m "
            "> level) MC", "Poisson 1 − exp(−ν+ L)"]
    if spec_case.exceedance is not None:
        cols.append(f"P(largest peak in {_fmt(spec_case.exceedance[1])} m > level) predicted")
    else:
        rows = [r[:-1] for r in rows]
    return head + _table(cols, rows) + [""]


def _support_forces(spec_case: Case, case: dict) -> list[str]:
    """A line on the pad, ballast and contact force maxima across realisations (mean and
    its 95 % interval, ``mean_ci95``) for a case with random supports (``fe-discrete``
    ``pad_cov``, ``ballast_cov``, ``hung_probability``); nothing otherwise."""
    var = spec_case.system.track.support_variability
    if var is None or not var.random_supports:
        return []
    parts = []
    for name, label in (("pad_force_max", "pad"), ("ballast_force_max", "ballast"),
                        ("contact_force_peak", "contact")):
        q = case["outputs"].get(name)
        if q is None:
            continue
        lo, hi = q.get("mean_ci95", [math.nan, math.nan])
        parts.append(f"{label} {_fmt(q['mean'])} N [{_fmt(lo)}, {_fmt(hi)}]")
    return [f"Random supports (pad_cov {_fmt(var.pad_cov)}, ballast_cov "
            f"{_fmt(var.ballast_cov)}, correlation {_fmt(var.correlation)} sleepers, "
            f"hung_probability {_fmt(var.hung_probability)}): mean maximum force per "
            "realisation with its 95 % interval: " + "; ".join(parts) + ".", ""]


def _outputs(case: dict, rd: dict) -> list[str]:
    ok = ~rd["unstable"]
    rows = []
    for name, q in case["outputs"].items():
        unit = store.OUTPUT_UNITS.get(name, "")
        rows.append([f"{name} [{unit}]", _fmt(q.get("mean")), _fmt(q.get("std")),
                     _fmt(q.get("q05")), _fmt(q.get("q50")), _fmt(q.get("q95")),
                     _fmt(q.get("max"))])
    for name, values in rd["outputs"].items():
        if name in case["outputs"]:
            continue
        x = values[ok]
        x = x[np.isfinite(x)]
        if not x.size:
            continue
        q05, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
        rows.append([f"{name} [{store.OUTPUT_UNITS.get(name, '')}]", _fmt(np.mean(x), 4),
                     _fmt(np.std(x, ddof=1) if x.size > 1 else math.nan, 4), _fmt(q05, 4),
                     _fmt(q50, 4), _fmt(q95, 4), _fmt(np.max(x), 4)])
    return ["Outputs per realisation:", ""] + _table(
        ["output", "mean", "std", "q05", "q50", "q95", "max"], rows) + [""]


OUTPUT_ORDER = ("impact_factor", "impact_factor_moment", "bridge_deflection_max",
                "bridge_moment_max", "rail_displacement_max", "rail_moment_max",
                "pad_force_max", "ballast_force_max")
"""Panel order of the output figures (track outputs; others follow alphabetically)."""


def _numeric(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _stable_outputs(rd: dict) -> dict[str, np.ndarray]:
    """The per-realisation track outputs of the stable realisations (finite values)."""
    ok = ~rd["unstable"]
    out = {}
    for name, v in rd["outputs"].items():
        x = np.asarray(v, dtype=float)[ok]
        out[name] = x[np.isfinite(x)]
    return out


def _irregularity_label(spec_case: Case) -> str:
    psd = spec_case.psd
    if psd is None:
        return "smooth"
    cls = getattr(psd, "track_class", None)
    return psd.name + (f" class {cls}" if cls is not None else "")


def _output_sweep_figures(campaign, reads: list[dict], out: Path,
                          figures) -> list[tuple[str, str]]:
    """``outputs_<key>.png`` for every numeric swept key along which some group of cases
    (equal in every other swept value but ``ensemble.*``) has two or more values; only for
    stores whose track records outputs."""
    values = [_stable_outputs(rd) for rd in reads]
    names = sorted({n for v in values for n in v if v[n].size},
                   key=lambda n: (OUTPUT_ORDER.index(n) if n in OUTPUT_ORDER
                                  else len(OUTPUT_ORDER), n))
    if not names:
        return []
    made = []
    sweeps = [rd["sweep"] for rd in reads]
    for key in study_keys(sweeps):
        sel = [i for i, sw in enumerate(sweeps) if _numeric(sw.get(key))]
        others = list(dict.fromkeys(k for i in sel for k in sweeps[i] if k != key
                                    and not k.startswith("ensemble.")))
        # drop the other keys that take one value in every selected case
        shown = [k for k in others
                 if len({repr(sweeps[i].get(k)) for i in sel}) > 1]
        groups: dict[tuple, list[int]] = {}
        def irr(i: int, key: str = key) -> str:
            # along an irregularity key (e.g. the track class) only the PSD names the group
            c = campaign.cases[i]
            if key.startswith("irregularity."):
                return "smooth" if c.psd is None else c.psd.name
            return _irregularity_label(c)

        for i in sel:
            gk = tuple(repr(sweeps[i].get(k)) for k in others) + (irr(i),)
            groups.setdefault(gk, []).append(i)
        if not any(len({float(sweeps[i][key]) for i in g}) > 1 for g in groups.values()):
            continue
        series: dict[str, list[dict]] = {n: [] for n in names}
        for members in groups.values():
            i0 = members[0]
            parts = [f"{k.split('.')[-1]}={sweeps[i0][k]}" for k in shown
                     if k in sweeps[i0] and not k.startswith("irregularity.")]
            label = ", ".join(parts + [irr(i0)])
            for n in names:
                pts = [(float(sweeps[i][key]), values[i][n]) for i in members
                       if n in values[i] and values[i][n].size]
                if not pts:
                    continue
                series[n].append({
                    "label": label, "x": [p[0] for p in pts],
                    "mean": [float(np.mean(v)) for _, v in pts],
                    "q05": [float(np.quantile(v, 0.05)) for _, v in pts],
                    "q95": [float(np.quantile(v, 0.95)) for _, v in pts],
                    "min": [float(np.min(v)) for _, v in pts],
                    "max": [float(np.max(v)) for _, v in pts],
                    "n": [v.size for _, v in pts]})
        series = {n: g for n, g in series.items() if g}
        if not series:
            continue
        name = f"outputs_{slug(key)}.png"
        figures.plot_output_sweep(axis_label(key), series, store.OUTPUT_UNITS, out / name,
                                  title=f"{campaign.name}: per-realisation outputs vs {key}")
        made.append((name, f"outputs vs {key}"))
    return made


def _configuration(spec_case: Case) -> tuple[str, ...]:
    """What the irregularity increment compares at: everything but the profile."""
    s = spec_case.system
    return (repr(s.track), repr(s.train), repr(s.contact), repr(float(s.speed)))


def _t975(dof: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


BRIDGE_NOTE = (
    "What this comparison means: Δ is the change of the mean impact factor (and of its 99th "
    "percentile) caused by the random profile alone, for this one vehicle model on this one "
    "PSD class, at this span and speed, over the stated number of profiles (95 % CI with "
    "Student's t). EN 1991-2 Annex C φ″ is a design envelope for the part of the dynamic "
    "increment due to track irregularity under real trains on real track (standard "
    "maintenance; ½φ″ for careful maintenance), calibrated on many vehicles and "
    "measurements, with L_Φ = span and n0 = the first natural frequency of the FE beam; "
    "1 + φ′ + φ″ is the whole code factor that the smooth-track IF and the random "
    "percentiles sit beside. It is not what Δ estimates: a Δ below φ″ says this model and PSD "
    "stay inside the code envelope, not that the code is conservative for real traffic, and "
    "a Δ above it would say the model or PSD is harsher than the code assumes. Annex C "
    "applies to v <= 200 km/h (55.6 m/s); larger speeds are marked *.")


def _minus(a: float, b: float | None) -> float:
    return math.nan if b is None else a - b


def _bridge_section(campaign, reads: list[dict], out: Path, figures) -> list[str]:
    """Impact factors of the bridge cases: smooth-track values beside EN 1991-2 φ′, and
    the Monte Carlo irregularity increment beside φ″ (see :data:`BRIDGE_NOTE`), with the
    distribution figure."""
    from analysis.oracles import en1991_phi_double_prime, en1991_phi_prime

    pos = [i for i, c in enumerate(campaign.cases)
           if "impact_factor" in _stable_outputs(reads[i])
           and _stable_outputs(reads[i])["impact_factor"].size]
    if not pos:
        return []
    groups: dict[tuple, list[int]] = {}
    for i in pos:
        groups.setdefault(_configuration(campaign.cases[i]), []).append(i)
    smooth_rows, rows, panels = [], [], []
    for members in groups.values():
        c0 = campaign.cases[members[0]]
        track, v = c0.system.track, float(c0.system.speed)
        span = float(track.span)
        n0 = float(track.natural_frequencies(1)[0])
        phi1 = float(en1991_phi_prime(v, span, n0))
        phi2 = float(en1991_phi_double_prime(v, span, n0))
        star = "*" if v > 200 / 3.6 else ""
        smooth = [i for i in members if campaign.cases[i].psd is None]
        IFs = (float(np.mean(_stable_outputs(reads[smooth[0]])["impact_factor"]))
               if smooth else None)
        where = (f"{_fmt(span)} m, {_fmt(n0, 2)} Hz, {_fmt(v)} m/s{star}")
        if smooth:
            o = _stable_outputs(reads[smooth[0]])
            IFm = (float(np.mean(o["impact_factor_moment"]))
                   if "impact_factor_moment" in o and o["impact_factor_moment"].size else None)
            smooth_rows.append([str(reads[smooth[0]]["index"]), where,
                                _fmt(v / (2 * span * n0), 3), _fmt(IFs, 4), _fmt(IFm, 4),
                                _fmt(1 + phi1, 4), _fmt(1 + phi1 + phi2, 4)])
        cases = []
        for i in members:
            if campaign.cases[i].psd is None:
                continue
            x = _stable_outputs(reads[i])["impact_factor"]
            R = x.size
            m = float(np.mean(x))
            sd = float(np.std(x, ddof=1)) if R > 1 else math.nan
            half = _t975(R - 1) * sd / math.sqrt(R) if R > 1 else math.nan
            q99 = float(np.quantile(x, 0.99))
            z = (m - IFs) / (sd / math.sqrt(R)) if IFs is not None and R > 1 and sd > 0 \
                else math.nan
            label = _irregularity_label(campaign.cases[i])
            rows.append([str(reads[i]["index"]), where, label, str(R), _fmt(IFs, 4),
                         f"{_fmt(m, 4)} ± {_fmt(half, 4)}", _fmt(_minus(m, IFs), 4), _fmt(z, 2),
                         _fmt(sd, 4), _fmt(q99, 4), _fmt(_minus(q99, IFs), 4),
                         _fmt(m + 2.326 * sd, 4), _fmt(float(np.max(x)), 4),
                         _fmt(phi2, 4), _fmt(1 + phi1 + phi2, 4)])
            cases.append((label, x))
        if cases:
            shown = ", ".join(str(reads[i]["index"]) for i in members)
            panels.append({"title": f"cases {shown}: span {_fmt(span)} m, {_fmt(v)} m/s",
                           "smooth": IFs, "cases": cases})
    lines = ["## Bridge impact factors", ""]
    if smooth_rows:
        lines += ["Smooth track (deterministic): impact factors of deflection and moment "
                  "beside EN 1991-2 Annex C for real trains, K = v/(2 L_Φ n0), L_Φ = span:",
                  ""]
        lines += _table(["case", "span, n0, speed", "K", "IF", "IF moment", "1 + φ′",
                         "1 + φ′ + φ″"], smooth_rows) + [""]
    if rows:
        lines += ["Irregularity increment Δ = (random-profile IF) − (smooth IF at the same "
                  "bridge, train and speed); mean with its 95 % CI, z = Δ / standard error, "
                  "the empirical 99th percentile (interpolated; with R < 100 it lies among "
                  "the largest few values) and the normal estimate mean + 2.326 std (as the "
                  "thesis, §7.2.2):", ""]
        lines += _table(["case", "span, n0, speed", "profile", "R", "IF smooth",
                         "mean IF ± 95 %", "Δ mean", "z", "std", "q99", "Δ q99",
                         "mean + 2.326 std", "max", "φ″ (EN 1991-2)", "1 + φ′ + φ″"],
                        rows) + [""]
        lines += [BRIDGE_NOTE, ""]
    if panels:
        name = "impact_factor_distributions.png"
        figures.plot_impact_factor_distributions(
            panels, out / name, title=f"{campaign.name}: impact factor per case")
        lines += [f"![impact factor distributions]({name})", ""]
    return lines


def _defect_section(campaign, reads: list[dict], out: Path, figures) -> list[str]:
    """Thesis Ch. 6 extras: the wheel-flat phase study (``phase = "grid"``: realisation r of
    N first meets the rail r·bay/N past the sleeper) as a figure of peak force against the
    impact position, and the dipped-joint peaks beside Jenkins's P1/P2 (thesis eq 2.7) with
    the parameters used."""
    from analysis.oracles import JENKINS_TRACK_P2, jenkins_p1_p2
    from taichi_rail.system import assemble_vehicle_part

    lines: list[str] = []
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    bay = None
    joint_rows = []
    for spec_case, rd in zip(campaign.cases, reads, strict=True):
        d = spec_case.defects
        if not d:
            continue
        track = spec_case.system.track
        sweep = ", ".join(f"{k} = {v}" for k, v in rd["sweep"].items()) or "case"
        for f in d.flats:
            if f.phase == "grid" and rd["done"].all() and rd["summaries"]["max"].size:
                bay = float(track.flat_phase_range(f.flat)[0])  # the bay on fe-discrete
                size = rd["size"]
                ok = ~rd["unstable"]
                x = (bay * np.arange(size) / size)[ok]
                y = rd["summaries"]["max"][ok, f.flat.wheel] / rd["static"][f.flat.wheel]
                curves[f"{sweep} (wheel {f.flat.wheel})"] = (x, y)
        for joint in d.joints:
            if "hung-sleeper" not in track.DEFECTS:  # Jenkins's M_T1: the rail over a bay
                continue
            vm, k_H, static, _ = assemble_vehicle_part(spec_case.system)
            P0 = float(static[0])
            mt1 = float(track.mu * track.bay)
            p1, p2 = jenkins_p1_p2(static_load=P0, speed=rd["speed"],
                                   joint_angle_total=2.0 * joint.slope,
                                   unsprung_mass=float(vm.wheel_mass[0]),
                                   hertz_stiffness=float(k_H[0]), track_mass_p1=mt1)
            mx = rd["summaries"]["max"]
            joint_rows.append([sweep, _fmt(rd["speed"]), _fmt(np.mean(mx[:, 0]) / 1e3),
                               _fmt(np.max(mx[:, 0]) / 1e3),
                               _fmt(np.max(mx[:, 1:]) / 1e3) if mx.shape[1] > 1 else "–",
                               _fmt(p1 / 1e3), _fmt(p2 / 1e3)])
            joint_params = (f"P0 = {P0:.1f} N, 2α = {2.0 * joint.slope:g} rad (the two mean "
                            f"ramp slopes), M_u = {float(vm.wheel_mass[0]):g} kg, h = k_H = "
                            f"{float(k_H[0]):.4g} N/m (eq 2.16), M_T1 = {mt1:.1f} kg (the rail "
                            f"over one bay; the thesis gives none), M_T2 = "
                            f"{JENKINS_TRACK_P2['M_T2']:g} kg, K_T2 = "
                            f"{JENKINS_TRACK_P2['K_T2']:.3g} N/m, C_T = "
                            f"{JENKINS_TRACK_P2['C_T']:.3g} N s/m")
    if curves:
        name = "wheel_flat_phase.png"
        figures.plot_phase_peaks(curves, bay, out / name)
        lines += ["## Wheel flat: impact force against its position in the bay", "",
                  "Phase ensembles (`phase = \"grid\"`): the peak contact force of the "
                  "flatted wheel over the recording window (one impact) against where the "
                  "flat first meets the rail past the sleeper; the force peak follows about "
                  "0.07-0.12 m later (thesis §6.3.2, conclusion 5).", "",
                  f"![wheel-flat impact vs position in the bay]({name})", ""]
    if joint_rows:
        lines += ["## Dipped joint beside Jenkins's P1/P2", "",
                  "Peak contact forces [kN] over the realisations (mean and max of the "
                  "leading wheel's maxima, max of the trailing wheels) beside thesis eq 2.7 "
                  f"with {joint_params}. The formulas assume a V-shaped joint; the dip here "
                  "is a raised cosine with no kink (no true P1).", ""]
        lines += _table(["case", "speed [m/s]", "lead max, mean", "lead max, max",
                         "trailing max", "Jenkins P1", "Jenkins P2"], joint_rows) + [""]
    return lines
