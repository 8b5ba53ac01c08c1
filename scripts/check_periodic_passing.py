"""Sleeper passing on ``fe-discrete``: time domain against the first-order and the exact
periodic frequency-domain predictions.

bogie-ch6 on the default track (moving window), linearised Hertz, smooth rail: the case of
``ensembles.discrete_check`` without a profile. Per speed and wheel it prints the RMS of
``P - P_s`` [N] of one smooth time-domain realisation (the smooth twin: ``--warmup`` seconds,
then ``--record`` metres recorded), the first-order prediction
(:func:`analysis.frequency.sleeper_passing`), the periodic steady state
(:func:`analysis.periodic_passing.periodic_sleeper_passing`), the relative error of each
prediction (``predicted / time domain - 1``) and the wall time of each of the three.

Usage (from a source checkout)::

    PYTHONPATH=. python scripts/check_periodic_passing.py [--speeds 20 40 60]
        [--record 60] [--warmup 10] [--json out.json]

Exits 1 if a periodic prediction is 3 % or more from the time domain.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

TOLERANCE = 0.03
"""Largest accepted relative error of the periodic prediction."""


def time_domain_rms(speed: float, record: float, warmup_time: float) -> tuple[list[float], float]:
    """RMS of ``P - P_s`` per wheel [N] of the smooth case at ``speed`` [m/s] (one
    realisation, ``record`` [m] after ``warmup_time`` [s]) and its wall time [s]."""
    from ensembles.discrete_check import campaign_text
    from ensembles.runner import run_case
    from ensembles.spec import load_campaign

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        camp = load_campaign(campaign_text(speed, record, 1, smooth=True,
                                           warmup_time=warmup_time))
        res = run_case(camp.cases[0], camp.seed)
    if res.unstable.any():
        raise RuntimeError(f"the smooth run at {speed} m/s is unstable")
    return [float(v) for v in res.summaries["rms"][0]], time.perf_counter() - t0


def predictions(speed: float, harmonics: int | None = None) -> dict:
    """First-order and periodic sleeper-passing RMS per wheel [N] at ``speed`` [m/s] and
    their wall times [s] (each includes its own set-up: receptances, Bloch cell)."""
    from analysis.frequency import sleeper_passing
    from analysis.periodic_passing import periodic_sleeper_passing
    from ensembles.discrete_check import campaign_text
    from ensembles.spec import load_campaign
    from taichi_rail.system import assemble

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case = load_campaign(campaign_text(speed, 100.0, 1, smooth=True)).cases[0]
    lin = assemble(case.system)
    track = case.system.track
    t0 = time.perf_counter()
    first = sleeper_passing(lin, track, harmonics)
    t1 = time.perf_counter()
    new = periodic_sleeper_passing(lin, track, harmonics)
    t2 = time.perf_counter()
    return {"first_order": [w.rms for w in first], "first_order_s": t1 - t0,
            "periodic": [w.rms for w in new], "periodic_s": t2 - t1,
            "harmonics": len(new[0].amplitudes), "frequency": new[0].frequency}


def check(speed: float, record: float, warmup_time: float) -> dict:
    """One speed's row: time domain, both predictions, errors and times."""
    td, td_s = time_domain_rms(speed, record, warmup_time)
    row = {"speed": speed, "record": record, "warmup_time": warmup_time,
           "time_domain": td, "time_domain_s": td_s, **predictions(speed)}
    row["first_order_rel"] = [p / t - 1.0 for p, t in zip(row["first_order"], td, strict=True)]
    row["periodic_rel"] = [p / t - 1.0 for p, t in zip(row["periodic"], td, strict=True)]
    return row


def format_rows(rows: list[dict]) -> str:
    """Plain-text table of :func:`check` rows."""
    lines = [f"{'c [m/s]':>7} {'wheel':>5} {'TD [N]':>9} {'first [N]':>10} {'rel':>8} "
             f"{'periodic [N]':>12} {'rel':>8} {'N':>4} {'TD [s]':>7} {'first [s]':>9} "
             f"{'periodic [s]':>12}"]
    for r in rows:
        for j, td in enumerate(r["time_domain"]):
            lines.append(
                f"{r['speed']:7.1f} {('front', 'rear')[j] if len(r['time_domain']) == 2 else j:>5} "
                f"{td:9.1f} {r['first_order'][j]:10.1f} {100 * r['first_order_rel'][j]:+7.2f}% "
                f"{r['periodic'][j]:12.1f} {100 * r['periodic_rel'][j]:+7.2f}% "
                f"{r['harmonics']:4d} {r['time_domain_s']:7.1f} {r['first_order_s']:9.2f} "
                f"{r['periodic_s']:12.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[20.0, 40.0, 60.0],
                    help="speeds [m/s]")
    ap.add_argument("--record", type=float, default=60.0, help="recorded distance [m]")
    ap.add_argument("--warmup", type=float, default=10.0, help="warm-up [s]")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    args = ap.parse_args(argv)
    rows = []
    for c in args.speeds:
        rows.append(check(c, args.record, args.warmup))
        print(format_rows(rows[-1:]), flush=True)
    print("\nrel = predicted / time domain - 1")
    print(format_rows(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    bad = [e for r in rows for e in r["periodic_rel"] if not abs(e) < TOLERANCE]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
