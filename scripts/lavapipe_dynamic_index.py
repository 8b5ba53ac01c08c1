"""Shows what makes a large kernel compile for many minutes on lavapipe: a local vector
indexed at run time.

A Taichi local vector (``ti.Vector.zero(f64, n)``) indexed by a run-time loop variable
becomes a function-local array in SPIR-V; Mesa's lavapipe lowers each such access to a
ladder of branches over the vector's entries, and the coroutine splitting of llvmpipe's
LLVM back end (``llvm::coro::buildCoroutineFrame``, where gdb finds the compile of the
train kernel) grows much faster than the shader does. The same arithmetic on a
per-invocation row of a device buffer compiles in a fraction of a second. The CPU and CUDA
back ends keep such a vector in registers or on the stack and compile either form quickly.

    python scripts/lavapipe_dynamic_index.py vulkan local 20 10   # tens of seconds
    python scripts/lavapipe_dynamic_index.py vulkan buffer 20 10  # well under a second
    python scripts/lavapipe_dynamic_index.py cpu local 20 10

Arguments: arch, ``local`` or ``buffer``, the vector's length (the wheels of a train) and
the number of places it is indexed at run time (each inside a run-time loop). It prints
the first launch's wall time, compilation included (the offline cache is off). The
ensemble kernel of a train keeps its contact forces and wheel positions in such vectors
(docs/architecture.md, "GPU backends").
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

import sys
import time


def first_launch(arch: str, where: str, n: int, sites: int) -> float:
    """Wall time [s] of the first launch (compile and run) of a kernel that indexes an
    ``n``-vector at run time in ``sites`` places, the vector ``local`` or in a ``buffer``."""
    import taichi as ti

    ti.init(arch=getattr(ti, arch), offline_cache=False, log_level=ti.ERROR,
            default_fp=ti.f64)
    w = ti.ndarray(ti.f64, (4, n))
    scratch = ti.ndarray(ti.f64, (4, n))

    @ti.kernel
    def local_vector(w: ti.types.ndarray(), n_rt: ti.i32):
        for p in range(w.shape[0]):
            P = ti.Vector.zero(ti.f64, n)
            for j in ti.static(range(n)):
                P[j] = w[p, j]
            for m in ti.static(range(sites)):
                for j in range(n_rt):
                    P[j] = P[j] * 0.5 + P[(j + m) % n_rt] * 0.25 + ti.sqrt(ti.abs(P[j]))
            for j in ti.static(range(n)):
                w[p, j] = P[j]

    @ti.kernel
    def buffer_row(w: ti.types.ndarray(), P: ti.types.ndarray(), n_rt: ti.i32):
        for p in range(w.shape[0]):
            for j in range(n_rt):
                P[p, j] = w[p, j]
            for m in ti.static(range(sites)):
                for j in range(n_rt):
                    P[p, j] = (P[p, j] * 0.5 + P[p, (j + m) % n_rt] * 0.25
                               + ti.sqrt(ti.abs(P[p, j])))
            for j in range(n_rt):
                w[p, j] = P[p, j]

    t0 = time.perf_counter()
    if where == "local":
        local_vector(w, n)
    else:
        buffer_row(w, scratch, n)
    ti.sync()
    return time.perf_counter() - t0


if __name__ == "__main__":
    arch, where = sys.argv[1], sys.argv[2]
    n, sites = int(sys.argv[3]), int(sys.argv[4])
    print(f"{arch} {where}: n = {n}, {sites} sites: first launch "
          f"{first_launch(arch, where, n, sites):.2f} s")
