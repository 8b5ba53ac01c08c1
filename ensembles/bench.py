"""``taichi-rail bench``: the benchmarks of a source checkout, run as their own module.

The benchmarks and their peers (numpy, numba, JAX, solve_ivp) live in ``benchmarks/`` of a
source checkout, not in the installed package, and this package never imports them.
``taichi-rail bench [options]`` runs ``python -m benchmarks peers [options]`` (with
``--mesh``, the fixed-mesh problems too; :mod:`benchmarks.bench_peers` documents what is
measured and the JSON keys) in a child process whose working directory is the checkout root,
so ``python -m`` finds ``benchmarks`` there without any ``sys.path`` edit. The checkout is
the one this package is imported from (an editable install or ``PYTHONPATH``), else the
working directory; without one the command refuses with one line and exit code 2.

The child's standard output (the table or the JSON) is printed here when it ends; its
progress lines go straight to standard error.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

NO_CHECKOUT = ("bench runs the benchmarks of a source checkout of taichi-rail (benchmarks/ "
               "is not installed): run it from the root of a checkout")
"""The one-line refusal without a source checkout."""


def checkout_root() -> Path | None:
    """The source checkout to benchmark: the one holding this package, else the working
    directory; ``None`` where neither has ``benchmarks/__main__.py``."""
    for root in (Path(__file__).resolve().parents[1], Path.cwd()):
        if (root / "benchmarks" / "__main__.py").is_file():
            return root
    return None


def bench_command(args: Sequence[str]) -> list[str]:
    """The child's command line: ``python -m benchmarks peers ARGS``, named ``taichi-rail``
    in its error messages."""
    return [sys.executable, "-m", "benchmarks", "peers", *args, "--prog", "taichi-rail"]


def run(args: Sequence[str], root: Path | None = None) -> int:
    """Run ``python -m benchmarks peers ARGS`` in ``root`` (default :func:`checkout_root`);
    print its standard output and return its exit code (2 with :data:`NO_CHECKOUT` on
    standard error without a checkout)."""
    root = checkout_root() if root is None else root
    if root is None:
        print(f"taichi-rail: error: {NO_CHECKOUT}", file=sys.stderr)
        return 2
    proc = subprocess.run(bench_command(args), cwd=root, stdout=subprocess.PIPE, text=True)
    if proc.stdout:
        print(proc.stdout, end="", flush=True)
    return proc.returncode


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m ensembles.bench [options]``: the same as ``taichi-rail bench``."""
    return run(sys.argv[1:] if argv is None else list(argv))


if __name__ == "__main__":
    raise SystemExit(main())
