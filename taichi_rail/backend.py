"""The one place that initialises Taichi (docs/architecture.md, "Three layers").

``import taichi_rail`` never imports Taichi; kernels call :func:`init` (or :func:`ensure`)
on first use. Taichi can be initialised only once per process with a given architecture,
thread count and float precision, so a second call with other settings is refused rather
than silently ignored (docs/architecture.md, "Single precision", says why precision is not
re-initialised in place).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import devices
from .precision import check_precision, numpy_dtype, taichi_type

ARCHS = ("auto", "cpu", "cuda", "vulkan")


@dataclass(frozen=True)
class BackendSettings:
    """Settings Taichi was initialised with.

    Attributes
    ----------
    arch: requested architecture ``"auto" | "cpu" | "cuda" | "vulkan"``.
    threads: CPU thread count asked for (``None``: Taichi's default, all cores).
    resolved: the architecture Taichi actually runs on (``"x64"``, ``"arm64"``, ``"cuda"``,
        ``"vulkan"``).
    device: the device it runs on, by name (the processor, the CUDA or Vulkan device).
    storage_buffers: the storage buffers a kernel may bind on a Vulkan device
        (``maxPerStageDescriptorStorageBuffers``; ``None``: no such bound, or not known).
    precision: the kernels' float precision, ``"f64"`` or ``"f32"``
        (:mod:`taichi_rail.precision`; Taichi's ``default_fp``).
    """

    arch: str
    threads: int | None
    resolved: str
    device: str = ""
    storage_buffers: int | None = None
    precision: str = "f64"

    def float_type(self, ti: Any) -> Any:
        """The kernels' Taichi float type, ``ti.f64`` or ``ti.f32``."""
        return taichi_type(ti, self.precision)

    @property
    def float_dtype(self) -> type[np.floating]:
        """The numpy float type of the kernels' arrays (``float64`` or ``float32``)."""
        return numpy_dtype(self.precision)

    @property
    def gpu_style(self) -> bool:
        """Whether the kernels run one realisation per thread (CUDA, Vulkan), not in packs
        of SIMD lanes (the CPU)."""
        return self.resolved in GPU_ARCHS

    @property
    def loop_limit(self) -> int | None:
        """The loop iterations a kernel invocation may make in all before the driver cuts its
        loops short, or ``None`` (no such limit): Mesa's llvmpipe, the compiler behind
        lavapipe, ends every loop of an invocation after 65535 iterations counted over all
        its loops (``scripts/lavapipe_loop_limit.py`` shows it)."""
        return LLVMPIPE_LOOP_LIMIT if self.resolved == "vulkan" and self.device.startswith(
            "llvmpipe") else None

    @property
    def spirv(self) -> bool:
        """Whether kernels are compiled to SPIR-V (Vulkan), whose f64 lacks the
        transcendental functions (:func:`taichi_rail.packs.pack_functions`)."""
        return self.resolved == "vulkan"


_current: BackendSettings | None = None


class BackendError(RuntimeError):
    """Taichi was already initialised with other settings in this process."""


def init(arch: str = "auto", threads: int | None = None,
         precision: str = "f64") -> BackendSettings:
    """Initialise Taichi once: fp64 by default, offline kernel cache on.

    Parameters
    ----------
    arch: ``"auto"`` (CUDA if available, else a hardware Vulkan device with f64, else the
        CPU: never a software Vulkan device such as lavapipe), ``"cpu"``, ``"cuda"`` or
        ``"vulkan"`` (Taichi's choice of device, or the one ``TI_VISIBLE_DEVICE`` names;
        it must have f64).
    threads: number of CPU threads (``cpu_max_num_threads``), ``None`` for Taichi's default.
    precision: the kernels' float precision (:data:`taichi_rail.precision.PRECISIONS`):
        ``"f64"``, or ``"f32"`` (``default_fp = ti.f32``; the kernels' arrays float32;
        a Vulkan device then needs no f64).

    Returns
    -------
    The settings in force. Calling again with the same ``threads`` and ``precision`` and an
    ``arch`` that selects the same device (``"auto"`` is the same as what it resolved to)
    is a no-op.

    Raises
    ------
    ValueError: for an unknown ``arch`` or ``precision``, or a ``threads`` that is not a
        positive integer.
    BackendError: if Taichi was already initialised here with different settings (start a
        new process to change them), or the device asked for is not there (``cuda``
        without a CUDA device, ``vulkan`` without a Vulkan device, or in f64 without one
        with f64).
    """
    global _current
    check_precision("precision", precision)
    if arch not in ARCHS:
        raise ValueError(f"arch = {arch!r} is not allowed: expected one of {list(ARCHS)}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or threads < 1):
        raise ValueError(f"threads = {threads!r} is not allowed: expected an integer >= 1")
    if _current is not None:
        if ((_family(_current.arch), _current.threads, _current.precision)
                != (_family(arch), threads, precision)):
            raise BackendError(
                f"Taichi is already initialised with arch={_current.arch!r}, "
                f"threads={_current.threads!r}, precision={_current.precision!r}; it cannot "
                f"be re-initialised with arch={arch!r}, threads={threads!r}, "
                f"precision={precision!r} in the same process (its compiled kernels are "
                "typed for the first): run in a new process")
        return _current
    _current = _init_taichi(arch, threads, precision)
    return _current


PACK_VARIABLE = "TAICHI_RAIL_PACK"
"""Environment variable that fixes the realisations per lane (:func:`pack_size`)."""

POOL_VARIABLE = "TAICHI_RAIL_POOL"
"""Environment variable that, set to ``1``, pools the model's constant arrays on every
backend (:func:`pool_constants`)."""

ROWS_VARIABLE = "TAICHI_RAIL_WHEEL_ROWS"
"""Environment variable that, set to ``buffer``, keeps the kernels' contact forces and wheel
positions in a buffer on every backend wherever the wheel loops run at run time
(:func:`wheel_rows_in_buffer`)."""

GPU_ARCHS = ("cuda", "vulkan")
"""Taichi architectures on which a thread runs one realisation (lane pack 1)."""

LLVMPIPE_LOOP_LIMIT = 65535
"""Mesa's ``LP_MAX_TGSI_LOOP_ITERATIONS``: loop iterations per shader invocation on
lavapipe, shared by all its loops."""

GPU_BLOCK = 32
"""Threads to a workgroup of the kernel's parallel loop on Vulkan."""

CACHE_TAG = "ticache-2"
"""Offline-cache directory name of this package's kernel settings (change it with them);
f32 kernels have their own, ``CACHE_TAG + "-f32"`` (a process of each precision never
shares a cache entry, whatever Taichi's key holds)."""

CPU_BLOCK = 4
"""Iterations (packs of realisations) per task of the kernel's parallel loop on the CPU."""


def _init_taichi(arch: str, threads: int | None, precision: str = "f64") -> BackendSettings:
    # Taichi prints a banner at import and "Starting on arch=..." at init, both to stdout:
    # keep stdout clean for machine-readable output (``run --json``). The banner is switched
    # off by its environment variable (redirecting the import would make Taichi believe it
    # runs in a graphical shell and wrap every kernel call); the init line goes to stderr.
    family = _family(arch)
    vulkan = None
    if family == "vulkan":
        vulkan = _vulkan_device(arch, needs_f64=precision == "f64")
    if family == "cuda" and not devices.cuda_available():
        # before Taichi starts: on a machine without CUDA it prints two C++ warnings
        # ("libcuda.so lib not found", "falling back to CPU") and then starts on the CPU
        raise BackendError(f"arch = {arch!r} was asked for, and this machine shows no CUDA "
                           "device (nvidia-smi is not found): use --arch cpu or auto")
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    import taichi as ti

    target = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}[family]
    # make_cpu_multithreading_loop=False: Taichi's default CPU loop gives each thread a
    # grain of hundreds of iterations, so below ~1000 realisations one core did all the
    # work; without it the realisations spread over every core (measured: fe-discrete,
    # 64 realisations, 1.0 -> 1.96 cores, 3.6e4 -> 7.1e4 realisation-steps/s; the wagon at
    # 4096 unchanged). Taichi's offline cache does not key on that flag, so ours has a
    # directory of its own (unless TI_OFFLINE_CACHE_FILE_PATH says otherwise).
    kwargs = {"arch": target, "default_fp": taichi_type(ti, precision), "default_ip": ti.i32,
              "offline_cache": True, "log_level": ti.WARN,
              "make_cpu_multithreading_loop": False}
    # cache_loop_invariant_global_vars=False: with it on (Taichi's default), Taichi 1.7.4
    # hoists loads of a vector-typed ndarray out of a loop that also stores to it through
    # a constant index (the kernel's vehicle accelerations): wrong results, on every
    # backend, whether matrices are scalarised or not (tests/taichi_rail/test_packs.py has
    # the 10-line case)
    kwargs["cache_loop_invariant_global_vars"] = False
    if target == ti.cpu:
        # 4 packs per task of the parallel loop. Taichi's CPU default is 32 iterations per
        # task, so 16 packs (64 realisations) ran on one core; measured (2 threads, L = 4):
        # block 1 / 2 / 4 / 32: wagon (1024 packs) 2.2 / 2.9 / 3.6 / 3.5e7, fe-discrete
        # (16 packs) - / - / 2.18 / 1.19e5 realisation-steps/s (benchmarks/README.md)
        kwargs["default_cpu_block_dim"] = CPU_BLOCK
        # keep Taichi matrices as LLVM vectors on the CPU: the kernel's packs of
        # realisations (taichi_rail.packs) then compile to packed SIMD arithmetic; with the
        # default (scalarised) most of it stays scalar (benchmarks/README.md, "Packs")
        kwargs["real_matrix_scalarize"] = False
    if target == ti.vulkan:
        # one realisation per thread, 32 threads to a workgroup: a realisation's loop runs
        # for the whole launch (the time loop is inside), so Taichi's default of 128 threads
        # to a group leaves most of a small ensemble's groups empty
        kwargs["default_gpu_block_dim"] = GPU_BLOCK
    if not os.environ.get("TI_OFFLINE_CACHE_FILE_PATH"):
        tag = CACHE_TAG if precision == "f64" else f"{CACHE_TAG}-{precision}"
        kwargs["offline_cache_file_path"] = str(Path.home() / ".cache" / "taichi-rail" / tag)
    if threads is not None:
        kwargs["cpu_max_num_threads"] = threads
    with contextlib.redirect_stdout(sys.stderr):
        ti.init(**kwargs)
    resolved = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if family != "cpu" and resolved != family:
        raise BackendError(f"arch = {arch!r} was asked for but Taichi runs on {resolved!r}: "
                           f"no usable {family.upper() if family == 'cuda' else 'Vulkan'} "
                           "device")
    device = {"cuda": devices.cuda_device_name,
              "vulkan": lambda: vulkan.name}.get(resolved, devices.cpu_name)()
    buffers = (vulkan.storage_buffers or None) if resolved == "vulkan" else None
    return BackendSettings(arch=arch, threads=threads, resolved=resolved, device=device,
                           storage_buffers=buffers, precision=precision)


def _vulkan_device(arch: str, needs_f64: bool = True) -> devices.VulkanDevice:
    """The Vulkan device Taichi will run on for ``arch`` (``"vulkan"``, or ``"auto"`` that
    chose Vulkan: then the hardware device, named to Taichi by ``TI_VISIBLE_DEVICE`` unless
    that is set); refused without f64 when ``needs_f64`` (the f64 kernels)."""
    if arch == "auto" and not os.environ.get("TI_VISIBLE_DEVICE", "").strip():
        dev = devices.hardware_vulkan_device()
        os.environ["TI_VISIBLE_DEVICE"] = str(dev.index)
    else:
        dev = devices.taichi_vulkan_device()
    if dev is None:
        raise BackendError("arch = 'vulkan' was asked for but no Vulkan device was found "
                           "(install a Vulkan driver: on Debian, mesa-vulkan-drivers gives "
                           "lavapipe, a software device on the CPU)")
    if needs_f64 and not dev.float64:
        raise BackendError(f"arch = {arch!r}: the Vulkan device {dev.name!r} has no f64 "
                           "(shaderFloat64), which the f64 kernels need: use --arch cpu")
    return dev


def pack_size(n_w: int) -> int:
    """Realisations per parallel lane of the ensemble kernel for a vehicle of ``n_w`` wheels
    on the backend in force (initialising it with the defaults if needed):
    :func:`taichi_rail.packs.cpu_pack` on the CPU, 1 on CUDA and Vulkan (there the lanes are
    threads; a pack per thread would not coalesce). The environment variable
    ``TAICHI_RAIL_PACK`` (1, 2, 4, 8 or 16) overrides it: the backend-parity tests run the
    CPU with 1, the layout of CUDA and Vulkan."""
    from .packs import check_pack, cpu_pack

    forced = os.environ.get(PACK_VARIABLE, "").strip()
    if forced:
        return check_pack(int(forced)) if forced.isdigit() else check_pack(forced)
    return 1 if ensure().gpu_style else cpu_pack(n_w)


def pool_constants() -> bool:
    """Whether the kernels take the model's constant arrays in two pools
    (:mod:`taichi_rail.kernels.pool`): on a device that bounds the storage buffers a kernel
    binds (Vulkan), or everywhere with ``TAICHI_RAIL_POOL=1`` (the backend-parity tests run
    the CPU so, the argument layout of Vulkan). Elsewhere each array is an argument of its
    own, as the CPU and CUDA kernels have always had them: pooled, the CPU's fast-math
    groups a few operations differently (quickstart's sigma_P moves by 7e-15 relative)."""
    if os.environ.get(POOL_VARIABLE, "").strip() == "1":
        return True
    return ensure().storage_buffers is not None


def wheel_rows_in_buffer(n_w: int) -> bool:
    """Whether the kernel for ``n_w`` wheels keeps its contact forces and wheel positions in
    a buffer, not registers (:mod:`taichi_rail.kernels.wheel_rows`): on SPIR-V (Vulkan)
    with more wheels than the kernel unrolls, or there on every backend with
    ``TAICHI_RAIL_WHEEL_ROWS=buffer`` (the tests run the CPU so, the layout of Vulkan)."""
    from .kernels.wheel_rows import in_buffer

    forced = os.environ.get(ROWS_VARIABLE, "").strip() == "buffer"
    return in_buffer(forced or ensure().spirv, n_w)


def ensure() -> BackendSettings:
    """The current settings, initialising with the defaults (``auto``) if needed."""
    return _current if _current is not None else init()


def current() -> BackendSettings | None:
    """The settings in force, or ``None`` before :func:`init`."""
    return _current


def _family(arch: str) -> str:
    """``"cuda"``, ``"vulkan"`` or ``"cpu"``: the device kind ``arch`` selects on this
    machine (``"auto"``: CUDA, then a hardware Vulkan device with f64, then the CPU)."""
    if arch != "auto":
        return arch
    if devices.cuda_available():
        return "cuda"
    return "vulkan" if devices.hardware_vulkan_device() is not None else "cpu"
