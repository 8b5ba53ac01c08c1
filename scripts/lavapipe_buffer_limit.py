"""Shows what Taichi 1.7.4 does past a Vulkan device's storage-buffer limit, with a kernel of
plain ndarrays.

A compute shader may bind ``maxPerStageDescriptorStorageBuffers`` storage buffers (32 on
lavapipe, the Vulkan device on the CPU); Taichi binds one per ndarray a kernel reads or
writes and does not check the limit. The kernel below adds ``j`` to element 0 of each of
``n`` arrays. On lavapipe (Mesa 22.3.6) with ``n = 32`` every array is right; with
``n = 33`` arrays 0 and 32 come out wrong, silently; with ``n = 40`` the driver's worker
thread crashes the process (SIGSEGV). The CPU is right for any ``n``. This is why the
ensemble kernel pools its constant arrays (:mod:`taichi_rail.kernels.pool`) and refuses a
kernel that would bind more than the device allows
(:func:`taichi_rail.kernels.check_supported`).

    python scripts/lavapipe_buffer_limit.py vulkan 33   # lavapipe: arrays 0 and 32 wrong
    python scripts/lavapipe_buffer_limit.py cpu 33      # all right
"""

import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np


def wrong_arrays(arch: str, n: int) -> list[int]:
    """The arrays (by index) that a kernel writing ``j`` into element 0 of each of ``n``
    ndarrays leaves wrong on ``arch`` (``"cpu"`` or ``"vulkan"``)."""
    import taichi as ti

    ti.init(arch=getattr(ti, arch), default_fp=ti.f64, offline_cache=False,
            log_level=ti.ERROR)
    names = [f"a{j}" for j in range(n)]
    # Taichi reads a kernel's source from its file: write the n-argument kernel to one
    source = ("import taichi as ti\n\n\n@ti.kernel\ndef write("
              + ", ".join(f"{a}: ti.types.ndarray(dtype=ti.f64, ndim=1)" for a in names)
              + "):\n    for _ in range(1):\n"
              + "".join(f"        {a}[0] = {j}.0\n" for j, a in enumerate(names)))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"write_{n}.py"
        path.write_text(source)
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        arrays = [np.full(1, -1.0) for _ in names]
        module.write(*arrays)
    return [j for j, a in enumerate(arrays) if a[0] != j]


if __name__ == "__main__":
    arch = sys.argv[1] if len(sys.argv) > 1 else "vulkan"
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 33
    wrong = wrong_arrays(arch, n)
    print(f"{arch}, {n} arrays: " + (f"arrays {wrong} left wrong" if wrong else "all right"))
