"""The campaign key ``run.precision`` (docs/campaign.md): its validation, the refusal of
f32 where it is not offered (taichi_rail.precision), the ``--precision`` / ``precision=``
override and the backend's one precision per process. No kernel runs here
(tests/ensembles/test_precision_runs.py runs them)."""

from __future__ import annotations

import copy

import pytest

from ensembles.case_plan import plan_case
from ensembles.cli import main
from ensembles.spec import CampaignError, load_campaign
from ensembles.toml_text import to_toml, with_precision
from taichi_rail import backend
from taichi_rail.errors import ModelError
from taichi_rail.precision import F32_MAX_STEPS, F32_PAIRS, f32_refusal, f32_steps_refusal

BASE = {"campaign": {"name": "f32"}, "vehicle": {"preset": "flat-wagon"},
        "track": {"model": "discrete-masses"}, "contact": {"model": "hertz-linear"},
        "irregularity": {"psd": "fra-fryba", "track_class": 4},
        "run": {"speed": 40.0, "distance": 120.0, "warmup": 40.0}}


def _campaign(**run) -> dict:
    d = copy.deepcopy(BASE)
    d["run"].update(run)
    return d


def _load(d: dict):
    return load_campaign(to_toml(d))


def test_default_is_f64_and_f32_is_kept():
    assert _load(_campaign()).precision == "f64"
    campaign = _load(_campaign(precision="f32"))
    assert campaign.precision == "f32"
    assert all(c.run.precision == "f32" for c in campaign.cases)


@pytest.mark.parametrize("value", ["f16", "F32", "double"])
def test_bad_value_names_key_value_and_allowed(value):
    with pytest.raises(CampaignError) as err:
        _load(_campaign(precision=value))
    assert err.value.key == "run.precision"
    assert str(err.value) == (f"run.precision = {value!r} is not allowed: expected one of "
                              "['f64', 'f32']")


def test_bad_type_is_refused():
    with pytest.raises(CampaignError) as err:
        _load(_campaign(precision=32))
    assert err.value.key == "run.precision"


@pytest.mark.parametrize("edit, reason", [
    ({"vehicle": {"preset": "coach-2dof"}, "run": {"integrator": "newmark"}},
     "Newton tolerance is below f32 resolution"),
    ({"vehicle": {"preset": "loco-2dof"}, "track": {"model": "rigid"},
      "run": {"integrator": "zhai"}}, "1.2e-3"),
    ({"run": {"integrator": "zhai"}}, "Zhai"),
    ({"vehicle": {"preset": "bogie-ch5"}, "contact": {"model": "hertz", "c_H": 93.0e9},
      "track": {"model": "beam-fd", "length": 20.0, "nodes": 201},
      "run": {"integrator": "rk4"}}, "beam-fd"),
])
def test_f32_outside_the_measured_set_is_refused_with_the_reason(edit, reason):
    d = _campaign(precision="f32")
    for section, table in edit.items():
        d[section].update(table)
    with pytest.raises(CampaignError) as err:
        _load(d)
    assert err.value.key == "run.precision"
    assert reason in str(err.value), str(err.value)
    d["run"]["precision"] = "f64"  # the same campaign in f64 is fine
    assert _load(d).precision == "f64"


def test_auto_integrator_of_beam_fd_is_refused_in_f32():
    # 'auto' resolves to the track's Newmark before the check
    d = _campaign(precision="f32")
    d["vehicle"] = {"preset": "bogie-ch5"}
    d["contact"] = {"model": "hertz", "c_H": 93.0e9}
    d["track"] = {"model": "beam-fd", "length": 20.0, "nodes": 201}
    with pytest.raises(CampaignError, match="Newmark"):
        _load(d)


def test_the_policy_refuses_every_unlisted_pair_and_long_runs():
    assert f32_refusal("discrete-masses", "rk4") is None
    assert f32_steps_refusal(F32_MAX_STEPS) is None
    assert f32_steps_refusal(F32_MAX_STEPS + 1) is not None
    for track in ("rigid", "discrete-masses", "beam-fd", "fe-discrete", "bridge"):
        for integ in ("rk4", "zhai", "newmark"):
            assert (f32_refusal(track, integ) is None) == ((track, integ) in F32_PAIRS)


def test_a_run_longer_than_measured_is_refused_when_planned():
    # the quickstart's 1400 m (1.06e5 steps) is offered; 5000 m (3.8e5 steps) is not
    assert plan_case(_load(_campaign(precision="f32", distance=1400.0,
                                     warmup=400.0)).cases[0]).steps <= F32_MAX_STEPS
    long = _load(_campaign(precision="f32", distance=5000.0, warmup=400.0)).cases[0]
    with pytest.raises(ModelError) as err:
        plan_case(long)
    assert err.value.key == "run.precision" and "time steps >" in str(err.value)
    f64 = _load(_campaign(distance=5000.0, warmup=400.0)).cases[0]
    assert plan_case(f64).steps > F32_MAX_STEPS  # the same case in f64 plans


def test_a_sweep_mixing_precisions_is_refused():
    d = _campaign()
    d["sweep"] = {"run.precision": ["f64", "f32"]}
    with pytest.raises(CampaignError, match="one precision for every case"):
        _load(d)


def test_override_sets_the_key_in_the_stored_text():
    campaign = _load(_campaign())
    assert with_precision(campaign, None) is campaign
    assert with_precision(campaign, "f64") is campaign
    f32 = with_precision(campaign, "f32")
    assert f32.precision == "f32"
    assert load_campaign(f32.text).precision == "f32"  # what a resume and a worker parse
    with pytest.raises(CampaignError, match="precision = 'f16'"):
        with_precision(campaign, "f16")
    newmark = _load(_campaign(integrator="newmark"))
    with pytest.raises(CampaignError, match="Newton tolerance"):
        with_precision(newmark, "f32")


def _write(tmp_path, d: dict) -> str:
    path = tmp_path / "c.toml"
    path.write_text(to_toml(d))
    return str(path)


def test_cli_bad_value_exits_2_with_one_line(tmp_path, capsys):
    code = main(["run", _write(tmp_path, _campaign(precision="half")), "--out",
                 str(tmp_path / "s.zarr")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and "run.precision = 'half'" in err, err
    assert not (tmp_path / "s.zarr").exists()


def test_cli_precision_f32_refused_for_newmark_exits_2(tmp_path, capsys):
    d = _campaign(integrator="newmark")
    code = main(["run", _write(tmp_path, d), "--precision", "f32", "--out",
                 str(tmp_path / "s.zarr")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "Newton tolerance is below f32 resolution" in err, err
    assert not (tmp_path / "s.zarr").exists()


def test_cli_f32_beyond_the_measured_steps_exits_2_before_the_store(tmp_path, capsys):
    code = main(["run", _write(tmp_path, _campaign(distance=5000.0, warmup=400.0)),
                 "--precision", "f32", "--out", str(tmp_path / "s.zarr")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "time steps >" in err, err
    assert not (tmp_path / "s.zarr").exists()


def test_cli_precision_choices(tmp_path, capsys):
    assert main(["run", _write(tmp_path, _campaign()), "--precision", "f16"]) == 2
    assert "--precision: invalid choice: 'f16'" in capsys.readouterr().err


def test_backend_refuses_the_other_precision_in_one_process():
    settings = backend.ensure()
    other = "f32" if settings.precision == "f64" else "f64"
    with pytest.raises(backend.BackendError, match="precision"):
        backend.init(settings.arch, settings.threads, other)
    with pytest.raises(ValueError, match="precision = 'f16'"):
        backend.init(settings.arch, settings.threads, "f16")
    assert backend.init(settings.arch, settings.threads, settings.precision) is settings
