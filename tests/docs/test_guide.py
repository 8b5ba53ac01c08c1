"""Every command of the user guide (docs/guide/*.md) runs, and the numbers it states hold.

Each page is run in a temporary directory holding a copy of ``ensembles/campaigns/``, block by
block in page order, through the command line in-process (``ensembles.cli.main``, as the
tests in tests/ensembles do). ``run`` of a shipped campaign runs a fast version (a reduced
copy under the same campaign name, ``REDUCTIONS``) with a small ``--size``; ``predict`` runs
the shipped file itself, and so does the test for every shipped campaign a page runs. Then
the page's ``CHECKS`` compare the fast results with the numbers the page prints.

The guide marks what a test runs with fenced blocks whose info string names it
(docs/guide/README.md, "How the guide is tested"):

* ```` ```bash guide ````: one command per line (``taichi-rail ...``); ``#`` comments and blank
  lines are skipped, a line ending in ``\\`` continues on the next;
* ```` ```text guide-output ````: lines that the output of the command just before must
  contain (compared with runs of white space collapsed);
* ```` ```toml guide-file=NAME ````: text appended to the file ``NAME`` in the working
  directory (a campaign shown section by section is the concatenation of its blocks);
* ```` ```python guide ````: a snippet run with the working directory as the current one.

Blocks without ``guide`` in the info string are illustrations and are not run. Reduced
campaigns are written with :func:`ensembles.toml_text.to_toml`.
"""

from __future__ import annotations

import re
import shlex
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)


@dataclass(frozen=True)
class Block:
    """One executable block of a page: ``kind`` is ``command``, ``output``, ``file`` or
    ``python``; ``text`` its content; ``name`` the file name (``file`` only); ``line`` the
    line of the page where the block starts (for messages)."""

    kind: str
    text: str
    line: int
    name: str = ""


def blocks(page: Path) -> list[Block]:
    """The executable blocks of ``page`` in page order; each command line is its own block."""
    source = page.read_text(encoding="utf-8")
    found: list[Block] = []
    for match in FENCE.finditer(source):
        words = match.group(1).split()
        body = match.group(2)
        line = source.count("\n", 0, match.start()) + 1
        if len(words) < 2:
            continue
        lang, tag = words[0], words[1]
        if lang == "bash" and tag == "guide":
            found += [Block("command", cmd, line) for cmd in commands(body)]
        elif lang == "text" and tag == "guide-output":
            found.append(Block("output", body, line))
        elif lang == "toml" and tag.startswith("guide-file="):
            found.append(Block("file", body, line, name=tag.removeprefix("guide-file=")))
        elif lang == "python" and tag == "guide":
            found.append(Block("python", body, line))
    return found


def commands(body: str) -> list[str]:
    """Command lines of a ``bash guide`` block (continuations joined, comments dropped)."""
    out, pending = [], ""
    for raw in body.splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if line.endswith("\\"):
            pending += line[:-1].rstrip() + " "
            continue
        out.append((pending + line).strip())
        pending = ""
    if pending:
        out.append(pending.strip())
    return out


def argv(command: str) -> list[str]:
    """The arguments after ``taichi-rail`` of a guide command."""
    words = shlex.split(command)
    if not words or words[0] != "taichi-rail":
        raise ValueError(f"a guide command must start with 'taichi-rail': {command!r}")
    return words[1:]


def normalised(text: str) -> list[str]:
    """Non-empty lines of ``text`` with runs of white space collapsed."""
    return [" ".join(ln.split()) for ln in text.splitlines() if ln.strip()]


# -- fast versions of the shipped campaigns -----------------------------------------------
# A guide command `taichi-rail run ensembles/campaigns/NAME.toml` runs, in the test, a reduced
# copy of NAME.toml (same [campaign] name, so the store and `report` commands of the page are
# unchanged) with `--size SIZE` added, or with the copy's own sizes (size None) where the cases
# are deterministic (one realisation) or a grid of defect positions that --size would change.
# `predict` always runs the shipped file itself. Each reduction keeps the cases whose numbers
# the page states.


def _ch3(raw: dict) -> dict:
    raw["sweep"] = [{"irregularity.track_class": [1]}, {"run.speed": [40.0, 60.0]}]
    raw["run"].update(distance=300.0, warmup=100.0)
    return raw


def _ch4(raw: dict) -> dict:
    raw["sweep"] = [{"contact.model": ["hertz-linear", "hertz"]},
                    {"run.speed": [20.0, 60.0, 100.0]}]
    raw["run"].update(distance=700.0, warmup=200.0)
    return raw


def _ch5(raw: dict) -> dict:
    raw["sweep"] = [{"vehicle.preload": [250.0e3, 0.0], "irregularity.psd": ["fra-fryba"],
                     "run.speed": [40.0]},
                    {"irregularity.psd": ["fra"], "run.speed": [40.0]}]
    raw["run"].update(distance=300.0, warmup=100.0)
    return raw


def _only(key: str, values: list) -> Callable[[dict], dict]:
    """Keep only ``values`` of the swept ``key`` in every sweep table that sweeps it."""

    def reduce(raw: dict) -> dict:
        sweeps = raw["sweep"] if isinstance(raw["sweep"], list) else [raw["sweep"]]
        for table in sweeps:
            if key in table:
                table[key] = values
        return raw
    return reduce


def _dipped_joint(raw: dict) -> dict:
    raw["sweep"] = [{"run.speed": [40.0]}]
    return raw


def _long_run(raw: dict) -> dict:
    raw["run"].update(distance=60.0, warmup=20.0)
    raw["defect"][0]["position"] = 50.3
    return raw


def _impact_factors(raw: dict) -> dict:
    smooth = [t for t in raw["sweep"] if "irregularity.psd" not in t]
    rough = [t for t in raw["sweep"] if "irregularity.psd" in t]
    for t in smooth:  # 10 m at 30 and 60 m/s, 35 m at 30 m/s, 70 m at 60 m/s
        t["run.speed"] = {10.0: [30.0, 60.0], 35.0: [30.0], 70.0: [60.0]}[t["track.span"][0]]
    rough = [t for t in rough if t["track.span"] == [10.0]]
    for t in rough:
        t["run.speed"] = [60.0]
        t["ensemble.size"] = [4]
    raw["sweep"] = smooth + rough
    return raw


def _case_study(raw: dict) -> dict:
    raw["sweep"] = [{"run.speed": [40.0]}]
    return raw


def _track_on_bridge(raw: dict) -> dict:
    raw["sweep"] = [{"run.speed": [40.0]}]
    raw["ensemble"].update(size=1, chunk=1)
    return raw


# campaign file -> (reduction, --size or None to keep the reduced file's sizes)
REDUCTIONS = {
    "ch3_parametric_loco.toml": (_ch3, 8),
    "ch3_parametric_coach.toml": (_ch3, 8),
    "ch4_wagon_coupling.toml": (_ch4, 16),
    "ch5_hertz_linearisation.toml": (_ch5, 8),
    "ch6_wheel_flat.toml": (_only("run.speed", [40.0]), None),
    "ch6_hung_sleeper.toml": (_only("run.speed", [40.0]), None),
    "ch6_dipped_joint.toml": (_dipped_joint, None),
    "ch6_ballast_stiffness.toml": (_only("track.k_ballast", [4.66e7, 1.864e8]), None),
    "ch6_long_run_window.toml": (_long_run, 2),
    "ch7_impact_factors.toml": (_impact_factors, None),
    "ch7_case_study.toml": (_case_study, None),
    "ch7_track_on_bridge.toml": (_track_on_bridge, None),
}


# -- running a page ---------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "guide"
CAMPAIGNS = ROOT / "ensembles" / "campaigns"
SHIPPED = Path("ensembles") / "campaigns"
PAGES = sorted(p.name for p in GUIDE.glob("*.md") if p.name != "README.md")


@dataclass
class Session:
    """What a page's commands left behind: stores by campaign file name, in page order."""

    work: Path
    stores: dict
    outputs: list
    predicted: set


def _fast_copy(campaign: Path, work: Path) -> tuple[Path, int | None]:
    """The reduced copy of a shipped campaign (written under ``work/fast``) and its size."""
    import tomllib

    from ensembles.toml_text import to_toml

    reduce, size = REDUCTIONS[campaign.name]
    raw = reduce(tomllib.loads((CAMPAIGNS / campaign.name).read_text(encoding="utf-8")))
    text = to_toml(raw)
    assert tomllib.loads(text) == raw, f"to_toml lost something of {campaign.name}"
    fast = work / "fast" / campaign.name
    fast.parent.mkdir(exist_ok=True)
    fast.write_text(text, encoding="utf-8")
    return fast, size


def _command(cmd: str, where: str, session: Session, capsys) -> str:
    """Run one guide command in-process (``ensembles.cli.main``, as tests/ensembles do) and
    return its standard output; ``run`` of a shipped campaign runs its fast version."""
    from ensembles.cli import main

    redirect = None
    if " > " in cmd:
        cmd, redirect = (part.strip() for part in cmd.split(" > ", 1))
    args = argv(cmd)
    campaign = None
    if args[0] == "predict" and Path(args[1]).parent == SHIPPED:
        session.predicted.add(Path(args[1]).name)
    if args[0] == "run":
        campaign = Path(args[1])
        if campaign.parent == SHIPPED:
            assert campaign.name in REDUCTIONS, (
                f"{where}: `{cmd}` runs a shipped campaign with no fast version: add one to "
                "REDUCTIONS in tests/docs/test_guide.py")
            fast, size = _fast_copy(campaign, session.work)
            args[1] = str(fast)
            if size is not None and "--size" not in args:
                args += ["--size", str(size)]
    capsys.readouterr()
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 0, f"{where}: `{cmd}` exited with {code}: {err.strip()[-2000:]}"
    if redirect:
        (session.work / redirect).write_text(out, encoding="utf-8")
    if campaign is not None:
        from ensembles.store import default_store_name
        store = Path(args[args.index("--out") + 1]) if "--out" in args else \
            Path(default_store_name(campaign_name(Path(args[1]))))
        session.stores[campaign.name] = session.work / store
    if args[0] == "report":
        _check_report(Path(out.strip()), where)
    return out


def campaign_name(path: Path) -> str:
    import tomllib

    return tomllib.loads(path.read_text(encoding="utf-8"))["campaign"]["name"]


def _check_report(report: Path, where: str) -> None:
    """``report.md`` exists and every figure it links was written."""
    assert report.is_file(), f"{where}: no report.md at {report}"
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text(encoding="utf-8"))
    missing = [name for name in links if not (report.parent / name).is_file()]
    assert not missing, f"{where}: report.md links figures that were not written: {missing}"


def run_page(page: str, work: Path, capsys) -> Session:
    """Run every block of ``page`` in ``work`` (the current directory), in page order."""
    import shutil

    shutil.copytree(CAMPAIGNS, work / SHIPPED)
    session = Session(work, {}, [], set())
    out = None
    for block in blocks(GUIDE / page):
        where = f"docs/guide/{page}:{block.line}"
        if block.kind == "file":
            with (work / block.name).open("a", encoding="utf-8") as f:
                f.write(block.text)
        elif block.kind == "command":
            out = _command(block.text, where, session, capsys)
            session.outputs.append(out)
        elif block.kind == "output":
            assert out is not None, f"{where}: an output block with no command before it"
            have = normalised(out)
            for line in normalised(block.text):
                assert any(line in h for h in have), (
                    f"{where}: the output of the command before has no line containing "
                    f"{line!r}; it printed:\n{out[-3000:]}")
        elif block.kind == "python":
            code = compile(block.text, where, "exec")
            exec(code, {"__name__": "__guide__"})  # the page's own snippet, as it stands
    return session


# -- the numbers the pages state --------------------------------------------------------


def case_results(store: Path) -> list[dict]:
    """The ``run --json`` cases of a store (the numbers ``report`` prints)."""
    from ensembles.runner import case_json, result_from_store
    from ensembles.store import campaign_of

    return [case_json(result_from_store(store, pos))
            for pos in range(len(campaign_of(store).cases))]


def stated(page_text: str, value: float, text: str, what: str) -> None:
    """``text`` (a number as the page prints it) is on the page and ``value`` rounds to it."""
    assert text in page_text, f"{what}: the page no longer states {text}"
    digits = len(text.split(".")[1]) if "." in text else 0
    assert abs(value - float(text)) <= 0.5 * 10.0 ** -digits * (1 + 1e-9), (
        f"{what}: the page states {text}, the fast run gives {value!r}")


def z_within(cases: list[dict], limit: float = 3.0, only: tuple[int, ...] | None = None) -> int:
    """Every predicted sigma_P of ``cases`` (or of the case indices ``only``) within
    ``|z| < limit`` of the Monte Carlo; returns how many were compared. z is the report's
    (sigma_MC - sigma_pred) / standard error, the standard error from the 95 % CI."""
    compared = 0
    for case in cases:
        if only is not None and case["index"] not in only:
            continue
        for w in case["wheels"]:
            pred = w.get("predicted", {}).get("std")
            if pred is None:
                continue
            lo, hi = w["std"]["ci95"]
            z = (w["std"]["estimate"] - pred) / ((hi - lo) / (2 * 1.96))
            assert abs(z) < limit, (f"case {case['index']} {case['sweep']} wheel {w['wheel']}:"
                                    f" sigma_P {w['std']['estimate']:.1f} [{lo:.1f}, {hi:.1f}]"
                                    f" against the prediction {pred:.2f}: z = {z:.2f}")
            compared += 1
    return compared


def predicted_sigmas(output: str) -> dict[tuple[int, int], float]:
    """sigma_P [N] by (case, wheel) from the text table of ``predict`` (the sweep column may
    hold spaces, so the row is read from the right: wheel, static, sigma_P, N0, Np, beta,
    P(exceed))."""
    table = {}
    for line in output.splitlines():
        words = line.split()
        if len(words) >= 8 and words[0].isdigit() and words[-7].isdigit():
            table[int(words[0]), int(words[-7])] = float(words[-5])
    return table


def _check_ch3(s: Session, text: str) -> None:
    assert z_within(case_results(s.stores["ch3_parametric_loco.toml"])) == 3
    loco, coach = (predicted_sigmas(out) for out in s.outputs[:2])
    stated(text, (loco[0, 0] / loco[5, 0]) ** 2, "15.85", "variance ratio class 1 / class 6")
    stated(text, loco[11, 0] / loco[10, 0], "6.09", "sigma_P 60 / 50 m/s")
    stated(text, 100 * (loco[21, 0] / loco[17, 0] - 1), "11.5", "loco m_w range")
    stated(text, 100 * (coach[21, 0] / coach[17, 0] - 1), "23.4", "coach m_w range")
    for table, best, keys in ((loco, 23, range(22, 27)), (coach, 23, range(22, 27)),
                              (loco, 33, range(32, 37)), (coach, 32, range(32, 37))):
        assert max(keys, key=lambda k: table[k, 0]) == best  # the stated optima


def _check_ch4(s: Session, text: str) -> None:
    from ensembles.prediction import predict_case
    from ensembles.spec import load_campaign

    assert z_within(case_results(s.stores["ch4_wagon_coupling.toml"])) == 10
    sigma = predicted_sigmas(s.outputs[0])
    for case, ratio in ((2, "1.001"), (4, "1.256"), (0, "1.337"), (6, "1.307"), (10, "1.210")):
        stated(text, sigma[case, 1] / sigma[case, 0], ratio, f"rear / front, case {case}")
    table42 = predict_case(load_campaign(CAMPAIGNS / "ch4_wagon_coupling.toml").cases[0])
    for wheel, m0, m2, m4 in ((0, "429.52", "45.386", "6.946"), (1, "767.82", "85.156",
                                                                  "11.976")):
        w = table42.wheels[wheel]
        for value, text_ in ((w.m0, m0), (w.m2, m2), (w.m4, m4)):
            stated(text, value / 1e3, text_, f"Table 4.2 moment, wheel {wheel}")
    front, rear = (w.to_json()["p_first_peak_exceeds_rice"] for w in table42.wheels)
    stated(text, front * 1e4, "1.4", "Rice peak count, front")
    stated(text, rear, "0.0126", "Rice peak count, rear")


def _check_ch5(s: Session, text: str) -> None:
    cases = case_results(s.stores["ch5_hertz_linearisation.toml"])
    assert z_within(cases, only=(0, 1)) == 4
    fra = cases[2]
    assert fra["sweep"]["irregularity.psd"] == "fra"
    for w in fra["wheels"]:  # the linearisation fails: contact is lost, sigma_P falls below
        assert w["loss_of_contact_fraction"] > 0
        assert w["std"]["ci95"][1] < w["predicted"]["std"]


def _kn(x: float) -> float:
    return x / 1e3


def _check_ch6(s: Session, text: str) -> None:
    import xarray as xr

    flat = xr.open_zarr(s.stores["ch6_wheel_flat.toml"])
    lead = flat["max"].values[0, :, 0] / flat["static"].values[0, 0]
    stated(text, lead[0], "2.53", "wheel flat over a sleeper, peak / P_s")
    stated(text, lead.max(), "2.71", "wheel flat, largest over the bay / P_s")
    hung = case_results(s.stores["ch6_hung_sleeper.toml"])
    for case, force, rail in ((hung[0], "200.4", "3.535"), (hung[1], "267.6", "7.178")):
        out = case["outputs"]
        stated(text, _kn(out["contact_force_peak"]["max"]), force, f"hung {case['sweep']}")
        stated(text, out["rail_displacement_max"]["max"] * 1e3, rail, f"hung {case['sweep']}")
    joint = case_results(s.stores["ch6_dipped_joint.toml"])[0]
    stated(text, _kn(joint["wheels"][0]["max"]["max"]), "276.3", "dipped joint, lead")
    stated(text, _kn(joint["wheels"][1]["max"]["max"]), "309.3", "dipped joint, rear")
    steady, stiff = case_results(s.stores["ch6_ballast_stiffness.toml"])
    for case, lead_max, rear_max in ((steady, "152.6", "153.0"), (stiff, "228.0", "225.0")):
        stated(text, _kn(case["wheels"][0]["max"]["max"]), lead_max, f"{case['sweep']} lead")
        stated(text, _kn(case["wheels"][1]["max"]["max"]), rear_max, f"{case['sweep']} rear")
    stated(text, _kn(steady["outputs"]["pad_force_max"]["max"]), "63.8", "steady pad peak")
    stated(text, _kn(steady["outputs"]["ballast_force_max"]["max"]), "68.1", "steady ballast")
    assert case_results(s.stores["ch6_long_run_window.toml"])[0]["unstable"] == 0


def _check_ch7(s: Session, text: str) -> None:
    smooth = {(c["sweep"]["track.span"], c["sweep"]["run.speed"]): c
              for c in case_results(s.stores["ch7_impact_factors.toml"])
              if "irregularity.psd" not in c["sweep"]}
    for key, value in (((10.0, 60.0), "1.3642"), ((10.0, 30.0), "1.0926"),
                       ((35.0, 30.0), "1.0656"), ((70.0, 60.0), "1.0723")):
        stated(text, smooth[key]["outputs"]["impact_factor"]["mean"], value, f"IF {key}")
    train = case_results(s.stores["ch7_case_study.toml"])[0]["outputs"]
    stated(text, train["impact_factor"]["mean"], "1.0744", "train IF")
    stated(text, train["impact_factor_moment"]["mean"], "1.0696", "train IF moment")
    track = case_results(s.stores["ch7_track_on_bridge.toml"])[0]["outputs"]
    stated(text, track["impact_factor"]["mean"], "1.0742", "IF with the track on the bridge")


CHECKS = {
    "ch3_parametric.md": _check_ch3,
    "ch4_two_axle_wagon.md": _check_ch4,
    "ch5_hertz_linearisation.md": _check_ch5,
    "ch6_discrete_defects.md": _check_ch6,
    "ch7_bridges.md": _check_ch7,
}


# -- the tests --------------------------------------------------------------------------


def test_every_page_is_listed_and_every_campaign_page_has_a_check():
    index = (GUIDE / "README.md").read_text(encoding="utf-8")
    for page in PAGES:
        assert f"({page})" in index, f"docs/guide/README.md does not link {page}"
        assert any(b.kind == "command" for b in blocks(GUIDE / page)), f"{page}: no command"
    assert set(CHECKS) == {p for p in PAGES if p.startswith("ch")}
    assert "docs/guide/README.md" in (ROOT / "README.md").read_text(encoding="utf-8")


def test_reductions_name_shipped_campaigns_and_keep_them_valid(tmp_path):
    """Every fast version parses as a campaign with fewer cases than the file it reduces."""
    from ensembles.spec import load_campaign

    for name in REDUCTIONS:
        fast, _ = _fast_copy(SHIPPED / name, tmp_path)
        shipped = load_campaign(CAMPAIGNS / name)
        reduced = load_campaign(fast)
        assert reduced.name == shipped.name
        assert len(reduced.cases) <= len(shipped.cases)


@pytest.mark.parametrize("page", PAGES)
def test_guide_page(page, tmp_path, monkeypatch, capsys):
    """Run the page's blocks in order; `predict` every shipped campaign the page runs (the
    exact file); then check the numbers the page states."""
    from ensembles.cli import main

    monkeypatch.chdir(tmp_path)
    session = run_page(page, tmp_path, capsys)
    for name in session.stores:
        if (CAMPAIGNS / name).exists() and name not in session.predicted:
            capsys.readouterr()
            assert main(["predict", str(CAMPAIGNS / name)]) == 0, f"predict {name}"
    text = (GUIDE / page).read_text(encoding="utf-8")
    if page in CHECKS:
        CHECKS[page](session, text)


def test_blocks_are_read_in_order_and_a_wrong_output_line_fails(tmp_path, monkeypatch, capsys):
    """The reader keeps page order, joins continued lines and skips illustrations; an output
    line the command did not print fails the page."""
    page = tmp_path / "page.md"
    page.write_text("```toml guide-file=a.toml\nx = 1\n```\n"
                    "```bash\ntaichi-rail not-run\n```\n"
                    "```bash guide\n# comment\ntaichi-rail presets \\\n  --json\n```\n"
                    "```text guide-output\nflat-wagon\n```\n", encoding="utf-8")
    found = blocks(page)
    assert [(b.kind, b.text.strip()) for b in found] == [
        ("file", "x = 1"), ("command", "taichi-rail presets --json"),
        ("output", "flat-wagon")]
    assert found[0].name == "a.toml"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "GUIDE", tmp_path)
    (tmp_path / "ok").mkdir()
    run_page("page.md", tmp_path / "ok", capsys)
    assert (tmp_path / "ok" / "a.toml").read_text(encoding="utf-8") == "x = 1\n"
    page.write_text(page.read_text(encoding="utf-8").replace("flat-wagon", "tgv-wagon"),
                    encoding="utf-8")
    (tmp_path / "bad").mkdir()
    with pytest.raises(AssertionError, match="tgv-wagon"):
        run_page("page.md", tmp_path / "bad", capsys)
