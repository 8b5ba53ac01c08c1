"""The fixed-mesh benchmark problems: ours against numpy, numba and JAX, in one process.

Problems (RK4, ``dt = "auto"``, nonlinear Hertz, fra-fryba class 4 profiles, static start):

* ``fe-discrete``: bogie-ch6 on the 42 m Timoshenko track (352 track DOFs, band 4), 40 m/s;
* ``bridge``: class-181 (10 vehicle DOFs, 4 wheels) crossing the 10 m bridge (48 DOFs,
  band 3), 60 m/s.

Peers, each checked against the numpy reference over the first ``check_steps`` steps
(``numpy_realisations`` rows: max |P - P_ref| / max static load < 1e-8, else "check failed"
and no time) before it is timed:

* numpy: the integrator vectorised over realisations (:mod:`taichi_rail.reference`: the same
  equations, dense ``M⁻¹`` by BLAS, the way a numpy user would batch it), timed on fewer
  realisations and steps (it is slower), with ``--numpy-blas-threads`` OpenBLAS threads
  (default: as loaded; on a shared machine 1 avoids the spin-waits of a busy core);
* numba (:mod:`benchmarks.peers.mesh_numba`): ``@njit(parallel=True)``, ``prange`` over
  realisations, plain loops (band products, supports, shape functions, banded Cholesky);
* JAX (:mod:`benchmarks.peers.mesh_jax`): ``vmap`` over realisations, ``lax.fori_loop`` over
  steps, ``jit``, CPU, fp64; the mass solved by the dense ``M⁻¹`` matvec.

ours, numba and JAX are timed on the same realisations and steps, best of ``repeats`` calls
after a first (compiling) call (numpy: best of ``repeats`` on its own rows and steps);
"first call" is the check call (compilation, or its load from a cache, plus ``check_steps``
steps; JAX compiles again for the timed shape: ``{peer}_warmup_s``). All rates in
realisation-steps/s; the ratios are ours / peer. Threads: ``--threads`` sets Taichi's and
numba's; JAX's XLA CPU runtime decides its own (the vmapped loop runs on one core). "cores
used": process CPU time over wall time of the best timed call (on a shared machine, what
the others left).

FLOP count per realisation-step (:func:`mesh_flops_per_step`): what the kernel evaluates,
counted from its loops (the band products over 2p + 1 offsets, the support elements, the
shape functions, the two triangular solves, the vehicle products, RK4's four stages and its
bookkeeping, the records); the fraction of the machine's fp64 peak follows with
:func:`benchmarks.bench_wagon.cpu_bound`. The per-lane working set (six (n,) rows of the
state and stage buffers, ~17 kB for fe-discrete) stays in L1/L2, so the memory bound is
not the binding one; the FLOP bound is.

Run (in the checkout root): ``python -m benchmarks mesh [--realisations 256] [--steps 2000]
[--threads N] [--numpy-blas-threads N] [--peers numba,jax] [--repeats 2] [--json]``, or
``taichi-rail bench --mesh``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

PROBLEMS = ("fe-discrete", "bridge")
PEERS = ("numba", "jax")
CHECK_TOLERANCE = 1e-8
"""Max |P - P_ref| / max static load of a peer's check."""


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
    # the kernel generates the vehicle products for their nonzero pattern only
    nnz_kc = int(np.count_nonzero((model.A_K != 0) | (model.A_C != 0))) if nv else 0
    nnz_w = int(np.count_nonzero(model.W)) if nv else 0
    vehicle = 4 * nnz_kc + 2 * nnz_w
    contact = (20 + 40 + 5) * nw  # Catmull-Rom profile, rail under the wheel, Hertz law
    stage = band + supports + loads + solve + vehicle + contact + 6 * nt + 4 * nv
    lo, hi = model.mesh.record_sleepers
    records = 15 * nw + 14 * max(0, hi - lo) + 40 * nw + 2 * width * hook.n_probe
    return int(4 * stage + 6 * nt + 6 * nv + records)


def _setup(problem: str, R: int, steps: int, seed: int):
    from ensembles.case_plan import plan_case
    from ensembles.sampling import ProfileSampler
    from ensembles.spec import load_campaign
    from taichi_rail.realisation_inputs import initial_state

    system, warmup = mesh_system(problem)
    track = system.track.model
    vehicle = {"fe-discrete": "bogie-ch6", "bridge": "class-181"}[problem]
    text = (f'[campaign]\nname = "bench-{problem}"\nseed = {seed}\n[vehicle]\n'
            f'preset = "{vehicle}"\n[track]\nmodel = "{track}"\n[irregularity]\n'
            f'psd = "fra-fryba"\ntrack_class = 4\n[run]\nspeed = {system.speed}\n'
            f'distance = {warmup + 1.0}\nwarmup = {warmup}\nintegrator = "rk4"\n')
    case = load_campaign(text).cases[0]
    plan = plan_case(case)
    model = plan.model
    travel = (steps + 2) * case.system.speed * plan.dt
    sampler = ProfileSampler.for_case(case.psd, 2000, model.wheel_x, travel)
    profiles = sampler.sample(seed, 0, range(R))
    return model, plan.dt, profiles, initial_state(model, profiles)


def fresh_rows(model, state0, profiles, rows: slice):
    """``(state, empty records, profiles)`` of realisations ``rows`` of a problem, copies."""
    from taichi_rail.records import Records

    st = state0.copy()
    for name in ("y", "v", "a_prev", "force"):
        setattr(st, name, np.ascontiguousarray(getattr(st, name)[rows]))
    if st.support is not None:  # per-realisation ballast factors (hung sleepers)
        st.support = np.ascontiguousarray(st.support[rows])
    phase = None if profiles.flat_phase is None else profiles.flat_phase[rows]
    prof = type(profiles)(np.ascontiguousarray(profiles.values[rows]), profiles.dx,
                          profiles.x0, phase, profiles.flat_shape)
    R = st.y.shape[0]
    return st, Records.empty(R, model.n_w, n_track=getattr(model, "n_track_stats", 1)), prof


def blas_threads(n: int | None) -> int | None:
    """Set the threads of the OpenBLAS libraries loaded in this process (numpy's) to ``n``
    (``None``: leave them); returns the previous count, ``None`` where none was found.
    (Two OpenBLAS threads on a machine whose other core is busy run ~10x slower than one.)"""
    import ctypes

    try:
        with open("/proc/self/maps") as f:
            paths = sorted({ln.split()[-1] for ln in f if "openblas" in ln.lower()
                            and ln.split()[-1].startswith("/")})
    except OSError:
        return None
    before = None
    for path in paths:
        lib = ctypes.CDLL(path)
        for prefix, suffix in (("scipy_openblas", "64_"), ("scipy_openblas", ""),
                               ("openblas", "64_"), ("openblas", "")):
            get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
            put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
            if get is None or put is None:
                continue
            get.restype = ctypes.c_int
            before = int(get()) if before is None else before
            if n is not None:
                put(ctypes.c_int(n))
            break
    return before


def peer_module(name: str):
    """The module of a fixed-mesh peer (``run``, ``unavailable``)."""
    if name == "numba":
        from benchmarks.peers import mesh_numba as mod
    elif name == "jax":
        from benchmarks.peers import mesh_jax as mod
    else:
        raise ValueError(f"peer = {name!r} is not known: expected one of {PEERS}")
    return mod


def run(problem: str, *, realisations: int = 256, steps: int = 2000,
        numpy_realisations: int = 32, numpy_steps: int = 200, check_steps: int = 100,
        seed: int = 1, peers: tuple[str, ...] = PEERS, repeats: int = 2,
        threads: int | None = None, numpy_blas_threads: int | None = None) -> dict:
    """Time ours, the numpy peer and ``peers`` on ``problem``; returns a dict of rates and
    checks (a peer that is missing or fails its check has a status and no rate)."""
    from benchmarks.bench_wagon import cpu_bound
    from taichi_rail import backend, kernels, reference

    if threads is not None:
        backend.init("cpu", threads)
    model, dt, profiles, state0 = _setup(problem, realisations, steps, seed)
    hook = kernels.MeshTrackHook(model)
    static = float(np.max(model.static_loads))

    def fresh(rows: slice):
        return fresh_rows(model, state0, profiles, rows)

    # check: first check_steps, numpy_realisations rows
    sub, full = slice(0, numpy_realisations), slice(0, realisations)
    s_ref, r_ref, p_ref = fresh(sub)
    reference.advance(model, "rk4", s_ref, r_ref, p_ref, steps=check_steps, dt=dt)
    s_ker, r_ker, p_ker = fresh(sub)
    t0 = time.perf_counter()
    kernels.advance(model, "rk4", s_ker, r_ker, p_ker, steps=check_steps, dt=dt)
    first_call = time.perf_counter() - t0
    err = float(np.max(np.abs(s_ker.force - s_ref.force)) / static)
    # ours, timed (best of repeats, after the check call compiled it)
    best, cores = np.inf, None
    for _ in range(repeats):
        s, r, p = fresh(full)
        c0, t0 = time.process_time(), time.perf_counter()
        kernels.advance(model, "rk4", s, r, p, steps=steps, dt=dt)
        wall = time.perf_counter() - t0
        if wall < best:
            best, cores = wall, (time.process_time() - c0) / wall
    ours = realisations * steps / best
    # numpy, timed (best of repeats), with numpy_blas_threads BLAS threads
    before = blas_threads(numpy_blas_threads)
    blas = blas_threads(None)
    best = np.inf
    try:
        for _ in range(repeats):
            s, r, p = fresh(sub)
            t0 = time.perf_counter()
            reference.advance(model, "rk4", s, r, p, steps=numpy_steps, dt=dt)
            best = min(best, time.perf_counter() - t0)
    finally:
        if numpy_blas_threads is not None and before is not None:
            blas_threads(before)
    peer = numpy_realisations * numpy_steps / best
    flops = mesh_flops_per_step(model, hook)
    bound = cpu_bound(threads)
    out = {"problem": problem, "n_v": model.n_v, "n_t": model.n_t, "n_w": model.n_w,
           "band": hook.band, "dt": dt, "realisations": realisations, "steps": steps,
           "repeats": repeats, "threads": threads,
           "taichi_realisation_steps_per_s": ours,
           "numpy_realisation_steps_per_s": peer, "ratio_ours_over_numpy": ours / peer,
           "numpy_blas_threads": blas,
           "first_call_s": first_call, "check_max_rel_error": err, "cores_used": cores,
           "flops_per_step": flops,
           "flop_bound_fraction": ours * flops / bound["peak_vector_flops"],
           "scalar_bound_fraction": ours * flops / bound["peak_scalar_flops"],
           "machine": bound, "pack": backend.pack_size(model.n_w)}
    for name in peers:
        out.update(_time_peer(name, model, dt, fresh, sub, full, s_ref.force, static,
                              check_steps, steps, repeats, ours, threads))
    out["load_average"] = list(os.getloadavg())  # 1, 5, 15 min, at the end of the run
    return out


def _time_peer(name: str, model, dt: float, fresh, sub: slice, full: slice,
               force_ref: np.ndarray, static: float, check_steps: int, steps: int,
               repeats: int, ours: float, threads: int | None) -> dict:
    """Check and time one peer; its entries of :func:`run`'s dict (``{name}_…``)."""
    res = {f"{name}_status": "ok", f"{name}_realisation_steps_per_s": None,
           f"ratio_ours_over_{name}": None, f"{name}_first_call_s": None,
           f"{name}_warmup_s": None, f"{name}_check_max_rel_error": None,
           f"{name}_cores_used": None}
    mod = peer_module(name)
    why = mod.unavailable()
    if why:
        res[f"{name}_status"] = why
        return res
    if name == "numba" and threads is not None:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        s, _, p = fresh(sub)
        t0 = time.perf_counter()
        P, _ = mod.run(model, s, p, check_steps, dt)
        res[f"{name}_first_call_s"] = time.perf_counter() - t0
        err = float(np.max(np.abs(P - force_ref)) / static)
        res[f"{name}_check_max_rel_error"] = err
        if not err < CHECK_TOLERANCE:
            res[f"{name}_status"] = "check failed"
            return res
        s, _, p = fresh(full)
        t0 = time.perf_counter()
        mod.run(model, s, p, 1, dt)  # compiles for the timed shape (JAX)
        res[f"{name}_warmup_s"] = time.perf_counter() - t0
        best = np.inf
        for _ in range(repeats):
            c0, t0 = time.process_time(), time.perf_counter()
            seconds = mod.run(model, s, p, steps, dt)[1]
            cpu = time.process_time() - c0
            if seconds < best:
                best, cores = seconds, cpu / (time.perf_counter() - t0)
    except Exception as exc:  # a peer's failure is a result, not the benchmark's
        res[f"{name}_status"] = f"error: {type(exc).__name__}: {exc}"
        return res
    rate = (full.stop - full.start) * steps / best
    res[f"{name}_realisation_steps_per_s"] = rate
    res[f"ratio_ours_over_{name}"] = ours / rate
    res[f"{name}_cores_used"] = cores
    return res


def _peer_names(rows: list[dict]) -> list[str]:
    return [n for n in PEERS if any(f"{n}_status" in r for r in rows)]


def format_results(rows: list[dict]) -> str:
    """A Markdown table of :func:`run` results (rates in realisation-steps/s; the ratios
    ours / peer; a peer without a rate shows its status)."""
    peers = _peer_names(rows)

    def rate(r, n):
        v = r.get(f"{n}_realisation_steps_per_s")
        return f"{v:.3g}" if v is not None else r.get(f"{n}_status", "—")

    def ratio(r, n):
        v = r.get(f"ratio_ours_over_{n}")
        return f"{v:.2f}" if v is not None else "—"

    def opt(v, fmt):
        return format(v, fmt) if v is not None else "—"

    head = (["problem", "DOFs (vehicle + track)", "taichi [real.-steps/s]", "numpy"]
            + peers + ["ours/numpy"] + [f"ours/{n}" for n in peers]
            + ["FLOP/step", "% fp64 bound (vector / scalar)",
               "first call [s] (" + " / ".join(["ours"] + peers) + ")",
               "cores used (" + " / ".join(["ours"] + peers) + ")",
               "check (" + " / ".join(["ours"] + peers) + ")"])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["problem"], f"{r['n_v']} + {r['n_t']}",
                 f"{r['taichi_realisation_steps_per_s']:.3g}",
                 f"{r['numpy_realisation_steps_per_s']:.3g}"]
        cells += [rate(r, n) for n in peers]
        cells += [f"{r['ratio_ours_over_numpy']:.1f}"] + [ratio(r, n) for n in peers]
        cells += [str(r["flops_per_step"]),
                  f"{100 * r['flop_bound_fraction']:.2f} / "
                  f"{100 * r['scalar_bound_fraction']:.1f}",
                  " / ".join([f"{r['first_call_s']:.1f}"]
                             + [opt(r.get(f"{n}_first_call_s"), ".1f") for n in peers]),
                  " / ".join([opt(r.get("cores_used"), ".1f")]
                             + [opt(r.get(f"{n}_cores_used"), ".1f") for n in peers]),
                  " / ".join([f"{r['check_max_rel_error']:.1e}"]
                             + [opt(r.get(f"{n}_check_max_rel_error"), ".1e")
                                for n in peers])]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    a = argparse.ArgumentParser(prog="python -m benchmarks mesh",
                                description=__doc__.splitlines()[0])
    a.add_argument("--problems", default=",".join(PROBLEMS))
    a.add_argument("--realisations", type=int, default=256)
    a.add_argument("--steps", type=int, default=2000)
    a.add_argument("--numpy-realisations", type=int, default=32)
    a.add_argument("--numpy-steps", type=int, default=200)
    a.add_argument("--check-steps", type=int, default=100)
    a.add_argument("--peers", default=",".join(PEERS),
                   help="fixed-mesh peers besides numpy (comma-separated; '' for none)")
    a.add_argument("--repeats", type=int, default=2, help="timed calls (best is kept)")
    a.add_argument("--threads", type=int, default=None,
                   help="Taichi and numba CPU threads (default: theirs)")
    a.add_argument("--numpy-blas-threads", type=int, default=None,
                   help="OpenBLAS threads of the numpy peer (default: as loaded)")
    a.add_argument("--json", action="store_true")
    args = a.parse_args(argv)
    peers = tuple(n for n in args.peers.split(",") if n)
    rows = [run(pb, realisations=args.realisations, steps=args.steps,
                numpy_realisations=args.numpy_realisations, numpy_steps=args.numpy_steps,
                check_steps=args.check_steps, peers=peers, repeats=args.repeats,
                threads=args.threads, numpy_blas_threads=args.numpy_blas_threads)
            for pb in args.problems.split(",") if pb]
    if args.json:
        print(json.dumps(rows, indent=1, default=float))
    else:
        print(format_results(rows))
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        blas = rows[0]["numpy_blas_threads"] if rows else None
        print(f"\nthreads: {args.threads or 'default'} (numpy BLAS: {blas}); "
              f"{args.realisations} realisations x {args.steps} steps, best of "
              f"{args.repeats}; load average {load}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
