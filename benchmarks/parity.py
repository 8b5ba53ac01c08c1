"""Backend parity: the same small campaigns on two backends, compared per realisation.

Each backend runs in a process of its own (Taichi is initialised once per process):

    python -m benchmarks.parity run --arch vulkan --out vk.npz [CASE ...]
    python -m benchmarks.parity run --arch cpu --pack 1 --out cpu1.npz [CASE ...]
    python -m benchmarks.parity compare cpu.npz vk.npz

``run`` integrates the cases of :data:`CASES` (small campaigns of the shipped ones: two
realisations, one case of each sweep, a short distance) into result stores and saves every
per-realisation variable of every store in one ``.npz`` (``CASE/VARIABLE``) with the wall
time per case; ``compare`` prints the largest relative difference per case and variable.
``tests/test_backend_parity.py`` runs them on every backend this machine has.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomllib

CAMPAIGNS = Path(__file__).resolve().parent.parent / "ensembles" / "campaigns"

CASES: dict[str, tuple[str, dict]] = {
    # name: (shipped campaign, overrides as {"table.key": value})
    "wagon-masses-rk4": ("quickstart.toml", {"run.distance": 120.0, "run.warmup": 40.0}),
    "loco-rigid-zhai": ("quickstart.toml", {"vehicle.preset": "loco-2dof",
                                            "track.model": "rigid", "run.integrator": "zhai",
                                            "run.distance": 120.0, "run.warmup": 40.0}),
    "coach-masses-newmark": ("quickstart.toml", {"vehicle.preset": "coach-2dof",
                                                 "run.integrator": "newmark",
                                                 "run.distance": 120.0, "run.warmup": 40.0}),
    "bogie-beam-newmark": ("ch5_hertz_linearisation.toml", {"run.distance": 40.0,
                                                            "run.warmup": 20.0}),
    # with the campaign's kept force history (record.histories = 1), on the default mesh
    # (4 elements per bay with the interior flexibility in series with the contact); the
    # shortest run the flat allows (its first impact in any phase): lavapipe takes about
    # 0.1 s per step of this mesh (measured: Newmark 2424 steps in 347 s, 5.6e-14 from the
    # CPU), so RK4 runs at 40 m/s (2116 steps, where 10 m/s takes 8461)
    "flat-fe-rk4": ("ch6_wheel_flat.toml", {"run.integrator": "rk4", "run.speed": 40.0,
                                            "run.warmup": 0.1, "run.distance": 1.2}),
    "flat-fe-newmark": ("ch6_wheel_flat.toml", {"run.warmup": 0.1, "run.distance": 1.2}),
    # the thesis mesh (2 elements per bay, no interior flexibility; lavapipe against the
    # CPU: 4.3e-14 in 213 s)
    "flat-fe-thesis-newmark": ("ch6_wheel_flat.toml", {
        "run.warmup": 1.0, "run.distance": 2.0, "track.elements_per_bay": 2,
        "track.interior_flexibility": False}),
    "bridge-newmark": ("ch7_track_on_bridge.toml", {"run.warmup": 1.0, "run.distance": 3.0}),
    # more wheels than the kernel unrolls: on Vulkan the forces and wheel positions live in
    # a buffer (taichi_rail.kernels.wheel_rows); the class 181's four wheels with RK4 (its
    # forces at every stage), and the 20 wheels of ch7_case_study's train on the bridge with
    # the implicit step (lavapipe: 28 s; with the forces in registers it had not compiled
    # in an hour)
    "loco4-masses-rk4": ("quickstart.toml", {"vehicle.preset": "class-181",
                                             "run.integrator": "rk4",
                                             "run.distance": 60.0, "run.warmup": 20.0}),
    "train-bridge-newmark": ("ch7_case_study.toml", {"run.warmup": 1.0, "run.distance": 3.0}),
}
"""The parity cases (tests/backends/test_backend_parity.py)."""

CAMPAIGN_CASES: dict[str, tuple[str, dict]] = {
    # every other shipped campaign, reduced the same way, the fixed meshes to a few metres
    # (``run --campaigns``; not in the tests: lavapipe takes minutes per fixed-mesh case)
    "ch3-coach": ("ch3_parametric_coach.toml", {"run.distance": 120.0, "run.warmup": 40.0}),
    "ch3-loco": ("ch3_parametric_loco.toml", {"run.distance": 120.0, "run.warmup": 40.0}),
    "ch4-wagon": ("ch4_wagon_coupling.toml", {"run.distance": 120.0, "run.warmup": 40.0}),
    "ch6-ballast": ("ch6_ballast_stiffness.toml", {"run.warmup": 1.0, "run.distance": 2.0}),
    "ch6-dipped-joint": ("ch6_dipped_joint.toml", {"run.warmup": 1.0, "run.distance": 2.0,
                                                   "defect.position": 18.3}),
    "ch6-hung-sleeper": ("ch6_hung_sleeper.toml", {"run.warmup": 1.0, "run.distance": 2.0}),
    "ch6-long-window": ("ch6_long_run_window.toml", {"run.warmup": 2.0, "run.distance": 4.0,
                                                    "defect.position": 24.0}),
    "ch6-random": ("ch6_random_profile.toml", {"run.warmup": 1.0, "run.distance": 3.0}),
    "ch7-impact": ("ch7_impact_factors.toml", {"run.warmup": 1.0, "run.distance": 3.0}),
    "hslm-a1": ("hslm_a1_bridge.toml", {"run.warmup": 1.0, "run.distance": 3.0}),
    "measured": ("measured_profile.toml", {"run.distance": 120.0, "run.warmup": 40.0}),
}
"""Every shipped campaign not among :data:`CASES`, reduced."""

SCALE_FLOOR = 1e-9
"""Relative tolerance floor of the comparison: a difference is measured against at least
this fraction of the variable's scale (the 1e-9 of docs/architecture.md, "GPU backends")."""


def reduced(name: str, table: dict[str, tuple[str, dict]] | None = None) -> dict:
    """The campaign of parity case ``name`` as a dict: two realisations in one chunk, the
    first value of every sweep key, the overrides; ``table``: more cases, as :data:`CASES`
    (``scripts/f32_errors.py`` adds its own)."""
    file, overrides = {**CASES, **CAMPAIGN_CASES, **(table or {})}[name]
    with open(CAMPAIGNS / file, "rb") as f:
        d = tomllib.load(f)
    sweeps = d.pop("sweep", None)
    if sweeps is not None:
        first = sweeps[0] if isinstance(sweeps, list) else sweeps
        for key, values in first.items():
            overrides = {key: values[0], **overrides}
    irregularity = d.get("irregularity", {})
    if "file" in irregularity:  # read from the campaign's folder, as for the file itself
        irregularity["file"] = str(CAMPAIGNS / irregularity["file"])
    d["ensemble"] = {"size": 2, "chunk": 2}
    d.setdefault("campaign", {})["name"] = f"parity-{name}"
    for key, value in overrides.items():
        table, field = key.split(".", 1)
        target = d.setdefault(table, {})
        if isinstance(target, list):  # an array of tables ([[defect]]): as a sweep does
            target = target[0]
        target[field] = value
    return d


def run(arch: str, names: list[str], out: Path,
        table: dict[str, tuple[str, dict]] | None = None,
        precision: str | None = None) -> dict[str, float]:
    """Run the parity cases on ``arch`` into stores in a temporary folder; save their
    per-realisation variables to ``out``; return the wall time [s] per case (``table``: more
    cases, :func:`reduced`; ``precision``: ``run.precision`` of every case, ``None``: the
    campaign's)."""
    import ensembles as tr

    arrays: dict[str, np.ndarray] = {}
    walls: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            t0 = time.perf_counter()
            res = tr.run(tr.load_campaign(reduced(name, table)), out=Path(tmp) / f"{name}.zarr",
                         arch=arch, precision=precision)
            walls[name] = time.perf_counter() - t0
            ds = tr.open_store(res.attrs["store"])
            for var in ds.data_vars:
                values = np.asarray(ds[var].values)
                if values.dtype.kind in "fiub":
                    arrays[f"{name}/{var}"] = values.astype(np.float64)
    arrays["__walls__"] = np.array(json.dumps(walls))
    np.savez(out, **arrays)
    return walls


def load(path: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The arrays and wall times saved by :func:`run`."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "__walls__"}
        walls = json.loads(str(z["__walls__"]))
    return arrays, walls


def differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, float]:
    """Per ``CASE/VARIABLE`` the largest ``|a - b|`` over the largest ``|a|`` of that
    variable (0 where both are all zero; inf where NaNs differ or shapes do)."""
    out = {}
    for key in sorted(a):
        x, y = a[key], b.get(key)
        if y is None or x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
            out[key] = float("inf")
            continue
        x, y = np.nan_to_num(x), np.nan_to_num(y)
        scale = float(np.max(np.abs(x))) if x.size else 0.0
        out[key] = 0.0 if scale == 0.0 else float(np.max(np.abs(x - y)) / scale)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.parity", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the parity cases on one backend")
    r.add_argument("--arch", default="cpu")
    r.add_argument("--pack", type=int, help="realisations per lane (TAICHI_RAIL_PACK)")
    r.add_argument("--pool", action="store_true",
                   help="the model's constant arrays in pools, as on Vulkan (TAICHI_RAIL_POOL)")
    r.add_argument("--rows-buffer", action="store_true",
                   help="the contact forces and wheel positions in a buffer wherever the "
                        "wheel loops run at run time, as on Vulkan (TAICHI_RAIL_WHEEL_ROWS)")
    r.add_argument("--out", required=True, type=Path)
    r.add_argument("--campaigns", action="store_true",
                   help=f"also every other shipped campaign, reduced: {list(CAMPAIGN_CASES)}")
    r.add_argument("cases", nargs="*", help=f"default: all of {list(CASES)}")
    c = sub.add_parser("compare", help="largest relative difference per case and variable")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = p.parse_args(argv)
    if args.cmd == "run":
        if args.pack is not None:
            os.environ["TAICHI_RAIL_PACK"] = str(args.pack)
        if args.pool:
            os.environ["TAICHI_RAIL_POOL"] = "1"
        if args.rows_buffer:
            os.environ["TAICHI_RAIL_WHEEL_ROWS"] = "buffer"
        names = args.cases or list(CASES)
        if args.campaigns:
            names += [n for n in CAMPAIGN_CASES if n not in names]
        walls = run(args.arch, names, args.out)
        print(json.dumps(walls))
        return 0
    a, wa = load(args.a)
    b, wb = load(args.b)
    for key, d in differences(a, b).items():
        print(f"{d:10.3g}  {key}")
    print("wall [s]:", json.dumps({k: [round(wa[k], 2), round(wb.get(k, float("nan")), 2)]
                                   for k in wa}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
