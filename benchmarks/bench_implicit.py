"""The implicit step against explicit RK4 on the tracks with a mesh, side by side in one run.

``python -m benchmarks implicit [--json] [--threads N] [--realisations R] [--problems a,b]``

Each problem is a shipped campaign's case, shortened (its own vehicle, track, speed, profile
and defects), run through the production path (:func:`ensembles.chunks.run_case`) twice on
the same profiles: ``run.integrator = "rk4"`` at its stability step and the default
(``"auto"``: ``newmark`` at the accuracy step). Reported per problem: the steps, the wall
time of the integration (the kernel warm: each is run once first to compile), the
realisation-steps per second, the speed-up and the accuracy of the implicit step against
RK4 (RK4 at its stability step is converged to far below these differences: it is fourth
order at a step 8-60 times shorter): the relative difference of the pooled sigma_P, of the
mean of the maxima and of the largest maximum, worst wheel.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "ensembles" / "campaigns"

PROBLEMS: dict[str, tuple[str, int, float, float]] = {
    "beam-fd": ("ch5_hertz_linearisation.toml", 3, 140.0, 40.0),
    "beam-fd-fra": ("ch5_hertz_linearisation.toml", 29, 140.0, 40.0),
    "track-on-bridge": ("ch7_track_on_bridge.toml", 4, 0.0, 0.0),
    "fe-discrete": ("ch6_long_run_window.toml", 0, 60.0, 20.0),
    "fe-wheel-flat": ("ch6_wheel_flat.toml", 3, 0.0, 0.0),
}
"""Problem -> (campaign file, case index, distance [m], warm-up [m]; 0: the case's own)."""


def _case(problem: str, integrator: str, realisations: int):
    from ensembles.spec import load_campaign

    path, index, distance, warmup = PROBLEMS[problem]
    case = load_campaign(CAMPAIGNS / path).cases[index]
    run = case.run
    if distance:
        run = dataclasses.replace(run, distance=distance, warmup=warmup)
    if integrator == "auto":  # as the spec resolves it: the track's method
        integrator = case.system.track.DEFAULT_INTEGRATOR
    run = dataclasses.replace(run, integrator=integrator, dt="auto")
    # the case's own size where it is small (the wheel flat's phase grid; the track on the
    # bridge, whose RK4 run costs about a minute per realisation)
    own = problem in ("fe-wheel-flat", "track-on-bridge")
    size = min(realisations, case.ensemble.size) if own else realisations
    ens = dataclasses.replace(case.ensemble, size=size, chunk=size)
    case = dataclasses.replace(case, run=run, ensemble=ens)
    if problem == "fe-discrete":  # the random profile alone (the campaign's dipped joint
        from ensembles.case import Defects  # lies beyond the shortened run)

        case = dataclasses.replace(case, defects=Defects())
    return case


def _timed(case, seed: int):
    from ensembles.case_plan import plan_case
    from ensembles.chunks import run_case

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plan = plan_case(case)
        t = time.perf_counter()
        run_case(case, seed, plan=plan)  # compiles (or loads the cached kernel)
        first = time.perf_counter() - t
        res = run_case(case, seed, plan=plan)
    return plan, res, first


def run_problem(problem: str, realisations: int, seed: int = 1) -> dict:
    """Both integrators on ``problem``: steps, times, rates and the implicit step's
    accuracy (module docstring)."""
    from taichi_rail.integrators import get_integrator

    rows = {}
    for label, integ in (("rk4", "rk4"), ("implicit", "auto")):
        case = _case(problem, integ, realisations)
        plan, res, first = _timed(case, seed)
        seconds = res.timing.get("integration", math.nan)
        R = res.summaries["max"].shape[0]
        rows[label] = dict(integrator=get_integrator(case.run.integrator).name, dt=plan.dt,
                           steps=plan.steps, realisations=R, first_call_s=first,
                           integration_s=seconds, rate=R * plan.steps / seconds,
                           reason=plan.step_choice.reason if plan.step_choice else "stability",
                           unstable=int(res.unstable.sum()), summaries=res.summaries)
    a, b = rows["implicit"]["summaries"], rows["rk4"]["summaries"]
    sig_a = np.sqrt(np.mean(a["rms"] ** 2, axis=0))
    sig_b = np.sqrt(np.mean(b["rms"] ** 2, axis=0))
    accuracy = {
        "sigma_P": float(np.max(np.abs(sig_a / sig_b - 1))),
        "mean_max": float(np.max(np.abs(a["max"].mean(axis=0) / b["max"].mean(axis=0) - 1))),
        "largest_max": float(np.max(np.abs(a["max"].max(axis=0) / b["max"].max(axis=0) - 1))),
        "loss_of_contact_s": float(b["loss_of_contact_time"].sum()),
    }
    for r in rows.values():
        del r["summaries"]
    return dict(problem=problem, case=PROBLEMS[problem][:2], rk4=rows["rk4"],
                implicit=rows["implicit"],
                speedup=rows["rk4"]["integration_s"] / rows["implicit"]["integration_s"],
                step_ratio=rows["rk4"]["steps"] / rows["implicit"]["steps"],
                accuracy=accuracy)


def format_rows(results: list[dict]) -> str:
    """A markdown table of :func:`run_problem` results."""
    out = ["| problem | RK4 dt [s] / steps | implicit dt [s] (rule) / steps | RK4 s | implicit s"
           " | speed-up | rs/s RK4 / implicit | sigma_P diff | mean max diff | largest max diff |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        a, b, acc = r["rk4"], r["implicit"], r["accuracy"]
        out.append(f"| {r['problem']} | {a['dt']:.3g} / {a['steps']} | {b['dt']:.3g} "
                   f"({b['reason']}) / {b['steps']} | {a['integration_s']:.2f} | "
                   f"{b['integration_s']:.2f} | {r['speedup']:.1f}x | {a['rate']:.3g} / "
                   f"{b['rate']:.3g} | {acc['sigma_P']:.2e} | {acc['mean_max']:.2e} | "
                   f"{acc['largest_max']:.2e} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(prog="python -m benchmarks implicit", description=__doc__)
    p.add_argument("--json", action="store_true", help="one JSON document")
    p.add_argument("--threads", type=int, default=None, help="CPU threads")
    p.add_argument("--realisations", type=int, default=16)
    p.add_argument("--problems", default=",".join(PROBLEMS),
                   help=f"comma-separated, of {list(PROBLEMS)}")
    a = p.parse_args(argv)
    names = [n for n in a.problems.split(",") if n]
    unknown = [n for n in names if n not in PROBLEMS]
    if unknown:
        p.error(f"--problems: {unknown} not in {list(PROBLEMS)}")
    from taichi_rail import backend

    backend.init("cpu", threads=a.threads)
    results = []
    for n in names:
        results.append(run_problem(n, a.realisations))
        print(format_rows(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    if a.json:
        print(json.dumps(results, indent=1))
    else:
        print(format_rows(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
