"""Device discovery (:mod:`taichi_rail.devices`) and ``arch = "auto"``: CUDA, then a
hardware Vulkan device with f64, then the CPU, never a software Vulkan device unless asked."""

from __future__ import annotations

import subprocess
import sys

from taichi_rail import devices
from taichi_rail.devices import VulkanDevice


def _dev(index, kind, *, f64=True, api=(1, 3), compute=True, wide=True, name=None):
    return VulkanDevice(index=index, name=name or f"{kind}-{index}", kind=kind, api=api,
                        float64=f64, compute=compute, wide_lines=wide)


LAVAPIPE = _dev(0, "cpu", name="llvmpipe (LLVM 15.0.6, 256 bits)")


def test_auto_never_takes_a_software_device():
    assert devices.hardware_vulkan_device((LAVAPIPE,)) is None
    gpu = _dev(1, "integrated-gpu", api=(1, 2))
    assert devices.hardware_vulkan_device((LAVAPIPE, gpu)) == gpu


def test_a_gpu_without_f64_is_not_taken():
    assert devices.hardware_vulkan_device((_dev(0, "discrete-gpu", f64=False),)) is None


def test_taichi_score_prefers_a_discrete_gpu(monkeypatch):
    """Taichi 1.7.4's ranking: a discrete GPU above an integrated one above lavapipe, even
    where lavapipe has the newer API version; TI_VISIBLE_DEVICE names a device."""
    monkeypatch.delenv("TI_VISIBLE_DEVICE", raising=False)
    integrated = _dev(1, "integrated-gpu", api=(1, 2))
    discrete = _dev(2, "discrete-gpu", api=(1, 1))
    assert devices.taichi_vulkan_device((LAVAPIPE, integrated)) == integrated
    assert devices.taichi_vulkan_device((LAVAPIPE, integrated, discrete)) == discrete
    assert devices.taichi_vulkan_device((LAVAPIPE,)) == LAVAPIPE
    monkeypatch.setenv("TI_VISIBLE_DEVICE", "0")
    assert devices.taichi_vulkan_device((LAVAPIPE, discrete)) == LAVAPIPE


def test_describe_names_the_cpu_and_what_auto_picks():
    d = devices.describe()
    assert d["cpu"] and "cores" in d["cpu"]
    assert d["auto"] in ("cpu", "cuda", "vulkan")
    for v in d["vulkan"]:
        assert {"index", "name", "type", "api", "float64"} <= set(v)


def test_auto_runs_on_the_cpu_where_the_only_vulkan_device_is_software():
    """In a fresh process: with no CUDA device and no hardware Vulkan device (lavapipe, if
    installed, does not count), ``auto`` resolves to the CPU and says so by name."""
    code = """
from taichi_rail import backend, devices
hw = devices.hardware_vulkan_device(devices.vulkan_devices())
if devices.cuda_available() or hw is not None:
    print("SKIP")
else:
    s = backend.init("auto", 1)
    print(s.resolved, s.gpu_style, s.device)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()[-1]
    if out != "SKIP":
        resolved, gpu_style, device = out.split(" ", 2)
        assert resolved in ("x64", "arm64") and gpu_style == "False"
        assert device == devices.cpu_name()
