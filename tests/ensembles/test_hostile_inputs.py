"""Hostile inputs: each gives exit code 2 and one line naming the file, key or
store, never a traceback. (Store damage behind done flags: test_store_integrity.py.)"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ensembles import cli

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = (ROOT / "ensembles" / "campaigns" / "quickstart.toml").read_text()


def _error_line(capsys, argv) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize(("content", "expected"), [
    (b"\xff\xfe\x00\x01binary", "UTF-8 text"),
    ("name = 'caf\u00e9'\n".encode("latin-1"), "UTF-8 text (byte 11"),
    (b"[campaign]\nname = \"a\x00b\"\n", "NUL"),
    (b"x = " + b"[" * 100_000 + b"]" * 100_000 + b"\n", "nest"),
])
def test_files_that_are_not_campaign_text(tmp_path, capsys, content, expected):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    line = _error_line(capsys, ["predict", str(path)])
    assert expected in line and "campaign file" in line


def test_a_byte_order_mark_is_accepted(tmp_path, capsys):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + QUICKSTART.encode())
    assert cli.main(["predict", str(path), "--json"]) == 0
    assert '"quickstart"' in capsys.readouterr().out


def test_an_endless_file_is_refused_by_size(capsys):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    line = _error_line(capsys, ["predict", "/dev/zero"])
    assert "at most" in line and "bytes" in line


def test_usage_errors_are_one_line(capsys):
    line = _error_line(capsys, ["run"])
    assert "campaign" in line and "--help" in line
    line = _error_line(capsys, ["run", "x.toml", "--arch", "tpu"])
    assert "--arch" in line


@pytest.mark.parametrize("metadata", [
    '{"zarr_format": 3, "node_type": "group", "attributes": {}}',  # a foreign Zarr group
    '{"zarr_for',  # a truncated zarr.json
])
def test_report_of_a_store_that_is_not_ours(tmp_path, capsys, metadata):
    path = tmp_path / "foreign.zarr"
    path.mkdir()
    (path / "zarr.json").write_text(metadata)
    line = _error_line(capsys, ["report", str(path), "--out", str(tmp_path / "rep")])
    assert str(path) in line
    assert not (tmp_path / "rep").exists()


def test_control_characters_are_not_printed_raw(tmp_path, capsys):
    path = tmp_path / "ctl.toml"
    path.write_text(QUICKSTART.replace("[run]", '[run]\n"\\u001b[2Jx" = 1'))
    line = _error_line(capsys, ["predict", str(path)])
    assert "\x1b" not in line and "\\x1b" in line


def _campaign_file(tmp_path, text: str) -> str:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("old", "new", "key"), [
    ("speed = 40.0", "speed = 1e308", "run.speed"),
    ("speed = 40.0", "speed = 0.0", "run.speed"),
    ("warmup = 400.0", "warmup = 400.0\ndt = 1e-9", "run.dt"),
    ("distance = 1400.0", "distance = 1e9", "run.distance"),
    ("size = 2048", "size = 1000000000", "ensemble.size"),
    ("track_class = 4", "track_class = 4\nterms = 1000000000", "irregularity.terms"),
    ('model = "hertz-linear"', 'model = "hertz-linear"\nc_H = 1e300', "contact.c_H"),
    ('[vehicle]\npreset = "flat-wagon"', '[[train]]\npreset = "flat-wagon"\ncount = 1000000',
     "train[0].count"),
    ('[vehicle]\npreset = "flat-wagon"', '[vehicle]\npreset = "flat-wagon"\ncount = 3',
     "vehicle.count"),
    ('[vehicle]\npreset = "flat-wagon"', '[vehicle]\npreset = "flat-wagon"\ngap = 2.0',
     "vehicle.gap"),
    ('psd = "fra-fryba"\ntrack_class = 4', 'psd = "none"\nband = [0.1, 1.0]',
     "irregularity.band"),
])
def test_values_outside_their_range_or_without_effect(tmp_path, capsys, old, new, key):
    assert old in QUICKSTART
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, QUICKSTART.replace(old, new)),
                                "--out", str(tmp_path / "s.zarr")])
    assert key in line
    assert not (tmp_path / "s.zarr").exists()


def test_a_sweep_of_too_many_cases_is_refused_before_it_is_built(tmp_path, capsys):
    text = QUICKSTART + '[sweep]\n"run.speed" = [' + ", ".join(
        str(10.0 + i * 1e-3) for i in range(200)) + ']\n"contact.c_H" = [' + ", ".join(
        str(1e11 + i) for i in range(100)) + "]\n"
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
    assert "sweep" in line and "20000 cases" in line


def test_a_bad_swept_value_names_the_sweep_table_and_index(tmp_path, capsys):
    text = QUICKSTART + '[[sweep]]\n"run.speed" = [20.0]\n[[sweep]]\n"run.speed" = [30.0, -1.0]\n'
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
    assert "run.speed" in line and "sweep[1].run.speed[1] = -1.0" in line


def test_the_resource_budget_is_stated_and_can_be_passed(tmp_path, capsys, monkeypatch):
    from ensembles import budget

    # 1e6 realisations x 6.8e6 steps (90 km at 40 m/s, dt 3.3e-4 s) = 6.8e12 > 1e12
    text = QUICKSTART.replace("size = 2048", "size = 1000000").replace(
        "distance = 1400.0", "distance = 90000.0")
    camp = _campaign_file(tmp_path, text)
    line = _error_line(capsys, ["run", camp, "--out", str(tmp_path / "s.zarr")])
    assert "realisation-steps" in line and "--allow-large" in line
    assert not (tmp_path / "s.zarr").exists()
    # --allow-large passes the budget: the run starts (stopped here at the first chunk)
    calls = []

    def stop(*args, **kwargs):
        calls.append(args)
        raise budget.BudgetError("ensemble.size", "stopped by the test", "-")

    monkeypatch.setattr("ensembles.runner.run_case", stop)
    assert cli.main(["run", camp, "--out", str(tmp_path / "s.zarr"), "--allow-large"]) == 2
    assert calls and "stopped by the test" in capsys.readouterr().err


def test_threads_are_capped(tmp_path, capsys):
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, QUICKSTART), "--threads",
                                "100000", "--out", str(tmp_path / "s.zarr")])
    assert "--threads" in line and "cores" in line


@pytest.mark.parametrize(("defect", "key"), [
    ('kind = "dipped-joint"\nposition = 40.0', "defect.position"),
    ('kind = "dipped-joint"\nposition = 1e9', "defect.position"),
    ('kind = "wheel-flat"\nwheel = 99\nlength = 0.09\ndepth = 0.00093\nphase = 0.1',
     "defect.wheel"),
])
def test_defects_that_would_be_ignored_or_crash(tmp_path, capsys, defect, key):
    text = f"""
[campaign]
name = "d"
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
[irregularity]
psd = "none"
[run]
speed = 40.0
distance = 11.0
warmup = 7.0
[[defect]]
{defect}
"""
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert key in line


@pytest.mark.parametrize(("track", "vehicle", "defect", "key", "words"), [
    ("rigid", "loco-2dof", 'kind = "hung-sleeper"\nsleepers = [3]', "defect.kind",
     "fe-discrete"),
    ("bridge", "loco-2dof", 'kind = "hung-sleeper"\ncount = 1', "defect.kind", "fe-discrete"),
    ("beam-fd", "loco-2dof", 'kind = "wheel-flat"\nphase = 3.0', "defect.phase", "2.51327"),
    ("rigid", "loco-2dof", 'kind = "wheel-flat"\nphase = -0.1', "defect.phase", ">= 0"),
    ("rigid", "loco-2dof", 'kind = "dipped-joint"\nposition = 9.5', "defect.position",
     "recording"),
    ("rigid", "loco-2dof", 'kind = "wheel-flat"\nshape = "square"', "defect.shape", "'new'"),
    ("rigid", "loco-2dof", 'kind = "wheel-flat"\nshape = "new"\ndepth = 0.00093',
     "defect.depth", "0.00253"),
    ("fe-discrete", "bogie-ch6", 'kind = "wheel-flat"\nshape = "new"\nlength = 0.81',
     "defect.length", "diameter"),
    ("bridge", "moving-force", 'kind = "wheel-flat"', "defect.kind", "moving forces"),
])
def test_defects_on_every_track_refuse_bad_inputs(tmp_path, capsys, track, vehicle, defect,
                                                  key, words):
    """Hung sleepers off fe-discrete, a flat phase outside one wheel circumference, a joint the
    wheels never reach, an unknown flat shape, a new flat's depth that is not its chord's, a
    chord longer than the diameter, flats under moving forces: exit 2, one line."""
    text = f"""
[campaign]
name = "d"
[vehicle]
preset = "{vehicle}"
[track]
model = "{track}"
[irregularity]
psd = "none"
[run]
speed = 20.0
distance = {11.0 if track == "fe-discrete" else 4.0}
warmup = {7.0 if track == "fe-discrete" else 1.0}
[[defect]]
{defect}
"""
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert key in line and words in line, line


def test_warnings_are_one_clean_line(tmp_path, capsys):
    text = QUICKSTART.replace("size = 2048", "size = 4").replace(
        "distance = 1400.0", "distance = 60.0").replace("warmup = 400.0", "warmup = 20.0")
    assert cli.main(["run", _campaign_file(tmp_path, text), "--out",
                     str(tmp_path / "s.zarr"), "--arch", "cpu"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln.lower()]
    ours = [ln for ln in err if ln.startswith("taichi-rail: warning: ")]
    assert ours and "recording window" in ours[0]
    assert not any("UserWarning" in ln or "warnings.warn" in ln for ln in err)


def test_the_critical_speed_of_the_beam_is_warned_about():
    from ensembles.case_plan import plan_case
    from ensembles.spec import load_campaign

    text = """
[campaign]
name = "cr"
[vehicle]
preset = "bogie-ch5"
[track]
model = "beam-fd"
kappa = 1.0e6
[irregularity]
psd = "none"
[run]
speed = 180.0
distance = 2.0
warmup = 1.0
"""
    with pytest.warns(UserWarning, match="95% of the critical speed 188.8 m/s"):
        plan_case(load_campaign(text).cases[0])


def test_a_comment_added_to_the_campaign_does_not_block_resume(tmp_path):
    from ensembles import runner
    from ensembles.spec import load_campaign

    text = QUICKSTART.replace("size = 2048", "size = 4").replace(
        "distance = 1400.0", "distance = 60.0").replace("warmup = 400.0", "warmup = 20.0")
    out = tmp_path / "s.zarr"
    with pytest.warns(UserWarning):
        runner.run_campaign(load_campaign(text), out=out, arch="cpu")
        runner.run_campaign(load_campaign("# a note\n" + text.replace("seed = 2024",
                                                                     "seed = 2024  # same")),
                            out=out, arch="cpu", resume=True)
    with pytest.raises(ValueError, match="another text"):
        runner.run_campaign(load_campaign(text.replace("seed = 2024", "seed = 2025")),
                            out=out, arch="cpu", resume=True)


SMALL = QUICKSTART.replace("size = 2048", "size = 4").replace(
    "distance = 1400.0", "distance = 60.0").replace("warmup = 400.0", "warmup = 20.0")


@pytest.mark.parametrize(("old", "new", "key"), [
    ('preset = "flat-wagon"', 'preset = "flat-wagon"\nm_c = 1e308', "vehicle.m_c"),
    ('preset = "flat-wagon"', 'preset = "flat-wagon"\nm_w = 1e-300', "vehicle.m_w"),
    ('preset = "flat-wagon"', 'preset = "flat-wagon"\nk_b = 1e300', "vehicle.k_b"),
    ('model = "discrete-masses"', 'model = "discrete-masses"\nk_g = 1e-300', "track.k_g"),
    ('model = "discrete-masses"', 'model = "fe-discrete"\nlength = 6000.0', "track.model"),
    ('model = "discrete-masses"', 'model = "beam-fd"\nnodes = 100001', "track.model"),
])
def test_implausible_vehicle_and_track_parameters(tmp_path, capsys, old, new, key):
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, SMALL.replace(old, new))])
    assert key in line


def test_a_huge_value_is_not_echoed_whole(tmp_path, capsys):
    band = "[" + ", ".join(["0.1"] * 500_000) + "]"
    text = SMALL.replace("track_class = 4", f"track_class = 4\nband = {band}")
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
    assert "irregularity.band" in line and len(line) <= 2100


def test_a_campaign_file_beyond_10_mib_is_refused(tmp_path, capsys):
    text = SMALL + "# " + "x" * (11 * 2**20) + "\n"
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
    assert "at most" in line and "bytes" in line


def test_outputs_that_cannot_be_written(tmp_path, capsys):
    camp = _campaign_file(tmp_path, SMALL)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    line = _error_line(capsys, ["predict", camp, "--out", str(blocker)])
    assert "a_file" in line
    line = _error_line(capsys, ["run", camp, "--out", str(blocker / "s.zarr"), "--arch", "cpu"])
    assert "a_file" in line
    dangling = tmp_path / "dangling.zarr"
    dangling.symlink_to(tmp_path / "nowhere" / "x")
    line = _error_line(capsys, ["run", camp, "--out", str(dangling), "--arch", "cpu"])
    assert "dangling.zarr" in line


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
def test_a_full_disk_and_a_lost_creation_race_are_one_line(tmp_path, capsys, monkeypatch):
    import errno

    from ensembles import store

    camp = _campaign_file(tmp_path, SMALL)

    for code in (errno.ENOSPC, errno.EROFS, errno.EDQUOT):
        def full(*args, code=code, **kwargs):
            raise OSError(code, os.strerror(code), str(tmp_path / "s.zarr"))

        monkeypatch.setattr(store, "write_chunk", full)
        line = _error_line(capsys, ["run", camp, "--out", str(tmp_path / f"s{code}.zarr"),
                                    "--arch", "cpu"])
        assert os.strerror(code) in line
        monkeypatch.undo()

    def lost(src, dst):
        raise OSError(errno.ENOTEMPTY, "Directory not empty", str(dst))

    monkeypatch.setattr("ensembles.store.os.rename", lost)
    line = _error_line(capsys, ["run", camp, "--out", str(tmp_path / "t.zarr"), "--arch", "cpu"])
    assert "t.zarr" in line


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
def test_leftover_creations_are_reported(tmp_path, capsys):
    (tmp_path / ".s.zarr.creating-0badc0de").mkdir()
    assert cli.main(["run", _campaign_file(tmp_path, SMALL), "--out", str(tmp_path / "s.zarr"),
                     "--arch", "cpu"]) == 0
    err = capsys.readouterr().err
    assert "unfinished store creation" in err and ".s.zarr.creating-0badc0de" in err
    (tmp_path / "a_file").write_text("not a folder")  # report --out on an existing file
    line = _error_line(capsys, ["report", str(tmp_path / "s.zarr"), "--out",
                                str(tmp_path / "a_file")])
    assert "a_file" in line


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
@pytest.mark.parametrize("damage", ["no size", "no chunks group", "edited shape"])
def test_stores_with_missing_or_edited_arrays(tmp_path, capsys, damage):
    import shutil

    import zarr

    from ensembles import runner
    from ensembles.spec import load_campaign

    out = tmp_path / "s.zarr"
    runner.run_campaign(load_campaign(SMALL), out=out, arch="cpu")
    if damage == "no size":
        shutil.rmtree(out / "size")
    elif damage == "no chunks group":
        shutil.rmtree(out / "chunks")
    else:
        group = zarr.open_group(str(out), mode="r+", use_consolidated=False)
        group["unstable"].resize((1, 2))
    camp = _campaign_file(tmp_path, SMALL)
    for argv in (["report", str(out), "--out", str(tmp_path / "rep")],
                 ["run", camp, "--out", str(out), "--resume", "--arch", "cpu"]):
        line = _error_line(capsys, argv)
        assert str(out) in line


@pytest.mark.parametrize("address", ["bogus", "tcp://127.0.0.1:1"])
def test_a_scheduler_that_is_not_there_is_refused_at_once(tmp_path, capsys, monkeypatch,
                                                          address):
    """Refused before Dask's client is made (it retries until its 30 s time-out)."""
    import distributed

    def no_client(*args, **kwargs):
        raise AssertionError("a Dask client was made for an address known to be bad")

    monkeypatch.setattr(distributed, "Client", no_client)
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, SMALL), "--scheduler", address,
                                "--out", str(tmp_path / "s.zarr")])
    assert address in line
    assert not (tmp_path / "s.zarr").exists()


def test_cuda_without_a_gpu_is_one_line(tmp_path):
    """In a fresh process (this one already runs Taichi on the CPU): one error line of ours
    (Taichi prints its own log lines before it), exit 2, no store; on a machine with a GPU
    the run simply succeeds."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "ensembles.cli", "run",
                           _campaign_file(tmp_path, SMALL), "--arch", "cuda", "--out",
                           str(tmp_path / "s.zarr")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    if proc.returncode == 0:
        return
    ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("taichi-rail: error:")]
    assert proc.returncode == 2 and len(ours) == 1 and "cuda" in ours[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "s.zarr").exists()


MOVING_FORCES = """[campaign]
name = "axles"
[vehicle]
preset = "moving-force"
{vehicle}
[track]
model = "beam-fd"
[run]
speed = 45.0
distance = 20.0
warmup = 10.0
"""


@pytest.mark.parametrize(("vehicle", "key"), [
    ("positions = [0.0, -3.0]\nloads = [1.7e5]", "vehicle.loads"),  # lengths differ
    ("positions = [0.0, -3.0]", "vehicle.loads"),  # the other array missing
    ("loads = [1.7e5, 1.7e5]", "vehicle.positions"),
    ('positions = [0.0, "x"]\nloads = [1.7e5, 1.7e5]', "vehicle.positions[1]"),
    ("positions = [0.0, -3.0]\nloads = [1.7e5, true]", "vehicle.loads[1]"),
    ("positions = 0.0\nloads = [1.7e5]", "vehicle.positions"),
    ("positions = []\nloads = []", "vehicle.positions"),  # empty
    ("positions = [0.0, 3.0]\nloads = [1.7e5, 1.7e5]", "vehicle.positions[1]"),  # ahead
    ("positions = [1.0, -3.0]\nloads = [1.7e5, 1.7e5]", "vehicle.positions[0]"),
    ("positions = [0.0, -3.0, -3.0]\nloads = [1.7e5, 1.7e5, 1.7e5]", "vehicle.positions[2]"),
    ("positions = [0.0, -3.0]\nloads = [1.7e5, 0.0]", "vehicle.loads[1]"),
    ("positions = [0.0, -3.0]\nloads = [1.7e5, 1.7e5]\nload = 1.7e5", "vehicle.load"),
    ("positions = [0.0, -3.0]\nloads = [1.7e5, 1.7e5]\ncount = 2\nspacing = 3.0",
     "vehicle.count"),
    ("positions = [0.0, -3.0]\nloads = [1.7e5, 1.7e5]\nspacing = 3.0", "vehicle.spacing"),
])
def test_bad_axle_lists_are_one_line(tmp_path, capsys, vehicle, key):
    """``moving-force`` with ``positions``/``loads`` (docs/campaign.md, "vehicle and train"):
    exit 2 and one line naming the key (with its index for a bad element)."""
    text = MOVING_FORCES.format(vehicle=vehicle)
    line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
    assert f"{key} = " in line, line


def test_a_good_axle_list_predicts_with_its_reason(tmp_path, capsys):
    text = MOVING_FORCES.format(vehicle="positions = [0.0, -3.0]\nloads = [1.7e5, 1.2e5]")
    assert cli.main(["predict", _campaign_file(tmp_path, text)]) == 0
    out = capsys.readouterr().out
    assert "170000.0" in out and "120000.0" in out and "prescribed load" in out


def test_a_wheel_flat_on_moving_forces_is_refused(tmp_path, capsys):
    """Moving forces have no wheels and no contact law: a flat would change nothing."""
    text = MOVING_FORCES.format(vehicle="load = 1.0e5").replace(
        'model = "beam-fd"', 'model = "fe-discrete"').replace(
        "distance = 20.0\nwarmup = 10.0", "distance = 11.0\nwarmup = 7.0") + (
        '[[defect]]\nkind = "wheel-flat"\nwheel = 0\n')
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text),
                                "--out", str(tmp_path / "s.zarr")])
    assert "defect.kind = 'wheel-flat'" in line and "moving forces" in line
    assert not (tmp_path / "s.zarr").exists()
