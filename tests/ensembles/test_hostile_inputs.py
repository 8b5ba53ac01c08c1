"""Hostile inputs (issue 18): each gives exit code 2 and one line naming the file, key or
store, never a traceback. (Store damage behind done flags: test_store_integrity.py.)"""

from __future__ import annotations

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
