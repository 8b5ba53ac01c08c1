"""Packs of realisations per lane in the production kernel: the measured effect of ``L``.

For each problem (the flat wagon on discrete masses, bogie-ch6 on ``fe-discrete``,
class-181 on the 10 m ``bridge``) and each pack size ``L`` this times
:func:`taichi_rail.kernels.advance` with ``pack=L`` in one process (the backend as
:mod:`taichi_rail.backend` sets it up: CPU, ``real_matrix_scalarize`` off), after a first
call that compiles the kernel (or loads it from the offline cache: point
``TI_OFFLINE_CACHE_FILE_PATH`` at an empty directory to measure cold compiles). Each result
is checked against the numpy reference (:mod:`taichi_rail.reference`, the first
``check_rows`` realisations, ``check_steps`` steps: max |P - P_ref| / max static load) and
against ``L = 1`` over the timed run (the same quantity; 0: bitwise identical).

Run (in the checkout root): ``python -m benchmarks packs [--problems wagon,fe-discrete,
bridge] [--packs 1,2,4,8] [--realisations N] [--steps N] [--threads N] [--repeats 2]
[--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

PROBLEMS = ("wagon", "fe-discrete", "bridge")
DEFAULT_SIZE = {"wagon": (4096, 2000), "fe-discrete": (64, 500), "bridge": (64, 1000)}
"""Realisations and timed steps per problem (each timed call a few seconds on 2 cores)."""


def setup(problem: str, R: int, steps: int, seed: int = 1):
    """``(model, dt, profiles, initial state, FLOP per realisation-step)`` of a problem."""
    from taichi_rail import kernels

    if problem == "wagon":
        from benchmarks.bench_wagon import flops_per_step
        from benchmarks.peers.problem import make_problem

        pb = make_problem(R, steps + 2, seed=seed)
        m = pb.model
        return m, pb.dt, pb.profiles, pb.state(), flops_per_step(m.n_v, m.n_t, m.n_w)
    from benchmarks.bench_mesh import _setup, mesh_flops_per_step

    model, dt, profiles, state = _setup(problem, R, steps + 2, seed)
    return model, dt, profiles, state, mesh_flops_per_step(model, kernels.MeshTrackHook(model))


def run(problem: str, packs: tuple[int, ...], *, realisations: int | None = None,
        steps: int | None = None, repeats: int = 2, threads: int | None = None,
        check_rows: int = 8, check_steps: int = 100) -> list[dict]:
    """One row per pack size: rate, first call, checks (see the module docstring)."""
    from benchmarks.bench_mesh import fresh_rows
    from benchmarks.bench_wagon import cpu_bound
    from taichi_rail import backend, kernels, reference

    backend.init("cpu", threads)
    R0, n0 = DEFAULT_SIZE[problem]
    R, steps = realisations or R0, steps or n0
    model, dt, profiles, state0, flops = setup(problem, R, max(steps, check_steps))
    static = float(np.max(model.static_loads))
    sub = slice(0, min(check_rows, R))
    s_ref, r_ref, p_ref = fresh_rows(model, state0, profiles, sub)
    reference.advance(model, "rk4", s_ref, r_ref, p_ref, steps=check_steps, dt=dt)
    bound = cpu_bound(threads)
    rows, base = [], None
    for L in packs:
        s, r, p = fresh_rows(model, state0, profiles, sub)
        t0 = time.perf_counter()
        kernels.advance(model, "rk4", s, r, p, steps=check_steps, dt=dt, pack=L)
        first = time.perf_counter() - t0
        check = float(np.max(np.abs(s.force - s_ref.force)) / static)
        best, cores, force = np.inf, None, None
        for _ in range(repeats):
            s, r, p = fresh_rows(model, state0, profiles, slice(0, R))
            c0, t0 = time.process_time(), time.perf_counter()
            kernels.advance(model, "rk4", s, r, p, steps=steps, dt=dt, pack=L)
            wall = time.perf_counter() - t0
            if wall < best:
                best, cores, force = wall, (time.process_time() - c0) / wall, s.force
        if base is None:
            base = force
        rate = R * steps / best
        rows.append({"problem": problem, "pack": L, "realisations": R, "steps": steps,
                     "realisation_steps_per_s": rate, "first_call_s": first,
                     "check_max_rel_error": check,
                     "diff_vs_first_pack": float(np.max(np.abs(force - base)) / static),
                     "cores_used": cores, "flops_per_step": flops,
                     "flop_bound_fraction": rate * flops / bound["peak_vector_flops"],
                     "scalar_bound_fraction": rate * flops / bound["peak_scalar_flops"],
                     "load_average": list(os.getloadavg())})
    for row in rows:
        row["speedup_vs_first_pack"] = (row["realisation_steps_per_s"]
                                        / rows[0]["realisation_steps_per_s"])
    return rows


def format_rows(rows: list[dict]) -> str:
    head = ("| problem | L | realisation-steps/s | x first L | first call [s] | check | "
            "diff vs first L | % fp64 bound (vector / scalar) | cores | load |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['problem']} | {r['pack']} | {r['realisation_steps_per_s']:.3g} | "
            f"{r['speedup_vs_first_pack']:.2f} | {r['first_call_s']:.1f} | "
            f"{r['check_max_rel_error']:.0e} | {r['diff_vs_first_pack']:.0e} | "
            f"{100 * r['flop_bound_fraction']:.1f} / {100 * r['scalar_bound_fraction']:.1f} | "
            f"{r['cores_used']:.2f} | {r['load_average'][0]:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks packs",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--packs", default="1,2,4,8")
    ap.add_argument("--realisations", type=int)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    packs = tuple(int(x) for x in a.packs.split(","))
    rows = []
    for problem in a.problems.split(","):
        if problem not in PROBLEMS:
            ap.error(f"--problems: {problem!r} is not one of {list(PROBLEMS)}")
        rows += run(problem, packs, realisations=a.realisations, steps=a.steps,
                    repeats=a.repeats, threads=a.threads)
    print(json.dumps(rows, indent=1) if a.json else format_rows(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
