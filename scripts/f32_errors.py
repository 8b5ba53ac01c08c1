"""What single precision costs: the parity cases in f32 against f64, on the CPU.

Consumer GPUs run f64 at 1/16 to 1/64 of their f32 rate and Apple's Metal has no f64, so
an f32 kernel is the fast path there. This script measures how far the shipped statistics
move: it runs the parity cases (:data:`benchmarks.parity.CASES`, small campaigns of the
shipped ones, and :data:`EXTRA_CASES`) once in f64 and once with ``run.precision = "f32"``,
and prints per case the largest relative change of σ_P, the force maxima, the impact factor
``max / static`` and every other per-realisation variable.

f32 is the production path (docs/architecture.md, "Single precision"): Taichi initialised
with ``default_fp = ti.f32``, the kernel built for ``ti.f32``, float32 work arrays; the host
side (profiles, plans, statistics from the kernel's running sums) stays f64. The pairs that
are offered in f32 (:data:`taichi_rail.precision.F32_PAIRS`) are those this script found
within :data:`TOLERANCE`, so to measure the others the f32 process lifts the refusal (it
sets every pair as offered and any number of steps, in that process only).

    PYTHONPATH=. python scripts/f32_errors.py [CASE ...] [--json out.json]

Each precision runs in a process of its own (Taichi is initialised once per process).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASES = ["wagon-masses-rk4", "loco-rigid-zhai", "coach-masses-newmark",
                 "bogie-beam-newmark", "flat-fe-newmark", "bridge-newmark"]
EXTRA_CASES: dict[str, tuple[str, dict]] = {
    # the (track, integrator) pairs the parity cases leave out, reduced the same way
    "wagon-rigid-rk4": ("quickstart.toml", {"track.model": "rigid", "run.integrator": "rk4",
                                            "run.distance": 120.0, "run.warmup": 40.0}),
    "loco-rigid-rk4": ("quickstart.toml", {"vehicle.preset": "loco-2dof",
                                           "track.model": "rigid", "run.integrator": "rk4",
                                           "run.distance": 120.0, "run.warmup": 40.0}),
    "wagon-masses-zhai": ("quickstart.toml", {"run.integrator": "zhai",
                                              "run.distance": 120.0, "run.warmup": 40.0}),
    "bogie-beam-rk4": ("ch5_hertz_linearisation.toml", {"run.integrator": "rk4",
                                                        "run.distance": 40.0,
                                                        "run.warmup": 20.0}),
    # the flat on fe-discrete at 10 m/s over 3 m, as measured for the table of
    # docs/architecture.md, "Single precision" (the parity case flat-fe-rk4 runs shorter
    # and faster, for lavapipe)
    "flat-fe-rk4-3m": ("ch6_wheel_flat.toml", {"run.integrator": "rk4", "run.warmup": 1.0,
                                               "run.distance": 3.0}),
    "class181-bridge-rk4": ("ch7_impact_factors.toml", {"run.integrator": "rk4",
                                                        "run.warmup": 1.0,
                                                        "run.distance": 3.0}),
    # the quickstart's own length (1400 m), two between and longer ones: without a launch
    # origin of its own f32's error grew with the distance run (docs/architecture.md,
    # "Single precision")
    "wagon-masses-rk4-long": ("quickstart.toml", {}),
    "wagon-masses-rk4-400": ("quickstart.toml", {"run.distance": 400.0, "run.warmup": 100.0}),
    "wagon-masses-rk4-800": ("quickstart.toml", {"run.distance": 800.0, "run.warmup": 200.0}),
    "wagon-rigid-rk4-long": ("quickstart.toml", {"track.model": "rigid",
                                                 "run.integrator": "rk4"}),
    # a moving window over random supports: the kernel shifts the supports with the mesh
    "window-supports-fe-rk4": ("ch6_long_run_window.toml", {
        "run.integrator": "rk4", "run.warmup": 5.0, "run.distance": 20.0,
        "defect.position": 30.0, "track.ballast_cov": 0.3}),
    # a wheel flat on a co-moving track over several launches (each f32 launch there has
    # an origin of its own: the flat's phase moves with it)
    "flat-masses-rk4": ("ch6_wheel_flat.toml", {"track.model": "discrete-masses",
                                                "run.integrator": "rk4", "run.warmup": 20.0,
                                                "run.distance": 300.0}),
    "wagon-masses-rk4-10km": ("quickstart.toml", {"run.distance": 10000.0}),
    "flat-masses-rk4-long": ("ch6_wheel_flat.toml", {"track.model": "discrete-masses",
                                                     "run.integrator": "rk4",
                                                     "run.warmup": 20.0,
                                                     "run.distance": 1400.0}),
    "bridge-track-rk4": ("ch7_track_on_bridge.toml", {"run.integrator": "rk4",
                                                      "run.warmup": 1.0, "run.distance": 3.0}),
}
"""Cases of this script besides :data:`benchmarks.parity.CASES` (same reduction)."""
TOLERANCE = 1e-3
"""Relative change below which f32 is acceptable for a statistic
(:data:`taichi_rail.precision.TOLERANCE`)."""
JUDGED = ("sigma_P (ensemble)", "max", "contact_force_peak", "impact factor")
"""The statistics the verdict is on: σ_P, the force maxima and the impact factor (the
per-realisation mean of ``P - P_s``, a small number, moves more everywhere)."""


def _run(precision: str, cases: list[str], out: Path) -> None:
    if precision == "f32":
        from taichi_rail import precision as policy
        from taichi_rail.integrators import INTEGRATORS
        from taichi_rail.tracks import TRACK_MODELS

        policy.F32_PAIRS = frozenset((t, i) for t in TRACK_MODELS for i in INTEGRATORS)
        policy.F32_MAX_STEPS = 2**62
    from benchmarks.parity import run

    run("cpu", cases, out, EXTRA_CASES, precision=precision)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(a))) if a.size else 0.0
    if not np.array_equal(np.isnan(a), np.isnan(b)):
        return float("inf")
    a, b = np.nan_to_num(a), np.nan_to_num(b)
    return 0.0 if scale == 0.0 else float(np.max(np.abs(a - b)) / scale)


def compare(f64_file: Path, f32_file: Path) -> dict[str, dict[str, float]]:
    """Per case, the largest relative change of each per-realisation variable, and of the
    ensemble σ_P (the pooled ``std``) and impact factor ``max / static``."""
    from benchmarks.parity import load

    a, _ = load(f64_file)
    b, _ = load(f32_file)
    out: dict[str, dict[str, float]] = {}
    for key in sorted(a):
        case, var = key.split("/", 1)
        row = out.setdefault(case, {})
        row[var] = _relative(a[key], b[key])
        if var == "std":  # (case, realisation, wheel): pooled over the realisations
            sa = np.sqrt(np.mean(a[key] ** 2, axis=1))
            sb = np.sqrt(np.mean(b[key] ** 2, axis=1))
            row["sigma_P (ensemble)"] = float(np.max(np.abs(sb - sa) / sa))
    for case, row in out.items():
        if f"{case}/max" in a and f"{case}/static" in a:
            ia = a[f"{case}/max"] / a[f"{case}/static"][:, None, :]
            ib = b[f"{case}/max"] / b[f"{case}/static"][:, None, :]
            row["impact factor"] = _relative(ia, ib)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cases", nargs="*", default=DEFAULT_CASES)
    parser.add_argument("--json", type=Path, help="write the table as JSON")
    parser.add_argument("--precision", choices=("f32", "f64"), help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.precision:
        _run(args.precision, args.cases, args.out)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for precision in ("f64", "f32"):
            files[precision] = Path(tmp) / f"{precision}.npz"
            done = subprocess.run([sys.executable, __file__, "--precision", precision,
                                   "--out", str(files[precision]), *args.cases], cwd=ROOT)
            if done.returncode:
                return done.returncode
        table = compare(files["f64"], files["f32"])
    for case, row in table.items():
        worst = max(row.get(k, 0.0) for k in JUDGED)
        verdict = "within" if worst <= TOLERANCE else "outside"
        print(f"{case}: largest relative change of σ_P, maxima, impact factor {worst:.2e} "
              f"({verdict} {TOLERANCE:g})")
        for var, d in sorted(row.items(), key=lambda kv: -kv[1])[:6]:
            print(f"    {var:28s} {d:.2e}")
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
