"""``run.precision = "f32"`` on Vulkan (lavapipe in CI) against f64 on the CPU: a reduced
quickstart (the wagon on discrete masses, RK4, 80 m, two realisations), each run in a fresh
process (one backend and precision per process). Measured on lavapipe: σ_P and the maxima
within 4.4e-6 of CPU f64, and within 1.5e-5 of CPU f32 with lane pack 1
(docs/architecture.md, "Single precision"); the test asks for the offered 1e-3."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_rail import devices

ROOT = Path(__file__).resolve().parents[2]
CODE = """
import json, sys, warnings
from pathlib import Path
warnings.simplefilter("ignore")
import numpy as np
import ensembles as tr
from benchmarks.parity import reduced
d = reduced("wagon-masses-rk4")
d["run"].update(distance=80.0, warmup=20.0)
res = tr.run(d, out=Path(sys.argv[3]), arch=sys.argv[1], precision=sys.argv[2])
store = tr.open_store(res.attrs["store"])
print(json.dumps({"precision": store.attrs["precision"], "device": res.attrs["device"],
                  "sigma_P": res.std_estimate.values.ravel().tolist(),
                  "max": np.asarray(store["max"].values).ravel().tolist()}))
"""


def _run(tmp_path: Path, arch: str, precision: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("XDG_RUNTIME_DIR", str(tmp_path))
    done = subprocess.run([sys.executable, "-c", CODE, arch, precision,
                           str(tmp_path / f"{arch}-{precision}.zarr")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.skipif(not devices.vulkan_devices(), reason="no Vulkan device (on Debian: "
                    "apt-get install mesa-vulkan-drivers)")
def test_vulkan_f32_against_cpu_f64(tmp_path):
    vk = _run(tmp_path, "vulkan", "f32")
    cpu = _run(tmp_path, "cpu", "f64")
    assert (vk["precision"], cpu["precision"]) == ("f32", "f64")
    for key in ("sigma_P", "max"):
        x, y = np.asarray(cpu[key]), np.asarray(vk[key])
        assert np.max(np.abs(y - x) / np.abs(x)) <= 1e-3, key
        assert not np.array_equal(x, y), (key, "f32 gave the f64 bits")
