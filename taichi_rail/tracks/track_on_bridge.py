"""The track on the bridge (thesis §7.4, docs/model.md §5.5): one fixed mesh of rail, sleepers and
bridge beam, for :meth:`BridgeTrack.fixed_mesh <taichi_rail.tracks.bridge.BridgeTrack.fixed_mesh>`
with ``with_track = True``.

Model (thesis §7.4, parameters from Dong et al. 1994 as the thesis quotes them):

* the rail, an Euler–Bernoulli beam of cubic Hermite elements, ``elements_per_bay`` per
  bay (an even number; default 2, elements of half a bay as in the thesis: with the
  interior flexibility converged, docs/model.md §5.5), free ends, at least ``approach``
  (9.2 m) past each abutment, lengthened symmetrically to a whole number of bays (the
  thesis's track is 49.2 m = 82 bays; on the 30 m case-study span ours is 81 bays =
  48.6 m, 9.3 m past each abutment);
* sleepers (250 kg) every 0.6 m, the first half a bay from the rail's start, on rail pads
  (4.0e8 N/m) under the rail nodes above them;
* ballast springs (6.32e7 N/m) under every sleeper, to rigid ground past the abutments and
  to the bridge beam's deflection at the sleeper (the bridge element's Hermite shape
  functions: a ballast force goes to the deck as its consistent nodal load) on the span;
* pads and ballast undamped ("conservatively assumed to be undamped", §7.4); the bridge
  keeps its Rayleigh damping if any.

Everything is linear (no lift-off on the bridge), so the pads and ballast are in ``K``; the
DOFs are ordered by position along the track (rail ``w, θ``, sleeper, bridge ``w, θ`` at
each place) so that the matrices stay banded. The wheels run on the rail (its elements are
the contact mesh, from ``-approach``); before and after the rail they roll on rigid ground.
No own weight: the state is the live-load response, like the bridge alone, so the impact
factor compares live-load deflections. Probes: the bridge's mid-span deflection and moment.
"""

from __future__ import annotations

import numpy as np

from .fixed_mesh_description import FixedMesh, hermite_coefficients, hermite_element


def track_on_bridge_mesh(bridge) -> FixedMesh:
    """The :class:`~taichi_rail.tracks.fixed_mesh_description.FixedMesh` of rail + sleepers +
    ``bridge``."""
    bay, L = float(bridge.bay), float(bridge.span)
    n_bays = int(np.ceil((L + 2.0 * float(bridge.approach)) / bay - 1e-9))
    a = 0.5 * (n_bays * bay - L)  # whole bays, symmetric about the span
    epb = int(bridge.elements_per_bay)
    h_r = bay / epb
    rail_x = -a + h_r * np.arange(epb * n_bays + 1)
    sleeper_x = -a + bay * (0.5 + np.arange(n_bays))
    # bridge DOFs (free): from the bridge's own numbering, at their node positions
    Mb, Cb, Kb = bridge.fe_matrices()
    idx = bridge._free_index()
    nodes = bridge.node_positions()
    bridge_pos = np.empty(bridge.n_dof)
    bridge_kind = np.empty(bridge.n_dof)
    for full, free in enumerate(idx):
        if free >= 0:
            bridge_pos[free] = nodes[full // 2]
            bridge_kind[free] = 3 + full % 2
    # all DOFs with a position and a kind (0/1 rail w/θ, 2 sleeper, 3/4 bridge w/θ)
    pos = np.concatenate([np.repeat(rail_x, 2), sleeper_x, bridge_pos])
    kind = np.concatenate([np.tile([0, 1], rail_x.size), np.full(sleeper_x.size, 2),
                           bridge_kind])
    order = np.lexsort((kind, pos))
    new = np.empty(order.size, dtype=np.int64)
    new[order] = np.arange(order.size)
    n = order.size
    rail_w, rail_t = new[0:2 * rail_x.size:2], new[1:2 * rail_x.size:2]
    sleeper = new[2 * rail_x.size:2 * rail_x.size + sleeper_x.size]
    bdof = new[2 * rail_x.size + sleeper_x.size:]
    M, K, C = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    m_e, k_e = hermite_element(bridge.rail_EI, bridge.rail_mu, h_r)
    for e in range(rail_x.size - 1):
        d = np.array([rail_w[e], rail_t[e], rail_w[e + 1], rail_t[e + 1]])
        M[np.ix_(d, d)] += m_e
        K[np.ix_(d, d)] += k_e
    kp, kb = float(bridge.k_pad), float(bridge.k_ballast)
    above = epb // 2 + epb * np.arange(n_bays)  # rail node above each sleeper
    for s in range(n_bays):
        r, z = rail_w[above[s]], sleeper[s]
        K[r, r] += kp
        K[z, z] += kp + kb
        K[r, z] -= kp
        K[z, r] -= kp
        M[z, z] += float(bridge.m_sleeper)
        x = sleeper_x[s]
        if 0.0 < x < L:  # ballast on the deck: spring from the sleeper to w_bridge(x)
            dofs, w = bridge.shape_functions(x)
            g = bdof[dofs]
            K[z, g] -= kb * w
            K[g, z] -= kb * w
            K[np.ix_(g, g)] += kb * np.outer(w, w)
    sel = np.ix_(bdof, bdof)
    M[sel] += Mb
    K[sel] += Kb
    C[sel] += Cb
    elem = np.stack([rail_w[:-1], rail_t[:-1], rail_w[1:], rail_t[1:]], axis=1)
    moment = -bridge.rail_EI * np.array([[-6.0 / h_r**2, 12.0 / h_r**2],
                                         [-4.0 / h_r, 6.0 / h_r],
                                         [6.0 / h_r**2, -12.0 / h_r**2],
                                         [-2.0 / h_r, 6.0 / h_r]])
    wd, ww = bridge.midspan_weights()
    md, mw = bridge.midspan_moment_weights()
    return FixedMesh(M=M, K=K, C=C, gravity=np.zeros(n), x_start=-a, element_length=h_r,
                     element_dofs=elem, shape_coeffs=hermite_coefficients(h_r),
                     moment_coeffs=moment,
                     probes=(("bridge_deflection", bdof[np.asarray(wd)], np.asarray(ww)),
                             ("bridge_moment", bdof[np.asarray(md)], np.asarray(mw))))


def static_probe_max(mesh: FixedMesh, probe: int, axle_positions: np.ndarray,
                     axle_forces: np.ndarray, points_per_element: int = 40) -> float:
    """Maximum over all positions of the axle group of the static value of ``probe``
    (e.g. the bridge's mid-span deflection) under the axle loads on the rail [m or N m].

    By reciprocity the probe under a unit load at ``x`` is ``N(x) · g`` with ``K g = p``
    (``p`` the probe's weights): one solve, then a scan of the group's position on a grid of
    ``points_per_element`` per rail element (the influence line is a cubic per element:
    the grid's error is far below 1e-4 of the maximum).
    """
    _, dofs, w = mesh.probes[probe]
    p = np.zeros(mesh.n_t)
    p[dofs] = w
    g = np.linalg.solve(mesh.K, p)
    rel = np.asarray(axle_positions, float) - np.max(axle_positions)
    F = np.asarray(axle_forces, float)
    h = mesh.element_length
    s = np.arange(mesh.x_start, mesh.x_start + mesh.length - rel.min() + h,
                  h / points_per_element)
    x = s[:, None] + rel[None, :]
    d, N, _ = mesh.weights_at(x)
    return float(np.max(np.einsum("sak,sak->sa", N, g[d]) @ F))
