"""The launch check of :mod:`taichi_rail.kernels.loop_limit` on lavapipe, whose loops all
end once an invocation has made 65535 loop iterations in all: a launch whose limit is spent
anywhere, its last step included, reports -1; one that stays under it reports its steps.
Run in a fresh process (one backend per process). The old form of the check (a loop that
``break``-s at its second lap) is run beside it: Mesa unrolls it, and it misses the cut."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_rail import devices

ROOT = Path(__file__).resolve().parents[2]
CODE = """
import json
import taichi as ti
from taichi_rail.kernels.loop_limit import completed_function
ti.init(arch=ti.vulkan, offline_cache=False, log_level=ti.ERROR)
completed = completed_function(ti, True, ti.f64)
out = ti.ndarray(ti.f64, 3)

@ti.kernel
def launch(count: ti.i32, per_step: ti.i32, res: ti.types.ndarray()):
    for _ in range(1):  # one invocation: count steps of per_step loop laps each
        ran = 0
        total = 0
        for _k in range(count):
            for _i in range(per_step):
                total = total + 1
            ran = ran + 1
        laps = 0  # the old check: unrolled by the shader compiler
        for _j in range(count + 1):
            laps = laps + 1
            if laps == 2:
                break
        res[0] = completed(count, ran)
        res[1] = ti.select(laps != 2 or ran != count, -1.0, ti.cast(count, ti.f64))
        res[2] = total

rows = {}
for per_step in (1000, 9000, 9361, 9400):
    launch(7, per_step, out)
    rows[per_step] = out.to_numpy().tolist()
print(json.dumps(rows))
"""


@pytest.mark.skipif(not any(d.name.startswith("llvmpipe") for d in devices.vulkan_devices()),
                    reason="no lavapipe (on Debian: apt-get install mesa-vulkan-drivers)")
def test_a_launch_cut_in_its_last_step_is_found(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("XDG_RUNTIME_DIR", str(tmp_path))
    script = tmp_path / "launch_check.py"  # Taichi reads a kernel's source from its file
    script.write_text(CODE)
    done = subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = {int(k): v for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items()}
    # 7 steps of 1000 or 9000 laps fit in 65535 with the checks' own laps: complete
    assert rows[1000] == [7.0, 7.0, 7000.0]
    assert rows[9000] == [7.0, 7.0, 63000.0]
    # 7 x 9361 = 65527: the limit is spent in the last step's loop or in the check's own
    # laps; 7 x 9400: in the last step (six steps ran in full, the seventh was cut)
    for per_step in (9361, 9400):
        new, old, total = rows[per_step]
        assert new == -1.0, per_step
        assert total < 7 * per_step or per_step == 9361, per_step
    assert rows[9400][1] == 7.0, "the old check found the cut: update the module's docstring"
