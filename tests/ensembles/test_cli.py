"""Campaign validation and the presets / predict / validate commands (docs/campaign.md)."""

import json
from pathlib import Path

import pytest

from ensembles.cli import main
from ensembles.spec import CampaignError, load_campaign

CAMPAIGNS = Path(__file__).resolve().parents[2] / "ensembles" / "campaigns"

GOOD = """
[campaign]
name = "t"
seed = 1
[vehicle]
preset = "flat-wagon"
[track]
model = "discrete-masses"
[irregularity]
psd = "fra-fryba"
track_class = 4
[run]
speed = 40.0
distance = 1500.0
warmup = 800.0
"""


def _write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(("edit", "key"), [
    (("[track]", "[track]\nbogus = 1"), "track.bogus"),
    (('seed = 1', 'seed = 1\ncolour = "red"'), "campaign.colour"),
    (("speed = 40.0", 'speed = "fast"'), "run.speed"),
    (("speed = 40.0", "speed = -40.0"), "run.speed"),
    (('preset = "flat-wagon"', 'preset = "tgv"'), "vehicle.preset"),
    (('preset = "flat-wagon"', 'preset = "flat-wagon"\nm_c = -1.0'), "vehicle.m_c"),
    (("track_class = 4", "track_class = 4\nband = [0.001, 0.5]"), "irregularity.band"),
    (("track_class = 4", "track_class = 9"), "irregularity.track_class"),
    (('model = "discrete-masses"', 'model = "slab-track"'), "track.model"),
    (('model = "discrete-masses"', 'model = "fe-discrete"\nlift_off = 1'), "track.lift_off"),
    (("[run]", "[sweep]\n\"run.speed\" = [10.0, -5.0]\n[run]"), "run.speed"),
    (("[run]", "[[defect]]\nkind = \"wheel-flat\"\nphase = \"late\"\n[run]"), "defect.phase"),
    (("[run]", "[[defect]]\nkind = \"crack\"\n[run]"), "defect.kind"),
    (("warmup = 800.0", "warmup = 1600.0"), "run.warmup"),
])
def test_bad_campaign_exit_2_one_line_naming_key(tmp_path, capsys, edit, key):
    text = GOOD.replace(*edit, 1)
    assert text != GOOD
    code = main(["predict", _write(tmp_path, text)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert key in err
    with pytest.raises(CampaignError) as exc:
        load_campaign(text)
    assert exc.value.key == key
    assert isinstance(exc.value, ValueError)


def test_toml_syntax_error_exit_2(tmp_path, capsys):
    assert main(["predict", _write(tmp_path, "[campaign\nname=")]) == 2
    assert "TOML" in capsys.readouterr().err


def test_sweep_cartesian_and_list(tmp_path):
    text = GOOD + '[sweep]\n"run.speed" = [20.0, 40.0]\n"irregularity.track_class" = [1, 4, 6]\n'
    camp = load_campaign(text)
    assert len(camp.cases) == 6
    assert camp.cases[5].sweep == {"run.speed": 40.0, "irregularity.track_class": 6}
    text = GOOD + '[[sweep]]\n"run.speed" = [20.0, 40.0]\n[[sweep]]\n"vehicle.k_b" = [1e6]\n'
    camp = load_campaign(text)
    assert [c.sweep for c in camp.cases] == [{"run.speed": 20.0}, {"run.speed": 40.0},
                                             {"vehicle.k_b": 1e6}]
    assert camp.cases[2].system.speed == 40.0


def test_train_with_count_and_gap():
    text = GOOD.replace('[vehicle]\npreset = "flat-wagon"',
                        '[[train]]\npreset = "class-181"\n[[train]]\npreset = "mark3-coach"\n'
                        'count = 4\ngap = 1.0')
    camp = load_campaign(text)
    assert len(camp.cases[0].system.train.vehicles) == 5
    assert camp.cases[0].system.train.gaps == (0.0, 1.0, 1.0, 1.0, 1.0)


def test_predict_json_reproduces_table_4_2(capsys):
    code = main(["predict", str(CAMPAIGNS / "ch4_wagon_coupling.toml"), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    case = out["cases"][0]
    assert out["campaign"] == "ch4-wagon-coupling"
    assert case["index"] == 0 and case["sweep"] == {"contact.model": "hertz-linear"}
    front, rear = (w["predicted"] for w in case["wheels"])
    assert case["wheels"][0]["static"] == pytest.approx(218.86e3, rel=1e-5)
    assert front["std"] == pytest.approx(655.3, rel=0.005)
    assert rear["std"] == pytest.approx(876.2, rel=0.005)
    assert front["m0"] == pytest.approx(429.442e3, rel=0.005)
    assert front["m2"] == pytest.approx(45.355e3, rel=0.005)
    assert front["m4"] == pytest.approx(6.934e3, rel=0.005)
    assert front["zero_crossings_per_m"] == pytest.approx(0.325, abs=5e-4)
    assert front["peaks_per_m"] == pytest.approx(0.391, abs=5e-4)
    assert front["bandwidth"] == pytest.approx(0.556, abs=5e-4)
    assert front["p_first_peak_exceeds"] == pytest.approx(0.000912, rel=0.02)
    assert rear["p_first_peak_exceeds"] == pytest.approx(0.089436, rel=0.02)


@pytest.mark.parametrize("name", sorted(p.name for p in CAMPAIGNS.glob("*.toml")))
def test_every_shipped_campaign_parses_and_predicts(name, tmp_path, capsys):
    assert main(["predict", str(CAMPAIGNS / name), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cases"]


def test_predict_figures(tmp_path, capsys):
    text = GOOD + '[sweep]\n"run.speed" = [20.0, 40.0, 60.0]\n'
    code = main(["predict", _write(tmp_path, text), "--out", str(tmp_path / "figs"), "--json"])
    assert code == 0
    figs = json.loads(capsys.readouterr().out)["figures"]
    names = sorted(Path(f).name for f in figs)
    assert "sweep_run_speed.png" in names and "case000_psd.png" in names
    assert all(Path(f).stat().st_size > 5000 for f in figs)


def test_presets_json_lists_variances(capsys):
    assert main(["presets", "--json"]) == 0
    cat = json.loads(capsys.readouterr().out)
    assert cat["psds"]["fra-fryba"]["classes"]["4"]["variance"] == pytest.approx(7.335e-6,
                                                                                 rel=1e-3)
    assert set(cat["vehicles"]["flat-wagon"]["parameters"]) == {"m_c", "I_c", "m_w", "k_b",
                                                                 "c_b", "a", "b"}
    assert set(cat["vehicles"]["loco-2dof"]["parameters"]) == {"m_b", "m_w", "k_b", "c_b",
                                                                "static_load"}
    assert set(cat["tracks"]["discrete-masses"]["parameters"]) == {"m_g", "k_g", "c_g"}
    assert main(["presets"]) == 0
    assert "fra-fryba" in capsys.readouterr().out


def test_validate_all_rows_pass(capsys):
    assert main(["validate", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["passed"] and len(out["checks"]) >= 15
    assert all(r["pass"] is not False for r in out["checks"])


def test_bench_cli_times_taichi_next_to_numpy(capsys):
    # A tiny bench: both engines pass their check against the numpy reference and report a
    # positive rate and a ratio (the numbers themselves are not asserted: no timing tests).
    assert main(["bench", "--realisations", "32", "--steps", "50", "--peers", "numpy",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["engines"]["taichi"]["status"] == "ok"
    assert out["engines"]["numpy"]["status"] == "ok"
    assert out["engines"]["numpy"]["realisation_steps_per_s"] > 0
    assert out["engines"]["numpy"]["ratio_ours_over_peer"] > 0


def test_bench_cli_bad_arguments(capsys):
    assert main(["bench", "--realisations", "0"]) == 2
    assert "--realisations" in capsys.readouterr().err
