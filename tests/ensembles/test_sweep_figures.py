"""Report figures an engineer reads at a glance (ensembles.sweep_figures): one figure per
physical study variable, one line per combination of the other swept keys, no figures
against bookkeeping keys unless nothing physical is swept."""

import itertools
import math

import numpy as np

from analysis import figures
from ensembles import sweep_figures as sf
from ensembles.cli import main

PNG = b"\x89PNG"


def _case(index, sweep, n_w, sigma):
    wheels = [{"wheel": j, "std": {"estimate": sigma * (1 + 0.1 * j),
                                   "ci95": [0.9 * sigma, 1.1 * sigma * (1 + 0.1 * j)]},
               "predicted": {"std": sigma}} for j in range(n_w)]
    return {"index": index, "sweep": sweep, "wheels": wheels}


def _impact_factor_like(n_w=8):
    """3 spans x 6 speeds x 3 profile classes and one bookkeeping key (ch7-like)."""
    cases = []
    for span, speed, cls in itertools.product([10.0, 35.0, 70.0], [10.0, 20.0, 30.0, 40.0,
                                                                    50.0, 60.0], [1, 4, 6]):
        sweep = {"track.span": span, "run.speed": speed, "irregularity.track_class": cls,
                 "ensemble.size": 64}
        cases.append(_case(len(cases), sweep, n_w, speed * cls + span))
    return cases


def test_one_figure_per_physical_key_one_line_per_other_combination(tmp_path):
    made = sf.sigma_figures("ch7-impact-factors", _impact_factor_like())
    assert [f.key for f in made] == ["track.span", "run.speed", "irregularity.track_class"]
    by_key = {f.key: f for f in made}
    speed = by_key["run.speed"]
    assert len(speed.series) == 9  # 3 spans x 3 classes; 8 wheels: the largest over wheels
    assert speed.ylabel == "σ_P [N], largest over wheels"
    assert {s.label.split(",")[0] for s in speed.series} == {
        "span = 10 m", "span = 35 m", "span = 70 m"}
    assert all(len(s.x) == 6 and np.all(np.diff(s.x) > 0) for s in speed.series)
    # the largest wheel is the last (1 + 0.1 j): its estimate and CI go with it
    first = speed.series[0]
    np.testing.assert_allclose(first.estimate, (first.x * 1 + 10.0) * 1.7)
    np.testing.assert_allclose(first.high, (first.x * 1 + 10.0) * 1.1 * 1.7)
    for f in made:
        lines = f.title.splitlines()
        assert all(len(line) <= sf.TITLE_WIDTH for line in lines)
        assert f.title.replace("\n", " ").startswith(f"ch7-impact-factors: σ_P vs {f.key}")
        assert "ensemble" not in f.title and "size" not in f.title  # constant: not named
        path = figures.plot_sigma_series(f.xlabel, f.series, tmp_path / f.name, f.title,
                                         f.ylabel)
        assert path.read_bytes().startswith(PNG)
    assert "one line per span, track_class" in speed.title.replace("\n", " ")


def test_few_series_get_a_line_per_wheel():
    cases = [_case(i, {"run.speed": v, "irregularity.track_class": c}, 2, v * c)
             for i, (v, c) in enumerate(itertools.product([20.0, 40.0], [3, 4]))]
    (speed, cls) = sf.sigma_figures("t", cases)
    assert len(speed.series) == 4  # 2 classes x 2 wheels <= MAX_WHEEL_LINES
    assert [s.label for s in speed.series] == ["class 3, wheel 0", "class 3, wheel 1",
                                               "class 4, wheel 0", "class 4, wheel 1"]
    assert [s.label for s in cls.series][:2] == ["speed = 20 m/s, wheel 0",
                                                 "speed = 20 m/s, wheel 1"]


def test_bookkeeping_keys_get_no_figure_unless_alone():
    cases = [_case(i, {"run.speed": v, "run.distance": d, "ensemble.size": n}, 1, v)
             for i, (v, d, n) in enumerate(itertools.product([20.0, 40.0], [500.0, 900.0],
                                                             [16, 32]))]
    made = sf.sigma_figures("t", cases)
    assert [f.key for f in made] == ["run.speed"]
    assert len(made[0].series) == 4  # one per (distance, size) combination
    assert made[0].series[0].label == "distance = 500 m, size = 16"
    alone = [_case(i, {"ensemble.size": n}, 1, 1.0) for i, n in enumerate([8, 16, 32])]
    assert [f.key for f in sf.sigma_figures("t", alone)] == ["ensemble.size"]
    # one-at-a-time sweeps ([[sweep]] tables): each key's figure holds the cases sweeping it
    oat = [_case(0, {"run.speed": 20.0}, 1, 1.0), _case(1, {"run.speed": 40.0}, 1, 2.0),
           _case(2, {"vehicle.m_b": 2000.0}, 1, 1.0), _case(3, {"vehicle.m_b": 3000.0}, 1, 1.5),
           _case(4, {"vehicle.preset": "x", "record.histories": 4}, 1, 1.0)]
    made = sf.sigma_figures("t", oat)
    assert [(f.key, len(f.series)) for f in made] == [("run.speed", 1), ("vehicle.m_b", 1)]
    assert made[0].series[0].label == "σ_P"
    assert not math.isnan(made[1].series[0].predicted[0])


def test_report_of_a_two_key_campaign_draws_the_study_figures(tmp_path, capsys):
    text = """
[campaign]
name = "two-keys"
seed = 5
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[contact]
model = "hertz-linear"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = 300.0
warmup = 100.0
[ensemble]
size = 4
[[sweep]]
"run.speed" = [30.0, 50.0]
"irregularity.track_class" = [3, 4]
"run.distance" = [300.0]
"""
    path = tmp_path / "c.toml"
    path.write_text(text)
    store = tmp_path / "s.zarr"
    assert main(["run", str(path), "--out", str(store), "--json"]) == 0
    capsys.readouterr()
    assert main(["report", str(store), "--out", str(tmp_path / "r")]) == 0
    names = sorted(p.name for p in (tmp_path / "r").glob("sweep_*.png"))
    assert names == ["sweep_irregularity_track_class.png", "sweep_run_speed.png"]
    md = (tmp_path / "r" / "report.md").read_text()
    assert "two-keys: σ_P vs run.speed; one line per track_class" in md


def test_series_are_named_by_physical_keys_unless_that_leaves_two_alike():
    """ch7_impact_factors' 9 series were labelled with run.distance, run.warmup and
    ensemble.size beside the span, I and class; bookkeeping keys now name a series only
    where the physical ones leave two the same."""
    from pathlib import Path

    import ensembles as tr
    from ensembles.sweep_figures import group_cases

    camp = Path(__file__).resolve().parents[2] / "ensembles" / "campaigns"
    sweeps = [dict(c.sweep) for c in tr.load_campaign(camp / "ch7_impact_factors.toml").cases]
    groups, labels = group_cases(sweeps, "run.speed")
    assert len(labels) == len(set(labels)) == len(groups) == 9
    assert not any(w in label for label in labels for w in ("distance", "warmup", "size"))
    assert "span = 10 m, I = 0.014, fra-fryba, class 1" in labels
    # two series alike in their physical keys keep a bookkeeping key to tell them apart
    sweeps = [{"run.speed": v, "run.distance": d} for v in (10.0, 20.0) for d in (50.0, 80.0)]
    _, labels = group_cases(sweeps, "run.speed")
    assert labels == ["distance = 50 m", "distance = 80 m"]
