"""The fixed-mesh problems of issue 8: ours against the numpy peer, in one process.

Problems (RK4, ``dt = "auto"``, nonlinear Hertz, fra-fryba class 4 profiles, static start):

* ``fe-discrete``: bogie-ch6 on the 42 m Timoshenko track (352 track DOFs, band 4), 40 m/s;
* ``bridge``: class-181 (10 vehicle DOFs, 4 wheels) crossing the 10 m bridge (48 DOFs,
  band 3), 60 m/s.

Peer: the numpy integrator vectorised over realisations (:mod:`taichi_rail.reference`: the
same equations, dense ``M⁻¹`` by BLAS, the way a numpy user would batch it), checked against
ours over the first steps before it is timed (fewer realisations and steps: it is slower),
both rates in realisation-steps/s. numba, JAX and solve_ivp peers are written for the flat
wagon only (``ensembles/bench.py``); for these problems they are not, and no number is given
for them.

FLOP count per realisation-step (:func:`mesh_flops_per_step`): what the kernel evaluates,
counted from its loops (the band products over 2p + 1 offsets, the support elements, the
shape functions, the two triangular solves, the vehicle products, RK4's four stages and its
bookkeeping, the records); the fraction of the machine's fp64 peak follows with
:func:`benchmarks.bench_wagon.cpu_bound`. The per-lane working set (six (n,) rows of the
state and stage buffers, ~17 kB for fe-discrete) stays in L1/L2, so the memory bound is
not the binding one; the FLOP bound is.

Run: ``python benchmarks/bench_mesh.py [--realisations 256] [--steps 2000] [--json]``, or
``taichi-rail bench --mesh``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PROBLEMS = ("fe-discrete", "bridge")


def mesh_system(problem: str):
    """The :class:`~taichi_rail.system.System` and warm-up distance [m] of a problem."""
    from taichi_rail.contact import HertzContact
    from taichi_rail.system import System
    from taichi_rail.tracks import BridgeTrack, FEDiscreteTrack
    from taichi_rail.vehicles import vehicle_preset

    if problem == "fe-discrete":
        return System(vehicle_preset("bogie-ch6"), FEDiscreteTrack(), HertzContact(), 40.0), 7.0
    if problem == "bridge":
        # warm-up 0: the leading wheel starts at the deck's start, so the check and the
        # timed steps integrate the bridge under load
        return System(vehicle_preset("class-181"), BridgeTrack(), HertzContact(), 60.0), 0.0
    raise ValueError(f"problem = {problem!r} is not known: expected one of {PROBLEMS}")


def mesh_flops_per_step(model, hook) -> int:
    """FLOP per realisation-step of the kernel for ``model`` (counted, see module doc)."""
    nv, nw, nt, p = model.n_v, model.n_w, model.n_t, hook.band
    ns, width = hook.n_s, hook.width
    band = 2 * (2 * p + 1) * (2 if hook.damped else 1) * nt
    supports = 14 * ns
    loads = 40 * nw
    solve = 2 * (2 * p + 1) * nt
    vehicle = 4 * nv * nv + 2 * nv * nw
    contact = (20 + 40 + 5) * nw  # Catmull-Rom profile, rail under the wheel, Hertz law
    stage = band + supports + loads + solve + vehicle + contact + 6 * nt + 4 * nv
    records = 15 * nw + 14 * (hook_record_sleepers(model)) + 40 * nw + 2 * width * hook.n_probe
    return int(4 * stage + 6 * nt + 6 * nv + records)


def hook_record_sleepers(model) -> int:
    lo, hi = model.mesh.record_sleepers
    return max(0, hi - lo)


def _setup(problem: str, R: int, steps: int, seed: int):
    from ensembles.case_plan import plan_case
    from ensembles.runner import initial_state
    from ensembles.sampling import ProfileSampler
    from ensembles.spec import load_campaign

    system, warmup = mesh_system(problem)
    track = system.track.model
    vehicle = {"fe-discrete": "bogie-ch6", "bridge": "class-181"}[problem]
    text = (f'[campaign]\nname = "bench-{problem}"\nseed = {seed}\n[vehicle]\n'
            f'preset = "{vehicle}"\n[track]\nmodel = "{track}"\n[irregularity]\n'
            f'psd = "fra-fryba"\ntrack_class = 4\n[run]\nspeed = {system.speed}\n'
            f'distance = {warmup + 1.0}\nwarmup = {warmup}\n')
    case = load_campaign(text).cases[0]
    plan = plan_case(case)
    model = plan.model
    travel = (steps + 2) * case.system.speed * plan.dt
    sampler = ProfileSampler.for_case(case.psd, 2000, model.wheel_x, travel)
    profiles = sampler.sample(seed, 0, range(R))
    return model, plan.dt, profiles, initial_state(model, profiles)


def run(problem: str, *, realisations: int = 256, steps: int = 2000,
        numpy_realisations: int = 32, numpy_steps: int = 200, check_steps: int = 100,
        seed: int = 1) -> dict:
    """Time ours and the numpy peer on ``problem``; returns a dict of rates and checks."""
    from benchmarks.bench_wagon import cpu_bound
    from taichi_rail import kernels, reference
    from taichi_rail.records import Records

    model, dt, profiles, state0 = _setup(problem, realisations, steps, seed)
    hook = kernels.MeshTrackHook(model)

    def fresh(rows: slice):
        st = state0.copy()
        for name in ("y", "v", "a_prev", "force"):
            setattr(st, name, np.ascontiguousarray(getattr(st, name)[rows]))
        prof = type(profiles)(np.ascontiguousarray(profiles.values[rows]), profiles.dx,
                              profiles.x0)
        R = st.y.shape[0]
        return st, Records.empty(R, model.n_w, n_track=model.n_track_stats), prof

    # check: first check_steps, numpy_realisations rows
    sub = slice(0, numpy_realisations)
    s_ref, r_ref, p_ref = fresh(sub)
    reference.advance(model, "rk4", s_ref, r_ref, p_ref, steps=check_steps, dt=dt)
    s_ker, r_ker, p_ker = fresh(sub)
    t0 = time.perf_counter()
    kernels.advance(model, "rk4", s_ker, r_ker, p_ker, steps=check_steps, dt=dt)
    first_call = time.perf_counter() - t0
    err = float(np.max(np.abs(s_ker.force - s_ref.force)) / np.max(model.static_loads))
    # ours, timed
    s, r, p = fresh(slice(0, realisations))
    kernels.advance(model, "rk4", s, r, p, steps=1, dt=dt)
    t0 = time.perf_counter()
    kernels.advance(model, "rk4", s, r, p, steps=steps, dt=dt)
    ours = realisations * steps / (time.perf_counter() - t0)
    # numpy, timed
    s, r, p = fresh(sub)
    t0 = time.perf_counter()
    reference.advance(model, "rk4", s, r, p, steps=numpy_steps, dt=dt)
    peer = numpy_realisations * numpy_steps / (time.perf_counter() - t0)
    flops = mesh_flops_per_step(model, hook)
    bound = cpu_bound()
    return {"problem": problem, "n_v": model.n_v, "n_t": model.n_t, "n_w": model.n_w,
            "band": hook.band, "dt": dt, "realisations": realisations, "steps": steps,
            "taichi_realisation_steps_per_s": ours,
            "numpy_realisation_steps_per_s": peer, "ratio_ours_over_numpy": ours / peer,
            "first_call_s": first_call, "check_max_rel_error": err,
            "flops_per_step": flops,
            "flop_bound_fraction": ours * flops / bound["peak_vector_flops"],
            "scalar_bound_fraction": ours * flops / bound["peak_scalar_flops"],
            "machine": bound}


def format_results(rows: list[dict]) -> str:
    """A Markdown table of :func:`run` results."""
    out = ["| problem | DOFs (vehicle + track) | taichi [real.-steps/s] | numpy | ours/numpy "
           "| FLOP/step | % fp64 bound (vector / scalar) | first call [s] | check |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['problem']} | {r['n_v']} + {r['n_t']} | "
                   f"{r['taichi_realisation_steps_per_s']:.3g} | "
                   f"{r['numpy_realisation_steps_per_s']:.3g} | "
                   f"{r['ratio_ours_over_numpy']:.1f} | {r['flops_per_step']} | "
                   f"{100 * r['flop_bound_fraction']:.2f} / "
                   f"{100 * r['scalar_bound_fraction']:.1f} | {r['first_call_s']:.1f} | "
                   f"{r['check_max_rel_error']:.1e} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--problems", default=",".join(PROBLEMS))
    a.add_argument("--realisations", type=int, default=256)
    a.add_argument("--steps", type=int, default=2000)
    a.add_argument("--numpy-realisations", type=int, default=32)
    a.add_argument("--numpy-steps", type=int, default=200)
    a.add_argument("--json", action="store_true")
    args = a.parse_args(argv)
    rows = [run(pb, realisations=args.realisations, steps=args.steps,
                numpy_realisations=args.numpy_realisations, numpy_steps=args.numpy_steps)
            for pb in args.problems.split(",") if pb]
    print(json.dumps(rows, indent=1, default=float) if args.json else format_results(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
