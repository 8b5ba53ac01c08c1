"""Marks ``slow`` the tests listed in ``tests/slow_tests.txt`` (the slowest, measured: see
``scripts/slow_tests.py``), besides those marked in their files, so that the default run
(``python -m pytest -q``) fits its time budget."""

from pathlib import Path

import pytest

_LISTED = frozenset(
    line.strip()
    for line in (Path(__file__).parent / "slow_tests.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#"))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid in _LISTED:
            item.add_marker(pytest.mark.slow)
