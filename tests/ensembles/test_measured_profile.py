"""Measured profiles: ``[irregularity] file`` and ``offset``.

* A file that samples one cosine ξ = a cos(Ω0 s), ridden by a linear model (flat wagon, linear
  Hertz, discrete masses), gives each wheel the contact-force amplitude |H_P(cΩ0)|·a of the
  frequency domain (analysis.frequency) within 1 %, for a uniform and a jittered spacing.
  Why 1 % is reachable: the cubic spline of a cosine sampled at 16 points per wavelength and
  the kernel's Catmull-Rom on the 4 times finer grid lower its amplitude by 3.5e-5 together
  (measured), the start transient (the wagon set down at rest on the cosine) has decayed
  below 1e-6 of the response after the 120 m warm-up (a 400 m warm-up changes the amplitude
  by < 1e-6), and the least-squares fit of a cosine at the known frequency over 80 m (20
  periods) has no leakage. What is left is RK4's step error at dt = "auto" (half its
  stability bound, 3.3e-4 s), set by the stiff wheel-on-Hertz mode that carries the force:
  +9e-4 (measured, both spacings; at dt = 5e-5 s the difference is the interpolation's
  -3.5e-5). The numpy reference integrator runs it (the Taichi kernel is held to it to
  round-off in tests/taichi_rail/test_kernels.py).
* Offsets: a fixed offset puts the rear wheel at that distance along the file; "uniform" draws
  from the realisation's own stream, independently of the chunk, within the length that keeps
  every wheel on the file.
* Bad files and keys: exit code 2 and one line naming ``irregularity.file`` and the line.
* The store records the file's SHA-256: a resume with a changed file is refused.
* The shipped example campaign plans and predicts.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from analysis.frequency import frequency_response
from ensembles import cli, runner, store
from ensembles.case_plan import plan_case
from ensembles.sampling import OFFSET_STREAM, MeasuredSampler, measured_step
from ensembles.spec import CampaignError, campaign_from_text, load_campaign
from taichi_rail import reference
from taichi_rail.system import assemble

ROOT = Path(__file__).resolve().parents[2]
CAMPAIGNS = ROOT / "ensembles" / "campaigns"


def campaign(file: str = "level.csv", *, offset: str = '"uniform"', contact="hertz-linear",
             distance=300.0, warmup=200.0, extra_irr="", record="") -> str:
    return f"""
[campaign]
name = "measured"
seed = 3
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[contact]
model = "{contact}"
[irregularity]
file = "{file}"
offset = {offset}
{extra_irr}
[run]
speed = 40.0
distance = {distance}
warmup = {warmup}
[ensemble]
size = 4
chunk = 2
{record}
"""


def write_level(path: Path, s: np.ndarray, z: np.ndarray, sep: str = ",",
                header: str | None = "distance [m], level [m]") -> Path:
    rows = [f"{a:.9f}{sep}{b:.12e}" for a, b in zip(s, z, strict=True)]
    lines = ([header] if header else []) + rows
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------------------------
# the acceptance check: a sampled cosine against the frequency-response function
# ------------------------------------------------------------------------------------------

AMPLITUDE = 1.0e-3
"""Cosine amplitude a [m]."""
WAVELENGTH = 4.0
"""Cosine wavelength [m]: Ω0 = 1.571 rad/m, 10 Hz at 40 m/s."""


@pytest.mark.parametrize("spacing", ["uniform", "jittered"])
def test_a_sampled_cosine_gives_the_frf_amplitude(tmp_path, spacing):
    omega0 = 2.0 * math.pi / WAVELENGTH
    if spacing == "uniform":
        s = np.arange(0.0, 600.0, 0.25)
    else:  # spacing 0.25 m ± 20 %, drawn once
        steps = 0.25 * (1.0 + 0.4 * (np.random.default_rng(1).random(2400) - 0.5))
        s = np.concatenate([[0.0], np.cumsum(steps)])
    write_level(tmp_path / "level.csv", s + 100.0, AMPLITUDE * np.cos(omega0 * s), sep=";")
    text = campaign(offset="20.0", distance=200.0, warmup=120.0,
                    record="[record]\nhistories = 1\nevery = 1")
    case = load_campaign(text, base=tmp_path).cases[0]
    res = runner.run_case(case, 3, size=1, advance=reference.advance)
    t = res.history_time
    keep = t * case.system.speed >= case.run.warmup
    w = case.system.speed * omega0
    basis = np.stack([np.cos(w * t[keep]), np.sin(w * t[keep]), np.ones(keep.sum())], axis=1)
    lin = assemble(case.system)
    H = frequency_response(lin, case.system.track, np.array([omega0])).contact_force[0]
    for j in range(2):
        coef, *_ = np.linalg.lstsq(basis, res.history[0, keep, j] - res.static[j], rcond=None)
        amp = math.hypot(coef[0], coef[1])
        expected = abs(H[j]) * AMPLITUDE
        assert amp == pytest.approx(expected, rel=0.01), (
            f"wheel {j}: {amp:.6g} N vs |H_P| a = {expected:.6g} N "
            f"({amp / expected - 1:+.2e})")


# ------------------------------------------------------------------------------------------
# offsets and the grid
# ------------------------------------------------------------------------------------------

def _ramp_case(tmp_path, offset: str):
    s = np.arange(0.0, 800.0, 0.25)
    write_level(tmp_path / "level.csv", s + 50.0, 1e-6 * s)  # level = 1 µm per metre
    return load_campaign(campaign(offset=offset), base=tmp_path).cases[0]


def test_a_fixed_offset_puts_the_rear_wheel_there(tmp_path):
    case = _ramp_case(tmp_path, "12.5")
    plan = plan_case(case)
    sampler = MeasuredSampler.for_case(case.measured, plan.model.wheel_x,
                                       plan.steps * case.system.speed * plan.dt)
    assert sampler.dx == measured_step(0.25) == 0.0625
    grid = sampler.sample(3, 0, range(2))
    rear = grid.x0 + float(np.min(plan.model.wheel_x))  # profile coordinate of the rear wheel
    # the spline of a linear level is that line: 1e-6 x (distance from the first sample)
    np.testing.assert_allclose(grid.at(np.array([[rear]])), 1e-6 * 12.5, rtol=1e-12)
    line = 1e-6 * (12.5 + (np.arange(sampler.n_points) - 2) * sampler.dx)
    np.testing.assert_allclose(grid.values, np.broadcast_to(line, grid.values.shape),
                               rtol=0, atol=1e-15)


def test_uniform_offsets_come_from_their_own_stream_and_not_the_chunk(tmp_path):
    case = _ramp_case(tmp_path, '"uniform"')
    plan = plan_case(case)
    travel = plan.steps * case.system.speed * plan.dt
    sampler = MeasuredSampler.for_case(case.measured, plan.model.wheel_x, travel)
    span = float(-np.min(plan.model.wheel_x))
    assert sampler.max_offset == pytest.approx(case.measured.profile.length - span - travel)
    a = sampler.sample(3, 0, range(0, 4)).values
    b = sampler.sample(3, 0, range(2, 3)).values
    np.testing.assert_array_equal(a[2], b[0])
    offsets = [sampler.offset(3, 0, r) for r in range(4)]
    expected = [np.random.default_rng([3, 0, r, OFFSET_STREAM]).uniform(0, sampler.max_offset)
                for r in range(4)]
    assert offsets == expected
    assert len(set(offsets)) == 4 and all(0 <= o <= sampler.max_offset for o in offsets)


def test_relative_paths_of_campaign_text_are_read_from_the_working_directory(tmp_path,
                                                                           monkeypatch):
    _ramp_case(tmp_path, '"uniform"')
    monkeypatch.chdir(tmp_path)
    camp = campaign_from_text(campaign())
    assert camp.base == str(tmp_path.resolve())
    assert camp.cases[0].measured.profile.path == str((tmp_path / "level.csv").resolve())
    path = tmp_path / "c.toml"
    path.write_text(campaign())
    monkeypatch.chdir(ROOT)
    assert load_campaign(path).cases[0].measured.profile.length == pytest.approx(799.75)


# ------------------------------------------------------------------------------------------
# bad files and keys: exit 2, one line naming the key and the line
# ------------------------------------------------------------------------------------------

GOOD = [f"{0.25 * k:.2f},{1e-3 * math.sin(0.3 * k):.6f}" for k in range(4000)]


def _lines(*edits: tuple[int, str]) -> str:
    rows = list(GOOD)
    for k, row in edits:
        rows[k] = row
    return "distance,level\n" + "\n".join(rows) + "\n"


@pytest.mark.parametrize(("content", "expected"), [
    (_lines((10, "2.50,abc")), ("line 12", "not a number")),  # line 1: the header
    (_lines((10, "2.50;x")), ("line 12", "cell 2 is not a number")),  # never the text
    (_lines((20, "4.00,0.001")), ("line 22", "strictly increasing", "decreases")),
        (_lines((30, "7.25,0.001")), ("line 32", "repeats", "of line 31")),
    (_lines((40, "10.00,nan")), ("line 42", "finite numbers")),
    (_lines((40, "10.00,-inf")), ("line 42", "finite numbers")),
    (_lines((50, "12.50,0.001,7")), ("line 52", "two columns", "has 3")),
    (_lines((50, "12.50")), ("line 52", "has 1")),
    ("d,z\n" + "\n".join(GOOD[:10]) + "\n", ("line 11", "at least 32 samples")),
    ("\n".join(GOOD[:1000]) + "\n", ("line 1000", "a profile at least")),
])
def test_bad_level_files_give_exit_2_and_the_line(tmp_path, capsys, content, expected):
    (tmp_path / "level.csv").write_text(content)
    (tmp_path / "c.toml").write_text(campaign())
    for argv in (["predict", str(tmp_path / "c.toml")],
                 ["profile", str(tmp_path / "level.csv")]):
        if "a profile at least" in expected and argv[0] == "profile":
            continue  # a short file is only too short for a run
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "Traceback" not in err[0], err
        assert "irregularity.file" in err[0] and "level.csv" in err[0], err[0]
        assert all(e in err[0] for e in expected), err[0]


@pytest.mark.parametrize(("irr", "offset", "expected"), [
    ('psd = "fra-fryba"', '"uniform"', "irregularity.psd"),
    ("track_class = 4", '"uniform"', "irregularity.track_class"),
    ("terms = 100", '"uniform"', "irregularity.terms"),
    ("", "-1.0", "irregularity.offset"),
    ("", '"grid"', "irregularity.offset"),
    ("", "3500.0", "offset 3500 m"),
])
def test_bad_measured_keys_give_exit_2(tmp_path, capsys, irr, offset, expected):
    (tmp_path / "level.csv").write_text(_lines())
    (tmp_path / "c.toml").write_text(campaign(offset=offset, extra_irr=irr))
    assert cli.main(["predict", str(tmp_path / "c.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expected in err[0], err


def test_missing_file_and_offset_without_file(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(campaign(file="nowhere.csv"))
    assert cli.main(["predict", str(tmp_path / "c.toml")]) == 2
    err = capsys.readouterr().err
    assert "irregularity.file" in err and "nowhere.csv" in err and "readable" in err
    text = campaign().replace('file = "level.csv"\n', 'psd = "fra-fryba"\ntrack_class = 4\n')
    with pytest.raises(CampaignError, match="irregularity.offset"):
        load_campaign(text)


# ------------------------------------------------------------------------------------------
# the store: a changed file is refused on resume
# ------------------------------------------------------------------------------------------

def test_a_resume_with_a_changed_file_is_refused(tmp_path):
    (tmp_path / "level.csv").write_text(_lines())
    path = tmp_path / "c.toml"
    path.write_text(campaign())
    camp = load_campaign(path)
    layouts = [runner.case_layout(c, predict=False) for c in camp.cases]
    out = tmp_path / "s.zarr"
    store.create(out, camp, layouts, 2, {"arch": "cpu", "threads": 1, "scheduler": None})
    store.check_resumable(out, camp, layouts, 2)  # the same file: fine
    assert store.campaign_of(out).cases[0].measured.profile.sha256 == \
        camp.cases[0].measured.profile.sha256
    (tmp_path / "level.csv").write_text(_lines((100, "25.00,0.002")))
    changed = load_campaign(path)
    with pytest.raises(store.StoreError, match="irregularity.file .* differs"):
        store.check_resumable(out, changed, layouts, 2)


# ------------------------------------------------------------------------------------------
# the shipped example
# ------------------------------------------------------------------------------------------

def test_the_shipped_measured_campaign_plans_and_predicts():
    camp = load_campaign(CAMPAIGNS / "measured_profile.toml")
    case = camp.cases[0]
    plan = plan_case(case)
    assert plan.steps > plan.record_from > 0
    assert case.measured.profile.median_spacing == pytest.approx(0.25)
    from ensembles.prediction import predict_case

    pred = predict_case(case)
    # the file is one fra-fryba class 4 realisation: its estimate predicts sigma_P near the
    # class's own (Table 4.2: 655.3 / 876.2 N) to its sampling error
    assert pred.wheels[0].std == pytest.approx(655.3, rel=0.15)
    assert pred.wheels[1].std == pytest.approx(876.2, rel=0.15)


def test_a_level_in_millimetres_is_warned_about(tmp_path, capsys):
    s = np.arange(0.0, 100.0, 0.25)
    write_level(tmp_path / "mm.csv", s, 3.0 * np.sin(0.7 * s))  # 3 "m": a level in mm
    assert cli.main(["profile", str(tmp_path / "mm.csv")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "warning" in err[0] and "in mm?" in err[0], err


def test_a_measured_profile_plans_on_a_fixed_mesh_track(tmp_path):
    s = np.arange(0.0, 60.0, 0.25)
    write_level(tmp_path / "level.csv", s, 1e-3 * np.cos(0.5 * s))
    text = campaign(distance=11.0, warmup=7.0).replace(
        'preset = "flat-wagon"', 'preset = "bogie-ch6"').replace(
        'model = "discrete-masses"', 'model = "fe-discrete"')
    case = load_campaign(text, base=tmp_path).cases[0]
    plan = plan_case(case)
    travel = plan.steps * case.system.speed * plan.dt
    sampler = MeasuredSampler.for_case(case.measured, plan.model.wheel_x, travel)
    grid = sampler.sample(3, 0, range(2))
    assert grid.values.shape == (2, sampler.n_points)
    assert sampler.offset(3, 0, 0) != sampler.offset(3, 0, 1)
    short = campaign(distance=11.0, warmup=7.0, offset="50.0").replace(
        'preset = "flat-wagon"', 'preset = "bogie-ch6"').replace(
        'model = "discrete-masses"', 'model = "fe-discrete"')
    with pytest.raises(CampaignError, match="irregularity.file .* line 241"):
        load_campaign(short, base=tmp_path)


def test_a_changed_level_file_is_read_again_not_served_from_the_cache(tmp_path):
    """campaign_from_text caches parsed campaigns (stores, Dask workers); a level file
    changed on disk since is parsed again, so no worker runs a stale profile and the
    store's SHA-256 check sees the file as it is now."""
    import os

    from ensembles.spec import campaign_from_text

    s = np.arange(0.0, 2000.0, 0.25)
    level = write_level(tmp_path / "level.csv", s, 1e-3 * np.sin(0.5 * s))
    text = campaign(str(level))
    first = campaign_from_text(text, str(tmp_path))
    assert campaign_from_text(text, str(tmp_path)) is first  # cached while unchanged
    write_level(level, s, 2e-3 * np.sin(0.5 * s))
    st = os.stat(level)
    os.utime(level, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a later time stamp
    again = campaign_from_text(text, str(tmp_path))
    assert again is not first
    assert again.measured_files() != first.measured_files()  # the new SHA-256


def _sine_campaign(tmp_path, wavelength: float) -> str:
    x = np.arange(0.0, 400.0, 0.25)
    level = tmp_path / "sine.csv"
    level.write_text("distance,level\n" + "\n".join(
        f"{d:.2f},{1e-3 * math.sin(2.0 * math.pi * d / wavelength):.9f}" for d in x) + "\n")
    text = (CAMPAIGNS / "measured_profile.toml").read_text()
    text = text.replace('file = "measured_level.csv"', f'file = "{level}"')
    return text.replace("distance = 1000.0", "distance = 100.0").replace(
        "warmup = 300.0", "warmup = 50.0")


def test_wavelengths_below_the_estimates_band_are_warned_of(tmp_path):
    """A 44 m sine in a 400 m file lies below the band of its Welch estimate (32 m
    segments): the prediction (29.9 N) missed what the Monte Carlo rode (640 N) without a
    word; now a warning names the band and the share of sigma_P² left out."""
    from ensembles.prediction import predict_case

    case = campaign_from_text(_sine_campaign(tmp_path, 2.0 * math.pi * 7.0)).cases[0]
    with pytest.warns(UserWarning, match=r"wavelengths longer than .* below the band"):
        predict_case(case)


def test_the_shipped_measured_profile_is_not_warned_of():
    import warnings

    from ensembles.prediction import predict_case

    case = load_campaign(CAMPAIGNS / "measured_profile.toml").cases[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        predict_case(case)
    assert not [w for w in caught if "below the band" in str(w.message)]


@pytest.mark.parametrize(("rows", "expected"), [
    ([f"{250 * k},{1e-3 * math.sin(0.3 * k):.6f}" for k in range(400)],
     ("median sample spacing", "found 250 m", "in mm")),
    ([f"{1e300 * k:g},0.001" for k in range(40)], ("line 3", "a distance within")),
    ([f"{0.25 * k:.2f},{1e300 if k == 7 else 0.001:g}" for k in range(40)],
     ("line 9", "a level within")),
    ([f"{1e-6 * k:.7f},0.001" for k in range(40)], ("median sample spacing", "found 1e-06")),
])
def test_implausible_spacings_and_magnitudes_are_refused(tmp_path, capsys, rows, expected):
    level = tmp_path / "level.csv"
    level.write_text("distance,level\n" + "\n".join(rows) + "\n")
    text = (CAMPAIGNS / "measured_profile.toml").read_text().replace(
        'file = "measured_level.csv"', f'file = "{level}"')
    campaign = tmp_path / "c.toml"
    campaign.write_text(text)
    assert cli.main(["predict", str(campaign)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(e in err[0] for e in expected), err
