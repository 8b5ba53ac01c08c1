"""Bit-for-bit fingerprint of the numbers the project computes, to show that a refactor
changed none of them.

It records, as exact hexadecimal floats or SHA-256 of the raw bytes:

* every row of ``taichi-rail validate`` (``--quick`` by default, ``--full`` for all);
* the quickstart campaign run into a fresh store (``--size`` realisations, default 256):
  every per-realisation array of the store and the JSON statistics;
* the benchmark problems through the production kernel: the flat wagon on discrete masses
  (64 realisations, 400 steps), bogie-ch6 on ``fe-discrete`` and class-181 on the 10 m
  bridge (16 realisations, 200 steps): final states and running records.

Usage (from a source checkout)::

    python -m scripts.fingerprint --out before.json            # on the old commit
    python -m scripts.fingerprint --out after.json             # on the new one
    python -m scripts.fingerprint --compare before.json after.json

(``python -m`` in the checkout root puts it on ``sys.path``, so the uninstalled
``benchmarks`` package is found; ``PYTHONPATH=. python scripts/fingerprint.py`` works too.)

``--compare`` prints every entry that differs and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def validate_rows(full: bool) -> dict[str, str]:
    from ensembles.validation import run_checks

    return {f"validate:{r.name}": float(r.ours).hex() for r in run_checks(quick=not full)}


def quickstart(size: int) -> dict[str, str]:
    from ensembles.runner import run_campaign
    from ensembles.spec import load_campaign
    from ensembles.store import open_store

    campaign = load_campaign(ROOT / "ensembles" / "campaigns" / "quickstart.toml")
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = run_campaign(campaign, out=Path(tmp) / "q.zarr", arch="cpu", size=size)
        ds = open_store(Path(tmp) / "q.zarr")
        rows = {f"quickstart:store:{name}": _digest(ds[name].values)
                for name in sorted(ds.data_vars)}
    for case in out["cases"]:
        for w in case["wheels"]:
            rows[f"quickstart:case{case['index']}:wheel{w['wheel']}:std"] = \
                float(w["std"]["estimate"]).hex()
    return rows


def benchmark_problems() -> dict[str, str]:
    try:  # the benchmarks are not part of the installed package
        import benchmarks  # noqa: F401
    except ImportError:
        sys.exit("fingerprint: benchmarks/ is not importable: run `python -m "
                 "scripts.fingerprint ...` in the checkout root (or set PYTHONPATH to it)")
    from benchmarks.bench_mesh import _setup, fresh_rows
    from benchmarks.peers import engine
    from benchmarks.peers import problem as pb
    from taichi_rail import kernels

    rows = {}
    res = engine("taichi").run(pb.make_problem(64, 401, seed=1), 400)
    rows["bench:wagon"] = _digest(*(getattr(res, f) for f in res.__dataclass_fields__))
    for name in ("fe-discrete", "bridge"):
        model, dt, profiles, state0 = _setup(name, 16, 200, 1)
        st, rec, prof = fresh_rows(model, state0, profiles, slice(0, 16))
        kernels.advance(model, "rk4", st, rec, prof, steps=200, dt=dt)
        rows[f"bench:{name}"] = _digest(st.y, st.v, st.force, rec.stats, rec.track)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="write the fingerprint here (JSON)")
    parser.add_argument("--size", type=int, default=256, help="quickstart realisations")
    parser.add_argument("--full", action="store_true", help="every validate row")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"))
    args = parser.parse_args(argv)
    if args.compare:
        a, b = (json.loads(Path(p).read_text()) for p in args.compare)
        diff = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
        for k in diff:
            print(f"differs: {k}: {a.get(k)} != {b.get(k)}")
        print(f"{len(a.keys() | b.keys()) - len(diff)} identical, {len(diff)} different")
        return 1 if diff else 0
    from taichi_rail import backend

    backend.init("cpu")
    rows = {**validate_rows(args.full), **quickstart(args.size), **benchmark_problems()}
    text = json.dumps(rows, indent=1, sort_keys=True)
    if args.out:
        Path(args.out).write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
