"""What compute devices this machine has, found without initialising Taichi.

:mod:`taichi_rail.backend` uses this to resolve ``arch = "auto"`` (CUDA, then a hardware
Vulkan device with f64, then the CPU) and to record the device a run used by name.

Vulkan devices are listed through the Vulkan loader (``libvulkan.so.1``) with ``ctypes``, in
a child process (:func:`vulkan_devices`): a broken driver then cannot take this process down,
and a process that never asks for Vulkan never loads it. A device is described by what the
Vulkan specification's ``VkPhysicalDeviceProperties`` and ``VkPhysicalDeviceFeatures`` give:
its name, its type (``"discrete-gpu"``, ``"integrated-gpu"``, ``"virtual-gpu"``, ``"cpu"``:
a software rasteriser such as Mesa's lavapipe, ``"other"``), its API version and whether its
shaders have f64 (``shaderFloat64``), which every kernel of this package needs.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

DEVICE_TYPES = ("other", "integrated-gpu", "discrete-gpu", "virtual-gpu", "cpu")
"""``VkPhysicalDeviceType`` 0 ... 4, by name."""

HARDWARE_TYPES = ("integrated-gpu", "discrete-gpu", "virtual-gpu")
"""Device types ``arch = "auto"`` may pick: a software (``"cpu"``) device never."""

PROBE_TIMEOUT = 30.0
"""Seconds the child process that lists the Vulkan devices may take [s]."""


@dataclass(frozen=True)
class VulkanDevice:
    """One Vulkan physical device, as the loader enumerates it.

    Attributes
    ----------
    index: its place in the loader's enumeration (what ``TI_VISIBLE_DEVICE`` takes).
    name: ``deviceName``.
    kind: one of :data:`DEVICE_TYPES`.
    api: ``(major, minor)`` of its ``apiVersion``.
    float64: whether its shaders have f64 (``shaderFloat64``).
    compute: whether it has a queue family with compute.
    wide_lines: ``wideLines`` (part of Taichi's device score).
    storage_buffers: ``maxPerStageDescriptorStorageBuffers``, the storage buffers (one per
        ndarray a kernel reads or writes) a compute shader may bind (32 on lavapipe; 0:
        not known).
    """

    index: int
    name: str
    kind: str
    api: tuple[int, int]
    float64: bool
    compute: bool
    wide_lines: bool
    storage_buffers: int = 0

    @property
    def hardware(self) -> bool:
        """Whether it is a GPU (not a software device on the CPU)."""
        return self.kind in HARDWARE_TYPES

    def taichi_score(self) -> int:
        """The score Taichi 1.7.4's Vulkan backend ranks devices by (it takes the highest,
        the first of equals, unless ``TI_VISIBLE_DEVICE`` names one): a compute queue 1000,
        ``wideLines`` 100, an integrated GPU 500, a discrete one 1000, 100 per minor API
        version."""
        return (1000 * self.compute + 100 * self.wide_lines
                + 500 * (self.kind == "integrated-gpu") + 1000 * (self.kind == "discrete-gpu")
                + 100 * self.api[1])


def _probe_vulkan() -> list[dict]:
    """List the Vulkan physical devices through the loader (runs in the child process)."""
    import ctypes

    try:
        vk = ctypes.CDLL("libvulkan.so.1")
    except OSError:
        return []
    vp = ctypes.c_void_p
    u32 = ctypes.c_uint32

    class InstanceCreateInfo(ctypes.Structure):
        _fields_ = [("sType", u32), ("pNext", vp), ("flags", u32), ("pApplicationInfo", vp),
                    ("enabledLayerCount", u32), ("ppEnabledLayerNames", vp),
                    ("enabledExtensionCount", u32), ("ppEnabledExtensionNames", vp)]

    vk.vkCreateInstance.argtypes = [vp, vp, ctypes.POINTER(vp)]
    vk.vkEnumeratePhysicalDevices.argtypes = [vp, ctypes.POINTER(u32), vp]
    vk.vkGetPhysicalDeviceProperties.argtypes = [vp, vp]
    vk.vkGetPhysicalDeviceFeatures.argtypes = [vp, vp]
    vk.vkGetPhysicalDeviceQueueFamilyProperties.argtypes = [vp, ctypes.POINTER(u32), vp]
    vk.vkDestroyInstance.argtypes = [vp, vp]
    info = InstanceCreateInfo(sType=1)  # VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO
    instance = vp()
    if vk.vkCreateInstance(ctypes.byref(info), None, ctypes.byref(instance)) != 0:
        return []
    try:
        count = u32(0)
        vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), None)
        handles = (vp * count.value)()
        vk.vkEnumeratePhysicalDevices(instance, ctypes.byref(count), handles)
        out = []
        for i in range(count.value):
            # VkPhysicalDeviceProperties: apiVersion, driverVersion, vendorID, deviceID,
            # deviceType (uint32 each), deviceName[256], then more (a generous buffer)
            props = ctypes.create_string_buffer(4096)
            vk.vkGetPhysicalDeviceProperties(handles[i], props)
            head = (u32 * 5).from_buffer_copy(props.raw[:20])
            name = props.raw[20:276].split(b"\0", 1)[0].decode("utf-8", "replace")
            # VkPhysicalDeviceLimits starts at byte 296 (after pipelineCacheUUID[16], at
            # 8-byte alignment); maxPerStageDescriptorStorageBuffers is at 76 in it
            storage = int.from_bytes(props.raw[372:376], sys.byteorder)
            # VkPhysicalDeviceFeatures: 55 VkBool32; wideLines is the 16th, shaderFloat64
            # the 40th
            feats = (u32 * 64)()
            vk.vkGetPhysicalDeviceFeatures(handles[i], feats)
            nq = u32(0)
            vk.vkGetPhysicalDeviceQueueFamilyProperties(handles[i], ctypes.byref(nq), None)
            queues = (u32 * (6 * max(nq.value, 1)))()  # 24-byte VkQueueFamilyProperties
            vk.vkGetPhysicalDeviceQueueFamilyProperties(handles[i], ctypes.byref(nq), queues)
            compute = any(queues[6 * q] & 0x2 for q in range(nq.value))  # COMPUTE_BIT
            api = head[0]
            out.append({"index": i, "name": name,
                        "kind": DEVICE_TYPES[head[4]] if head[4] < 5 else "other",
                        "api": [(api >> 22) & 0x7F, (api >> 12) & 0x3FF],
                        "float64": bool(feats[39]), "compute": bool(compute),
                        "wide_lines": bool(feats[15]), "storage_buffers": storage})
        return out
    finally:
        vk.vkDestroyInstance(instance, None)


@lru_cache(maxsize=1)
def vulkan_devices() -> tuple[VulkanDevice, ...]:
    """The Vulkan devices of this machine (none without a loader or a driver), listed once
    per process in a child process (:data:`PROBE_TIMEOUT`)."""
    code = "import json, taichi_rail.devices as d; print(json.dumps(d._probe_vulkan()))"
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=PROBE_TIMEOUT, env=_probe_env())
        rows = json.loads(done.stdout.strip().splitlines()[-1]) if done.returncode == 0 else []
    except (OSError, subprocess.TimeoutExpired, ValueError, IndexError):
        rows = []
    return tuple(VulkanDevice(index=r["index"], name=r["name"], kind=r["kind"],
                              api=tuple(r["api"]), float64=r["float64"], compute=r["compute"],
                              wide_lines=r["wide_lines"],
                              storage_buffers=r.get("storage_buffers", 0)) for r in rows)


def _probe_env() -> dict[str, str]:
    """The environment of the probe: this one, with ``XDG_RUNTIME_DIR`` left as it is and
    the package importable from where it is loaded."""
    env = dict(os.environ)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH")) if p)
    return env


def taichi_vulkan_device(devices: tuple[VulkanDevice, ...] | None = None
                         ) -> VulkanDevice | None:
    """The device Taichi's Vulkan backend will run on: the one ``TI_VISIBLE_DEVICE`` names
    where that is a valid index of a device with a compute queue, else the highest
    :meth:`VulkanDevice.taichi_score` (the first of equals); ``None`` without a device."""
    devices = vulkan_devices() if devices is None else devices
    wanted = os.environ.get("TI_VISIBLE_DEVICE", "").strip()
    if wanted.isdigit() and int(wanted) < len(devices) and devices[int(wanted)].compute:
        return devices[int(wanted)]
    best = None
    for dev in devices:
        if dev.compute and (best is None or dev.taichi_score() > best.taichi_score()):
            best = dev
    return best


def hardware_vulkan_device(devices: tuple[VulkanDevice, ...] | None = None
                           ) -> VulkanDevice | None:
    """The best hardware (GPU) Vulkan device with f64 and a compute queue, by Taichi's
    score; ``None`` if there is none (a software device such as lavapipe does not count)."""
    if devices is None:
        devices = vulkan_devices() if _may_have_gpu() else ()
    usable = [d for d in devices if d.hardware and d.float64 and d.compute]
    return max(usable, key=VulkanDevice.taichi_score, default=None)


def _may_have_gpu() -> bool:
    """Whether this machine may have a hardware Vulkan device. On Linux a GPU driver shows
    itself as a device node (``/dev/dri/renderD*`` for Mesa's drivers, ``/dev/nvidia*``,
    ``/dev/dxg`` under WSL); without one the probe is skipped: listing the devices loads every
    installed driver, lavapipe's LLVM among them, about 2 s. Elsewhere: ``True``."""
    if not sys.platform.startswith("linux"):
        return True
    dev = Path("/dev")
    return (any(dev.glob("dri/renderD*")) or any(dev.glob("nvidia[0-9]*"))
            or (dev / "dxg").exists())


def cuda_available() -> bool:
    """Whether a CUDA device is visible (``nvidia-smi`` on the path; checked without
    initialising Taichi)."""
    return shutil.which("nvidia-smi") is not None


@lru_cache(maxsize=1)
def cuda_device_name() -> str:
    """The name of the first visible CUDA device (``nvidia-smi``), or ``"CUDA device"``."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES", "").split(",")[0].strip()
    cmd = ["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"]
    if visible:
        cmd += ["-i", visible]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=PROBE_TIMEOUT)
        name = done.stdout.strip().splitlines()[0].strip() if done.returncode == 0 else ""
    except (OSError, subprocess.TimeoutExpired, IndexError):
        name = ""
    return name or "CUDA device"


@lru_cache(maxsize=1)
def cpu_name() -> str:
    """The processor's model name (``/proc/cpuinfo`` on Linux), with its logical core
    count, e.g. ``"Intel(R) Xeon(R) ... (2 cores)"``."""
    name = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    name = name or platform.processor() or platform.machine() or "CPU"
    return f"{name} ({os.cpu_count() or 1} cores)"


def describe() -> dict:
    """Every device this package could run on, for ``taichi-rail presets``: the CPU, the
    CUDA device (or ``None``), the Vulkan devices, and what ``arch = "auto"`` picks."""
    vk = vulkan_devices()
    hw = hardware_vulkan_device(vk)
    auto = "cuda" if cuda_available() else "vulkan" if hw is not None else "cpu"
    return {"cpu": cpu_name(),
            "cuda": cuda_device_name() if cuda_available() else None,
            "vulkan": [{"index": d.index, "name": d.name, "type": d.kind,
                        "api": f"{d.api[0]}.{d.api[1]}", "float64": d.float64}
                       for d in vk],
            "auto": auto}
