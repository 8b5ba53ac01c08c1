"""Backend parity: small campaigns on every backend this machine has, per realisation
against the CPU (``benchmarks/parity.py``), each backend in a fresh process.

Backends: the CPU with lane pack 1 (the layout of CUDA and Vulkan), the model's constant
arrays pooled (Vulkan's arguments, :mod:`taichi_rail.kernels.pool`) and the forces of more
than two wheels in a buffer (Vulkan's, :mod:`taichi_rail.kernels.wheel_rows`) always; Vulkan where a
Vulkan device with f64 exists (lavapipe in CI: ``.ci/run`` installs ``mesa-vulkan-drivers``);
CUDA where ``nvidia-smi`` is found. Without a device those tests skip, saying why.

Tolerance: every per-realisation variable (maxima, minima, sigma, means, loss of contact,
up-crossings, track outputs, unstable flags) within ``1e-9`` of the largest magnitude of
that variable. The backends differ in operation order and FMA contraction, about one
rounding (1e-16) per operation, carried through 10^3 to 10^4 steps of a damped system:
measured at most 3.9e-11 (lavapipe against the CPU, bogie-ch5 on beam-fd with Newmark),
1e-9 is the lowest tolerance allowed here and leaves a margin of 25. None of these cases
loses contact (where a bouncing wheel amplifies round-off, backends agree only
statistically: such a case would be compared within its CI instead).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.parity import CASES, SCALE_FLOOR, differences, load
from taichi_rail import devices

ROOT = Path(__file__).resolve().parents[2]
FAST = ["wagon-masses-rk4", "loco-rigid-zhai", "coach-masses-newmark"]
"""The cases of the default test run; the beam and the fixed meshes run in the slow suite,
one case per process pair (lavapipe: about 0.1 s per time step of the fe-discrete default
mesh; measured on 2 loaded cores, CPU reference included: the beam 191 s, the flat with RK4
1080 s, with Newmark 283 s, on the thesis mesh 325 s, the track on the bridge 1280 s)."""
SLOW = ["bogie-beam-newmark", "flat-fe-rk4", "flat-fe-newmark", "flat-fe-thesis-newmark",
        "bridge-newmark", "loco4-masses-rk4", "train-bridge-newmark"]


def _vulkan_reason() -> str | None:
    devs = devices.vulkan_devices()
    if not devs:
        return "no Vulkan device (on Debian: apt-get install mesa-vulkan-drivers)"
    if devices.taichi_vulkan_device(devs) is None or not devices.taichi_vulkan_device(
            devs).float64:
        return "the Vulkan device has no f64"
    return None


BACKENDS = {
    "cpu-pack1-pooled": (["--arch", "cpu", "--pack", "1", "--pool", "--rows-buffer"], None),
    "vulkan": (["--arch", "vulkan"], _vulkan_reason()),
    "cuda": (["--arch", "cuda"], None if devices.cuda_available() else "no CUDA device"),
}


def _run(tmp: Path, name: str, args: list[str], cases: list[str], timeout: float = 1500.0
         ) -> Path:
    out = tmp / f"{name}.npz"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("XDG_RUNTIME_DIR", str(tmp))
    env.pop("TAICHI_RAIL_PACK", None)
    done = subprocess.run([sys.executable, "-m", "benchmarks.parity", "run", *args,
                           "--out", str(out), *cases], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def cpu_reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("parity")
    return tmp, _run(tmp, "cpu", ["--arch", "cpu"], FAST)


def _compare(reference: Path, other: Path, cases: list[str]) -> None:
    a, _ = load(reference)
    b, _ = load(other)
    assert {k.split("/")[0] for k in a} == set(cases)
    worst = differences(a, b)
    bad = {k: d for k, d in worst.items() if not d <= SCALE_FLOOR}
    assert not bad, bad
    # the comparison is not empty: the forces moved and were compared
    assert any(k.endswith("/std") for k in worst)


@pytest.mark.parametrize("backend", list(BACKENDS))
def test_backend_matches_the_cpu_per_realisation(backend, cpu_reference):
    args, skip = BACKENDS[backend]
    if skip:
        pytest.skip(skip)
    tmp, ref = cpu_reference
    _compare(ref, _run(tmp, backend, args, FAST), FAST)


@pytest.mark.slow
@pytest.mark.parametrize("case", SLOW)
@pytest.mark.parametrize("backend", list(BACKENDS))
def test_beam_and_fixed_mesh_cases_match_the_cpu(backend, case, tmp_path):
    args, skip = BACKENDS[backend]
    if skip:
        pytest.skip(skip)
    _compare(_run(tmp_path, "cpu", ["--arch", "cpu"], [case]),
             _run(tmp_path, backend, args, [case], timeout=2400.0), [case])


def test_every_parity_case_is_a_campaign():
    """The cases are shipped campaigns, reduced: two realisations, one case."""
    import ensembles as tr
    from benchmarks.parity import reduced

    assert set(FAST) | set(SLOW) == set(CASES)
    for name in CASES:
        d = reduced(name)
        assert len(tr.load_campaign(d).cases) == 1 and d["ensemble"]["size"] == 2


def test_every_shipped_campaign_has_a_reduced_case():
    """``python -m benchmarks.parity run --campaigns`` covers every shipped campaign, each
    reduced to one case of two realisations that loads."""
    import ensembles as tr
    from benchmarks.parity import CAMPAIGN_CASES, CAMPAIGNS, reduced

    files = {file for file, _ in (*CASES.values(), *CAMPAIGN_CASES.values())}
    assert files == {p.name for p in CAMPAIGNS.glob("*.toml")}
    for name in CAMPAIGN_CASES:
        d = reduced(name)
        assert len(tr.load_campaign(d).cases) == 1 and d["ensemble"]["size"] == 2


@pytest.mark.slow
def test_every_reduced_case_plans():
    """Every reduction also plans: one the checks refuse (a dipped joint over a wheel's
    start) fails here, not minutes into a lavapipe run (20 s: the fixed meshes' plans)."""
    import ensembles as tr
    from benchmarks.parity import CAMPAIGN_CASES, reduced
    from ensembles.case_plan import plan_case

    for name in {**CASES, **CAMPAIGN_CASES}:
        plan_case(tr.load_campaign(reduced(name)).cases[0])
