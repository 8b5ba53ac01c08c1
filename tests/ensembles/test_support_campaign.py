"""Random fe-discrete supports through the campaign: the keys of
docs/campaign.md, their own random stream, bit-for-bit identity without variation, chunk
independence, the rise of the pad force, the fixed start offset, bad inputs. On the
thesis mesh (2 elements per bay, no interior flexibility: half the DOFs of the default),
where the numbers quoted were measured; the supports do not depend on the mesh."""

import math
import warnings

import numpy as np
import pytest

from ensembles import cli
from ensembles import reporting as report
from ensembles.case_stats import case_json
from ensembles.chunks import run_case
from ensembles.spec import load_campaign

BASE = """
[campaign]
name = "rs"
seed = 3
[vehicle]
preset = "bogie-ch6"
[track]
model = "fe-discrete"
elements_per_bay = 2
interior_flexibility = false
{track}
[contact]
model = "hertz"
[irregularity]
{irregularity}
[run]
speed = 40.0
distance = 3.0
warmup = 1.0
[ensemble]
size = {size}
chunk = {chunk}
[record]
histories = {histories}
every = 1
"""
PROFILE = 'psd = "fra-fryba"\ntrack_class = 4\nterms = 200'
VARIED = "pad_cov = 0.3\nballast_cov = 0.3\nsupport_correlation = 2.0"


def _run(track="", size=6, chunk=6, irregularity=PROFILE, histories=0):
    camp = load_campaign(BASE.format(track=track, size=size, chunk=chunk,
                                     irregularity=irregularity, histories=histories))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 2 m window is shorter than the PSD's waves
        return run_case(camp.cases[0], camp.seed)


def _same(a, b) -> bool:
    return (all(np.array_equal(a.summaries[k], b.summaries[k]) for k in a.summaries)
            and all(np.array_equal(a.outputs[k], b.outputs[k]) for k in a.outputs))


def test_no_variation_is_bit_for_bit_the_deterministic_run():
    """Every key at its no-variation value gives the arrays of the run without the keys."""
    a = _run()
    b = _run("pad_cov = 0.0\nballast_cov = 0.0\nsupport_correlation = 3.0\n"
             "hung_probability = 0.0\nstart_offset = 0.0")
    assert _same(a, b)


def test_variation_raises_the_pad_force_and_ignores_the_chunk_size():
    """pad_cov = ballast_cov = 0.3 over 6 realisations, chunks of 4 and 6: identical bits.
    Against the uniform track on the same profiles (their stream is not the supports'),
    the maximum pad force rises in every realisation; the paired mean rise divided by its
    standard error is > 3 (measured: rise 13 %, z = 5.6)."""
    det = _run()
    a = _run(VARIED, chunk=4)
    b = _run(VARIED, chunk=6)
    assert _same(a, b)
    d = a.outputs["pad_force_max"] - det.outputs["pad_force_max"]
    z = d.mean() / (d.std(ddof=1) / math.sqrt(d.size))
    assert np.all(d > 0) and z > 3.0
    entry = case_json(a)["outputs"]["pad_force_max"]
    lo, hi = entry["mean_ci95"]
    assert lo < entry["mean"] < hi
    assert lo > float(np.mean(det.outputs["pad_force_max"]))
    # the report's line on the support forces (ensembles.report._support_forces)
    spec_case = load_campaign(BASE.format(track=VARIED, size=6, chunk=6, irregularity=PROFILE,
                                          histories=0)).cases[0]
    line = report._support_forces(spec_case, case_json(a))[0]
    assert "pad_cov 0.3" in line and "pad " in line and "ballast " in line
    assert report._fmt(entry["mean"]) in line and report._fmt(lo) in line
    plain = load_campaign(BASE.format(track="", size=6, chunk=6, irregularity=PROFILE,
                                      histories=0)).cases[0]
    assert report._support_forces(plain, case_json(det)) == []  # no line without variation


def test_fixed_start_offset_shifts_the_sleeper_passing_by_s_over_c():
    """Smooth rail: a run started s = 0.15 m (a quarter bay) further along the sleepers
    gives the s = 0 force ``s / c`` later, P_s(t) = P_0(t + s/c), up to what is left of the
    start transients (they differ: the runs start at other places in the bay). Over the
    last 1.5 m (P_0 interpolated linearly, (ω dt)²/8 ≈ 3e-5 of the 67 Hz amplitude): the
    mismatch is below half of P_0's own departure from bay-periodicity there (the
    transient's size; measured 585 N against 2.3 kN) and below a tenth of the mismatch with
    the shift off by ±1 cm (measured 7.2 and 7.4 kN)."""
    s, c = 0.15, 40.0
    a = _run(size=1, chunk=1, irregularity='psd = "none"', histories=1)
    b = _run(f"start_offset = {s}", size=1, chunk=1, irregularity='psd = "none"',
             histories=1)
    t = a.history_time
    pa, pb = a.history[0, :, 0], b.history[0, :, 0]
    late = t > t[-1] - 1.5 / c

    def mismatch(shift: float) -> float:
        x = t[late] + shift / c
        inside = x <= t[-1]
        return float(np.max(np.abs(pb[late][inside] - np.interp(x[inside], t, pa))))

    periodic = float(np.max(np.abs(pa[late] - np.interp(t[late] - 0.6 / c, t, pa))))
    err = mismatch(s)
    assert err < 0.5 * periodic
    assert err < 0.1 * min(mismatch(s - 0.01), mismatch(s + 0.01))


@pytest.mark.parametrize(("track", "key"), [
    ("pad_cov = -0.1", "track.pad_cov"),
    ("ballast_cov = -1.0", "track.ballast_cov"),
    ("ballast_cov = 2.5", "track.ballast_cov"),
    ("support_correlation = 0.0", "track.support_correlation"),
    ("support_correlation = -2.0", "track.support_correlation"),
    ("hung_probability = 1.0", "track.hung_probability"),
    ("hung_probability = -0.1", "track.hung_probability"),
    ("start_offset = 0.6", "track.start_offset"),
    ("start_offset = -0.1", "track.start_offset"),
    ('start_offset = "random"', "track.start_offset"),
    ("pad_cov = true", "track.pad_cov"),
])
def test_bad_values_exit_2_naming_the_key(tmp_path, capsys, track, key):
    path = tmp_path / "c.toml"
    path.write_text(BASE.format(track=track, size=2, chunk=2, irregularity='psd = "none"',
                                histories=0))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "s.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0]
    assert not (tmp_path / "s.zarr").exists()


@pytest.mark.parametrize("model", ["beam-fd", "discrete-masses", "bridge"])
def test_keys_on_another_track_exit_2(tmp_path, capsys, model):
    text = BASE.format(track="pad_cov = 0.2", size=2, chunk=2, irregularity='psd = "none"',
                       histories=0).replace('"fe-discrete"', f'"{model}"')
    text = text.replace("elements_per_bay = 2\ninterior_flexibility = false\n", "")
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "s.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "track.pad_cov" in err[0]


def test_uniform_start_offset_with_a_wheel_flat_exit_2(tmp_path, capsys):
    """The flat's impact is placed relative to the sleepers by its own phase."""
    text = BASE.format(track='start_offset = "uniform"\n[[defect]]\nkind = "wheel-flat"',
                       size=2, chunk=2, irregularity='psd = "none"', histories=0)
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "s.zarr")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "track.start_offset" in err[0]


@pytest.mark.slow
def test_uniform_start_offsets_ignore_the_chunk_size_and_spread_the_phase():
    """``start_offset = "uniform"`` over 6 realisations, chunks of 4 and 6: identical bits;
    on smooth rail the offsets make the realisations differ (the uniform track alone gives
    6 equal ones). Slow: the default integrator's lane-by-lane kernel compiles for about a
    minute at 8 realisations per pack. The same runs on a moving window with random
    ballast."""
    a = _run('start_offset = "uniform"', chunk=4, irregularity='psd = "none"')
    b = _run('start_offset = "uniform"', chunk=6, irregularity='psd = "none"')
    assert _same(a, b)
    assert np.ptp(a.summaries["max"][:, 0]) > 1e-3 * a.static[0]
    w = _run('start_offset = "uniform"\nmoving_window = true\nballast_cov = 0.2', chunk=6,
             irregularity='psd = "none"')  # and on a moving window
    assert not w.unstable.any() and np.ptp(w.summaries["max"][:, 0]) > 1e-3 * w.static[0]
