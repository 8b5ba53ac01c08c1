"""Throughput of the ensemble kernel: flat wagon on discrete masses (thesis Ch. 4).

4096 realisations, RK4, nonlinear Hertz, fra-fryba class 4 profiles, 40 m/s, CPU. Measures
realisation-steps per second of the Taichi kernel and, in the same run, of the numpy
reference integrator vectorised over the same 4096 realisations; prints their ratio, the
share of profile sampling in a full run of one chunk, the FLOP-per-step estimate and the
machine's fp64 bound from /proc/cpuinfo.

Run (in the checkout root): ``python -m benchmarks wagon [--threads N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import time

import numpy as np

from ensembles.sampling import ProfileSampler
from taichi_rail import (
    HertzContact,
    System,
    assemble,
    backend,
    kernels,
    make_psd,
    reference,
    vehicle_preset,
)
from taichi_rail.co_moving_model import EnsembleState, build_model
from taichi_rail.integrators import stable_dt
from taichi_rail.records import Records
from taichi_rail.tracks import DiscreteMassTrack


def flops_per_step(n_v: int, n_t: int, n_w: int) -> int:
    """Floating-point operations of one RK4 step of one realisation (count of + - * /, a
    sqrt and a max counted as one each; address arithmetic not counted).

    acceleration: 4 n_v² (two mat-vecs, multiply-add) + 2 n_v n_w (contact forces on the
    vehicle) + 6 n_t (track springs, dampers, contact); contact force per wheel: 4 for the
    position, 16 for Catmull-Rom, 2 for the compression, 4 for the Hertz law; four of each
    per step; stage updates 4 n x 3 stages + 12 n for the final combination (n = n_v + n_t);
    recording 10 per wheel.
    """
    n = n_v + n_t
    accel = 4 * n_v**2 + 2 * n_v * n_w + 6 * n_t
    contact = 26 * n_w
    return 4 * accel + 4 * contact + 12 * n + 12 * n + 10 * n_w


def cpu_bound(threads: int | None = None) -> dict:
    """fp64 peak of ``threads`` cores (default: all this process may use), from the
    /proc/cpuinfo flags (AVX-512 / AVX2 lanes, FMA) and the reported clock."""
    text = open("/proc/cpuinfo").read()
    flags = set(re.search(r"^flags\s*:\s*(.*)$", text, re.M).group(1).split())
    mhz = float(re.search(r"^cpu MHz\s*:\s*([\d.]+)", text, re.M).group(1))
    model = re.search(r"^model name\s*:\s*(.*)$", text, re.M).group(1)
    lanes = 8 if "avx512f" in flags else 4 if "avx2" in flags else 2
    fma = 2 if "fma" in flags else 1
    cores = min(threads or len(os.sched_getaffinity(0)), len(os.sched_getaffinity(0)))
    # two FMA pipes per core assumed (Skylake-SP and later server cores)
    per_core_vector = 2 * lanes * fma * mhz * 1e6
    per_core_scalar = 2 * fma * mhz * 1e6
    return {"model": model, "cores": cores, "mhz": mhz, "simd_lanes_fp64": lanes,
            "peak_vector_flops": cores * per_core_vector,
            "peak_scalar_flops": cores * per_core_scalar}


def main(argv: list[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks wagon",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--realisations", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=4000, help="Taichi steps timed")
    parser.add_argument("--numpy-steps", type=int, default=200, help="numpy steps timed")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    settings = backend.init("cpu", args.threads)
    R = args.realisations
    system = System(vehicle_preset("flat-wagon"), DiscreteMassTrack(), HertzContact(), 40.0)
    lin = assemble(system)
    model = build_model(system)
    dt = stable_dt(lin, "rk4")
    steps = args.steps
    travel = (steps + args.numpy_steps + 10) * dt * system.speed
    sampler = ProfileSampler.for_case(make_psd("fra-fryba", 4), 2000, model.wheel_x, travel)

    t0 = time.perf_counter()
    profiles = sampler.sample(1, 0, range(R))
    xi0 = profiles.at(np.broadcast_to(profiles.x0 + model.wheel_x, (R, model.n_w)).copy())
    state0 = EnsembleState.at_rest(model, xi0)
    t_sampling = time.perf_counter() - t0

    def fresh():
        return state0.copy(), Records.empty(R, model.n_w, record_from=0)

    # compile and warm up
    s, r = fresh()
    kernels.advance(model, "rk4", s, r, profiles, steps=10, dt=dt)
    s, r = fresh()
    t0 = time.perf_counter()
    kernels.advance(model, "rk4", s, r, profiles, steps=steps, dt=dt)
    t_taichi = time.perf_counter() - t0
    s_np, r_np = fresh()
    t0 = time.perf_counter()
    reference.advance(model, "rk4", s_np, r_np, profiles, steps=args.numpy_steps, dt=dt)
    t_numpy = time.perf_counter() - t0

    rate_ti = R * steps / t_taichi
    rate_np = R * args.numpy_steps / t_numpy
    flops = flops_per_step(model.n_v, model.n_t, model.n_w)
    bound = cpu_bound(args.threads)
    # share of sampling in a whole run of this case (1500 m at 40 m/s, the thesis campaign)
    full_steps = int(np.ceil(1500.0 / (system.speed * dt)))
    full_sampler = ProfileSampler.for_case(make_psd("fra-fryba", 4), 2000, model.wheel_x,
                                           1500.0)
    t0 = time.perf_counter()
    full_sampler.sample(1, 0, range(256))
    t_sample_256 = time.perf_counter() - t0
    t_integrate_256 = 256 * full_steps / rate_ti
    result = {
        "case": "flat-wagon, discrete-masses, nonlinear Hertz, RK4, 40 m/s, fra-fryba 4",
        "backend": settings.resolved, "threads": settings.threads or bound["cores"],
        "realisations": R, "dt": dt, "flops_per_step": flops,
        "taichi_realisation_steps_per_s": rate_ti,
        "numpy_realisation_steps_per_s": rate_np, "ratio": rate_ti / rate_np,
        "taichi_gflops": rate_ti * flops / 1e9,
        "fraction_of_vector_peak": rate_ti * flops / bound["peak_vector_flops"],
        "fraction_of_scalar_peak": rate_ti * flops / bound["peak_scalar_flops"],
        "cpu": bound, "sampling_and_equilibrium_s_4096": t_sampling,
        "sampling_share_of_1500m_run": t_sample_256 / (t_sample_256 + t_integrate_256),
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"{result['case']}, {R} realisations, dt = {dt:.4g} s, "
          f"{result['threads']} thread(s) on {bound['model']}")
    print(f"  Taichi ({settings.resolved}):  {rate_ti:.4g} realisation-steps/s")
    print(f"  numpy reference: {rate_np:.4g} realisation-steps/s")
    print(f"  ratio Taichi/numpy: {rate_ti / rate_np:.1f}")
    print(f"  FLOP per realisation-step (estimate): {flops}  ->  "
          f"{result['taichi_gflops']:.2f} GFLOP/s")
    print(f"  fp64 bound: {bound['peak_vector_flops'] / 1e9:.1f} GFLOP/s vector "
          f"({bound['cores']} cores x {bound['mhz']:.0f} MHz x {bound['simd_lanes_fp64']} lanes"
          f" x 2 FMA x 2 pipes), {bound['peak_scalar_flops'] / 1e9:.1f} GFLOP/s scalar; "
          f"kernel at {100 * result['fraction_of_vector_peak']:.1f} % / "
          f"{100 * result['fraction_of_scalar_peak']:.1f} %")
    print(f"  profile sampling share of a 1500 m run (chunk of 256): "
          f"{100 * result['sampling_share_of_1500m_run']:.1f} %")


if __name__ == "__main__":
    main()
