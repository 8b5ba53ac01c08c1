"""Monte Carlo check of the bay-averaged prediction on ``fe-discrete`` (docs/model.md §8).

The case: the Ch. 6 bogie (``bogie-ch6``) on the default ``fe-discrete`` track with the
moving window, linearised Hertz contact, ``fra-fryba`` class 4, no defects. Two runs per
speed on the same time step, warm-up and recording window:

* the **smooth** run (no profile, one realisation, the same step): the deterministic
  sleeper-passing response ``P_det(t)`` of the time domain, mean square ``ms_det`` about the
  static load: the rough case's smooth twin, which :func:`ensembles.chunks.run_case` runs
  with it (:mod:`ensembles.sleeper_passing`);
* the **rough** run (``size`` realisations): ``P = P_det + P_rand`` with ``P_rand`` linear
  in the profile (linear Hertz, no lift-off), so ``E[ms_r] = ms_det + σ_random²`` exactly
  (the cross term has zero mean).

Compared like with like:

* random part: ``mean(ms_r) - ms_det`` against the predicted ``sigma_P_random²``, with
  ``z = (mean(ms_r) - ms_det - sigma_P_random²) / (s / sqrt(R))`` (``s`` the sample
  standard deviation of the ``ms_r``; ``ms_det`` carries no sampling error);
* sleeper passing: ``sqrt(ms_det)`` against the predicted ``sleeper_passing_rms``
  (deterministic, a relative difference);
* total: ``mean(ms_r)`` against the predicted ``std²`` (random + sleeper passing), with the
  same standard error: what ``report`` shows as z.

``scripts/check_fe_discrete_prediction.py`` runs it at 20, 40 and 60 m/s;
tests/ensembles/test_discrete_check.py runs a small version in CI.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

CAMPAIGN = """
[campaign]
name = "fe-discrete-check"
seed = {seed}

[vehicle]
preset = "bogie-ch6"

[track]
model = "fe-discrete"
moving_window = true
{track_keys}

[contact]
model = "hertz-linear"

[irregularity]
psd = "{psd}"
{track_class}

[run]
speed = {speed!r}
distance = {distance!r}
warmup = {warmup!r}
dt = {dt}

[ensemble]
size = {size}
chunk = {chunk}
"""

WARMUP_TIME = 10.0
"""Warm-up [s] before recording: the bogie bounce (about 15 Hz, damping ratio about 0.01)
started by the static initial state decays by e⁻¹⁰ in amplitude over it."""


def campaign_text(speed: float, record: float, size: int, *, smooth: bool = False,
                  dt: float | None = None, seed: int = 16,
                  warmup_time: float = WARMUP_TIME, chunk: int | None = None,
                  track: dict[str, object] | None = None) -> str:
    """The campaign of one run of the check: ``speed`` [m/s], ``record`` [m] recorded after
    a warm-up of ``warmup_time`` [s], ``size`` realisations, smooth rail if ``smooth``, the
    time step ``dt`` [s] (``"auto"`` if ``None``), more ``track`` keys (e.g. the mesh:
    ``taichi_rail.tracks.THESIS_MESH``; booleans, integers and floats)."""
    warmup = warmup_time * speed
    keys = "\n".join(f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v)}"
                     for k, v in (track or {}).items())
    return CAMPAIGN.format(track_keys=keys,
        seed=seed, psd="none" if smooth else "fra-fryba",
        track_class="" if smooth else "track_class = 4", speed=float(speed),
        distance=float(warmup + record), warmup=float(warmup),
        dt='"auto"' if dt is None else repr(float(dt)), size=int(size),
        chunk=int(chunk or size))


def check_speed(speed: float, size: int, record: float, *, seed: int = 16,
                warmup_time: float = WARMUP_TIME, chunk: int | None = None) -> dict:
    """Run the smooth and the rough case at ``speed`` [m/s] and compare with the prediction.

    Parameters
    ----------
    speed: [m/s]. size: realisations of the rough run. record: recorded distance [m].
    seed: campaign seed. warmup_time: warm-up [s]. chunk: realisations per launch.

    Returns
    -------
    ``{"speed", "dt", "realisations", "record", "wheels": [...]}``; per wheel the MC and
    predicted numbers [N, N²] and ``z_random``, ``z_total``, ``sleeper_passing_rel``
    (time-domain smooth RMS over the predicted one, minus 1).
    """
    from .runner import run_case
    from .spec import load_campaign

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rough = load_campaign(campaign_text(speed, record, size, seed=seed,
                                            warmup_time=warmup_time, chunk=chunk))
        res_r = run_case(rough.cases[0], rough.seed)  # with its smooth twin
    if res_r.smooth_rms is None:
        raise RuntimeError(f"no smooth twin for the case at {speed} m/s")
    ok = ~res_r.unstable
    R = int(ok.sum())
    wheels = []
    for j, pred in enumerate(res_r.predicted):
        ms = res_r.summaries["rms"][ok, j] ** 2
        ms_det = float(res_r.smooth_rms[j]) ** 2
        se = float(np.std(ms, ddof=1)) / math.sqrt(R)
        mean = float(np.mean(ms))
        var_random = mean - ms_det
        wheels.append({
            "wheel": j,
            "mc_std": math.sqrt(mean), "mc_random_var": var_random,
            "mc_random_std": math.sqrt(max(var_random, 0.0)), "se_ms": se,
            "mc_sleeper_passing_rms": math.sqrt(ms_det),
            "predicted_std": pred["std"], "predicted_random_std": pred["sigma_P_random"],
            "predicted_sleeper_passing_rms": pred["sleeper_passing_rms"],
            "z_random": (var_random - pred["sigma_P_random"] ** 2) / se,
            "z_total": (mean - pred["std"] ** 2) / se,
            "sleeper_passing_rel": math.sqrt(ms_det) / pred["sleeper_passing_rms"] - 1.0})
    return {"speed": float(speed), "dt": res_r.dt, "realisations": R, "record": record,
            "wheels": wheels}


def format_check(rows: list[dict]) -> str:
    """Plain-text table of :func:`check_speed` results."""
    lines = [f"{'c [m/s]':>7} {'wheel':>5} {'R':>4} {'sigma_rand MC':>13} {'pred':>8} "
             f"{'z_rand':>7} {'SP rms TD':>10} {'SP pred':>9} {'rel':>7} {'std MC':>9} "
             f"{'std pred':>9} {'z_tot':>7}"]
    for row in rows:
        for w in row["wheels"]:
            lines.append(
                f"{row['speed']:7.1f} {w['wheel']:5d} {row['realisations']:4d} "
                f"{w['mc_random_std']:13.2f} {w['predicted_random_std']:8.2f} "
                f"{w['z_random']:7.2f} {w['mc_sleeper_passing_rms']:10.1f} "
                f"{w['predicted_sleeper_passing_rms']:9.1f} {w['sleeper_passing_rel']:7.3f} "
                f"{w['mc_std']:9.1f} {w['predicted_std']:9.1f} {w['z_total']:7.1f}")
    return "\n".join(lines)
