"""SIMD across realisations in Taichi on the CPU: a pack of L realisations per lane.

Standalone experiment (does not touch :mod:`taichi_rail.kernels`). The same flat-wagon RK4
step (nonlinear Hertz, Catmull-Rom profiles, contact-force reductions) is written once for a
*pack* of ``L`` realisations per parallel lane: every state value is an ``(n, L)`` Taichi
matrix and every operation is element-wise over the ``L`` realisations, on arrays laid out
realisation-fastest inside a pack (``y[p, i, l]`` is DOF ``i`` of realisation ``p L + l``;
``prof[p, k, l]`` its profile at grid point ``k``). All realisations of a run share the time,
hence the profile grid index and fraction of each wheel: the Catmull-Rom gather becomes four
contiguous loads of ``L`` values. ``L = 1`` is the plain one-realisation-per-lane kernel.

For each ``L`` the script checks the result against the numpy reference
(:func:`taichi_rail.reference.advance`, to :data:`~benchmarks.peers.problem.ROUND_OFF`) and
against ``L = 1`` (largest difference of y, v, P and the sum of squares relative to the
largest |value| of each; 0 means bitwise identical), times it in the same process as the
production kernel (:func:`taichi_rail.kernels.advance`), and, with ``--ir-dir``, dumps the
optimised LLVM IR and the assembly of every kernel (``TI_PRINT_KERNEL_LLVM_IR_OPTIMIZED=1``,
``TI_PRINT_KERNEL_ASM=1`` and a fresh offline cache, so that each kernel is compiled here)
and counts its vector and scalar fp64 arithmetic instructions (IR) and its packed (by
register width) and scalar fp64 arithmetic instructions (assembly).

Taichi's ``real_matrix_scalarize`` option (default on) splits every matrix into scalars
before LLVM sees it; with ``TI_REAL_MATRIX_SCALARIZE=0`` in the environment (read by
``ti.init``) the ``(n, L)`` matrices stay LLVM vectors. Both settings are worth measuring:
the result table (``benchmarks/README.md``) compares them, each in its own process.

Run (in the checkout root): ``python -m benchmarks simd [--packs 1,4,8]
[--realisations 4096] [--steps 2000] [--threads N] [--ir-dir DIR] [--json]``
(prefix ``TI_REAL_MATRIX_SCALARIZE=0`` for the vector-matrix setting).
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

import argparse
import contextlib
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.peers import problem as pb
from taichi_rail.packs import from_packs, to_packs

_VEC = re.compile(r"= f(add|sub|mul|div|neg)\b[^=]*?<(\d+) x double>")
_SCAL = re.compile(r"= f(add|sub|mul|div|neg)\b(?: [a-z]+)* double ")
_VSQRT = re.compile(r"@llvm\.sqrt\.v(\d+)f64")
_ASM_PD = re.compile(r"^\s*(v?[a-z0-9]+pd)\s+[^\n]*%([xyz])mm", re.M)
_ASM_SD = re.compile(r"^\s*(v?[a-z0-9]+sd)\s", re.M)
_ASM_ARITH = ("add", "sub", "mul", "div", "sqrt", "fmadd", "fmsub", "fnmadd", "fnmsub", "max",
              "min")


def build_pack_kernel(eq: pb.WagonEquations, L: int) -> Any:
    """The Taichi kernel advancing packs of ``L`` realisations (compiled on first call).

    Arguments of the kernel: ``y, v`` (R/L, n, L), ``P`` (R/L, n_w, L), ``stats``
    (R/L, n_w, 5, L) [count, sum, sumsq of P - P_s, max, min of P], ``prof`` (R/L, n_pts, L),
    the model arrays ``AK, AC, gv, W, track, wx, ps`` and ``nsteps, dt, x0, c, inv_dx, cH``.
    """
    import taichi as ti

    nv, n, nw = eq.n_v, eq.n, eq.n_w
    nt = n - nv
    wd = tuple(int(i) for i in eq.wheel_dofs)
    rd = tuple(int(i) for i in eq.rail_dofs)
    f64 = ti.f64
    nd1 = ti.types.ndarray(dtype=f64, ndim=1)
    nd2 = ti.types.ndarray(dtype=f64, ndim=2)
    nd3 = ti.types.ndarray(dtype=f64, ndim=3)
    nd4 = ti.types.ndarray(dtype=f64, ndim=4)

    @ti.func
    def accel(Y, V, P, AK: ti.template(), AC: ti.template(), gv: ti.template(),
              W: ti.template(), tr: ti.template()):
        A = ti.Matrix.zero(f64, n, L)
        for i in ti.static(range(nv)):
            for l in ti.static(range(L)):
                acc = gv[i]
                for k in ti.static(range(nv)):
                    acc -= AK[i, k] * Y[k, l] + AC[i, k] * V[k, l]
                for j in ti.static(range(nw)):
                    acc -= W[i, j] * P[j, l]
                A[i, l] = acc
        for t in ti.static(range(nt)):
            for l in ti.static(range(L)):
                A[nv + t, l] = tr[t, 3] - tr[t, 0] * Y[nv + t, l] - tr[t, 1] * V[nv + t, l]
        for j in ti.static(range(nw)):
            for l in ti.static(range(L)):
                A[rd[j], l] += tr[rd[j] - nv, 2] * P[j, l]
        return A

    @ti.func
    def contact(Y, t, prof: ti.template(), p, wx: ti.template(), x0, c, inv_dx, cH):
        Pc = ti.Matrix.zero(f64, nw, L)
        npts = prof.shape[1]
        for j in ti.static(range(nw)):
            s = (x0 + c * t + wx[j]) * inv_dx
            i = ti.max(1, ti.min(ti.cast(ti.floor(s), ti.i32), npts - 3))
            f = s - ti.cast(i, f64)
            for l in ti.static(range(L)):
                p0 = prof[p, i - 1, l]
                p1 = prof[p, i, l]
                p2 = prof[p, i + 1, l]
                p3 = prof[p, i + 2, l]
                xi = p1 + 0.5 * f * ((p2 - p0) + f * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3)
                                                      + f * (3.0 * (p1 - p2) + p3 - p0)))
                d = ti.max(Y[wd[j], l] - Y[rd[j], l] - xi, 0.0)
                Pc[j, l] = cH * d * ti.sqrt(d)
        return Pc

    @ti.kernel
    def kernel(y: nd3, v: nd3, Pa: nd3, stats: nd4, prof: nd3, AK: nd2, AC: nd2, gv: nd1,
               W: nd2, tr: nd2, wx: nd1, ps: nd1, nsteps: ti.i32, dt: f64, x0: f64, c: f64,
               inv_dx: f64, cH: f64):
        for p in range(y.shape[0]):
            Y = ti.Matrix.zero(f64, n, L)
            V = ti.Matrix.zero(f64, n, L)
            P = ti.Matrix.zero(f64, nw, L)
            for i in ti.static(range(n)):
                for l in ti.static(range(L)):
                    Y[i, l] = y[p, i, l]
                    V[i, l] = v[p, i, l]
            for j in ti.static(range(nw)):
                for l in ti.static(range(L)):
                    P[j, l] = Pa[p, j, l]
            st = ti.Matrix.zero(f64, nw * 5, L)
            for j in ti.static(range(nw)):
                for q in ti.static(range(5)):
                    for l in ti.static(range(L)):
                        st[5 * j + q, l] = stats[p, j, q, l]
            h = 0.5 * dt
            for k in range(nsteps):
                t = ti.cast(k, f64) * dt
                t_next = ti.cast(k + 1, f64) * dt
                a1 = accel(Y, V, P, AK, AC, gv, W, tr)
                Y2 = Y + h * V
                V2 = V + h * a1
                P2 = contact(Y2, t + h, prof, p, wx, x0, c, inv_dx, cH)
                a2 = accel(Y2, V2, P2, AK, AC, gv, W, tr)
                Y3 = Y + h * V2
                V3 = V + h * a2
                P3 = contact(Y3, t + h, prof, p, wx, x0, c, inv_dx, cH)
                a3 = accel(Y3, V3, P3, AK, AC, gv, W, tr)
                Y4 = Y + dt * V3
                V4 = V + dt * a3
                P4 = contact(Y4, t_next, prof, p, wx, x0, c, inv_dx, cH)
                a4 = accel(Y4, V4, P4, AK, AC, gv, W, tr)
                Y = Y + (dt / 6.0) * (V + 2.0 * V2 + 2.0 * V3 + V4)
                V = V + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                P = contact(Y, t_next, prof, p, wx, x0, c, inv_dx, cH)
                for j in ti.static(range(nw)):
                    for l in ti.static(range(L)):
                        dP = P[j, l] - ps[j]
                        st[5 * j, l] += 1.0
                        st[5 * j + 1, l] += dP
                        st[5 * j + 2, l] += dP * dP
                        st[5 * j + 3, l] = ti.max(st[5 * j + 3, l], P[j, l])
                        st[5 * j + 4, l] = ti.min(st[5 * j + 4, l], P[j, l])
            for i in ti.static(range(n)):
                for l in ti.static(range(L)):
                    y[p, i, l] = Y[i, l]
                    v[p, i, l] = V[i, l]
            for j in ti.static(range(nw)):
                for l in ti.static(range(L)):
                    Pa[p, j, l] = P[j, l]
                for q in ti.static(range(5)):
                    for l in ti.static(range(L)):
                        stats[p, j, q, l] = st[5 * j + q, l]

    return kernel


class PackEngine:
    """:func:`build_pack_kernel`'s kernel on a :class:`~benchmarks.peers.problem.WagonProblem`."""

    def __init__(self, problem: pb.WagonProblem, L: int) -> None:
        if problem.realisations % L:
            raise ValueError(f"realisations = {problem.realisations} is not a multiple of the "
                             f"pack size L = {L}")
        self.problem, self.L = problem, L
        self.kernel = build_pack_kernel(problem.eq, L)
        self.prof = to_packs(problem.profiles.values, L)

    def run(self, steps: int) -> pb.PeerResult:
        """Advance every realisation by ``steps`` RK4 steps from the start."""
        p, L, eq = self.problem, self.L, self.problem.eq
        p.profiles.check_covers(p.model, steps * p.dt)
        R = p.realisations
        stats = np.zeros((R, eq.n_w, 5))
        stats[..., 3], stats[..., 4] = -np.inf, np.inf
        y, v, P, st = (to_packs(a, L) for a in (p.y0, p.v0, p.force0, stats))
        f = np.ascontiguousarray
        self.kernel(y, v, P, st, self.prof, f(eq.A_K), f(eq.A_C), f(eq.g_v), f(eq.W),
                    f(eq.track), f(eq.wheel_x), f(eq.static_loads), int(steps), float(p.dt),
                    float(p.profiles.x0), float(eq.speed), float(1.0 / p.profiles.dx),
                    float(eq.c_H))
        st = from_packs(st)
        return pb.PeerResult(from_packs(y), from_packs(v), from_packs(P), st[..., 0],
                             st[..., 1], st[..., 2], st[..., 3], st[..., 4])


def ir_counts(path: Path) -> dict[str, Any]:
    """fp64 arithmetic in an optimised LLVM IR file: vector instructions by width, scalar
    instructions, vector ``llvm.sqrt`` calls by width."""
    text = path.read_text()
    vec: dict[str, int] = {}
    for m in _VEC.finditer(text):
        vec[m.group(2)] = vec.get(m.group(2), 0) + 1
    sq: dict[str, int] = {}
    for m in _VSQRT.finditer(text):
        sq[m.group(1)] = sq.get(m.group(1), 0) + 1
    return {"file": path.name, "vector_fp64_ops": vec, "scalar_fp64_ops":
            len(_SCAL.findall(text)), "vector_sqrt": sq,
            "lines_with_4xdouble": text.count("<4 x double>"),
            "lines_with_8xdouble": text.count("<8 x double>")}


def asm_counts(path: Path) -> dict[str, Any]:
    """fp64 arithmetic instructions in a kernel's assembly: packed ones by register width
    (xmm 128, ymm 256, zmm 512 bit) and scalar (``*sd``) ones."""
    text = path.read_text()
    packed = {"xmm": 0, "ymm": 0, "zmm": 0}
    for m in _ASM_PD.finditer(text):
        if any(k in m.group(1) for k in _ASM_ARITH):
            packed[m.group(2) + "mm"] += 1
    scalar = sum(1 for m in _ASM_SD.finditer(text) if any(k in m.group(1) for k in _ASM_ARITH))
    return {"file": path.name, "packed_fp64_arith": packed, "scalar_fp64_arith": scalar}


def main(argv: list[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks simd",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--realisations", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--check-steps", type=int, default=200)
    ap.add_argument("--packs", default="1,2,4,8")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ir-dir", default=None, help="dump and count the optimised LLVM IR")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    packs = [int(x) for x in a.packs.split(",")]
    ir_dir = Path(a.ir_dir).resolve() if a.ir_dir else None
    if ir_dir is not None:
        ir_dir.mkdir(parents=True, exist_ok=True)
        os.environ["TI_PRINT_KERNEL_LLVM_IR_OPTIMIZED"] = "1"
        os.environ["TI_PRINT_KERNEL_ASM"] = "1"
        os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = tempfile.mkdtemp(prefix="ti-cache-")
    from taichi_rail import backend, kernels

    settings = backend.init("cpu", a.threads)
    problem = pb.make_problem(a.realisations, max(a.steps, a.check_steps) + 1)
    from benchmarks.peers import numpy_peer

    ref = numpy_peer.run(problem, a.check_steps)

    @contextlib.contextmanager
    def in_ir_dir() -> Any:
        # Taichi writes the IR files into the working directory at compile time
        old = os.getcwd()
        if ir_dir is not None:
            os.chdir(ir_dir)
        try:
            yield
        finally:
            os.chdir(old)

    def new_ir(before: set[str]) -> list[str]:
        if ir_dir is None:
            return []
        return sorted(set(os.listdir(ir_dir)) - before)

    rows: list[dict[str, Any]] = []

    def production(steps: int) -> pb.PeerResult:
        state, records = problem.state(), pb.fresh_records(problem)
        kernels.advance(problem.model, "rk4", state, records, problem.profiles, steps=steps,
                        dt=problem.dt)
        return pb.PeerResult.from_records(state, records)

    engines: list[tuple[str, Any]] = [("production", production)]
    for L in packs:
        engines.append((f"pack L={L}", PackEngine(problem, L).run))
    plain = None
    for name, run in engines:
        before = set(os.listdir(ir_dir)) if ir_dir is not None else set()
        t0 = time.perf_counter()
        with in_ir_dir():
            res = run(a.check_steps)
        t_first = time.perf_counter() - t0
        files = new_ir(before)
        err = pb.compare(res, ref)
        row: dict[str, Any] = {"engine": name, "first_call_s": t_first,
                               "check_max_rel_err": max(err.values())}
        if name == "pack L=1":
            plain = res
        if plain is not None:
            row["max_rel_diff_vs_L1"] = float(max(
                np.max(np.abs(getattr(res, q) - getattr(plain, q)))
                / np.max(np.abs(getattr(plain, q))) for q in ("y", "v", "force", "sumsq")))
        best = float("inf")
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            run(a.steps)
            best = min(best, time.perf_counter() - t0)
        row["realisation_steps_per_s"] = a.realisations * a.steps / best
        if files:
            row["ir"] = [ir_counts(ir_dir / f) for f in files if f.endswith(".ll")]
            row["asm"] = [asm_counts(ir_dir / f) for f in files if f.endswith(".s")]
        rows.append(row)
        print(f"[simd] {name}: {row['realisation_steps_per_s']:.3g} realisation-steps/s",
              file=sys.stderr, flush=True)
    base = next(r["realisation_steps_per_s"] for r in rows if r["engine"] == "production")
    for r in rows:
        r["speedup_vs_production"] = r["realisation_steps_per_s"] / base
    import taichi as ti

    cfg = ti.lang.impl.current_cfg()
    out = {"realisations": a.realisations, "steps": a.steps, "threads": settings.threads,
           "backend": settings.resolved, "real_matrix_scalarize": bool(cfg.real_matrix_scalarize),
           "fast_math": bool(cfg.fast_math), "rows": rows}
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print(f"flat wagon RK4, {a.realisations} realisations x {a.steps} steps, "
          f"threads {settings.threads or 'all'}, real_matrix_scalarize "
          f"{out['real_matrix_scalarize']}, fast_math {out['fast_math']}")
    print(f"{'kernel':<14} {'realisation-steps/s':>19} {'x production':>12} "
          f"{'check rel err':>13} {'rel diff L=1':>13}  IR: vector fp64 ops by width "
          "/ scalar fp64 ops / vector sqrt; asm: packed fp64 arith by register / scalar")
    for r in rows:
        irs = "; ".join(f"{c['vector_fp64_ops']} / {c['scalar_fp64_ops']} / {c['vector_sqrt']}"
                        for c in r.get("ir", []))
        irs += "; asm " + "; ".join(f"{c['packed_fp64_arith']} / {c['scalar_fp64_arith']}"
                                   for c in r.get("asm", []))
        print(f"{r['engine']:<14} {r['realisation_steps_per_s']:>19.3g} "
              f"{r['speedup_vs_production']:>12.2f} {r['check_max_rel_err']:>13.1e} "
              f"{r.get('max_rel_diff_vs_L1', float('nan')):>13.1e}  {irs}")


if __name__ == "__main__":
    main()
