"""``python -m benchmarks BENCHMARK [options]``, run in the root of a source checkout.

Benchmarks (each takes its own options; ``python -m benchmarks BENCHMARK --help``):

* ``peers``: Taichi against numpy, numba, JAX and a solve_ivp loop on the flat wagon, each
  engine in its own process (:mod:`benchmarks.bench_peers`; what ``taichi-rail bench`` runs);
* ``wagon``: the earlier flat-wagon throughput script, Taichi against numpy in one process,
  with the FLOP count and the fp64 bound (:mod:`benchmarks.bench_wagon`);
* ``mesh``: the fixed-mesh problems (bogie-ch6 on fe-discrete, class-181 on the 10 m bridge)
  against numpy, numba and JAX (:mod:`benchmarks.bench_mesh`);
* ``packs``: the production kernel at each pack size L (:mod:`benchmarks.bench_packs`);
* ``implicit``: the implicit step against RK4 on the tracks with a mesh, same profiles
  (:mod:`benchmarks.bench_implicit`);
* ``simd``: the SIMD-across-realisations experiment (:mod:`benchmarks.simd_experiment`);
* ``summarise``: ranges over repeated ``--json`` results (:mod:`benchmarks.summarise`);
* ``costs``: what each shipped campaign costs on this machine at its own size, a markdown
  table (sampled rates, extrapolated or measured wall times; :mod:`benchmarks.campaign_costs`);
* ``all``: ``peers``, ``wagon``, ``mesh`` and ``packs`` one after the other with their
  default sizes; only ``--json`` and ``--threads N`` are passed on (with ``--json``, one JSON
  document per benchmark, in that order).

``python -m`` puts the working directory first on ``sys.path``: run from the checkout root,
the benchmarks import this checkout's ``benchmarks``, ``ensembles`` and ``taichi_rail``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

BENCHMARKS: dict[str, str] = {
    "peers": "bench_peers",
    "wagon": "bench_wagon",
    "mesh": "bench_mesh",
    "packs": "bench_packs",
    "implicit": "bench_implicit",
    "simd": "simd_experiment",
    "summarise": "summarise",
    "costs": "campaign_costs",
}
"""Benchmark name -> its module in this package (each has ``main(argv) -> int | None``)."""

ALL = ("peers", "wagon", "mesh", "packs")
"""What ``all`` runs, in order."""


def run(name: str, argv: Sequence[str]) -> int:
    """Run benchmark ``name`` (a key of :data:`BENCHMARKS`) with options ``argv``; its exit
    code."""
    module = importlib.import_module(f"{__package__ or 'benchmarks'}.{BENCHMARKS[name]}")
    kwargs = {"prog": f"python -m benchmarks {name}"} if name == "peers" else {}
    code = module.main(list(argv), **kwargs)
    return 0 if code is None else int(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (module docstring); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    names = [*BENCHMARKS, "all"]
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in names:
        print(__doc__, file=sys.stdout if argv[:1] in (["-h"], ["--help"]) else sys.stderr)
        if argv and argv[0] not in ("-h", "--help"):
            print(f"python -m benchmarks: error: {argv[0]!r} is not one of {names}",
                  file=sys.stderr)
        return 0 if argv[:1] in (["-h"], ["--help"]) else 2
    name, rest = argv[0], argv[1:]
    if name != "all":
        return run(name, rest)
    p = argparse.ArgumentParser(prog="python -m benchmarks all",
                                description="peers, wagon, mesh and packs in turn")
    p.add_argument("--json", action="store_true")
    p.add_argument("--threads", type=int, default=None)
    a = p.parse_args(rest)
    common = (["--json"] if a.json else []) + (["--threads", str(a.threads)] if a.threads
                                               else [])
    worst = 0
    for each in ALL:
        print(f"[benchmarks] {each}", file=sys.stderr, flush=True)
        worst = max(worst, run(each, common))
    return worst


if __name__ == "__main__":
    raise SystemExit(main())
