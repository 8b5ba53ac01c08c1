"""What single precision would cost: the parity cases in f32 against f64, on the CPU.

Consumer GPUs run f64 at 1/16 to 1/64 of their f32 rate and Apple's Metal has no f64, so
an f32 kernel would be the fast path there. This script measures, before any such mode is
offered, how far the shipped statistics move: it runs the parity cases
(:data:`benchmarks.parity.CASES`, small campaigns of the shipped ones) once in f64 and once
with the whole kernel in f32, and prints per case the largest relative change of σ_P, the
force maxima, the impact factor ``max / static`` and every other per-realisation variable.

How f32 is made (for this measurement only; no campaign key selects it): ``ti.f64`` is
rebound to ``ti.f32`` before any kernel is built, so every type the kernel builder names
(scalars, vectors, argument packs, ``default_fp``) is f32, and every float64 array is
copied to float32 for each launch and back after it. The host side (profiles, plans,
statistics from the kernel's running sums) stays f64: the numbers measure the kernel's
arithmetic in f32, which is what a GPU port would change.

    PYTHONPATH=. python scripts/f32_errors.py [CASE ...] [--json out.json]

Each precision runs in a process of its own (Taichi is initialised once per process).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import fields, is_dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASES = ["wagon-masses-rk4", "loco-rigid-zhai", "coach-masses-newmark",
                 "bogie-beam-newmark", "flat-fe-newmark", "bridge-newmark"]
TOLERANCE = 1e-3
"""Relative change below which f32 would be acceptable for a statistic."""


def _aligned32(a: np.ndarray) -> np.ndarray:
    """A float32 copy of ``a`` whose data start on a 64-byte boundary (as the packs')."""
    buf = np.zeros(a.size + 16, dtype=np.float32)
    off = (-buf.ctypes.data % 64) // 4
    out = buf[off:off + a.size].reshape(a.shape)
    out[...] = a
    return out


def _f32_kernels() -> None:
    """Rebind ``ti.f64`` to ``ti.f32`` and run every ensemble kernel on float32 copies."""
    import taichi as ti

    ti.f64 = ti.f32
    from taichi_rail.kernels import builder, pool

    def cast(data):
        if data is None or not is_dataclass(data):
            return data, []
        changes, back = {}, []
        for f in fields(data):
            a = getattr(data, f.name)
            if isinstance(a, np.ndarray) and a.dtype == np.float64:
                c = _aligned32(a)
                changes[f.name] = c
                back.append((a, c))
        return replace(data, **changes), back

    original_call = builder.EnsembleKernel.__call__
    original_pools = pool.PoolLayout.pools

    def pools(self, groups):
        f, i = original_pools(self, groups)
        return _aligned32(f), i

    def call(self, state, work, vehicle, wheels, track, excitation, records, scalars,
             implicit=None):
        groups = [cast(g) for g in (state, vehicle, wheels, track, excitation, records,
                                    implicit)]
        work32 = {k: _aligned32(v) for k, v in work.items()}
        (s, bs), (v, _), (w, _), (t, bt), (e, _), (r, br), (im, _) = groups
        original_call(self, s, work32, v, w, t, e, r, scalars, im)
        for a, c in bs + bt + br:
            a[...] = c
        for k in work:
            work[k][...] = work32[k]

    builder.EnsembleKernel.__call__ = call
    pool.PoolLayout.pools = pools


def _run(precision: str, cases: list[str], out: Path) -> None:
    if precision == "f32":
        _f32_kernels()
    from benchmarks.parity import run

    run("cpu", cases, out)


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
        worst = max(row.values())
        verdict = "within" if worst <= TOLERANCE else "outside"
        print(f"{case}: largest relative change {worst:.2e} ({verdict} {TOLERANCE:g})")
        for var, d in sorted(row.items(), key=lambda kv: -kv[1])[:6]:
            print(f"    {var:28s} {d:.2e}")
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
