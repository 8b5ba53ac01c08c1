"""Progress of a campaign run: a tqdm bar per case on stderr and the per-case tracker that
drives the bars and/or a user callback.

Progress is counted in realisation-steps (one realisation advanced by one time step); the
bars show realisations (realisation-steps / steps per realisation), their rate
[realisations/s] and the ETA. Nothing here changes a result.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

Progress = Callable[[int, int, int], None]
"""``progress(case_index, done, total)`` with ``done``/``total`` in realisation-steps."""


class Bars:
    """Progress per case on stderr (tqdm): realisations done of the case's total, their rate
    [realisations/s] and the ETA; a resumed case starts at its finished realisations."""

    def __init__(self) -> None:
        self.bars: dict[int, Any] = {}

    def start(self, pos: int, index: int, total: int, done: int) -> None:
        """Open the bar of the case at position ``pos`` (case ``index``, ``total``
        realisations, ``done`` of them already finished), once."""
        from tqdm import tqdm

        if pos not in self.bars:
            self.bars[pos] = tqdm(total=total, initial=done, desc=f"case {index}",
                                  unit="real", position=len(self.bars), leave=True,
                                  bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/"
                                             "{total_fmt} real. [{elapsed}<{remaining}, "
                                             "{rate_fmt}]")

    def set(self, pos: int, done: float) -> None:
        """Move the bar of case position ``pos`` to ``done`` realisations."""
        bar = self.bars.get(pos)
        if bar is not None:
            bar.update(done - bar.n)

    def close(self) -> None:
        """Close every bar."""
        for bar in self.bars.values():
            bar.close()
        self.bars = {}


class CampaignProgress:
    """Per-case progress of a campaign: drives :class:`Bars` and/or a :data:`Progress`
    callback (``progress(case_index, done, total)`` in realisation-steps, counting the
    steps of chunks finished before a resume as done).

    Parameters
    ----------
    layouts: the cases' :class:`ensembles.store.CaseLayout` (``index``, ``size``,
        ``steps``). chunk: realisations per store chunk. done: (cases, chunks) bool, the
        chunks already in the store. bars, callback: where progress goes (either may be
        ``None``).
    """

    def __init__(self, layouts: list, chunk: int, done: np.ndarray,
                 bars: Bars | None, callback: Progress | None) -> None:
        from .store import chunk_ranges

        self.layouts, self.bars, self.callback = layouts, bars, callback
        self.finished = [sum(len(r) for r, d in zip(chunk_ranges(lay.size, chunk), row,
                                                    strict=False) if d)
                         for lay, row in zip(layouts, done, strict=True)]

    def partial(self, pos: int, steps_done: int) -> None:
        """``steps_done`` realisation-steps of the running chunk of case ``pos``."""
        lay = self.layouts[pos]
        done = self.finished[pos] * lay.steps + steps_done
        if self.bars is not None:  # a bar starts with its case's first work (rate, ETA)
            self.bars.start(pos, lay.index, lay.size, self.finished[pos])
            self.bars.set(pos, done / lay.steps)
        if self.callback is not None:
            self.callback(lay.index, done, lay.steps * lay.size)

    def chunk_done(self, pos: int, n: int) -> None:
        """A chunk of ``n`` realisations of case ``pos`` is in the store."""
        self.finished[pos] += n
        self.partial(pos, 0)
