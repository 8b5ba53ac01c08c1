"""Hostile inputs: each gives exit code 2 and one line naming the file, key or
store, never a traceback. (Store damage behind done flags: test_store_integrity.py.)"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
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
    assert "a device, not a regular file" in line and "campaign file" in line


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
    """In a fresh process (this one already runs Taichi on the CPU): exit 2, no store; on a
    machine without nvidia-smi only our line (Taichi printed two C++ warnings before it
    when it was started); on a machine with a GPU the run simply succeeds."""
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
    from taichi_rail import devices

    if not devices.cuda_available():
        assert proc.stderr.strip().splitlines() == ours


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


# ---------------------------------------------------------------- impossible defects and ranges
DEFECT_CAMPAIGN = """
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
distance = {distance}
warmup = {warmup}
[ensemble]
size = 2
[[defect]]
{defect}
"""


def _defect_campaign(track: str, defect: str, vehicle: str = "loco-2dof") -> str:
    fe = track == "fe-discrete"
    return DEFECT_CAMPAIGN.format(vehicle="bogie-ch6" if fe else vehicle, track=track,
                                  distance=11.0 if fe else 4.0, warmup=7.0 if fe else 1.0,
                                  defect=defect)


@pytest.mark.parametrize("track", ["rigid", "fe-discrete"])
def test_a_worn_flat_deeper_than_its_chord_is_refused(tmp_path, capsys, track):
    """depth 0.3999 m on a 90 mm flat of a 0.4 m wheel ran with a 4.2 MN peak; a flat is at
    most the chord's sagitta r − sqrt(r² − L²/4) = 2.539 mm deep (docs/campaign.md,
    "defect")."""
    text = _defect_campaign(track, 'kind = "wheel-flat"\nlength = 0.09\ndepth = 0.3999\n'
                                   'radius = 0.4\nphase = 0.1')
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert "defect.depth = 0.3999" in line and "0.00253931" in line, line
    assert "r − sqrt(r² − L²/4)" in line and not (tmp_path / "s.zarr").exists()


def test_the_flat_bounds_hold_in_the_api():
    """The chord's own depth is allowed (it is the new flat's), a hair deeper is not; a
    worn flat longer than the diameter has no chord; the radius is a wheel's."""
    from taichi_rail.defects import WheelFlat, new_flat_chord_depth
    from taichi_rail.errors import ModelError

    sagitta = float(new_flat_chord_depth(0.09, 0.4))
    assert WheelFlat(length=0.09, depth=sagitta, radius=0.4).depth == sagitta
    assert WheelFlat().depth == 0.00093  # the thesis's flat is unchanged
    for kw, key in ((dict(depth=sagitta * (1 + 1e-9)), "defect.depth"),
                    (dict(length=0.85, depth=0.01), "defect.length"),
                    (dict(radius=1e6, length=1.0), "defect.radius"),
                    (dict(radius=0.01, length=0.009, depth=1e-4), "defect.radius")):
        with pytest.raises(ModelError, match=key.replace(".", r"\.")) as err:
            WheelFlat(**{"length": 0.09, "radius": 0.4, **kw})
        assert isinstance(err.value, ValueError)


def test_a_joint_longer_than_a_joint_is_refused(tmp_path, capsys):
    """half_length = 1e4 m (a 100 m deep "dip") made every realisation unstable, exit 0;
    a ramp is at most 3 m (docs/campaign.md, "defect")."""
    text = _defect_campaign("rigid", 'kind = "dipped-joint"\nposition = 1.0\n'
                                     'half_length = 1e4')
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert "defect.half_length = 10000.0" in line and "(0, 3]" in line, line
    assert not (tmp_path / "s.zarr").exists()


@pytest.mark.parametrize("track", ["rigid", "fe-discrete"])
def test_a_joint_whose_dip_holds_a_wheel_at_the_start_is_refused(tmp_path, capsys, track):
    """A 3 m ramp of slope 0.1 under the wheels at rest flagged every realisation unstable
    (exit 0): the wheels must start on level rail."""
    position = 1.0 if track == "rigid" else 12.0  # the leading wheel starts at -1 m, 11 m
    text = _defect_campaign(track, f'kind = "dipped-joint"\nposition = {position}\n'
                                   "slope = 0.1\nhalf_length = 3.0")
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert f"defect.position = {position}" in line and "start" in line, line


def test_a_flat_of_a_huge_wheel_and_an_empty_recording_window_are_refused(tmp_path, capsys):
    """A flat of radius 1e6 m on fe-discrete put the second impact (the window's end) at step
    3.2e9, past the kernels' int32 step counter: "realisations 2, unstable 0", every
    statistic null. The radius is now a wheel's, and a window that records no step is
    refused when the case is planned (docs/campaign.md, "Fixed-mesh tracks")."""
    from ensembles.case_plan import plan_case, recording_window
    from ensembles.spec import load_campaign
    from taichi_rail.errors import ModelError
    from taichi_rail.records import RECORD_FOREVER

    text = _defect_campaign("fe-discrete", 'kind = "wheel-flat"\nradius = 1e6\nlength = 1.0\n'
                                           "phase = 0.1")
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert "defect.radius = 1000000.0" in line and "[0.15, 1.1]" in line, line
    # the largest wheel allowed (a 120 mm flat: the default 0.93 mm of a 90 mm one is
    # deeper than its chord's 0.92 mm there) records its one impact inside the run
    case = load_campaign(text.replace("radius = 1e6\nlength = 1.0",
                                      "radius = 1.1\nlength = 0.12")).cases[0]
    plan = plan_case(case)
    assert 0 < plan.record_from < min(plan.record_to, plan.steps + 1) and plan.record_to < 2**31
    # the window's own check: nothing recorded, a window past the counter, too many steps
    with pytest.raises(ModelError, match="run.warmup") as err:
        recording_window(case, plan.dt, plan.steps, plan.steps + 1, RECORD_FOREVER)
    assert isinstance(err.value, ValueError) and "nothing" in str(err.value)
    with pytest.raises(ModelError, match="run.warmup"):
        recording_window(case, plan.dt, plan.steps, 10, 10)
    assert recording_window(case, plan.dt, plan.steps, 10, 2**40) == (10, RECORD_FOREVER)
    with pytest.raises(ModelError, match="run.distance"):
        recording_window(case, plan.dt, RECORD_FOREVER, 10, RECORD_FOREVER)


@pytest.mark.parametrize(("old", "new", "key", "words"), [
    ("speed = 40.0", "speed = 5e-324", "run.speed", "(0.1, 300]"),
    ("speed = 40.0", "speed = 0.05", "run.speed", "(0.1, 300]"),
    ('[vehicle]\npreset = "flat-wagon"',
     '[[train]]\npreset = "flat-wagon"\n[[train]]\npreset = "flat-wagon"\ngap = 1e308',
     "train[1].gap", "[0, 1000]"),
    ('[vehicle]\npreset = "flat-wagon"',
     '[[train]]\npreset = "flat-wagon"\n[[train]]\npreset = "flat-wagon"\ngap = 1e16',
     "train[1].gap", "[0, 1000]"),
])
def test_speeds_and_gaps_outside_their_physical_range(tmp_path, capsys, old, new, key, words):
    """speed = 5e-324 gave ZeroDivisionError; gap = 1e308 an OverflowError in run and a
    rear-wagon prediction unlike the front one (as at 1e16): docs/campaign.md, "Ranges"."""
    assert old in SMALL
    text = SMALL.replace(old, new)
    for argv in (["predict", _campaign_file(tmp_path, text)],
                 ["run", _campaign_file(tmp_path, text), "--out", str(tmp_path / "s.zarr")]):
        line = _error_line(capsys, argv)
        assert f"{key} = " in line and words in line, line
    assert not (tmp_path / "s.zarr").exists()


def test_a_far_train_gap_predicts_the_rear_wagon_like_the_front(tmp_path, capsys):
    """At the largest gap the two wagons are independent on discrete masses: the rear one's
    prediction is the front one's (at 1e16 m it was not)."""
    import json

    text = SMALL.replace('[vehicle]\npreset = "flat-wagon"',
                         '[[train]]\npreset = "flat-wagon"\n[[train]]\npreset = "flat-wagon"\n'
                         "gap = 1000.0")
    assert cli.main(["predict", _campaign_file(tmp_path, text), "--json"]) == 0
    out = capsys.readouterr().out
    stds = [w["predicted"]["std"] for w in json.loads(out[out.index("{"):])["cases"][0]["wheels"]]
    assert stds[2:] == pytest.approx(stds[:2], rel=1e-9)


def test_a_table_header_nested_2000_deep_is_one_line(tmp_path, capsys):
    """A header [a.a.a...] 2000 levels deep parsed, then copying or printing it raised
    RecursionError (docs/campaign.md, "Errors")."""
    deep = ".".join(["a"] * 2000)
    for text in (SMALL + f"\n[{deep}]\nx = 1\n",
                 SMALL.replace("[run]", f"[run.{deep}]\nx = 1\n[run]"),
                 SMALL + f'\n[sweep]\n"run.speed" = [10.0]\n[campaign.{deep}]\nx = 1\n'):
        line = _error_line(capsys, ["predict", _campaign_file(tmp_path, text)])
        assert "campaign file" in line and "nest at most 32 levels" in line, line


def test_a_deep_or_cyclic_dict_is_refused_by_the_api():
    from ensembles import api
    from ensembles.spec import CampaignError, load_campaign

    deep: dict = {"x": 1}
    for _ in range(2000):
        deep = {"a": deep}
    cyclic: dict = {"name": "c"}
    cyclic["self"] = cyclic
    for spec in ({"campaign": {"name": "d"}, "run": deep}, {"campaign": cyclic}):
        with pytest.raises(CampaignError, match="nest at most 32") as err:
            api.load_campaign(spec)
        assert isinstance(err.value, ValueError)
    assert load_campaign(SMALL).name  # a valid campaign nests far less


def test_a_beam_mesh_too_fine_for_its_static_start_is_refused_at_once(tmp_path, capsys):
    """beam-fd nodes = 2000 planned for 142 s, then failed with "no static equilibrium": the
    static start's Newton solve stalls above f64 round-off once the beam's 16 EI/h⁴
    outweighs κ by more than 1e7 (docs/campaign.md, "Ranges"). Refused when the campaign
    loads, naming the largest node count; that count still loads."""
    import time

    text = SMALL.replace('model = "discrete-masses"', 'model = "beam-fd"\nnodes = 2000')
    start = time.perf_counter()
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--out",
                                str(tmp_path / "s.zarr")])
    assert time.perf_counter() - start < 30.0
    assert "track.nodes = 2000" in line and "at most 971 nodes" in line, line
    assert not (tmp_path / "s.zarr").exists()
    from ensembles.spec import load_campaign

    assert load_campaign(text.replace("nodes = 2000", "nodes = 971")).cases[0]


def _predict_json(tmp_path, capsys, text: str) -> tuple[dict, str]:
    import json

    assert cli.main(["predict", _campaign_file(tmp_path, text), "--json"]) == 0
    cap = capsys.readouterr()
    return json.loads(cap.out[cap.out.index("{"):])["cases"][0], cap.err


@pytest.mark.parametrize(("vehicle", "track", "frequency"), [
    # c_b = c_g = 0 predicted 4.11e10 N (after 170 s) against a Monte Carlo 2.03e3 N
    ("c_b = 0.0", 'model = "discrete-masses"\nc_g = 0.0', "2.2"),
    # 1e-3 N s/m each predicted 7.67e6 N: zeta 1.7e-9, transients decaying over 1.9e9 m
    ("c_b = 1e-3", 'model = "discrete-masses"\nc_g = 1e-3', "2.04"),
    # c_b = 0 on the undamped beam (gamma = 0): the body on the beam below its cut-on
    ("c_b = 0.0", 'model = "beam-fd"\ngamma = 0.0', "2.3"),
])
def test_an_undamped_mode_in_the_band_has_no_prediction(tmp_path, capsys, vehicle, track,
                                                        frequency):
    """An undamped mode has no stationary variance (docs/model.md §8, "Lightly damped
    modes"): ``no_prediction`` names the mode, its zeta and the threshold, at once."""
    import time

    text = QUICKSTART.replace('preset = "flat-wagon"', f'preset = "flat-wagon"\n{vehicle}')
    text = text.replace('model = "discrete-masses"', track)
    start = time.perf_counter()
    case, _ = _predict_json(tmp_path, capsys, text)
    assert time.perf_counter() - start < 30.0
    assert all("predicted" not in w for w in case["wheels"])
    reason = case["no_prediction"]
    assert reason.startswith("undamped mode: the mode at " + frequency), reason
    assert "damping ratio zeta" in reason and "needs zeta > 1e-08" in reason, reason


def test_a_lightly_damped_mode_is_predicted_with_a_warning(tmp_path, capsys):
    """c_b = 0 leaves the body modes zeta = 1.7e-3 (through the track's damper): their
    stationary sigma_P, 7389 N, is right (a Monte Carlo with a 10 000 m warmup gives
    7155 N, 95 % CI 6910-7392 N, docs/model.md §8); the quickstart's 400 m warmup is 0.22
    decay lengths c/(zeta omega_n) = 1795 m too short: its Monte Carlo falls short (5919 N,
    -20 %; the warning's estimate -19 %)."""
    text = QUICKSTART.replace('preset = "flat-wagon"', 'preset = "flat-wagon"\nc_b = 0.0')
    case, err = _predict_json(tmp_path, capsys, text)
    assert "no_prediction" not in case
    assert case["wheels"][0]["predicted"]["std"] == pytest.approx(7388.8, rel=1e-4)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "not stationary" in lines[0] and "1795 m" in lines[0], lines
    assert "by about 19%" in lines[0], lines
    _, err = _predict_json(tmp_path, capsys, text.replace("warmup = 400.0", "warmup = 5000.0")
                           .replace("distance = 1400.0", "distance = 6000.0"))
    assert "not stationary" not in err
    _, err = _predict_json(tmp_path, capsys, QUICKSTART)  # the shipped one: no warning
    assert "not stationary" not in err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
@pytest.mark.parametrize("which", ["campaign", "level"])
def test_a_fifo_is_refused_not_waited_on(tmp_path, which):
    """A FIFO as the campaign or the level file blocked the run at open; now one line."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    campaign = fifo
    if which == "level":
        campaign = tmp_path / "c.toml"
        campaign.write_text(QUICKSTART.replace('psd = "fra-fryba"', f'file = "{fifo}"')
                            .replace("track_class = 4\n", ""))
    done = subprocess.run([sys.executable, "-m", "ensembles.cli", "predict", str(campaign)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and "a FIFO, not a regular file" in err[0], err


def test_a_bad_level_file_is_not_echoed(tmp_path, capsys):
    """The error names the file, the line and the cell's position, never its text."""
    level = tmp_path / "secret.txt"
    level.write_text("distance, level\n0, 0\nsecret-entry:x:0:0:/bin/bash, 1\n")
    campaign = tmp_path / "c.toml"
    campaign.write_text(QUICKSTART.replace('psd = "fra-fryba"', f'file = "{level}"')
                        .replace("track_class = 4\n", ""))
    line = _error_line(capsys, ["predict", str(campaign)])
    assert "line 3" in line and "cell 1 is not a number" in line
    assert "secret-entry" not in line and "bash" not in line


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_predict", interrupted)
    assert cli.main(["predict", "x.toml"]) == cli.INTERRUPTED == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["taichi-rail: interrupted (a run continues with --resume)"]


@pytest.mark.parametrize("bad", ["\\u001b[31mred", "bell\\u0007", "\\u202eevil",
                                 "two\\nlines"])
def test_control_characters_in_a_name_are_refused(tmp_path, capsys, bad):
    """An ESC, a BEL, a right-to-left override or a line break in the campaign name (printed
    in every table and report) is refused, and the error shows it escaped."""
    campaign = tmp_path / "c.toml"
    campaign.write_text(QUICKSTART.replace('name = "quickstart"', f'name = "q{bad}"'))
    line = _error_line(capsys, ["predict", str(campaign)])
    assert "campaign.name" in line and "control characters" in line
    assert line.isprintable()


def test_printed_text_shows_control_characters_escaped(capsys):
    """What the CLI prints goes through one filter: each line's control characters are shown
    escaped (a value that is not a name, such as a swept string, cannot act either)."""
    cli._say("a\x1b[31mb\x07c\u202ed\nnext line")
    out = capsys.readouterr().out
    assert out == "a\\x1b[31mb\\x07c\\u202ed\nnext line\n"


@pytest.mark.parametrize(("argv", "key"), [
    (["--size", "100000000"], "--size"), (["--size", "0"], "--size"), (["--out", ""], "--out"),
    (["--out", "  "], "--out")])
def test_run_options_out_of_range(tmp_path, capsys, argv, key):
    campaign = tmp_path / "c.toml"
    campaign.write_text(QUICKSTART)
    line = _error_line(capsys, ["run", str(campaign), *argv])
    assert line.startswith(f"taichi-rail: error: {key} = ")


def _long_train(tmp_path, count: int) -> Path:
    path = tmp_path / "train.toml"
    path.write_text(QUICKSTART.replace(
        '[vehicle]\npreset = "flat-wagon"',
        f'[[train]]\npreset = "loco-2dof"\ncount = {count}\ngap = 5.0'))
    return path


def test_a_1000_vehicle_train_is_refused_before_planning_in_little_memory(tmp_path):
    """``count = 1000`` of loco-2dof (2000 vehicle DOFs) drove predict to 23.5 GB and kept
    run planning for minutes; now both refuse it in one line with an estimate, in well
    under 1 GiB."""
    campaign = _long_train(tmp_path, 1000)
    probe = ("import resource, sys; from ensembles import cli; code = cli.main(sys.argv[1:]); "
             "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(code)")
    for command in (["predict"], ["run", "--out", str(tmp_path / "s.zarr")]):
        done = subprocess.run([sys.executable, "-c", probe, *command, str(campaign)],
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 2, done.stderr
        err = done.stderr.strip().splitlines()
        assert len(err) == 1 and "2000 vehicle DOFs" in err[0] and "--allow-large" in err[0]
        assert "min of prediction" in err[0]
        assert int(done.stdout.split()[-1]) < 2**20  # ru_maxrss [KiB]: under 1 GiB


def test_a_train_within_the_dof_budget_is_predicted(tmp_path, capsys):
    from ensembles.budget import VEHICLE_DOF_BUDGET

    assert cli.main(["predict", str(_long_train(tmp_path, VEHICLE_DOF_BUDGET // 40))]) == 0
    assert not (tmp_path / "s.zarr").exists()


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
@pytest.mark.parametrize("name", ["s" * 240 + ".zarr", "odd[1]*?.zarr"])
def test_long_and_wildcard_store_names_run_and_find_their_leftovers(tmp_path, capsys, name):
    """A 245-character store name failed on its temporary name (19 bytes longer); a name
    with glob wildcards is matched literally when leftovers are looked for."""
    from ensembles.store import creating_prefix

    out = tmp_path / name
    (tmp_path / f"{creating_prefix(out)}0badc0de").mkdir()
    assert cli.main(["run", _campaign_file(tmp_path, SMALL), "--out", str(out),
                     "--arch", "cpu"]) == 0
    assert (out / "zarr.json").is_file()
    assert "unfinished store creation" in capsys.readouterr().err


def test_a_run_of_too_many_store_chunks_is_refused_with_the_count(tmp_path, capsys):
    """``--size 1000000`` in chunks of 8 meant 125 000 store chunks (1.75 million files)."""
    text = QUICKSTART.replace("chunk = 256", "chunk = 8")
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, text), "--size",
                                "1000000", "--out", str(tmp_path / "s.zarr")])
    assert "writes 125000 (8 realisations each" in line and "--allow-large" in line
    assert not (tmp_path / "s.zarr").exists()


@pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")
def test_a_full_disk_names_the_store(tmp_path, capsys, monkeypatch):
    """Zarr reports ENOSPC without a file name; the line names the store."""
    import errno

    from ensembles import store

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(store, "write_chunk", full)
    out = tmp_path / "full.zarr"
    line = _error_line(capsys, ["run", _campaign_file(tmp_path, SMALL), "--out", str(out),
                                "--arch", "cpu"])
    assert str(out) in line and "No space left on device" in line


@pytest.mark.slow  # not yet reliable: in 1 of 5 tries (CI, a slow host) the interrupt was
# swallowed and the run finished with exit 0, as the reliability audit saw once; open
@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix", reason="POSIX signals")
def test_a_real_ctrl_c_during_a_run_is_one_line_and_exit_130(tmp_path):
    """SIGINT while the kernel runs: one line, exit 130 (a 30-line traceback before, in 20
    of 21 tries). Passed 4 of 5 tries; the fifth finished the run with exit 0."""
    campaign = _campaign_file(tmp_path, QUICKSTART)
    out = tmp_path / "q.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "ensembles.cli", "run", campaign, "--out",
                             str(out), "--arch", "cpu"], cwd=ROOT, stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 120
    while not (out / "chunks").exists() and time.monotonic() < deadline:  # store created
        time.sleep(0.2)
    time.sleep(1.0)  # inside the first chunk's kernel launches
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("[Taichi]")]
    assert proc.returncode == 130, err
    assert lines[-1] == "taichi-rail: interrupted (a run continues with --resume)", err
    assert "Traceback" not in err
