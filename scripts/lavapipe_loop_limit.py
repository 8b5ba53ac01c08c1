"""Shows lavapipe's shared loop limit with a 15-line Taichi kernel.

Mesa's llvmpipe (the compiler behind lavapipe, the Vulkan device on the CPU) ends every
loop of a shader invocation once the invocation has made 65535 loop iterations in all,
counting every loop of the shader together (``LP_MAX_TGSI_LOOP_ITERATIONS`` in Mesa's
gallivm): past that a loop runs its body at most once more and exits, silently. A real GPU
has no such limit. The kernel below counts ``outer x inner`` iterations of two nested
run-time loops; on lavapipe the count stops near 65535, on the CPU it is exact.

    python scripts/lavapipe_loop_limit.py vulkan    # lavapipe: 65535-ish, not 200000
    python scripts/lavapipe_loop_limit.py cpu       # 200000

The ensemble kernel's launcher works around it on such a device by launching a run in
segments short enough for the limit (docs/architecture.md, "GPU backends").
"""

# No `from __future__ import annotations`: Taichi reads the annotations at run time.

import sys


def count(arch: str, outer: int = 1000, inner: int = 200) -> int:
    """``outer * inner`` iterations of two nested run-time loops, counted in a kernel on
    ``arch`` (``"cpu"`` or ``"vulkan"``)."""
    import taichi as ti

    ti.init(arch=getattr(ti, arch), offline_cache=False, log_level=ti.ERROR)
    out = ti.ndarray(ti.i32, 1)

    @ti.kernel
    def nested(a: ti.i32, b: ti.i32, res: ti.types.ndarray()):
        for _ in range(1):  # the parallel loop: one invocation
            total = 0
            for _i in range(a):
                for _j in range(b):
                    total = total + 1
            res[0] = total

    nested(outer, inner, out)
    return int(out.to_numpy()[0])


if __name__ == "__main__":
    arch = sys.argv[1] if len(sys.argv) > 1 else "vulkan"
    print(f"{arch}: counted {count(arch)} of {1000 * 200} iterations")
