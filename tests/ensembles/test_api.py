"""The Python API (ensembles.api, docs/api.md): campaigns from a path, text or dict, and
results equal to the command line's JSON bit for bit; the README's notebook example runs."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import tomllib

import ensembles as tr
from ensembles.cli import main
from ensembles.spec import CampaignError
from ensembles.toml_text import to_toml

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "ensembles" / "campaigns" / "quickstart.toml"


def _small_campaign() -> dict:
    spec = tomllib.loads(QUICKSTART.read_text())
    spec["campaign"]["name"] = "api-check"
    spec["run"].update(distance=500.0, warmup=200.0)
    spec["ensemble"] = {"size": 6, "chunk": 4}
    spec["sweep"] = {"run.speed": [30.0, 50.0]}
    return spec


def test_path_text_and_dict_give_the_same_campaign():
    text = QUICKSTART.read_text()
    from_path = tr.load_campaign(QUICKSTART)
    from_str_path = tr.load_campaign(str(QUICKSTART))
    from_text = tr.load_campaign(text)
    from_dict = tr.load_campaign(tomllib.loads(text))
    assert from_path.text == from_str_path.text == from_text.text == text
    for other in (from_str_path, from_text, from_dict):
        assert other.name == from_path.name and other.seed == from_path.seed
        assert [c.raw for c in other.cases] == [c.raw for c in from_path.cases]
    assert tr.load_campaign(from_path) is from_path


def test_dict_to_toml_round_trips_every_toml_type():
    spec = {"campaign": {"name": "x \"quoted\" é", "seed": 3},
            "run": {"speed": 0.1 + 0.2, "dt": 1e-300, "big": 1.5e300, "flag": True,
                    "neg": -math.inf, "n": 7},
            "analysis": {"exceedance": {"above_static": 3000.0, "distance": 100.0}},
            "defect": [{"kind": "wheel-flat", "phase": "uniform"},
                       {"kind": "hung-sleeper", "sleepers": [3, 4]}],
            "sweep": {"run.speed": [10.0, 20.0], "vehicle.preset": ["a", "b"]}}
    back = tomllib.loads(to_toml(spec))
    assert back == spec  # floats written by repr read back as the same doubles
    assert np.float64(2.5).item() == tomllib.loads(to_toml({"a": {"x": np.float64(2.5)}}))["a"]["x"]
    # notebook values: a numpy array of speeds, a pathlib.Path of a level file
    back = tomllib.loads(to_toml({"sweep": {"run.speed": np.linspace(10.0, 60.0, 3)},
                                  "irregularity": {"file": Path("a") / "level.csv"}}))
    assert back["sweep"]["run.speed"] == [10.0, 35.0, 60.0]
    assert back["irregularity"]["file"] == str(Path("a") / "level.csv")


@pytest.mark.parametrize(("spec", "key"), [
    ({"campaign": {"name": "x"}, "run": {"speed": {1, 2}}}, "run.speed"),
    ({"campaign": "x"}, "campaign"),
    ({"campaign": {"name": "x"}, "run": {3: 1.0}}, "run"),
])
def test_bad_dict_names_the_key(spec, key):
    with pytest.raises(CampaignError) as err:
        tr.load_campaign(spec)
    assert isinstance(err.value, ValueError)
    assert key in str(err.value)


def test_bad_values_in_a_dict_are_refused_like_a_file():
    spec = _small_campaign()
    spec["run"]["speed"] = -1.0
    spec.pop("sweep")
    with pytest.raises(CampaignError, match="run.speed"):
        tr.load_campaign(spec)
    with pytest.raises(ValueError, match="size"):
        tr.run(_small_campaign(), size=0)


def _numbers(entry, prefix=""):
    """Every number of a JSON entry by the dataset name it should have."""
    for key, value in entry.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _numbers(value, f"{name}_")
        elif isinstance(value, list) and key == "ci95":
            yield from zip((f"{name}_low", f"{name}_high"), value, strict=True)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield name, value


def _assert_dataset_is_json(ds, result):
    assert len(result["cases"]) == ds.sizes["case"]
    for i, case in enumerate(result["cases"]):
        for w in case["wheels"]:
            for name, value in _numbers({k: v for k, v in w.items() if k != "wheel"}):
                got = float(ds[name].values[i, w["wheel"]])
                assert got == value or (math.isnan(got) and value is None), name
        for key, value in case["sweep"].items():
            assert float(ds[key].values[i]) == value
        for name, value in _numbers({k: v for k, v in case.items()
                                     if k in ("realisations", "unstable", "dt", "outputs")}):
            name = name.replace("outputs_", "output_", 1)
            assert float(ds[name].values[i]) == value, name


def test_run_and_predict_equal_the_cli_bit_for_bit(tmp_path, capsys):
    spec = _small_campaign()
    path = tmp_path / "c.toml"
    path.write_text(to_toml(spec))
    assert main(["run", str(path), "--out", str(tmp_path / "cli.zarr"), "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    ds = tr.run(spec, out=tmp_path / "api.zarr")
    _assert_dataset_is_json(ds, cli)
    assert ds.attrs["store"] == str(tmp_path / "api.zarr")
    assert ds["std_estimate"].attrs["units"] == "N"
    est, lo, hi = (ds[k].values for k in ("std_estimate", "std_ci95_low", "std_ci95_high"))
    z = (est - ds["predicted_std"].values) / ((hi - lo) / (2 * 1.96))
    np.testing.assert_array_equal(ds["std_z"].values, z)
    raw = tr.open_store(ds.attrs["store"])
    assert raw.sizes["realisation"] == 6

    assert main(["predict", str(path), "--json"]) == 0
    _assert_dataset_is_json(tr.predict(spec), json.loads(capsys.readouterr().out))

    report = tr.report(ds.attrs["store"], tmp_path / "rep")
    assert report.name == "report.md" and report.is_file()
    with pytest.raises(ValueError, match="STORE"):
        tr.report(tmp_path / "nothing.zarr")


def test_run_without_out_writes_a_fresh_store_each_time():
    spec = _small_campaign()
    spec["sweep"] = {"run.speed": [40.0]}
    a = tr.run(spec, size=2)
    b = tr.run(spec, size=2)
    assert a.attrs["store"] != b.attrs["store"]
    np.testing.assert_array_equal(a["std_estimate"].values, b["std_estimate"].values)


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs_and_is_notebook_sized(tmp_path, monkeypatch):
    code = _readme_example()
    assert len(code.strip().splitlines()) <= 15
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 (the README's own code)
    res = scope["res"]
    assert list(res["run.speed"].values) == [20.0, 40.0, 60.0]
    assert (tmp_path / "sigma_P.png").stat().st_size > 10_000
    z = res["std_z"].values
    assert np.all(np.abs(z) < 4.5), z  # 64 realisations: the prediction within the noise


def test_run_arguments_are_checked_like_the_command_lines(monkeypatch):
    """threads = 10000 was accepted, a numpy integer size refused and progress = "yes"
    silently ignored: each is now a ValueError naming the argument, and numpy integers
    are integers."""
    import numpy as np

    from ensembles import runner

    seen = {}
    monkeypatch.setattr(runner, "run_campaign", lambda campaign, **kw: seen.update(kw) or {})
    tr.run_result(_small_campaign(), size=np.int64(3), threads=np.int32(1))
    assert seen["size"] == 3 and type(seen["size"]) is int and seen["threads"] == 1
    for kw, key in [({"threads": 10000}, "threads"), ({"threads": 0}, "threads"),
                    ({"size": 10**8}, "size"), ({"size": 2.0}, "size"),
                    ({"progress": "yes"}, "progress")]:
        with pytest.raises(ValueError, match=f"^{key} = "):
            tr.run_result(_small_campaign(), **kw)


def test_predict_shows_its_progress_over_the_cases_when_asked(capsys):
    """1000 cases took 57 s to predict without a sign of life: a bar of the cases."""
    res = tr.predict_result(_small_campaign(), progress=True)
    assert "predict" in capsys.readouterr().err
    assert res == tr.predict_result(_small_campaign())  # the numbers do not depend on it
