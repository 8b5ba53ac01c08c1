"""The ``taichi-rail`` command line (docs/campaign.md).

User errors (bad campaign files, bad values) print one line naming the key, the value and
what is allowed, and exit with code 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from taichi_rail.errors import ModelError
from taichi_rail.precision import PRECISIONS


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite_or_null(obj):
    """Replace non-finite floats (statistics of a case without stable realisations) by None,
    so the output is strict JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v) for v in obj]
    return obj


def _dump(data) -> str:
    data = json.loads(json.dumps(data, default=_json_default))
    return json.dumps(_finite_or_null(data), indent=1, allow_nan=False)


def cmd_presets(args) -> int:
    from .presets import catalogue, format_catalogue

    cat = catalogue()
    _say(_dump(cat) if args.json else format_catalogue(cat))
    return 0


def cmd_predict(args) -> int:
    from .api import load_campaign, predict_result
    from .prediction import format_prediction

    result = predict_result(load_campaign(Path(args.campaign)), args.out,
                            allow_large=args.allow_large,
                            progress=sys.stderr.isatty() and not args.json)
    _say(_dump(result) if args.json else format_prediction(result))
    return 0


def cmd_validate(args) -> int:
    from .validation import all_passed, format_rows, run_checks

    rows = run_checks(quick=args.quick)
    if args.json:
        _say(_dump({"checks": [r.to_json() for r in rows], "passed": all_passed(rows)}))
    else:
        _say(format_rows(rows))
    return 0 if all_passed(rows) else 1


def cmd_run(args) -> int:
    from .api import checked_size, checked_threads, load_campaign, run_result
    from .store import default_store_name

    campaign = load_campaign(Path(args.campaign))
    checked_size(args.size, "--size")
    checked_threads(args.threads, "--threads")
    if args.out is not None and not args.out.strip():
        raise ModelError("--out", args.out, "a store path (leave --out out for NAME.zarr)")
    progress = sys.stderr.isatty() and not args.json
    out = args.out if args.out else default_store_name(campaign.name)  # NAME.zarr here
    result = run_result(campaign, out, args.size, arch=args.arch, threads=args.threads,
                        progress=progress, resume=args.resume, scheduler=args.scheduler,
                        allow_large=args.allow_large, precision=args.precision)
    if args.json:
        _say(_dump(result))
    else:
        from .runner import format_result

        _say(format_result(result))
    return 0


def cmd_report(args) -> int:
    from .api import report

    _say(report(args.store, args.out, unverified=args.unverified))
    return 0


def cmd_profile(args) -> int:
    from .profiles import profile_command

    result, text = profile_command(Path(args.file), Path(args.out) if args.out else None,
                                   args.segment)
    _say(_dump(result) if args.json else text)
    return 0


def cmd_bench(args) -> int:
    from . import bench

    if args.realisations < 1 or args.steps < 1:
        raise ModelError("--realisations/--steps", (args.realisations, args.steps),
                         "integers >= 1")
    from .api import checked_threads

    checked_threads(args.threads, "--threads")
    forwarded = ["--realisations", str(args.realisations), "--steps", str(args.steps),
                 "--peers", args.peers]
    forwarded += (["--threads", str(args.threads)] if args.threads is not None else [])
    forwarded += (["--json"] if args.json else []) + (["--mesh"] if args.mesh else [])
    return bench.run(forwarded)  # python -m benchmarks peers ... in the source checkout


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand."""
    parser = _Parser(
        prog="taichi-rail",
        description="Ensemble solver for railway vehicle-track vertical dynamics (SI units).")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("presets", help="vehicles, tracks and PSDs with parameters and sources")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("predict", help="frequency-domain prediction of every case")
    p.add_argument("campaign", help="campaign TOML file")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--out", help="folder for PNG figures (FRFs, PSDs, sweeps)")
    p.add_argument("--allow-large", action="store_true",
                   help="predict a train beyond the vehicle-DOF budget, which is otherwise "
                        "refused with an estimate")
    p.set_defaults(func=cmd_predict)

    p = sub.add_parser("run", help="Monte Carlo run of a campaign")
    p.add_argument("campaign", help="campaign TOML file")
    p.add_argument("--out", help="result store (default NAME.zarr)")
    p.add_argument("--arch", choices=("auto", "cpu", "cuda", "vulkan"), default="auto")
    p.add_argument("--threads", type=int, help="CPU threads")
    p.add_argument("--precision", choices=PRECISIONS,
                   help="the kernels' float precision (overrides run.precision; f32 only "
                        "where it is offered, docs/campaign.md)")
    p.add_argument("--size", type=int, help="realisations per case (overrides ensemble.size)")
    p.add_argument("--resume", action="store_true",
                   help="continue an existing store of the same campaign (skips finished "
                        "chunks); without it an existing store is refused")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run chunks as tasks on a running dask.distributed scheduler, e.g. "
                        "tcp://127.0.0.1:8786 (docs/cluster.md)")
    p.add_argument("--allow-large", action="store_true",
                   help="run beyond the resource budget (realisation-steps, memory per chunk) "
                        "that is otherwise refused with an estimate")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("report", help="Markdown report and PNG figures of a result store")
    p.add_argument("store", help="result store written by `run`")
    p.add_argument("--out", help="output folder (default STORE_report)")
    p.add_argument("--unverified", action="store_true",
                   help="report a store without integrity digests (older, or removed) "
                        "anyway, marked unverified; without it such a store is refused")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("profile", help="PSD of a measured level file (Welch, rad/m) with its "
                       "confidence band, the nearest class of every library PSD family, figure")
    p.add_argument("file", help="level file: distance [m], level [m] (downward +) per line")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--out", help="folder for the PNG figure (FILE_psd.png)")
    p.add_argument("--segment", type=float, metavar="METRES",
                   help="Welch segment length [m] (default: the largest power of two of "
                        "samples within min(length/8, 2048 m))")
    p.set_defaults(func=cmd_profile)

    p = sub.add_parser("bench", help="throughput of the Taichi kernel next to numpy, numba, "
                       "JAX and a solve_ivp loop on the same problem (needs a source checkout)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--threads", type=int, help="CPU threads for every engine")
    p.add_argument("--realisations", type=int, default=4096, help="realisations (default 4096)")
    p.add_argument("--steps", type=int, default=4000, help="RK4 steps timed (default 4000)")
    p.add_argument("--peers", default="numpy,numba,jax,solve_ivp",
                   help="comma-separated peers (default: all; missing ones are reported)")
    p.add_argument("--mesh", action="store_true",
                   help="also the fixed-mesh problems (bogie-ch6 on fe-discrete, class-181 on "
                        "the 10 m bridge) against the numpy, numba and JAX peers")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("validate", help="validation suite: ours vs references, one row each")
    p.add_argument("--quick", action="store_true", help="only the fast checks")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_validate)
    return parser


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line (exit 2), like every other user error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taichi-rail`` console script; returns the exit code.

    User errors give one line on stderr and exit code 2: bad input (:class:`ModelError`,
    which includes campaign and store errors), a backend that is not there (``--arch cuda``
    without a GPU), and files that cannot be written (permissions, a full or read-only
    disk)."""
    from taichi_rail.backend import BackendError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage errors (one line, 2) and --help (0)
        return exc.code if isinstance(exc.code, int) else 2
    with warnings.catch_warnings():  # restored on return: main() may run inside a program
        warnings.showwarning = _show_warning
        warnings.simplefilter("ignore", DeprecationWarning)  # the libraries' business
        try:
            return args.func(args)
        except (ModelError, BackendError) as exc:
            print(f"taichi-rail: error: {_one_line(str(exc))}", file=sys.stderr)
            return 2
        except OSError as exc:
            where = f" {exc.filename!r}" if exc.filename else ""
            print(f"taichi-rail: error: cannot write or read{_one_line(where)}: "
                  f"{exc.strerror or type(exc).__name__}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            # a run's finished chunks are in its store (each written whole, then flagged):
            # --resume continues from them
            print("taichi-rail: interrupted (a run continues with --resume)", file=sys.stderr)
            return INTERRUPTED


INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT, the shell's convention)."""


def _say(text: str) -> None:
    """Print ``text`` (a table, a report, JSON) with every control character of each line
    shown escaped: names from a campaign file (a case's sweep values, the campaign's name)
    reach the terminal, and an ESC, a BEL or a right-to-left override must not act there,
    nor a line break forge a line."""
    print("\n".join(_one_line(line, limit=None) for line in str(text).split("\n")))


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one clean line each (no source line), control characters escaped."""
    print(f"taichi-rail: warning: {_one_line(str(message))}", file=file or sys.stderr)


def _one_line(text: str, limit: int | None = 2000) -> str:
    """``text`` on one line, control characters shown escaped, at most ``limit`` chars
    (``None``: no limit)."""
    flat = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text.replace("\n", " "))
    return flat if limit is None or len(flat) <= limit else flat[:limit] + " ..."


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
