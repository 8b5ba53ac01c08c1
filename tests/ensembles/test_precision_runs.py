"""``run.precision = "f32"`` against f64 on two tiny campaigns of the offered set: the
wagon on discrete masses (a reduced quickstart) and the bogie with a wheel flat on
fe-discrete, both RK4 (docs/architecture.md, "Single precision": within 1e-3 relative on
σ_P and the maxima). A process runs one precision (taichi_rail.backend), so the f32 runs
are in a fresh process and the f64 runs in this one; the run JSON and the store record the
precision of each. The fe-discrete cases (a wheel flat; a moving window over random
supports) take 20 to 60 s: they are in the slow suite."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.parity import reduced

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 1e-3


def campaigns() -> dict[str, dict]:
    """The two tiny campaigns (two realisations each), by name."""
    wagon = reduced("wagon-masses-rk4")
    wagon["run"].update(distance=80.0, warmup=20.0)
    flat = reduced("flat-fe-rk4")
    flat["run"].update(distance=2.0, warmup=1.0, speed=10.0)
    # a moving window over random supports: the kernel shifts the supports, which must come
    # back from the f32 copies (without that, 0.16 off: docs/architecture.md)
    window = reduced("ch6-long-window")
    window["run"].update(integrator="rk4", distance=20.0, warmup=5.0)
    window["track"]["ballast_cov"] = 0.3
    window["defect"][0]["position"] = 30.0
    return {"wagon-masses": wagon, "flat-fe": flat, "window-fe": window}


def run_all(precision: str, folder: Path, names: list[str]) -> dict[str, dict]:
    """σ_P per wheel, every realisation's maximum force and the recorded precisions of the
    campaigns ``names``."""
    import ensembles as tr

    out = {}
    for name in names:
        d = campaigns()[name]
        res = tr.run(d, out=folder / f"{name}-{precision}.zarr", arch="cpu",
                     precision=precision)
        store = tr.open_store(res.attrs["store"])
        out[name] = {"sigma_P": res.std_estimate.values.ravel().tolist(),
                     "max": np.asarray(store["max"].values).ravel().tolist(),
                     "json": res.attrs["precision"], "store": store.attrs["precision"],
                     "runs": json.loads(store.attrs["runs"])[0]["precision"]}
    return out


def _f32_in_a_fresh_process(tmp_path: Path, names: list[str]) -> dict[str, dict]:
    code = ("import json, sys, warnings; from pathlib import Path; "
            "warnings.simplefilter('ignore'); "
            "from tests.ensembles.test_precision_runs import run_all; "
            "print(json.dumps(run_all('f32', Path(sys.argv[1]), sys.argv[2:])))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path), *names], cwd=ROOT,
                          env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", ["wagon-masses",
                                  pytest.param("flat-fe", marks=pytest.mark.slow),
                                  pytest.param("window-fe", marks=pytest.mark.slow)])
def test_f32_within_1e3_of_f64_and_recorded(tmp_path, recwarn, name):
    b = _f32_in_a_fresh_process(tmp_path, [name])[name]
    a = run_all("f64", tmp_path, [name])[name]
    assert (a["json"], a["store"], a["runs"]) == ("f64", "f64", "f64")
    assert (b["json"], b["store"], b["runs"]) == ("f32", "f32", "f32")
    for key in ("sigma_P", "max"):
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert np.all(np.isfinite(y)), (key, y)
        rel = np.max(np.abs(y - x) / np.abs(x))
        assert rel <= TOLERANCE, (key, rel)
        assert not np.array_equal(x, y), (key, "f32 gave the f64 bits")
