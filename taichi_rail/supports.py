"""The discrete support elements of a track (rail pads, ballast under sleepers): their
force law and, for static solves, which of them carry load (thesis §6.2.2, §6.4.1).

One pad joins a rail node to its sleeper (compression ``Δ_p = w_rail − z_sleeper``), one
ballast element joins the sleeper to the ground (``Δ_b = z_sleeper``), both from the
unstressed state, downward positive. The force is ``k Δ + c dΔ/dt`` scaled by the
element's factor. With lift-off an element carries force only while compressed and never
tension, ``max(k Δ + c dΔ/dt, 0)`` for ``Δ > 0``, else 0 — except the pad of a hung sleeper
(ballast factor 0), from which the sleeper hangs: the fastening takes the tension.
The Taichi kernel (:class:`~taichi_rail.kernels.MeshTrackHook`) evaluates the same rules.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .errors import ModelError


def support_element_forces(dp: np.ndarray, vp: np.ndarray, db: np.ndarray, vb: np.ndarray,
                           k_pad: float, c_pad: float, k_ballast: float, c_ballast: float,
                           pad_scale: np.ndarray | float, ballast_scale: np.ndarray | float,
                           lift_off: bool) -> tuple[np.ndarray, np.ndarray]:
    """Compressive pad and ballast forces [N] (compression positive), broadcasting.

    Parameters
    ----------
    dp, vp: pad compressions [m] and their rates [m/s]. db, vb: the same for the ballast.
    k_pad [N/m], c_pad [N s/m], k_ballast [N/m], c_ballast [N s/m]: element constants.
    pad_scale, ballast_scale: factors on each element (0 = removed / hung sleeper).
    lift_off: no tension (see the module docstring).
    """
    pad = pad_scale * (k_pad * dp + c_pad * vp)
    bal = ballast_scale * (k_ballast * db + c_ballast * vb)
    if lift_off:
        hung = np.asarray(ballast_scale) <= 0.0
        pad = np.where(hung, pad, np.where(dp > 0.0, np.maximum(pad, 0.0), 0.0))
        bal = np.where(db > 0.0, np.maximum(bal, 0.0), 0.0)
    return pad, bal


def active_supports(dp: np.ndarray, db: np.ndarray, ballast_scale: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The elements a static lift-off solution keeps (``(n_s,)`` bool each) for compressions
    ``dp``, ``db`` [m] of the last solve: compressed pads (and every hung sleeper's pad),
    compressed ballast under supported sleepers."""
    scale = np.asarray(ballast_scale)
    return (dp > 0.0) | (scale <= 0), (db > 0.0) & (scale > 0)


def lift_off_active_set(solve: Callable[[np.ndarray, np.ndarray], Any],
                        compressions: Callable[[Any], tuple[np.ndarray, np.ndarray]],
                        ballast_scale: np.ndarray, lift_off: bool) -> tuple[Any, np.ndarray,
                                                                            np.ndarray]:
    """The static state with the support elements that carry load (thesis §6.4.1).

    Starting from every pad and the ballast of every supported sleeper, ``solve(pad_on,
    bal_on)`` gives a state and ``compressions(state)`` its pad and ballast compressions
    [m] (n_s,) each; with lift-off the elements in tension are dropped
    (:func:`active_supports`) until the set repeats, at most ``2 n_s + 2`` solves; without,
    one solve. Returns ``(state, pad_on, bal_on)``.

    Raises
    ------
    ModelError
        If the active set does not settle (``track.lift_off`` named).
    """
    scale = np.asarray(ballast_scale)
    pad_on = np.ones(scale.size, dtype=bool)
    bal_on = scale > 0
    max_iter = 2 * scale.size + 2 if lift_off else 1
    for _ in range(max_iter):
        state = solve(pad_on, bal_on)
        if not lift_off:
            return state, pad_on, bal_on
        new_pad, new_bal = active_supports(*compressions(state), scale)
        if np.array_equal(new_pad, pad_on) and np.array_equal(new_bal, bal_on):
            return state, pad_on, bal_on
        pad_on, bal_on = new_pad, new_bal
    raise ModelError("track.lift_off", True, "a static lift-off state that the active-set "
                     f"iteration finds within {max_iter} iterations")
