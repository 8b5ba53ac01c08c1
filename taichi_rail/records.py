"""What the integrators record while they run (:mod:`taichi_rail.kernels`,
:mod:`taichi_rail.reference`).

Per realisation and wheel the kernels keep running reductions of the contact force over the
recording window (every step whose end time satisfies ``c t >= warmup``), in one array
``stats`` of shape (R, n_w, N_STATS) with the columns below; the first ``histories``
realisations also keep the contact force every ``every``-th step, ``history`` of shape
(histories, n_hist, n_w) [N], entry ``k`` at the end of step ``(k + 1) * every``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COUNT, SUM, SUMSQ, MAX, MIN, LOSS, UPCROSS, ABOVE, RAIL_MAX = range(9)
"""Columns of ``stats``: number of recorded steps; sum [N] and sum of squares [N²] of
``P - P_s``; max and min of ``P`` [N]; time with ``P <= 0`` [s]; up-crossings of
``P_s + level`` (with the hysteresis :data:`UPCROSS_HYSTERESIS`); whether the force was
last above that level or below it by the hysteresis (1/0, -1 before either: internal state
of the up-crossing count); max of the rail displacement under
the wheel [m] (downward positive, from the unloaded state; 0 on a rigid track)."""
N_STATS = 9
UPCROSS_HYSTERESIS = 1e-9
"""The hysteresis of the up-crossing count [-], a fraction of the wheel's static load: a
sample counts as below the level once ``P - P_s <= level - UPCROSS_HYSTERESIS P_s``, and
between the two it keeps the previous state. Without it, round-off about a constant
force counted up-crossings: the coaches of ch7_case_study, on a smooth rigid approach
(sigma_P 5e-11 N of 1.2e5 N), counted up to 17 in 3 m, and another backend a different
number. 1e-9 of P_s (1e-4 N for a wagon) is above round-off (1e-16 per operation,
1e-12 after 10^4 steps) and below any force fluctuation the model resolves."""
RUNAWAY = 100.0
"""A realisation whose |P - P_s| exceeds RUNAWAY x P_s is flagged unstable."""

RUNAWAY_DISPLACEMENT = 1.0
"""A realisation with any displacement beyond this [m, rad] at the end of its run is flagged
unstable: no vertical railway displacement or rotation comes near it, and it is where a
step whose Newton did not converge sends the state (the forces
:data:`taichi_rail.integrators.NOT_CONVERGED_FORCE`)."""
RECORD_FOREVER = 2**31 - 1
"""``record_to`` of a run recorded to its end (the largest step index of the kernels)."""


@dataclass
class Records:
    """Running reductions and kept histories of an ensemble (mutable, filled in place).

    Attributes
    ----------
    stats: (R, n_w, N_STATS), columns as in :data:`COUNT` ... :data:`ABOVE`.
    history: (histories, n_hist, n_w) contact forces [N] (NaN where not reached).
    every: history decimation [steps]. level: up-crossing level above ``P_s`` [N].
    record_from: first step index whose end state is recorded.
    track: (R, n_track) running maxima of the track model's probes (fixed-mesh tracks:
        :data:`~taichi_rail.fixed_mesh_model.PAD_MAX` ...; one unused column otherwise), ``-inf``
        before the first sample.
    record_to: the first step index whose end state is no longer recorded (default: none).
    """

    stats: np.ndarray
    history: np.ndarray
    every: int
    level: float
    record_from: int
    track: np.ndarray = None  # type: ignore[assignment]
    record_to: int = RECORD_FOREVER

    def __post_init__(self) -> None:
        if self.track is None:
            self.track = np.full((self.stats.shape[0], 1), -np.inf)

    @classmethod
    def empty(cls, realisations: int, n_w: int, *, histories: int = 0, n_hist: int = 0,
              every: int = 1, level: float = 0.0, record_from: int = 0, n_track: int = 1,
              record_to: int = RECORD_FOREVER) -> Records:
        """Fresh records: zero counts, ``max = -inf``, ``min = +inf``, no previous sample."""
        stats = np.zeros((realisations, n_w, N_STATS))
        stats[..., MAX] = -np.inf
        stats[..., RAIL_MAX] = -np.inf
        stats[..., MIN] = np.inf
        stats[..., ABOVE] = -1.0
        history = np.full((min(histories, realisations), n_hist, n_w), np.nan)
        track = np.full((realisations, max(1, int(n_track))), -np.inf)
        return cls(stats, history, int(every), float(level), int(record_from), track,
                   int(record_to))

    def update(self, step: int, P: np.ndarray, static: np.ndarray, dt: float,
               rail: np.ndarray | None = None, track: np.ndarray | None = None) -> None:
        """Record the forces ``P`` (R, n_w) [N], the rail displacements under the wheels
        ``rail`` (R, n_w) [m] (``None``: zero, a rigid track) and the track probes ``track``
        (R, n_track) at the end of step ``step`` (numpy path)."""
        s = self.stats
        if self.record_from <= step < self.record_to:
            if track is not None:
                self.track[...] = np.maximum(self.track, track)
            s[..., RAIL_MAX] = np.maximum(s[..., RAIL_MAX], 0.0 if rail is None else rail)
            dP = P - static
            s[..., COUNT] += 1.0
            s[..., SUM] += dP
            s[..., SUMSQ] += dP * dP
            s[..., MAX] = np.maximum(s[..., MAX], P)
            s[..., MIN] = np.minimum(s[..., MIN], P)
            s[..., LOSS] += np.where(P <= 0.0, dt, 0.0)
            was = s[..., ABOVE]
            below = dP <= self.level - UPCROSS_HYSTERESIS * np.abs(static)
            above = np.where(dP > self.level, 1.0, np.where(below, 0.0, was))
            s[..., UPCROSS] += np.where((above == 1.0) & (was == 0.0), 1.0, 0.0)
            s[..., ABOVE] = above
        if self.history.shape[0] and step % self.every == 0:
            k = step // self.every - 1
            if 0 <= k < self.history.shape[1]:
                self.history[:, k, :] = P[: self.history.shape[0]]


def per_realisation(stats: np.ndarray) -> dict[str, np.ndarray]:
    """Per-realisation, per-wheel summaries (R, n_w) from ``stats``.

    Returns
    -------
    ``rms`` [N]: root mean square of ``P - P_s`` over the window (about the static load, the
    unbiased per-realisation estimator of ``sigma_P²`` when squared and averaged);
    ``mean`` [N]: mean of ``P - P_s``; ``max``, ``min`` [N]; ``loss_of_contact_time`` [s];
    ``upcrossings`` [-]; ``count`` [-] recorded steps; ``rail_max`` [m]: max rail
    displacement under the wheel over the window.
    """
    n = stats[..., COUNT]
    safe = np.where(n > 0, n, np.nan)
    return {"rms": np.sqrt(stats[..., SUMSQ] / safe), "mean": stats[..., SUM] / safe,
            "max": stats[..., MAX], "min": stats[..., MIN],
            "loss_of_contact_time": stats[..., LOSS], "upcrossings": stats[..., UPCROSS],
            "count": n, "rail_max": np.where(n > 0, stats[..., RAIL_MAX], np.nan)}


def unstable_realisations(y: np.ndarray, v: np.ndarray, stats: np.ndarray,
                          static: np.ndarray, hertz_limit: float) -> np.ndarray:
    """(R,) bool: which realisations are unstable (:mod:`ensembles.chunks` says why each
    rule): a non-finite final state (``y``, ``v``: (R, n) [m, m/s]) or sum of squares, a
    displacement beyond :data:`RUNAWAY_DISPLACEMENT`, a force beyond ``RUNAWAY x P_s``
    (``static``: P_s (n_w,) [N]; ``stats`` as :class:`Records`), or a peak force beyond
    ``P_s hertz_limit³``, where the stiffened Hertz springs put ``dt`` outside the stability
    bound (:func:`ensembles.case_plan.hertz_limit`)."""
    s = stats
    bad = ~np.all(np.isfinite(y), axis=1) | ~np.all(np.isfinite(v), axis=1)
    with np.errstate(invalid="ignore"):
        bad |= np.any(np.abs(y) > RUNAWAY_DISPLACEMENT, axis=1)
    bad |= ~np.all(np.isfinite(s[..., SUMSQ]), axis=1)
    with np.errstate(invalid="ignore"):
        recorded = s[..., COUNT] > 0
        swing = np.maximum(np.abs(s[..., MAX] - static), np.abs(s[..., MIN] - static))
        runaway = recorded & ((swing > RUNAWAY * static)
                              | (s[..., SUMSQ] > (RUNAWAY * static) ** 2 * s[..., COUNT])
                              | (s[..., MAX] > hertz_limit ** 3 * static))
    return bad | np.any(runaway, axis=1)
