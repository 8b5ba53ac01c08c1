"""``taichi-rail predict``: frequency-domain predictions of every case of a campaign."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from analysis.figures import plot_frf, plot_psd, plot_sweep
from analysis.frequency import (
    STATIONARY_SHORTFALL,
    Mode,
    Prediction,
    has_prediction,
    predict,
    slow_modes,
    undamped_mode,
    undamped_reason,
)
from taichi_rail.system import assemble
from taichi_rail.vehicles import MovingForces

from .budget import check_model_size
from .case import Case
from .spec import Campaign


def predict_case(case: Case) -> Prediction | None:
    """Linearised-Hertz prediction of a case; ``None`` on a smooth track (no excitation), for
    moving forces (no vehicle) and on the bridge (no frequency-domain model of a vehicle
    on it in this version; the time domain runs it), and with defects (a wheel flat or
    dipped joint is a transient the linear prediction does not hold) or random supports (the
    prediction is of the nominal track). ``fe-discrete`` is predicted bay-averaged with its
    sleeper-passing harmonic apart (docs/model.md §8). The one rule for ``predict``, the
    runner's store and :func:`ensembles.chunks.run_case`. A mode in the excitation band
    with a damping ratio at most :data:`analysis.frequency.UNDAMPED_ZETA` has no stationary
    variance: no prediction; a mode whose transients outlast the warmup enough that the
    Monte Carlo's sigma_P would fall short by more than
    :data:`analysis.frequency.STATIONARY_SHORTFALL` (:func:`analysis.frequency.slow_modes`)
    gets a warning (docs/model.md §8)."""
    if (case.psd is None or not has_prediction(case.system) or case.defects
            or _random_supports(case) or _undamped(case) is not None):
        return None
    _warn_slow_modes(case)
    prediction = predict(case.system, case.psd, exceedance=case.exceedance)
    if case.measured is not None:
        _warn_band_misses(case, prediction)
    return prediction


MISSED_FRACTION = 0.1
"""A measured profile whose wavelengths beyond its PSD estimate's band would add more than
this fraction to a wheel's predicted sigma_P² gets a warning (:func:`_warn_band_misses`)."""


def _warn_band_misses(case: Case, prediction: Prediction) -> None:
    """Warn when a measured profile's longer wavelengths, those below the band of its
    Welch estimate (the prediction's band), carry force the prediction leaves out: the
    whole file's periodogram through the case's contact-force response below the band,
    against the predicted m0, per wheel. A 400 m file of 1e-3 sin(x/7) (a 44 m
    wavelength, below the band of its 32 m segments) was predicted at 29.9 N against the
    Monte Carlo's 640 N without a word."""
    from analysis.frequency import bay_averaged, bay_averaged_force_power, frequency_response
    from analysis.profile_psd import whole_file_periodogram

    lo, hi = case.psd.band
    om, G = whole_file_periodogram(case.measured.profile)
    below = om < lo
    if not np.any(below):
        return
    lin = assemble(case.system)
    track = case.system.track
    om, G = om[below], G[below]
    power = (bay_averaged_force_power(lin, track, om) if bay_averaged(track)
             else np.abs(frequency_response(lin, track, om).contact_force) ** 2)
    d_omega = 2.0 * math.pi / case.measured.profile.length
    missed = d_omega * np.sum(power * G[:, None], axis=0)  # [N²] per wheel
    m0 = np.array([w.m0 for w in prediction.wheels])
    ratio = missed / np.where(m0 > 0, m0, np.inf)
    j = int(np.argmax(ratio))
    std = prediction.wheels[j].std
    if ratio[j] > MISSED_FRACTION:
        warnings.warn(
            f"case {case.index}: the measured profile {case.measured.profile.name!r} has "
            f"wavelengths longer than {2.0 * math.pi / lo:.4g} m, below the band "
            f"[{lo:.4g}, {hi:.4g}] rad/m of its PSD estimate that the prediction uses; from "
            f"the whole file's periodogram they would add about {ratio[j]:.3g} times wheel "
            f"{j}'s predicted m0 (sigma_P {std:.4g} N would be about "
            f"{math.sqrt(std ** 2 + missed[j]):.4g} N; the Monte Carlo rides them): the "
            "prediction covers the band only (docs/model.md §3, Measured profiles)",
            stacklevel=3)


def _undamped(case: Case) -> Mode | None:
    """The undamped mode in the excitation band of ``case`` (a vehicle on a track with a
    frequency-domain model and a PSD), else ``None``."""
    if case.psd is None or not has_prediction(case.system):
        return None
    return undamped_mode(assemble(case.system), case.system.track, case.psd.band)


def _warn_slow_modes(case: Case) -> None:
    c = case.system.speed
    warmup = case.run.warmup
    slow = slow_modes(assemble(case.system), case.system.track, case.psd.band, warmup,
                      case.run.distance - warmup)
    if slow:
        m, d = max(slow, key=lambda md: md[1])
        warnings.warn(f"case {case.index}: the mode at {m.frequency:.4g} Hz has damping ratio "
                      f"zeta = {m.zeta:.3g}; its transients decay over c/(zeta omega_n) = "
                      f"{m.decay_length(c):.4g} m against run.warmup = {warmup:g} m: the Monte "
                      f"Carlo is not stationary and its std would fall short of the "
                      f"(stationary) predicted std by about {d:.0%} (more than "
                      f"{STATIONARY_SHORTFALL:.0%}; a longer run.warmup cures it, "
                      "docs/model.md §8)", stacklevel=3)


def _random_supports(case: Case) -> bool:
    variability = case.system.track.support_variability
    return variability is not None and variability.random_supports


def no_prediction_reason(case: Case) -> str:
    """Why :func:`predict_case` gives no prediction for ``case`` (one line, for the JSON
    ``no_prediction`` key and the table)."""
    if isinstance(case.system.train, MovingForces):
        return ("moving forces: the contact force is the prescribed load, sigma_P = 0 "
                "whatever the profile")
    if case.psd is None:
        return "smooth track: no irregularity"
    if case.defects:
        return ("defects: the linear frequency domain has no model of a wheel flat, dipped "
                "joint or hung sleeper")
    if _random_supports(case):
        return ("random supports (pad_cov, ballast_cov, hung_probability): the frequency "
                "domain is of the nominal track")
    mode = _undamped(case)
    if mode is not None:
        return undamped_reason(mode)
    return f"no frequency-domain model of track {case.system.track.model!r} in this version"


def case_json(case: Case, prediction: Prediction | None) -> dict:
    """JSON of a case (docs/campaign.md) with ``index``, ``sweep`` and per wheel ``predicted``."""
    from taichi_rail.system import assemble_vehicle_part

    _, _, static_loads, _ = assemble_vehicle_part(case.system)
    wheels = []
    for j, static in enumerate(static_loads):
        entry = {"wheel": j, "static": float(static)}
        if prediction is not None:
            entry["predicted"] = prediction.wheels[j].to_json()
        wheels.append(entry)
    out = {"index": case.index, "sweep": case.sweep, "wheels": wheels}
    if prediction is None:
        out["no_prediction"] = no_prediction_reason(case)
    return out


def predict_campaign(campaign: Campaign, out: Path | None = None, *,
                     allow_large: bool = False, progress: bool = False) -> dict:
    """Predict every case; with ``out``, write FRF and PSD figures per case and, for every
    swept key, sigma_P against its values (cases differing from case 0 in that key only).
    A train beyond :data:`ensembles.budget.VEHICLE_DOF_BUDGET` is refused unless
    ``allow_large``; ``progress``: a bar of the cases predicted on stderr (1000 cases took
    57 s without a sign of life)."""
    if not allow_large:
        check_model_size(campaign)
    cases = campaign.cases
    if progress:
        from tqdm import tqdm

        cases = tqdm(cases, desc="predict", unit="case", leave=False)
    predictions = [predict_case(c) for c in cases]
    result = {"campaign": campaign.name,
              "cases": [case_json(c, p) for c, p in zip(campaign.cases, predictions, strict=True)]}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        figures = []
        for case, pred in zip(campaign.cases, predictions, strict=True):
            if pred is None:
                continue
            label = ", ".join(f"{k} = {v}" for k, v in case.sweep.items()) or campaign.name
            figures.append(plot_frf(pred, out / f"case{case.index:03d}_frf.png", label))
            figures.append(plot_psd(pred, out / f"case{case.index:03d}_psd.png", label))
        for key, cases in _sweep_groups(campaign).items():
            sel = [(c.sweep[key], predictions[c.index]) for c in cases
                   if predictions[c.index] is not None]
            if len(sel) < 2:
                continue
            values = [v for v, _ in sel]
            if not all(isinstance(v, (int, float)) for v in values):
                continue
            sigma = np.array([[w.std for w in p.wheels] for _, p in sel])
            name = key.replace(".", "_")
            figures.append(plot_sweep(key, values, sigma, out / f"sweep_{name}.png",
                                      f"{campaign.name}: sigma_P vs {key}"))
        result["figures"] = [str(f) for f in figures]
    return result


def _sweep_groups(campaign: Campaign) -> dict[str, list[Case]]:
    """Cases grouped by the single swept key they vary (one-at-a-time sweeps)."""
    groups: dict[str, list[Case]] = {}
    for case in campaign.cases:
        if len(case.sweep) == 1:
            (key,) = case.sweep
            groups.setdefault(key, []).append(case)
    return groups


def format_prediction(result: dict) -> str:
    """Plain-text table of a prediction result."""
    lines = [f"campaign {result['campaign']}: frequency-domain prediction (linearised Hertz)",
             f"{'case':>4s}  {'sweep':34s} {'wheel':>5s} {'static [N]':>11s} {'sigma_P [N]':>11s}"
             f" {'N0 [1/m]':>9s} {'Np [1/m]':>9s} {'beta':>6s} {'P(exceed)':>10s}"]
    for case in result["cases"]:
        sweep = ", ".join(f"{k}={v}" for k, v in case["sweep"].items())[:34]
        for w in case["wheels"]:
            p = w.get("predicted")
            if p is None:
                reason = case.get("no_prediction", "smooth track: no irregularity")
                lines.append(f"{case['index']:4d}  {sweep:34s} {w['wheel']:5d} {w['static']:11.1f}"
                             f"   ({reason})")
                continue
            pe = p.get("p_first_peak_exceeds")
            pe_s = f"{pe:10.4g}" if pe is not None else f"{'-':>10s}"
            lines.append(f"{case['index']:4d}  {sweep:34s} {w['wheel']:5d} {w['static']:11.1f} "
                         f"{p['std']:11.2f} {p['zero_crossings_per_m']:9.4f} "
                         f"{p['peaks_per_m']:9.4f} {p['bandwidth']:6.3f} {pe_s}")
            if "sleeper_passing_rms" in p:
                lines.append(f"{'':40s} = random {p['sigma_P_random']:.2f} N (bay-averaged; "
                             f"N0, Np, beta, P of it) + sleeper passing "
                             f"{p['sleeper_passing_rms']:.1f} N RMS (first harmonic "
                             f"{p['sleeper_passing_first_harmonic']:.1f} N at "
                             f"{p['sleeper_passing_frequency']:.1f} Hz)")
    return "\n".join(lines)
