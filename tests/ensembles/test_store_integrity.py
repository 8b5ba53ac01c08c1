"""Store integrity: chunk data missing or damaged behind a done flag is found by
its checksum; ``report`` refuses such a store in one line naming the chunk, ``run --resume``
recomputes exactly the damaged chunks and gives back the uninterrupted store."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ensembles import cli, runner, store
from ensembles.spec import load_campaign

pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")

TEXT = """
[campaign]
name = "integrity"
seed = 5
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
distance = 120.0
warmup = 20.0
[ensemble]
size = 16
chunk = 8
[record]
histories = 3
every = 50
[sweep]
"run.speed" = [30.0, 45.0]
"""

DATA = ("std", "mean", "max", "min", "loss_of_contact_time", "upcrossings", "count",
        "rail_max", "unstable", "contact_force_peak", "history_force")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from taichi_rail import backend

    backend.init("cpu")
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu")
    return path


def _copy(reference: Path, tmp_path: Path) -> Path:
    path = tmp_path / "s.zarr"
    shutil.copytree(reference, path)
    return path


def _numbers(path: Path) -> dict[str, np.ndarray]:
    ds = store.open_store(path)
    return {name: ds[name].values for name in DATA}


def _delete_chunk_files(path: Path, case: int, k: int) -> list[Path]:
    """Every data file of store chunk k of a case (what a power cut can lose)."""
    files = [f for name in DATA for f in (path / name / "c" / str(case)).glob(f"{k}*")
             if f.is_file() or f.is_dir()]
    for f in files:
        shutil.rmtree(f) if f.is_dir() else f.unlink()
    return files


MUTATIONS = {
    "unstable file deleted": lambda p: (p / "unstable" / "c" / "0" / "1").unlink(),
    "all data of the chunk deleted": lambda p: _delete_chunk_files(p, 0, 1),
    "std file deleted": lambda p: (p / "std" / "c" / "0" / "1" / "0").unlink(),
    "std file truncated": lambda p: (p / "std" / "c" / "0" / "1" / "0").write_bytes(
        (p / "std" / "c" / "0" / "1" / "0").read_bytes()[:7]),
    "std file garbage": lambda p: (p / "std" / "c" / "0" / "1" / "0").write_bytes(
        b"\x00garbage" * 9),
    "history rows deleted": lambda p: shutil.rmtree(p / "history_force" / "c" / "0" / "0"),
}


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
def test_damage_behind_a_done_flag_is_found_refused_and_repaired(mutation, reference,
                                                                  tmp_path, capsys):
    path = _copy(reference, tmp_path)
    assert store.damaged_chunks(path) == []
    MUTATIONS[mutation](path)
    bad = store.damaged_chunks(path)
    expected_chunk = 0 if mutation == "history rows deleted" else 1
    assert [(c, k) for c, k, _ in bad] == [(0, expected_chunk)]
    # report: exit 2, one line naming the chunk and the repair, no report written
    out = tmp_path / "rep"
    assert cli.main(["report", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"chunk {expected_chunk} of case 0" in err and "--resume" in err
    assert not (out / "report.md").exists()
    # resume: exactly that chunk recomputed, the store equal to the uninterrupted one
    calls = []
    with pytest.warns(UserWarning, match=f"chunk {expected_chunk} of case 0 is damaged"):
        runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu", resume=True,
                            progress=lambda c, d, t: calls.append(c))
    assert set(calls) == {0}
    assert store.damaged_chunks(path) == []
    ref, got = _numbers(reference), _numbers(path)
    for name in DATA:
        assert np.array_equal(ref[name], got[name], equal_nan=True), name


def test_a_store_without_damage_resumes_without_work_and_reports(reference, tmp_path):
    path = _copy(reference, tmp_path)
    calls = []
    runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu", resume=True,
                        progress=lambda c, d, t: calls.append(c))
    assert calls == []
    assert cli.main(["report", str(path), "--out", str(tmp_path / "rep")]) == 0


def test_an_edited_campaign_text_is_refused(reference, tmp_path, capsys):
    import zarr

    path = _copy(reference, tmp_path)
    group = zarr.open_group(str(path), mode="r+", use_consolidated=False)
    group.attrs["campaign_text"] = TEXT.replace("seed = 5", "seed = 6")
    zarr.consolidate_metadata(str(path))
    assert cli.main(["report", str(path), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "campaign_sha256" in err
    with pytest.raises(store.StoreError, match="campaign_sha256"):
        runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu", resume=True)


@pytest.mark.parametrize(("name", "stored_as"), [
    ("../escape", "_escape.zarr"), ("/abs/path", "_abs_path.zarr"), ("a/b/c", "a_b_c.zarr"),
    ("~", "_.zarr"), ("...", "campaign.zarr"), ("tab\there\x1b[2J", "tab_here__2J.zarr"),
    ("x" * 300, "x" * store.STORE_NAME_MAX + ".zarr"), ("ch4-wagon_1.2", "ch4-wagon_1.2.zarr")])
def test_the_default_store_name_is_one_safe_file_name(name, stored_as):
    assert store.default_store_name(name) == stored_as


def test_no_write_outside_the_output_path(reference, tmp_path, monkeypatch):
    """campaign.name = "../escape" and --out "~/x.zarr": the store lands in the working
    directory (the first) and in a directory literally called "~" there (the second);
    nothing is created beside the working directory or in $HOME."""
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(home))
    text = TEXT.replace('name = "integrity"', 'name = "../escape"').replace(
        "size = 16", "size = 8")
    out = runner.run_campaign(load_campaign(text), arch="cpu")
    assert out["store"] == "_escape.zarr" and (work / "_escape.zarr" / "zarr.json").is_file()
    runner.run_campaign(load_campaign(text), out="~/x.zarr", arch="cpu")
    assert (work / "~" / "x.zarr" / "zarr.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home", "work"]
    assert list(home.iterdir()) == []


# --- every array and attribute `report` reads is covered by a digest (docs/campaign.md,
# "Result store", "Integrity") ------------------------------------------------------------

CHUNK_ARRAYS = (*DATA, "chunks/seconds")
"""Written per store chunk, covered by the chunk digests (bound to their position)."""
SMALL_ARRAYS = ("case", "dt", "history", "history_time", "realisation", "run.speed", "sample",
                "size", "speed", "static", "steps", "wheel")
"""Written once at creation, covered by ``store_digest``."""
ATTRIBUTES = ("arch", "campaign", "campaign_dir", "campaign_sha256", "campaign_text", "chunk",
              "chunk_arrays", "device", "digest_format", "dt", "integrator", "measured_files",
              "package", "precision", "predicted", "runs", "scheduler", "seed", "seeds",
              "smooth_rms", "store_arrays", "store_digest", "threads", "version")


def _group(path: Path):
    import zarr

    return zarr.open_group(str(path), mode="r+", use_consolidated=False)


def _consolidate(path: Path) -> None:
    import zarr

    zarr.consolidate_metadata(str(path))


def _report(path: Path, tmp_path: Path, capsys, *extra: str) -> tuple[int, str]:
    out = tmp_path / "rep"
    capsys.readouterr()
    code = cli.main(["report", str(path), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    if code == 2:
        assert len(err.splitlines()) == 1, err
        assert not (out / "report.md").exists()
    return code, err


def _changed(value):
    """A value that differs from ``value`` and has its dtype."""
    value = np.asarray(value)
    if value.dtype == bool:
        return ~value
    if np.issubdtype(value.dtype, np.integer):
        return value + 1
    return np.where(np.isnan(value), 1.0, value * 2 + 1)


def test_the_lists_here_are_every_array_and_attribute_of_the_store(reference):
    import zarr

    group = zarr.open_group(str(reference), mode="r", use_consolidated=False)
    assert set(group.array_keys()) == set(CHUNK_ARRAYS) - {"chunks/seconds"} | set(SMALL_ARRAYS)
    assert set(group.attrs) == set(ATTRIBUTES)
    assert store.verified(reference) and store.check_integrity(reference)


@pytest.mark.parametrize("name", CHUNK_ARRAYS)
def test_an_edited_value_of_a_chunk_array_is_found(name, reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    group = _group(path)
    index = {2: (0, 8), 3: (0, 8, 0), 4: (0, 0, 0, 0)}[group[name].ndim]
    if name == "chunks/seconds":
        index = (0, 1, 0)
    group[name][index] = _changed(group[name][index])
    chunk = 0 if name == "history_force" else 1
    assert [(c, k) for c, k, _ in store.damaged_chunks(path)] == [(0, chunk)]
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and f"chunk {chunk} of case 0" in err


@pytest.mark.parametrize(("name", "factor"), [(n, None) for n in SMALL_ARRAYS] + [
    ("static", 2.0), ("speed", 10.0), ("dt", 0.5)])
def test_an_edited_small_array_is_found_and_named(name, factor, reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    group = _group(path)
    values = group[name][...]
    if factor is None:
        values.flat[0] = _changed(values.flat[0])
    else:
        values = values * factor
    group[name][...] = values
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and f"array {name!r} does not match store_digest" in err


def _edited_attribute(name: str, value):
    if name == "store_digest":
        digests = json.loads(value)
        digests["arrays/static"] = "0" * 64
        return json.dumps(digests)
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    return value + " "


@pytest.mark.parametrize("name", ATTRIBUTES)
@pytest.mark.parametrize("how", ["edited", "removed"])
def test_an_edited_or_removed_attribute_is_found(name, how, reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    group = _group(path)
    attrs = dict(group.attrs)
    if how == "edited":
        attrs[name] = _edited_attribute(name, attrs[name])
    else:
        del attrs[name]
    group.attrs.put(attrs)
    _consolidate(path)
    code, err = _report(path, tmp_path, capsys)
    assert code == 2, err
    expected = {"campaign_text": "campaign_sha256", "campaign_sha256": "campaign_sha256",
                "digest_format": "digest_format 3" if how == "edited" else "unverified",
                "store_digest": "store_digest"}.get(name, f"attribute {name!r}")
    assert expected in err, err


def test_the_prediction_scaled_is_found(reference, tmp_path, capsys):
    """``predicted`` x 1.3 moved a z from -1.45 to -29.4 without a word."""
    path = _copy(reference, tmp_path)
    group = _group(path)
    predicted = json.loads(group.attrs["predicted"])
    for wheels in predicted.values():
        for w in wheels or []:
            w["std"] *= 1.3
    group.attrs["predicted"] = json.dumps(predicted)
    _consolidate(path)
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and "attribute 'predicted' does not match store_digest" in err


def test_a_campaign_text_with_a_matching_sha256_is_found(reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    group = _group(path)
    text = TEXT.replace("[30.0, 45.0]", "[300.0, 450.0]")
    group.update_attributes({"campaign_text": text, "campaign_sha256": store.sha256(text)})
    _consolidate(path)
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and "attribute 'campaign_sha256' does not match store_digest" in err


def _move_chunk(path: Path, src: tuple[int, int], dst: tuple[int, int]) -> None:
    """Chunk ``src`` (case, k) copied over chunk ``dst`` with its digest and flag."""
    group = _group(path)
    (c0, k0), (c1, k1) = src, dst
    for name in json.loads(group.attrs["chunk_arrays"]):
        if name == "chunks/seconds":
            group[name][c1, k1] = group[name][c0, k0]
        else:
            n = group[name].shape[1]
            a, b = slice(min(n, k0 * 8), min(n, k0 * 8 + 8)), slice(min(n, k1 * 8),
                                                                    min(n, k1 * 8 + 8))
            if a.stop - a.start == b.stop - b.start:
                group[name][c1, b] = group[name][c0, a]
    group["chunks/digest"][c1, k1] = group["chunks/digest"][c0, k0]


@pytest.mark.parametrize(("src", "dst"), [((0, 1), (1, 1)), ((0, 0), (1, 0)),
                                          ((1, 1), (1, 0))])
def test_a_chunk_moved_with_its_digest_is_found(src, dst, reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    _move_chunk(path, src, dst)
    assert [(c, k) for c, k, _ in store.damaged_chunks(path)] == [dst]
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and f"chunk {dst[1]} of case {dst[0]}" in err


def _strip_digests(path: Path, chunk_digests: bool) -> None:
    """What an older store looks like: no store digest (and no chunk digests at all, or
    ones not bound to a position)."""
    group = _group(path)
    attrs = dict(group.attrs)
    for name in ("digest_format", "store_digest", "store_arrays"):
        del attrs[name]
    if not chunk_digests:
        del attrs["chunk_arrays"]
    group.attrs.put(attrs)
    group = _group(path)
    if chunk_digests:
        for c, k in zip(*np.nonzero(group["chunks/done"][...]), strict=True):
            group["chunks/digest"][c, k] = store.chunk_digest(group, int(c), int(k), 1)
    else:
        shutil.rmtree(path / "chunks" / "digest")
    _consolidate(path)


@pytest.mark.parametrize("chunk_digests", [False, True], ids=["format-0", "format-1"])
def test_a_store_without_digests_is_refused_or_reported_as_unverified(
        chunk_digests, reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    _strip_digests(path, chunk_digests)
    assert not store.verified(path)
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and "unverified" in err and "--unverified" in err
    code, err = _report(path, tmp_path, capsys, "--unverified")
    assert code == 0 and "UNVERIFIED" in err
    assert "**UNVERIFIED store**" in (tmp_path / "rep" / "report.md").read_text()
    # a resume keeps the older format (no digest blesses what was never checked) ...
    runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu", resume=True)
    assert not store.verified(path)
    # ... and a format-1 store's chunk digests still find damage
    group = _group(path)
    group["std"][1, 8, 0] = 1.0
    assert [(c, k) for c, k, _ in store.damaged_chunks(path)] == ([(1, 1)] if chunk_digests
                                                                  else [])


def test_a_flipped_byte_in_a_small_array_is_one_line_naming_it(reference, tmp_path, capsys):
    path = _copy(reference, tmp_path)
    files = [f for f in (path / "static").rglob("*") if f.is_file() and f.name != "zarr.json"]
    assert files
    data = bytearray(files[0].read_bytes())
    data[len(data) // 2] ^= 0xFF
    files[0].write_bytes(bytes(data))
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and "array 'static'" in err and "Traceback" not in err


def test_an_added_output_array_is_found(reference, tmp_path, capsys):
    """``report`` reads every output array it finds (``store.OUTPUT_UNITS``): one added by
    hand is covered by no digest, so the store is refused."""
    path = _copy(reference, tmp_path)
    group = _group(path)
    group.create_array("impact_factor", shape=(2, 16), chunks=(1, 8), dtype=float,
                       fill_value=np.nan, dimension_names=["case", "realisation"])
    group["impact_factor"][...] = 1.5
    _consolidate(path)
    code, err = _report(path, tmp_path, capsys)
    assert code == 2 and "array 'impact_factor' is not covered" in err


def test_a_resume_keeps_the_store_digest_exact(reference, tmp_path):
    path = _copy(reference, tmp_path)
    runner.run_campaign(load_campaign(TEXT), out=path, arch="cpu", resume=True)
    group = _group(path)
    assert len(json.loads(group.attrs["runs"])) == 2
    assert store.check_integrity(path)


@pytest.mark.parametrize(("name", "value"), [
    ("runs", "not JSON ["), ("predicted", "{'single': 'quotes'}"), ("runs", '{"a": 1}'),
    ("smooth_rms", "[" * 100_000)])
def test_a_non_json_attribute_of_an_unverified_store_is_one_line(name, value, reference,
                                                                 tmp_path, capsys):
    """Without digests nothing vouches for the attributes: one that is not the JSON this
    version writes is named in one line (it gave a JSONDecodeError)."""
    path = _copy(reference, tmp_path)
    _strip_digests(path, False)
    group = _group(path)
    group.attrs[name] = value
    _consolidate(path)
    capsys.readouterr()
    code = cli.main(["report", str(path), "--out", str(tmp_path / "rep"), "--unverified"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2, lines
    # the unverified store's warning, then the one error line
    assert [line.split(":")[1] for line in lines] == [" warning", " error"], lines
    assert f"attribute {name!r} is not the JSON" in lines[1], lines


def test_an_unverified_store_whose_campaign_names_another_vehicle_is_refused(
        reference, tmp_path, capsys):
    """With the digests gone and campaign_text rewritten to another vehicle (its SHA-256
    matching), the report drew another train's labels and predictions (an IndexError where
    the wheel counts differ); the text must give every case the stored wheels and loads."""
    path = _copy(reference, tmp_path)
    _strip_digests(path, False)
    text = TEXT.replace('preset = "flat-wagon"', 'preset = "class-181"')
    _group(path).update_attributes({"campaign_text": text, "campaign_sha256": store.sha256(text)})
    _consolidate(path)
    capsys.readouterr()
    code = cli.main(["report", str(path), "--out", str(tmp_path / "rep"), "--unverified"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "its campaign text gives case 0 4 wheel(s)" in err[-1], err
    assert "the store holds 2" in err[-1]


def test_concurrent_resumes_each_record_their_entry(reference, tmp_path, monkeypatch):
    """Two resumes at once each read the run log, appended and wrote it: one entry was
    lost. The resume's read-append-write holds the store's lock."""
    import threading
    import time

    path = _copy(reference, tmp_path)
    original = store._run_entry

    def slow_entry(kind, provenance):
        time.sleep(0.5)  # inside the read-append-write: the other resume waits
        return original(kind, provenance)

    monkeypatch.setattr(store, "_run_entry", slow_entry)
    campaign = load_campaign(TEXT)
    layouts = [runner.case_layout(c, None, predict=False) for c in campaign.cases]
    threads = [threading.Thread(target=store.prepare, args=(path, campaign, layouts, 8),
                                kwargs={"resume": True, "provenance": {"arch": "cpu"}})
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    runs = json.loads(_group(path).attrs["runs"])
    assert [r["kind"] for r in runs] == ["create", "resume", "resume"]
    store.check_store_digest(path)  # the log and its digest still agree
