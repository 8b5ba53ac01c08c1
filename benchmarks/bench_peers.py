"""Taichi against its peers on the same problem, in one run: ``python -m benchmarks
peers`` from a source checkout, also what ``taichi-rail bench`` runs.

Problem: the flat wagon on discrete masses (6 DOF per realisation), nonlinear Hertz, RK4 at
``dt = "auto"``, 40 m/s, fra-fryba class 4 profiles, static-equilibrium start
(:mod:`benchmarks.peers.problem`). Engines: ours (:func:`taichi_rail.kernels.advance`) and
the peers numpy (vectorised over realisations), numba (``prange``), JAX (``vmap`` +
``fori_loop``, jit) and a loop of ``scipy.integrate.solve_ivp`` (few realisations).

How it measures (:func:`run_bench`):

1. The parent draws the profiles and the static start once, writes them to a temporary
   ``.npz``, and runs the numpy reference over ``check_steps`` steps (all realisations) and
   over ``ivp_steps`` steps (the ``ivp_realisations`` of the solve_ivp loop).
2. Each engine runs in its own worker process (``python -m benchmarks.bench_peers --worker``
   in the checkout root), one after the other, pinned to ``threads`` cores
   (``os.sched_setaffinity``; numba and Taichi are also given the thread count): first call
   (``steps=1``, compiles), the check against the reference (raises beyond tolerance: an
   engine that fails its check is reported as such and not timed), then the timed call
   (best of ``repeats``).
3. Compile time, cold: the first call in a process with a fresh compilation cache (Taichi
   ``TI_OFFLINE_CACHE_FILE_PATH``, ``NUMBA_CACHE_DIR``, ``JAX_COMPILATION_CACHE_DIR``, all in
   a new temporary directory); warm: the first call in a second process with that cache.
   "start" is the wall time from launching the process to the end of its first call
   (interpreter, imports, ``ti.init``, compile or cache load).
4. Peak memory: ``tracemalloc`` peak over a short numpy run (numpy's arrays are Python
   allocations); the peak RSS of the worker process for every engine (the whole process:
   interpreter, libraries, the problem's arrays), read as ``VmHWM`` (see :func:`_rss_mib`
   for why not ``getrusage().ru_maxrss``). The peak RSS
   after the check and after the (longer) timed run are both reported: their difference is
   the growth with simulated time.
5. FLOP-bound fraction: realisation-steps/s x FLOP per realisation-step
   (:func:`benchmarks.bench_wagon.flops_per_step`) / fp64 peak of the cores used
   (:func:`benchmarks.bench_wagon.cpu_bound`, from /proc/cpuinfo).

An engine whose package is missing is reported ``"not installed"``; one whose worker fails
is reported ``"failed: <last line of its error>"``. Nothing is estimated in their place.

The peers live in ``benchmarks/`` of a source checkout (not in the installed package): run
``python -m benchmarks peers`` in the checkout root, or ``taichi-rail bench``, which does
that (:mod:`ensembles.bench`).
"""

from __future__ import annotations

import argparse
import json as _json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from taichi_rail.packs import cpu_pack

DEFAULT_PEERS = ("numpy", "numba", "jax", "solve_ivp")
COMPILED = ("taichi", "numba", "jax")
"""Engines with a compilation step (cold and warm compile times are measured for these)."""
MiB = 1024.0 * 1024.0


ROOT = Path(__file__).resolve().parents[1]
"""The source checkout this file is in: the workers run there (``python -m`` puts the working
directory first on their ``sys.path``, so they import this checkout's packages)."""


class BenchError(RuntimeError):
    """The benchmark cannot run (bad arguments)."""


def _worker_env(cache: Path, threads: int | None) -> dict[str, str]:
    env = dict(os.environ)
    env["TI_OFFLINE_CACHE_FILE_PATH"] = str(cache / "taichi")
    env["NUMBA_CACHE_DIR"] = str(cache / "numba")
    env["JAX_COMPILATION_CACHE_DIR"] = str(cache / "jax")
    env["JAX_PLATFORMS"] = "cpu"
    env["ENABLE_TAICHI_HEADER_PRINT"] = "0"
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    return env


def _launch(engine: str, args: dict[str, Any], env: dict[str, str], timeout: float
            ) -> dict[str, Any]:
    """Run one worker; its JSON result (or ``{"status": "failed: ..."}``)."""
    with tempfile.NamedTemporaryFile("r", suffix=".json", delete=False) as out:
        path = out.name
    cmd = [sys.executable, "-m", "benchmarks.bench_peers", "--worker", engine, "--out", path]
    for k, v in args.items():
        if v is not None and v is not False:
            cmd += [f"--{k.replace('_', '-')}"] + ([] if v is True else [str(v)])
    t0 = time.perf_counter()
    env = dict(env, BENCH_LAUNCH_T0=repr(time.time()))
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout,
                              cwd=ROOT)
    except subprocess.TimeoutExpired:
        os.unlink(path)
        return {"status": f"failed: worker timed out after {timeout:.0f} s"}
    wall = time.perf_counter() - t0
    try:
        text = Path(path).read_text()
        os.unlink(path)
        if proc.returncode != 0 or not text:
            lines = [ln for ln in (proc.stderr or "").strip().splitlines() if ln.strip()]
            return {"status": "failed: " + (lines[-1] if lines else f"exit {proc.returncode}")}
        result = _json.loads(text)
    except (OSError, ValueError) as exc:
        return {"status": f"failed: unreadable worker result ({exc})"}
    result["process_wall_s"] = wall
    return result


def run_bench(*, realisations: int = 4096, steps: int = 4000, threads: int | None = None,
              peers: tuple[str, ...] | list[str] = DEFAULT_PEERS, json: bool = False,
              numpy_steps: int | None = None, ivp_realisations: int = 4,
              ivp_steps: int = 2000, check_steps: int = 200, repeats: int = 1,
              seed: int = 1, verbose: bool = True, timeout: float = 900.0) -> dict[str, Any]:
    """Time Taichi and the ``peers`` on the flat-wagon problem in one run; print and return.

    Parameters
    ----------
    realisations: R for Taichi, numpy, numba and JAX.
    steps: RK4 steps timed for Taichi, numba and JAX (dt = 3.303e-4 s each).
    threads: cores (and threads) for every engine; ``None``: all this process may use.
    peers: any of ``"numpy", "numba", "jax", "solve_ivp"``.
    json: print the result as JSON (``True``) or as :func:`format_bench`'s table.
    numpy_steps: steps timed for numpy (default ``max(steps // 20, 20)``: it is ~20x slower).
    ivp_realisations, ivp_steps: the solve_ivp loop's realisations and simulated steps.
    check_steps: steps of the check against the numpy reference (all R realisations).
    repeats: timed calls per engine; the fastest counts.
    seed: profile seed. verbose: progress on stderr. timeout: per worker [s].

    Returns
    -------
    dict with ``case``, ``machine`` (CPU, fp64 bounds), ``realisations``, ``threads``,
    ``dt``, ``flops_per_step`` and ``engines``: per engine ``status`` (``"ok"``,
    ``"not installed"``, ``"check failed: ..."``, ``"failed: ..."``) and, when ok,
    ``realisation_steps_per_s``, ``ratio_ours_over_peer``, ``compile_cold_s``,
    ``compile_warm_s``, ``start_cold_s``, ``start_warm_s``, ``peak_memory_mib``,
    ``memory_method``, ``rss_growth_mib``, ``flop_bound_fraction`` (vector peak),
    ``scalar_bound_fraction``, ``check`` (max errors and tolerances) and the counts timed.
    """
    import numpy as np

    from benchmarks.bench_wagon import cpu_bound, flops_per_step
    from benchmarks.peers import ENGINES, PEERS, engine
    from benchmarks.peers import problem as pb

    unknown = [p for p in peers if p not in PEERS]
    if unknown:
        raise BenchError(f"peers = {unknown!r} are not known: expected some of {list(PEERS)}")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise BenchError(f"threads = {threads!r} is not allowed: expected an integer >= 1")
    numpy_steps = max(steps // 20, 20) if numpy_steps is None else numpy_steps

    def say(msg: str) -> None:
        if verbose:
            print(f"[bench] {msg}", file=sys.stderr, flush=True)

    max_steps = max(steps, numpy_steps, ivp_steps, check_steps) + 1
    t0 = time.perf_counter()
    problem = pb.make_problem(realisations, max_steps, seed=seed)
    say(f"problem: {realisations} realisations, profiles and static start in "
        f"{time.perf_counter() - t0:.1f} s")
    model, dt = problem.model, problem.dt
    flops = flops_per_step(model.n_v, model.n_t, model.n_w)
    bound = cpu_bound(threads)
    engines = ["taichi"] + [p for p in PEERS if p in peers]
    result: dict[str, Any] = {
        "case": pb.CASE, "realisations": realisations, "threads": bound["cores"],
        "dt": dt, "flops_per_step": flops, "machine": bound, "engines": {},
        "taichi_pack": cpu_pack(model.n_w)}  # realisations per lane of ours (CPU backend)
    with tempfile.TemporaryDirectory(prefix="taichi-rail-bench-") as tmp:
        tmpd = Path(tmp)
        problem.save(tmpd / "problem.npz")
        t0 = time.perf_counter()
        ref_check = engine("numpy").run(problem, check_steps)
        rows = slice(0, min(ivp_realisations, realisations))
        ref_ivp = engine("numpy").run(problem.subset(rows), ivp_steps)
        np.savez(tmpd / "ref_check.npz", **vars(ref_check))
        np.savez(tmpd / "ref_ivp.npz", **vars(ref_ivp))
        say(f"numpy reference for the checks in {time.perf_counter() - t0:.1f} s")
        for name in engines:
            why = engine(name).unavailable()
            if why is not None:
                result["engines"][name] = {"status": why}
                say(f"{name}: {why}")
                continue
            cache = tmpd / f"cache-{name}"
            cache.mkdir()
            env = _worker_env(cache, threads)
            args: dict[str, Any] = {
                "problem": tmpd / "problem.npz", "threads": threads, "repeats": repeats,
                "check_steps": check_steps, "ref": tmpd / "ref_check.npz", "steps": steps}
            if name == "numpy":
                args["steps"] = numpy_steps
            if name == "solve_ivp":
                args.update(steps=ivp_steps, ref=tmpd / "ref_ivp.npz",
                            subset=rows.stop, check_steps=ivp_steps)
            say(f"{name}: running ({args['steps']} steps)")
            res = _launch(name, args, env, timeout)
            if res.get("status") == "ok" and name in COMPILED:
                res["compile_cold_s"], res["start_cold_s"] = res["first_call_s"], res["start_s"]
                warm = _launch(name, dict(args, compile_only=True), env, timeout)
                if warm.get("status") == "ok":
                    res["compile_warm_s"] = warm["first_call_s"]
                    res["start_warm_s"] = warm["start_s"]
                else:
                    res["compile_warm_s"] = res["start_warm_s"] = None
                    res["warm_status"] = warm.get("status")
            rate = res.get("realisation_steps_per_s")
            if rate:
                res["flop_bound_fraction"] = rate * flops / bound["peak_vector_flops"]
                res["scalar_bound_fraction"] = rate * flops / bound["peak_scalar_flops"]
            result["engines"][name] = res
            say(f"{name}: {res.get('status')}" + (f", {rate:.3g} realisation-steps/s"
                                                   if rate else ""))
    ours = result["engines"].get("taichi", {}).get("realisation_steps_per_s")
    for res in result["engines"].values():
        rate = res.get("realisation_steps_per_s")
        res["ratio_ours_over_peer"] = ours / rate if (ours and rate) else None
    assert set(result["engines"]) <= set(ENGINES)
    if json:
        print(_json.dumps(result, indent=1, default=float))
    else:
        print(format_bench(result))
    return result


def _num(x: Any, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def format_bench(result: dict[str, Any]) -> str:
    """The table of a :func:`run_bench` result (one row per engine)."""
    m = result["machine"]
    lines = [
        f"{result['case']}: {result['realisations']} realisations, dt = {result['dt']:.4g} s, "
        f"{result['threads']} thread(s) on {m['model']}",
        f"fp64 bound {m['peak_vector_flops'] / 1e9:.1f} GFLOP/s ({m['cores']} cores x "
        f"{m['mhz']:.0f} MHz x {m['simd_lanes_fp64']} lanes x 2 FMA x 2 pipes; scalar "
        f"{m['peak_scalar_flops'] / 1e9:.1f}); {result['flops_per_step']} FLOP per "
        f"realisation-step; taichi: {result.get('taichi_pack', 1)} realisations per lane",
        "",
    ]
    head = (f"{'engine':<10} {'realisation-steps/s':>19} {'ours/peer':>9} "
            f"{'compile cold/warm [s]':>21} {'start cold/warm [s]':>19} "
            f"{'peak mem [MiB]':>20} {'% fp64 bound':>12} {'check (max rel. err)':>20}  status")
    lines += [head, "-" * len(head)]
    for name, r in result["engines"].items():
        ok = r.get("status") == "ok"
        if ok:
            mem = r.get("peak_memory_mib")
            mem_s = (f"{mem:.1f} {r.get('memory_method', '')}" if mem is not None else "-")
            chk = r.get("check", {})
            err = max((v for k, v in chk.items() if k.startswith("err_")), default=None)
            cc = f"{_num(r.get('compile_cold_s'), '.2f')}/{_num(r.get('compile_warm_s'), '.2f')}"
            st = f"{_num(r.get('start_cold_s'), '.1f')}/{_num(r.get('start_warm_s'), '.1f')}"
            lines.append(
                f"{name:<10} {_num(r.get('realisation_steps_per_s'), '.3g'):>19} "
                f"{_num(r.get('ratio_ours_over_peer'), '.1f'):>9} {cc:>21} {st:>19} "
                f"{mem_s:>20} {_num(100 * r['flop_bound_fraction'], '.1f'):>12} "
                f"{_num(err, '.1e'):>20}  ok")
        else:
            lines.append(f"{name:<10} {'':>19} {'':>9} {'':>21} {'':>19} {'':>20} {'':>12} "
                         f"{'':>20}  {r.get('status')}")
    notes = []
    for name, r in result["engines"].items():
        if r.get("status") == "ok":
            notes.append(f"{name}: {r['realisations']} realisations x {r['steps']} steps "
                         f"in {r['seconds']:.3g} s" + (f" (nfev {r['nfev']})" if "nfev" in r
                                                        else "")
                         + f"; RSS growth check->timed {_num(r.get('rss_growth_mib'), '.1f')}"
                         " MiB")
    return "\n".join(lines + [""] + notes)


# ---------------------------------------------------------------------------- worker side


def _rss_mib() -> float:
    """Peak resident memory of this process [MiB]: ``VmHWM`` of /proc/self/status (Linux).

    Not ``getrusage(RUSAGE_SELF).ru_maxrss``: Linux carries the launching process's peak
    RSS through ``execve`` into it (measured: every worker reported the parent's 221 MiB),
    whereas ``VmHWM`` is the high-water mark of this process's own address space. Falls
    back to ``ru_maxrss`` where /proc is missing.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) * 1024.0 / MiB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0 / MiB


def _worker(a: argparse.Namespace) -> dict[str, Any]:
    """One engine in this process (see :func:`run_bench`, step 2)."""
    launched = float(os.environ.get("BENCH_LAUNCH_T0", repr(time.time())))
    if a.threads:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, cpus[: a.threads])
    import numpy as np

    from benchmarks.peers import engine
    from benchmarks.peers import problem as pb

    mod = engine(a.worker)
    problem = pb.WagonProblem.load(a.problem)
    if a.subset:
        problem = problem.subset(slice(0, a.subset))
    if a.worker == "taichi":
        mod.init(a.threads)
    out: dict[str, Any] = {"status": "ok", "realisations": problem.realisations}

    def call(steps: int) -> Any:
        res = mod.run(problem, steps)
        return res[0] if isinstance(res, tuple) else res

    # first call: compiles (or loads the cache)
    t0 = time.perf_counter()
    if a.worker != "solve_ivp":
        call(1)
    out["first_call_s"] = time.perf_counter() - t0
    out["start_s"] = time.time() - launched
    if a.compile_only:
        return out
    # check against the numpy reference
    with np.load(a.ref) as f:
        ref = pb.PeerResult(**{k: f[k] for k in f.files})
    t0 = time.perf_counter()
    full = mod.run(problem, a.check_steps)
    t_check = time.perf_counter() - t0
    res = full[0] if isinstance(full, tuple) else full
    if a.worker == "solve_ivp":
        tol, sig = mod.STATE_TOL, mod.SIGMA_TOL
        out["nfev"] = full[1]["nfev"]
    else:
        tol = sig = pb.ROUND_OFF
    try:
        err = pb.compare(res, ref, tol=tol, sigma_tol=sig)
    except AssertionError as exc:
        return {"status": f"check failed: {exc}"}
    out["check"] = {"steps": a.check_steps, "tolerance": tol, "sigma_tolerance": sig,
                    **{f"err_{k}": v for k, v in err.items()}}
    rss_check = _rss_mib()
    # timed run (solve_ivp: the checked run is the timed one, it is too slow to repeat)
    if a.worker == "solve_ivp":
        best, steps = t_check, a.check_steps
    else:
        steps = a.steps
        best = float("inf")
        for _ in range(max(1, a.repeats)):
            t0 = time.perf_counter()
            call(steps)
            best = min(best, time.perf_counter() - t0)
    out.update(steps=steps, seconds=best,
               realisation_steps_per_s=problem.realisations * steps / best)
    out["rss_mib"] = _rss_mib()
    out["rss_growth_mib"] = out["rss_mib"] - rss_check
    out["peak_memory_mib"], out["memory_method"] = out["rss_mib"], "VmHWM"
    if a.worker == "numpy":
        import tracemalloc

        tracemalloc.start()
        call(min(steps, 20))
        out["peak_memory_mib"] = tracemalloc.get_traced_memory()[1] / MiB
        out["memory_method"] = "tracemalloc"
        tracemalloc.stop()
    return out


def main(argv: list[str] | None = None, prog: str = "python -m benchmarks peers") -> int:
    """Command line: ``python -m benchmarks peers [--json] [--threads N] ...`` (or a worker);
    returns the exit code (2 with one line on stderr for a :class:`BenchError`, prefixed
    ``prog`` or the hidden ``--prog``: ``taichi-rail bench`` passes its own name)."""
    p = argparse.ArgumentParser(prog=prog,
                                description="Taichi vs its peers on the flat wagon")
    p.add_argument("--realisations", type=int, default=4096)
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--peers", default=",".join(DEFAULT_PEERS))
    p.add_argument("--numpy-steps", type=int, default=None)
    p.add_argument("--ivp-realisations", type=int, default=4)
    p.add_argument("--ivp-steps", type=int, default=2000)
    p.add_argument("--check-steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--mesh", action="store_true",
                   help="also the fixed-mesh problems (bogie-ch6 on fe-discrete, class-181 on "
                        "the 10 m bridge) against the numpy, numba and JAX peers "
                        "(benchmarks/bench_mesh.py)")
    # worker-only
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--out", default=None, help=argparse.SUPPRESS)
    p.add_argument("--problem", default=None, help=argparse.SUPPRESS)
    p.add_argument("--ref", default=None, help=argparse.SUPPRESS)
    p.add_argument("--subset", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--compile-only", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--prog", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.worker:
        res = _worker(a)
        Path(a.out).write_text(_json.dumps(res, default=float))
        return 0
    peers = tuple(x for x in a.peers.split(",") if x)
    try:
        run_bench(realisations=a.realisations, steps=a.steps, threads=a.threads, peers=peers,
                  json=a.json, numpy_steps=a.numpy_steps, ivp_realisations=a.ivp_realisations,
                  ivp_steps=a.ivp_steps, check_steps=a.check_steps, repeats=a.repeats)
    except BenchError as exc:
        print(f"{a.prog or p.prog}: error: {exc}", file=sys.stderr)
        return 2
    if a.mesh:
        from benchmarks import bench_mesh

        bench_mesh.main((["--json"] if a.json else [])
                        + (["--threads", str(a.threads)] if a.threads else []))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
