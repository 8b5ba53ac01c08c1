"""Realisation-steps per second of whole campaign runs on one backend, for a GPU against the
CPU.

Three problems, each a shipped campaign cut to one case and a short distance: the flat
wagon on discrete masses (``quickstart.toml``, RK4), bogie-ch6 on ``fe-discrete`` with a
wheel flat (``ch6_wheel_flat.toml``, Newmark) and the track on the 10 m bridge
(``ch7_track_on_bridge.toml``, Newmark). Each runs twice through :func:`ensembles.run` at
the given size (the first run compiles or loads the kernel; the second is timed), and the
rate is realisations x steps / the second run's integration time:

    python -m benchmarks.device_rates --arch cuda --json
    python -m benchmarks.device_rates --arch cpu --scale 0.125

``benchmarks/device_check.sh`` runs it on a GPU machine beside the CPU.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path

from benchmarks.parity import CAMPAIGNS

PROBLEMS: dict[str, tuple[str, dict, int]] = {
    # name: (campaign, overrides, realisations at scale 1)
    "wagon-masses": ("quickstart.toml", {"run.distance": 200.0, "run.warmup": 40.0}, 16384),
    "bogie-fe-discrete": ("ch6_wheel_flat.toml", {"run.distance": 4.0, "run.warmup": 1.0},
                          1024),
    "bridge": ("ch7_track_on_bridge.toml", {"run.distance": 6.0, "run.warmup": 1.0}, 1024),
}
"""The problems and their realisations at ``--scale 1`` (sized for a GPU)."""


def campaign(name: str, size: int) -> dict:
    """Problem ``name`` as a campaign dict of ``size`` realisations in one chunk (the first
    value of every sweep key)."""
    import tomllib

    file, overrides, _ = PROBLEMS[name]
    with open(CAMPAIGNS / file, "rb") as f:
        d = tomllib.load(f)
    sweeps = d.pop("sweep", None)
    if sweeps is not None:
        first = sweeps[0] if isinstance(sweeps, list) else sweeps
        overrides = {**{key: values[0] for key, values in first.items()}, **overrides}
    for key, value in overrides.items():
        table, field = key.split(".", 1)
        d.setdefault(table, {})[field] = value
    d["ensemble"] = {"size": size, "chunk": size}
    d.setdefault("campaign", {})["name"] = f"rates-{name}"
    return d


def measure(arch: str, names: list[str], scale: float) -> dict:
    """Per problem: realisations, steps, integration time [s] of the timed run and its
    realisation-steps/s on ``arch``; and the device."""
    import ensembles as tr

    out: dict = {"arch": arch, "problems": {}}
    # the short recording windows warn that per-realisation variances are biased: these runs
    # measure speed only
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for name in names:
            size = max(8, int(PROBLEMS[name][2] * scale))
            d = campaign(name, size)
            tr.run(d, out=Path(tmp) / f"{name}-warm.zarr", arch=arch, allow_large=True)
            res = tr.run(d, out=Path(tmp) / f"{name}.zarr", arch=arch, allow_large=True)
            steps = int(tr.open_store(res.attrs["store"])["steps"].values.ravel()[0])
            seconds = float(res["timing_integration"].values.ravel()[0])
            out["problems"][name] = {"realisations": size, "steps": steps,
                                     "integration_s": seconds,
                                     "rate": size * steps / seconds}
            out["device"] = res.attrs.get("device", "")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.device_rates", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    p.add_argument("--scale", type=float, default=1.0,
                   help="realisations as a fraction of the GPU sizes (CPU: 0.125)")
    p.add_argument("--problems", default=",".join(PROBLEMS))
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    result = measure(args.arch, args.problems.split(","), args.scale)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.arch} ({result.get('device', '')}):")
        for name, r in result["problems"].items():
            print(f"  {name:18s} {r['realisations']:6d} x {r['steps']:6d} steps "
                  f"{r['integration_s']:8.2f} s  {r['rate']:.3g} realisation-steps/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
