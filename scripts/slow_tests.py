"""Writes ``tests/slow_tests.txt``: the tests kept out of the default run so that it fits
its time budget.

Reads the durations of a full run (``python -m pytest -q --durations=0 > LOG``), adds up the
setup, call and teardown of each test, and lists the slowest tests until what is left of
the run fits ``--budget`` seconds (default 270: the README's test command must stay under
6 minutes on 2 cores, with room for pytest's start and collection). ``tests/conftest.py``
marks the listed tests ``slow``; ``python -m pytest -m slow`` runs them.

    python scripts/slow_tests.py LOG [--budget 270] [--scale 1.0]

``--scale`` divides the measured times (a run measured on a busier machine: the ratio of its
wall time to an unloaded one's).
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict
from pathlib import Path

LIST = Path(__file__).resolve().parent.parent / "tests" / "slow_tests.txt"
ALWAYS = (
    "tests/backends/",
    "tests/taichi_rail/test_interior_flexibility.py::test_kernel_matches_reference_on_the_default_mesh",
    "tests/analysis/test_periodic_passing.py::test_against_the_time_domain_smooth_run[default]",
    "tests/ensembles/test_precision_runs.py::test_f32_within_1e3_of_f64_and_recorded[wagon-masses]",
    "tests/ensembles/test_runner.py::test_json_and_store_follow_the_contract",
    "tests/taichi_rail/test_hht.py::test_kernel_matches_reference",
)
"""Tests never listed: the backend-parity suite, the default ``fe-discrete`` mesh's kernel
against the numpy reference and its sleeper passing against the time domain (the shipped
default mesh is checked in every CI run), one f32 run (an f32 kernel that no longer
compiles or runs is found in every CI run), the JSON and store contract, and the second
implicit integrator's kernel against its reference (an implicit integrator is one module:
every CI run shows it)."""
LINE = re.compile(r"^([0-9.]+)s (setup|call|teardown)\s+(.+?)\s*$")


def durations(log: str) -> dict[str, float]:
    """Seconds per test node id (setup + call + teardown) in a ``--durations=0`` log."""
    out: dict[str, float] = defaultdict(float)
    for line in log.splitlines():
        m = LINE.match(line.strip())
        if m:
            out[m.group(3)] += float(m.group(1))
    return dict(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path)
    p.add_argument("--budget", type=float, default=270.0)
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--keep", type=Path, default=LIST, help="existing list, kept (default: ours)")
    args = p.parse_args()
    times = {k: v / args.scale for k, v in durations(args.log.read_text()).items()}
    kept = set()
    if args.keep.exists():
        kept = {ln.strip() for ln in args.keep.read_text().splitlines()
                if ln.strip() and not ln.startswith("#")}
    left = sum(t for k, t in times.items() if k not in kept)
    slow = set(kept)
    for key, t in sorted(times.items(), key=lambda kv: -kv[1]):
        if left <= args.budget:
            break
        if key not in slow and not key.startswith(ALWAYS):
            slow.add(key)
            left -= t
    header = ("# Tests marked slow by tests/conftest.py: kept out of the README's\n"
              "# `python -m pytest -q` (6 minutes at most on 2 cores), run with\n"
              "# `python -m pytest -m slow`. The slowest of a --durations=0 run, listed by\n"
              "# scripts/slow_tests.py until the rest fits "
              f"{args.budget:.0f} s (estimated: {left:.0f} s);\n"
              "# the backend-parity tests, the default mesh's two checks, one f32 run,\n"
              "# the JSON contract and HHT's kernel (ALWAYS)\n"
              "# are never listed.\n")
    LIST.write_text(header + "".join(f"{k}\n" for k in sorted(slow)))
    print(f"{len(slow)} tests listed; the rest: {left:.0f} s over {len(times) - len(slow)} tests")


if __name__ == "__main__":
    main()
