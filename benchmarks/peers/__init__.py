"""The peers: the flat-wagon benchmark written in numpy, numba, JAX and scipy.

Each engine module has ``NAME``, ``unavailable() -> str | None`` (why it cannot run, e.g.
``"not installed"``, or ``None``) and ``run(problem, steps)``; :mod:`.problem` holds the
shared problem and the check against the numpy reference. ``taichi_engine`` is ours.
"""

from __future__ import annotations

import importlib
from types import ModuleType

ENGINES: dict[str, str] = {
    "taichi": "taichi_engine",
    "numpy": "numpy_peer",
    "numba": "numba_peer",
    "jax": "jax_peer",
    "solve_ivp": "scipy_peer",
}
"""Engine name -> module in this package."""

PEERS = ("numpy", "numba", "jax", "solve_ivp")
"""The peers (every engine but ours)."""


def engine(name: str) -> ModuleType:
    """The module of engine ``name`` (one of :data:`ENGINES`)."""
    if name not in ENGINES:
        raise ValueError(f"engine = {name!r} is not known: expected one of {list(ENGINES)}")
    return importlib.import_module(f"{__name__}.{ENGINES[name]}")
