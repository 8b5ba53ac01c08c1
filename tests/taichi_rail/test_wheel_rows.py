"""The contact forces and wheel positions in a buffer (:mod:`taichi_rail.kernels.wheel_rows`,
the layout of a Vulkan kernel with more wheels than are unrolled) against the registers of
the CPU's kernel, on the CPU, realisation by realisation.

Both layouts do the same operations on the same values; only where the forces are kept
differs, which may change how fast-math groups a few operations. Tolerance: 1e-12 of each
variable's largest magnitude, about 10^4 roundings of 1e-16 (the runs take 10^3 steps).
"""

from __future__ import annotations

import numpy as np
import pytest

import ensembles as tr
from benchmarks.parity import reduced
from taichi_rail import backend
from taichi_rail.kernels.wheel_rows import in_buffer

TOLERANCE = 1e-12


def _variables(campaign: dict, tmp_path, name: str) -> dict[str, np.ndarray]:
    res = tr.run(tr.load_campaign(campaign), out=tmp_path / f"{name}.zarr", arch="cpu")
    ds = tr.open_store(res.attrs["store"])
    return {v: np.asarray(ds[v].values, dtype=float) for v in ds.data_vars
            if np.asarray(ds[v].values).dtype.kind in "fiub"}


def test_four_wheels_with_rk4_agree_in_both_layouts(tmp_path, monkeypatch):
    campaign = reduced("loco4-masses-rk4")
    campaign["run"].update({"warmup": 5.0, "distance": 15.0})
    campaign["irregularity"] = {"psd": "fra-fryba", "track_class": 4}
    assert not backend.wheel_rows_in_buffer(4)
    registers = _variables(campaign, tmp_path, "registers")
    monkeypatch.setenv(backend.ROWS_VARIABLE, "buffer")
    assert backend.wheel_rows_in_buffer(4) and not backend.wheel_rows_in_buffer(2)
    buffered = _variables(campaign, tmp_path, "buffered")
    assert registers.keys() == buffered.keys()
    assert np.std(registers["std"]) > 0  # the forces moved
    for name, a in registers.items():
        scale = np.max(np.abs(a)) if a.size else 0.0
        np.testing.assert_allclose(buffered[name], a, rtol=0,
                                   atol=TOLERANCE * scale, err_msg=name)


@pytest.mark.parametrize(("spirv", "n_w", "expected"), [
    (True, 4, True), (True, 20, True), (True, 2, False), (False, 20, False)])
def test_only_spirv_kernels_with_run_time_wheel_loops_buffer(spirv, n_w, expected):
    assert in_buffer(spirv, n_w) is expected
