"""Store integrity: chunk data missing or damaged behind a done flag is found by
its checksum; ``report`` refuses such a store in one line naming the chunk, ``run --resume``
recomputes exactly the damaged chunks and gives back the uninterrupted store."""

from __future__ import annotations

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
