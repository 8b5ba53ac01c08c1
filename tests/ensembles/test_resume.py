"""Resumable store: SIGKILL and resume, torn chunks, refusals, chunk-size independence."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ensembles import cli, runner, store
from ensembles.spec import load_campaign

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")


def campaign_text(*, size=32, chunk=8, distance=3000.0, histories=3, name="k", seed=11):
    """Two speeds of the flat wagon on discrete masses; ``chunk`` realisations per store
    chunk; ``histories`` kept time histories every 100 steps."""
    return f"""
[campaign]
name = "{name}"
seed = {seed}
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[contact]
model = "hertz"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = {distance}
warmup = 100.0
[ensemble]
size = {size}
chunk = {chunk}
[analysis]
exceedance = {{ above_static = 3000.0, distance = 100.0 }}
[record]
histories = {histories}
every = 100
[sweep]
"run.speed" = [30.0, 45.0]
"""


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


DATA = ("std", "mean", "max", "min", "loss_of_contact_time", "upcrossings", "count", "rail_max",
        "unstable", "contact_force_peak", "history_force", "history_time", "static", "dt",
        "speed", "steps", "size")


def stored(path: Path) -> dict[str, np.ndarray]:
    """Every stored number that must not depend on how the run went (not wall times)."""
    ds = store.open_store(path)
    out = {name: ds[name].values for name in DATA}
    out["run.speed"] = ds["run.speed"].values
    out["done"] = store.done_flags(path)
    return out


def attrs_of(path: Path) -> dict:
    """Attributes but those of the run that created the store (log, arch, threads, device, and the
    folder the campaign was read from, which only locates measured-profile files)."""
    attrs = dict(store.open_store(path).attrs)
    run_keys = ("runs", "arch", "threads", "scheduler", "device", "campaign_dir")
    for key in run_keys:
        attrs.pop(key)
    # the digests of everything but those attributes are the same too
    attrs["store_digest"] = {k: v for k, v in json.loads(attrs["store_digest"]).items()
                             if k.removeprefix("attrs/") not in run_keys}
    return attrs


def assert_same_store(a: Path, b: Path) -> None:
    assert store.check_integrity(a) and store.check_integrity(b)  # every digest right
    x, y = stored(a), stored(b)
    for name in (*DATA, "run.speed", "done"):
        assert x[name].shape == y[name].shape, name
        assert np.array_equal(x[name], y[name], equal_nan=True), name
    assert attrs_of(a) == attrs_of(b)


def comparable(result: dict) -> dict:
    """A run's JSON without wall times, store path and device (strict JSON as the CLI prints
    it)."""
    data = json.loads(cli._dump(result))
    data.pop("store")
    data.pop("device")
    for case in data["cases"]:
        case.pop("timing")
    return data


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run: its store and its JSON."""
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    out = runner.run_campaign(load_campaign(campaign_text()), out=path, arch="cpu")
    return path, out


def _start(campaign: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "ensembles.cli", "run", str(campaign),
                             "--out", str(out), "--arch", "cpu", "--threads", "1", "--json",
                             *extra], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _done(path: Path) -> int:
    try:
        return int(store.done_flags(path).sum())
    except Exception:  # noqa: BLE001 - not created yet
        return 0


def _kill_after(proc: subprocess.Popen, path: Path, chunks: int, timeout: float = 120.0) -> int:
    """SIGKILL ``proc`` as soon as at least ``chunks`` chunks are flagged done; returns the
    number flagged when it died."""
    t0 = time.monotonic()
    while _done(path) < chunks:
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() - t0 < timeout, "no progress"
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return _done(path)


def test_sigkill_then_resume_gives_the_uninterrupted_store_and_json(tmp_path, reference):
    """Killed after >= 1 chunk, resumed and killed again after >= 2 more, then resumed to
    the end: the same store arrays, attributes (but the run log) and JSON as one run."""
    ref_path, ref_out = reference
    camp = tmp_path / "k.toml"
    camp.write_text(campaign_text())
    out = tmp_path / "k.zarr"
    total = 8
    first = _kill_after(_start(camp, out), out, 1)
    assert 1 <= first < total, first
    second = _kill_after(_start(camp, out, "--resume"), out, first + 2)
    assert first + 2 <= second < total, second
    # the killed store is incomplete and says so: unfinished chunks are unstable/NaN
    partial = stored(out)
    assert 0 < partial["done"].sum() < total
    assert np.isnan(partial["std"][~partial["done"].astype(bool).repeat(8, axis=1)]).all()
    proc = _start(camp, out, "--resume")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-2000:]
    assert "real." not in stderr  # no progress bar when stderr is not a terminal
    assert_same_store(out, ref_path)
    assert comparable(json.loads(stdout)) == comparable(ref_out)
    runs = json.loads(store.open_store(out).attrs["runs"])
    assert [r["kind"] for r in runs] == ["create", "resume", "resume"]


def test_a_chunk_torn_before_its_flag_is_rerun_and_nothing_else(tmp_path, reference):
    """Simulates a kill between a chunk's data and its flag: the region holds garbage, a
    stale temporary file lies around and the flag is 0. A resume recomputes exactly that
    chunk, and a resume of a complete store computes nothing."""
    import shutil

    import zarr

    ref_path, ref_out = reference
    path = tmp_path / "torn.zarr"
    shutil.copytree(ref_path, path)
    group = zarr.open_group(str(path), mode="r+", use_consolidated=False)
    group["std"][1, 8:16] = 1.0e9
    group["unstable"][1, 8:16] = True
    group["chunks/done"][1, 1] = 0
    (path / "std" / "c" / "junk.1234.partial").write_bytes(b"torn")
    camp = load_campaign(campaign_text())
    calls = []
    out = runner.run_campaign(camp, out=path, arch="cpu", resume=True,
                              progress=lambda c, d, t: calls.append((c, d, t)))
    assert {c for c, _, _ in calls} == {1}  # only case 1 ran ...
    steps = int(stored(path)["steps"][1])
    assert calls[-1] == (1, 32 * steps, 32 * steps)  # ... and counted the others as done
    assert min(d for _, d, _ in calls) >= 24 * steps  # ... one chunk of 8 was recomputed
    assert not list(path.rglob("*.partial"))
    assert_same_store(path, ref_path)
    assert comparable(out) == comparable(ref_out)
    calls.clear()
    again = runner.run_campaign(camp, out=path, arch="cpu", resume=True,
                                progress=lambda c, d, t: calls.append((c, d, t)))
    assert calls == [] and comparable(again) == comparable(ref_out)


def test_existing_store_and_other_campaign_are_refused(tmp_path, reference, capsys):
    ref_path, _ = reference
    camp = tmp_path / "k.toml"
    camp.write_text(campaign_text())
    assert cli.main(["run", str(camp), "--out", str(ref_path), "--arch", "cpu"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "exists" in err and "--resume" in err
    other = tmp_path / "other.toml"
    other.write_text(campaign_text(seed=12))
    assert cli.main(["run", str(other), "--out", str(ref_path), "--arch", "cpu",
                     "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another text" in err and "SHA-256" in err
    assert cli.main(["run", str(camp), "--out", str(ref_path), "--arch", "cpu", "--resume",
                     "--size", "16"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--size" in err and "[32, 32]" in err
    assert_same_store(ref_path, ref_path)  # untouched and still readable


def test_provenance_attributes(reference):
    ref_path, _ = reference
    attrs = store.open_store(ref_path).attrs
    text = campaign_text()
    assert attrs["campaign_text"] == text and attrs["campaign_sha256"] == store.sha256(text)
    assert attrs["seed"] == 11 and attrs["version"] and attrs["chunk"] == 8
    assert attrs["arch"].startswith("cpu") and attrs["scheduler"] == "local"
    camp = load_campaign(text)
    assert json.loads(attrs["dt"]) == [runner.time_step(c) for c in camp.cases]
    assert json.loads(attrs["integrator"]) == ["rk4", "rk4"]
    assert set(json.loads(attrs["predicted"])) == {"0", "1"}


def test_store_chunk_size_does_not_change_a_number(tmp_path, reference):
    """chunk 5 (7 kept histories spread over two store chunks) against chunk 12."""
    runs = {}
    for chunk in (5, 12):
        path = tmp_path / f"c{chunk}.zarr"
        text = campaign_text(size=17, chunk=chunk, distance=600.0, histories=7)
        runs[chunk] = comparable(runner.run_campaign(load_campaign(text), out=path,
                                                     arch="cpu"))
    a, b = stored(tmp_path / "c5.zarr"), stored(tmp_path / "c12.zarr")
    for name in DATA:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a["history_force"].shape[1] == 7
    for c in (0, 1):  # every kept history complete over its case's samples
        samples = np.isfinite(a["history_time"][c])
        assert samples.sum() > 100 and np.isfinite(a["history_force"][c][:, samples]).all()
    assert runs[5] == runs[12]
