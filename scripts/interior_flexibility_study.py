"""What ``fe-discrete``'s ``interior_flexibility`` costs and changes (docs/model.md §5.4).

Three measurements, each with and without the option, printed as Markdown tables:

* ``cost``: the kernel's wall time per realisation-step for bogie-ch6 on the default mesh
  (16 realisations, RK4 and Newmark, a warm second launch; both variants in one process,
  so on the same machine);
* ``passing``: the sleeper-passing RMS of the contact force at 40 m/s for
  ``elements_per_bay`` 2, 4, 6, 8: the exact periodic steady state
  (:func:`analysis.periodic_passing.periodic_sleeper_passing`) and the time domain's smooth
  run (``ensembles.discrete_check``'s campaign: hertz-linear, moving window, 2 s warm-up,
  30 m recorded);
* ``flat``: the wheel-flat peak of ``ch6_wheel_flat.toml`` at 40 m/s (12 impact phases
  across the bay, nonlinear Hertz, the step rule's Newmark step) for the same meshes: the
  largest and smallest peak over the phases and their mean.

Usage (from the checkout root)::

    PYTHONPATH=. python scripts/interior_flexibility_study.py [cost] [passing] [flat]
        [--elements 2 4 6 8]
"""

from __future__ import annotations

import argparse
import time
import warnings
from importlib import resources

import numpy as np


def kernel_cost(steps: int = 2000, R: int = 16) -> list[tuple[str, bool, float]]:
    """``(integrator, option, µs per realisation-step)`` for bogie-ch6 at 40 m/s on the
    default mesh (a launch of ``steps`` after a compiling one)."""
    from taichi_rail import fixed_mesh_model, kernels
    from taichi_rail.co_moving_model import EnsembleState, ProfileGrid
    from taichi_rail.contact import HertzContact
    from taichi_rail.integrators import stable_dt_for
    from taichi_rail.records import Records
    from taichi_rail.system import System
    from taichi_rail.tracks.fe_discrete import FEDiscreteTrack
    from taichi_rail.vehicles import vehicle_preset

    out, prof_x0 = [], 4.0
    for integ in ("rk4", "newmark"):
        for flag in (False, True):
            model = fixed_mesh_model.build_mesh_model(
                System(vehicle_preset("bogie-ch6"), FEDiscreteTrack(interior_flexibility=flag),
                       HertzContact(), 40.0), x_lead0=11.0)
            dt = stable_dt_for(fixed_mesh_model.max_frequency(model), "rk4")
            n = int((prof_x0 + (steps + 50) * dt * 40.0) / 0.05) + 8
            x = np.arange(n) * 0.05
            prof = ProfileGrid(np.ascontiguousarray(
                np.tile(1e-4 * np.sin(2 * np.pi * x / 0.9), (R, 1))), 0.05, prof_x0)
            xi0 = prof.at(np.broadcast_to(prof.x0 + model.wheel_x, (R, 2)).copy())
            y = np.ascontiguousarray(fixed_mesh_model.static_equilibrium(model, xi0))
            P = np.ascontiguousarray(model.contact_forces(y, xi0))
            best = np.inf
            for k in range(3):  # the first compiles
                st = EnsembleState(y.copy(), np.zeros_like(y), np.zeros_like(y), P.copy())
                rec = Records.empty(R, 2, n_track=model.n_track_stats)
                t0 = time.perf_counter()
                kernels.advance(model, integ, st, rec, prof, steps=steps if k else 10, dt=dt)
                if k:
                    best = min(best, time.perf_counter() - t0)
            out.append((integ, flag, 1e6 * best / (steps * R)))
    return out


def _case(text: str):
    from ensembles.spec import load_campaign

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_campaign(text).cases[0]


def _with(text: str, anchor: str, elements: int, flag: bool) -> str:
    extra = f"\nelements_per_bay = {elements}"
    if flag:
        extra += "\ninterior_flexibility = true"
    return text.replace(anchor, anchor + extra, 1)


def sleeper_passing(elements: tuple[int, ...], speed: float = 40.0) -> list[tuple]:
    """``(epb, option, periodic rms (2,), time-domain rms (2,))`` [N]."""
    from analysis import periodic_passing as pp
    from ensembles.discrete_check import campaign_text
    from ensembles.runner import run_case
    from taichi_rail.system import assemble

    rows = []
    for epb in elements:
        for flag in (False, True):
            text = campaign_text(speed, 30.0, 1, smooth=True, warmup_time=2.0)
            case = _case(_with(text, "moving_window = true", epb, flag))
            per = pp.periodic_sleeper_passing(assemble(case.system), case.system.track)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = run_case(case, 16)
            rows.append((epb, flag, np.array([w.rms for w in per]),
                         np.asarray(res.summaries["rms"][0])))
    return rows


def wheel_flat(elements: tuple[int, ...], speed: float = 40.0) -> list[tuple]:
    """``(epb, option, peaks (12,) [N], static [N], wall s)`` of ch6_wheel_flat at
    ``speed``."""
    from ensembles.runner import run_case

    text = resources.files("ensembles.campaigns").joinpath("ch6_wheel_flat.toml").read_text()
    text = text.split("[sweep]")[0].replace("speed = 40.0", f"speed = {float(speed)!r}")
    rows = []
    for epb in elements:
        for flag in (False, True):
            case = _case(_with(text, 'model = "fe-discrete"', epb, flag))
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = run_case(case, 63)
            rows.append((epb, flag, np.asarray(res.summaries["max"][:, 0]),
                         float(res.static[0]), time.perf_counter() - t0))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["cost", "passing", "flat"])
    ap.add_argument("--elements", type=int, nargs="+", default=[2, 4, 6, 8])
    args = ap.parse_args(argv)
    epbs = tuple(args.elements)
    if "cost" in args.parts:
        print("| integrator | interior flexibility | µs per realisation-step |\n|---|---|---|")
        for integ, flag, us in kernel_cost():
            print(f"| {integ} | {flag} | {us:.3f} |", flush=True)
    if "passing" in args.parts:
        print("\n| elements_per_bay | interior flexibility | periodic RMS front, rear [N] "
              "| time domain [N] | periodic / time − 1 |\n|---|---|---|---|---|")
        for epb, flag, per, td in sleeper_passing(epbs):
            rel = per / td - 1.0
            print(f"| {epb} | {flag} | {per[0]:.0f}, {per[1]:.0f} | {td[0]:.0f}, {td[1]:.0f} "
                  f"| {100 * rel[0]:+.2f} %, {100 * rel[1]:+.2f} % |", flush=True)
    if "flat" in args.parts:
        print("\n| elements_per_bay | interior flexibility | peak / static: max, min, mean "
              "over 12 phases | wall [s] |\n|---|---|---|---|")
        for epb, flag, peaks, static, wall in wheel_flat(epbs):
            r = peaks / static
            print(f"| {epb} | {flag} | {r.max():.3f}, {r.min():.3f}, {r.mean():.3f} "
                  f"| {wall:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
