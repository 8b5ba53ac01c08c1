"""Ranges over repeated runs: ``python -m benchmarks summarise bench R1.json R2.json ...``
(results of ``python -m benchmarks peers --json``) or ``... simd S1.json S2.json ...``
(results of ``python -m benchmarks simd --json``). Prints markdown tables of min - max.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def _rng(vals: list[float | None], fmt: str, scale: float = 1.0) -> str:
    v = [x * scale for x in vals if x is not None]
    if not v:
        return "-"
    lo, hi = min(v), max(v)
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else (
        f"{format(lo, fmt)} – {format(hi, fmt)}")


def bench_table(runs: list[dict[str, Any]]) -> str:
    """Markdown table of :func:`benchmarks.bench_peers.run_bench` results (ranges over
    ``runs``)."""
    names = list(runs[0]["engines"])
    head = ("| engine | realisation-steps/s | ours/peer | compile cold / warm [s] | "
            "start cold / warm [s] | peak memory [MiB] | % fp64 bound (vector / scalar) | "
            "check: max rel. error |")
    out = [head, "|" + "---|" * 8]
    for n in names:
        rs = [r["engines"][n] for r in runs if r["engines"][n].get("status") == "ok"]
        if not rs:
            out.append(f"| {n} | {runs[0]['engines'][n].get('status')} |" + " |" * 7)
            continue

        def g(k: str, rs: list[dict[str, Any]] = rs) -> list[float | None]:
            return [r.get(k) for r in rs]

        err = [max(v for k, v in r["check"].items() if k.startswith("err_")) for r in rs]
        mem = f"{_rng(g('peak_memory_mib'), '.1f')} ({rs[0]['memory_method']})"
        out.append(
            f"| {n} | {_rng(g('realisation_steps_per_s'), '.3g')} | "
            f"{_rng(g('ratio_ours_over_peer'), '.3g')} | "
            f"{_rng(g('compile_cold_s'), '.2f')} / {_rng(g('compile_warm_s'), '.2f')} | "
            f"{_rng(g('start_cold_s'), '.1f')} / {_rng(g('start_warm_s'), '.1f')} | {mem} | "
            f"{_rng(g('flop_bound_fraction'), '.1f', 100)} / "
            f"{_rng(g('scalar_bound_fraction'), '.1f', 100)} | {_rng(err, '.1e')} |")
    return "\n".join(out)


def simd_table(runs: list[dict[str, Any]]) -> str:
    """Markdown table of ``simd_experiment.py --json`` results (ranges over ``runs``)."""
    out = ["| kernel | realisation-steps/s | x production (same process) | "
           "check: max rel. error | rel. diff vs L=1 |", "|---|---|---|---|---|"]
    for i, row in enumerate(runs[0]["rows"]):
        rs = [r["rows"][i] for r in runs]
        out.append(f"| {row['engine']} | "
                   f"{_rng([r['realisation_steps_per_s'] for r in rs], '.3g')} | "
                   f"{_rng([r['speedup_vs_production'] for r in rs], '.2f')} | "
                   f"{_rng([r['check_max_rel_err'] for r in rs], '.1e')} | "
                   f"{_rng([r.get('max_rel_diff_vs_L1') for r in rs], '.1e')} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int | None:
    """Command line: ``bench|simd FILE...`` (see the module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in ("bench", "simd"):
        print("usage: python -m benchmarks summarise bench|simd FILE.json ...", file=sys.stderr)
        return 2
    kind, files = argv[0], argv[1:]
    runs = [json.loads(Path(f).read_text()) for f in files]
    print(bench_table(runs) if kind == "bench" else simd_table(runs))


if __name__ == "__main__":
    main()
