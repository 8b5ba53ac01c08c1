"""The bridge (docs/model.md §5.5, thesis Ch. 7) through the production path: campaign text ->
``ensembles.runner.run_case`` -> ``case_plan`` / ``fixed_mesh_model.build_mesh_model`` -> the
Taichi kernel, against Frýba's series (docs/model.md §9: moving constant force, 1 % at a fine mesh)
and the thesis's class 181 number (§7.2.1: IF 1.340 at 60 m/s on the 10 m span).

``tests/taichi_rail/test_bridge.py`` checks the same series against the Newmark validation
integrator of :class:`BridgeTrack`; here the forces go through the kernel that the
campaigns run (RK4, ``dt = "auto"``; the ``moving-force`` preset: constant forces, no
vehicle dynamics, the leading force entering the deck at t = 0 with ``run.warmup = 0``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.oracles import fryba_impact_factor_detail
from ensembles import runner
from ensembles.spec import load_campaign
from taichi_rail.tracks.bridge import BridgeTrack

pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")

P = 100e3  # [N]
CLASS_181_AXLES = np.array([0.0, -2.47, -6.858, -9.328])  # [m], docs/model.md §4 geometry


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


def _text(*, vehicle: str, speed: float, distance: float, warmup: float = 0.0,
          elements: int = 24, irregularity: str = 'psd = "none"', size: int = 1,
          chunk: int = 256, span: float = 10.0, I: float = 0.014,
          integrator: str = "auto") -> str:
    return f"""
[campaign]
name = "bridge-td"
seed = 17
[vehicle]
{vehicle}
[track]
model = "bridge"
span = {span}
I = {I}
elements = {elements}
[irregularity]
{irregularity}
[run]
speed = {speed}
distance = {distance}
warmup = {warmup}
integrator = "{integrator}"
[ensemble]
size = {size}
chunk = {chunk}
"""


def _run(text: str, seed: int = 17):
    return runner.run_case(load_campaign(text).cases[0], seed)


def _closed_f1(b: BridgeTrack) -> float:
    """f1 = (π/2L²)√(EI/μ) [Hz]."""
    return math.pi / (2 * b.span**2) * math.sqrt(b.EI / b.mu)


def _moving_force(alpha: float, elements: int, distance: float | None = None,
                  integrator: str = "rk4"):
    """(IF, IF of the moment, result) of one constant force P at α = v/(2 f1 L) over the
    10 m Table 7.1 span; ``distance`` [m] default L(1 + 2α): the force's passage and one
    fundamental period of free vibration after it leaves (which contains the free
    vibration's maximum, every ω_j being a multiple of ω1). ``integrator`` ``"rk4"``: the
    mesh's convergence to the series, integration error far below it."""
    b = BridgeTrack()
    v = 2 * _closed_f1(b) * b.span * alpha
    d = b.span * (1 + 2 * alpha) if distance is None else distance
    r = _run(_text(vehicle=f'preset = "moving-force"\nload = {P}', speed=v, distance=d,
                   elements=elements, integrator=integrator))
    assert r.unstable.sum() == 0
    return r.outputs["impact_factor"][0], r.outputs["impact_factor_moment"][0], r


def fryba_midspan_moment_forced(theta, alpha: float, terms: int = 4001) -> np.ndarray:
    """Mid-span moment / (PL/4) of Frýba's series while the force is on the span
    (0 <= θ = πvt/L <= π), undamped simply supported beam, α = v/(2 f1 L) < 1.

    M = −EI w″ = (2PL/π²) Σ_j q_j/v0 · j² sin(jπ/2) (v0 = 2PL³/π⁴EI). The quasi-static
    part Σ sin(jθ) sin(jπ/2)/j² sums to the exact static influence line min(ξ, L − ξ)/2
    (ξ = vt), so it is taken in closed form and only the dynamic remainder
    j²q_j/v0 − sin(jθ)/j² = sin(jθ) α²/(j²(j² − α²)) − α sin(j²θ/α)/(j(j² − α²))
    (terms ~ 1/j³) is summed over odd j (even modes vanish at mid-span).
    """
    theta = np.asarray(theta, dtype=float)[..., None]
    j = np.arange(1, terms + 1, 2, dtype=float)
    a2 = alpha * alpha
    dyn = (np.sin(j * theta) * a2 / (j**2 * (j**2 - a2))
           - alpha * np.sin(j**2 * theta / alpha) / (j * (j**2 - a2)))
    xi = theta[..., 0] / np.pi
    static = 0.5 * np.minimum(xi, 1.0 - xi)
    return 4.0 * (static + (2 / np.pi**2) * np.sum(np.sin(j * np.pi / 2) * dyn, axis=-1))


def test_moment_series_helper():
    # quasi-static limit: α -> 0 gives the static influence line, maximum 1 at mid-span;
    # the series converges: 2001 and 4001 terms agree to 1e-6
    th = np.linspace(0.0, np.pi, 2001)
    m0 = fryba_midspan_moment_forced(th, 1e-6)
    assert m0.max() == pytest.approx(1.0, abs=1e-6)
    assert th[np.argmax(m0)] == pytest.approx(np.pi / 2, abs=2e-3)
    m1 = fryba_midspan_moment_forced(th, 0.25, terms=2001)
    m2 = fryba_midspan_moment_forced(th, 0.25, terms=4001)
    assert np.max(np.abs(m1 - m2)) < 1e-6
    # the dynamic remainder's algebra: q_j/v0 = (remainder + sin(jθ)/j²)/j² must give the
    # oracle's mid-span deflection (analysis.oracles.midspan_normalised)
    from analysis.oracles import midspan_normalised

    a = 0.37
    j = np.arange(1, 400, 2, dtype=float)
    t = th[:, None]
    rem = (np.sin(j * t) * a**2 / (j**2 * (j**2 - a**2))
           - a * np.sin(j**2 * t / a) / (j * (j**2 - a**2)))
    q = (rem + np.sin(j * t) / j**2) / j**2
    w = (96 / np.pi**4) * np.sum(q * np.sin(j * np.pi / 2), axis=1)
    np.testing.assert_allclose(w, midspan_normalised(th, a, terms=399), atol=1e-12)


# α = v/(2 f1 L): 0.1 … 1; at α = 0.8 the series' maximum comes after the force has left
# (asserted below), at α = 1 it is the value at departure
ALPHAS = (0.1, 0.25, 0.5, 0.8, 1.0)


@pytest.fixture(scope="module")
def fine_runs():
    return {a: _moving_force(a, 48) for a in ALPHAS}


def test_moving_force_through_the_kernel_matches_fryba(fine_runs):
    """docs/model.md §9: FE converges to the series, 1 % at a fine mesh. Measured at 48 elements
    (RK4, dt auto = 2.4e-6 s): |FE/Frýba − 1| <= 1e-6 for every α here (4e-6 to 1e-5 at
    24 elements); asserted at 1e-4."""
    detail = {a: fryba_impact_factor_detail(a) for a in ALPHAS}
    assert detail[0.8].after_departure and not detail[0.5].after_departure
    for a in ALPHAS:
        fe, _, r = fine_runs[a]
        print(f"alpha {a}: FE-48 {fe:.7f} Frýba {detail[a].value:.7f} "
              f"rel {fe / detail[a].value - 1:.2e} (dt {r.dt:.3g} s, {r.steps} steps)")
        assert fe == pytest.approx(detail[a].value, rel=1e-4), a
        # the run covers the series' maximum: the leading (only) force has travelled past
        # where the maximum occurs, θ·L/π
        assert r.steps * r.dt * r.speed > detail[a].theta * 10.0 / math.pi


def test_default_method_moving_force_matches_fryba(fine_runs):
    """The default method (the implicit step at its accuracy step: the 1e-3 s cap or the
    element crossing over 10, 50-400 times RK4's)
    against the series at 48 elements, |IF/Frýba − 1| <= 1e-3 (measured: 1.6e-4 at α = 0.1,
    where the bridge's fundamental has the fewest steps per period relative to its
    passage, and within 1e-4 of RK4 at every α)."""
    for a in ALPHAS:
        fe, _, r = _moving_force(a, 48, integrator="auto")
        assert r.dt > 50 * fine_runs[a][2].dt  # the implicit step, far above RK4's
        assert fe == pytest.approx(fryba_impact_factor_detail(a).value, rel=1e-3), a
        assert fe == pytest.approx(fine_runs[a][0], rel=2e-4), a


def test_moving_force_moment_matches_the_series(fine_runs):
    """Mid-span moment IF (max M / (PL/4), the static maximum with the force at mid-span)
    against the series of :func:`fryba_midspan_moment_forced` for α <= 0.5, where the
    moment's maximum falls while the force is on the span. The FE moment comes from the
    curvature of the elements next to mid-span, inexact while the force is inside one of
    them, so it converges more slowly than the deflection, most visibly at low α where the
    maximum falls with the force just past mid-span: measured |FE/series − 1| = 1.0e-3 at
    α = 0.1 with 48 elements (1.2e-2 with 24, 3e-5 with 96), <= 1e-4 at α = 0.25 and 0.5;
    asserted at 2.5e-3 (docs/model.md §9: 1 %)."""
    th = np.linspace(0.0, np.pi, 5001)
    for a in (0.1, 0.25, 0.5):
        ref = fryba_midspan_moment_forced(th, a, terms=2001).max()
        fe = fine_runs[a][1]
        print(f"alpha {a}: moment IF FE-48 {fe:.6f} series {ref:.6f} rel {fe / ref - 1:.2e}")
        assert fe == pytest.approx(ref, rel=2.5e-3), a


def test_mesh_convergence_24_48_96():
    """At α = 0.5 over 10.5 m (the maximum at θ = 2π/3 while the force is on the span):
    the errors of the deflection and moment IF against the series shrink from 24 to 48 to
    96 elements (allowing 1e-7 of noise from the sampled maximum)."""
    a = 0.5
    ref_w = fryba_impact_factor_detail(a).value
    ref_m = fryba_midspan_moment_forced(np.linspace(0.0, np.pi, 5001), a, terms=2001).max()
    err_w, err_m = [], []
    for ne in (24, 48, 96):
        w, m, _ = _moving_force(a, ne, distance=10.5)
        err_w.append(abs(w / ref_w - 1))
        err_m.append(abs(m / ref_m - 1))
    print("deflection errors", err_w, "moment errors", err_m)
    assert err_w[0] < 1e-4 and err_m[0] < 2e-3
    for e in (err_w, err_m):
        assert e[1] <= e[0] + 1e-7 and e[2] <= e[1] + 1e-7, e


def test_class_181_smooth_impact_factor_at_60_on_10m():
    """Thesis §7.2.1: class 181 on the 10 m span, smooth, 60 m/s: IF 1.340. Measured
    1.3647 (moment 1.3556); asserted in [1.30, 1.40]. The leading wheel starts 5 m before
    the deck; 25 m takes the last axle (9.33 m behind) off the span.

    Also: ``impact_factor`` is ``bridge_deflection_max`` / the maximum static mid-span
    deflection of the four static wheel loads over all positions, here recomputed from the
    closed-form influence line of a simply supported beam (mid-span deflection under a unit
    force at a <= L/2: a(3L² − 4a²)/(48EI)), and likewise for the moment (influence line
    min(a, L − a)/2)."""
    r = _run(_text(vehicle='preset = "class-181"', speed=60.0, distance=25.0, warmup=5.0))
    b = BridgeTrack()
    IF, IFm = r.outputs["impact_factor"][0], r.outputs["impact_factor_moment"][0]
    print(f"class 181, 10 m, 60 m/s: IF {IF:.5f}, moment IF {IFm:.5f} (thesis 1.340); "
          f"dt {r.dt:.3g} s, {r.steps} steps, {r.timing}")
    assert 1.30 <= IF <= 1.40 and 1.30 <= IFm <= 1.40
    L, EI = b.span, b.EI
    np.testing.assert_allclose(r.static, 159.3e3, rtol=1e-3)

    def infl_w(a):
        a = np.where((a >= 0) & (a <= L), a, 0.0)
        s = np.minimum(a, L - a)
        return s * (3 * L**2 - 4 * s**2) / (48 * EI)

    def infl_m(a):
        return np.where((a >= 0) & (a <= L), 0.5 * np.minimum(a, L - a), 0.0)

    # lead positions: a fine grid plus every position that puts an axle at a kink of the
    # moment influence line (0, L/2, L), where its piecewise-linear maximum lies
    lead = np.concatenate([np.linspace(0.0, L - CLASS_181_AXLES.min(), 200001),
                           (np.array([0.0, L / 2, L])[:, None] - CLASS_181_AXLES).ravel()])
    pos = lead[:, None] + CLASS_181_AXLES[None, :]
    static_w = np.max(infl_w(pos) @ r.static)
    static_m = np.max(infl_m(pos) @ r.static)
    assert IF == pytest.approx(r.outputs["bridge_deflection_max"][0] / static_w, rel=1e-6)
    assert IFm == pytest.approx(r.outputs["bridge_moment_max"][0] / static_m, rel=1e-6)
    # the static maximum is not at the symmetric position (docs/model.md §5.5, thesis §7.2.1)
    sym = infl_w(CLASS_181_AXLES - CLASS_181_AXLES.mean() + L / 2) @ r.static
    assert static_w > sym * (1 + 1e-4)


def test_random_profile_ensemble_is_reproducible_across_chunks():
    """Class 181 on the 10 m span at 60 m/s over FRA (Fryba) class 1 profiles: the same
    per-realisation outputs, bit for bit (docs/campaign.md: the chunk does not change results),
    whether the 5 realisations run as one chunk or in chunks of 2 (2 + 2 + 1), and they
    differ between realisations (the profile matters)."""
    kw = dict(vehicle='preset = "class-181"', speed=60.0, distance=30.0, warmup=10.0,
              irregularity='psd = "fra-fryba"\ntrack_class = 1', size=5)
    one = _run(_text(chunk=5, **kw))
    split = _run(_text(chunk=2, **kw))
    for name in ("impact_factor", "impact_factor_moment", "bridge_deflection_max",
                 "bridge_moment_max"):
        np.testing.assert_array_equal(one.outputs[name], split.outputs[name], err_msg=name)
    for name in ("max", "min", "rms"):
        np.testing.assert_array_equal(one.summaries[name], split.summaries[name],
                                      err_msg=name)
    IF = one.outputs["impact_factor"]
    print("class 1 impact factors", IF)
    assert np.unique(IF).size == IF.size and np.ptp(IF) > 1e-4
    assert np.all((IF > 1.2) & (IF < 1.6))


def test_report_of_a_bridge_store(tmp_path):
    """``report`` on a bridge campaign: the outputs-vs-speed figure, the impact-factor
    distributions and the irregularity-increment table beside EN 1991-2 φ″."""
    from analysis.oracles import en1991_phi_double_prime, en1991_phi_prime
    from ensembles import reporting as report
    from ensembles.store import open_store

    text = _text(vehicle='preset = "class-181"', speed=60.0, distance=25.0,
                 warmup=5.0) + """
[[sweep]]
"run.speed" = [40.0, 60.0]
[[sweep]]
"run.speed" = [60.0]
"run.warmup" = [10.0]
"run.distance" = [30.0]
"irregularity.psd" = ["fra-fryba"]
"irregularity.track_class" = [1]
"ensemble.size" = [3]
"""
    runner.run_campaign(load_campaign(text), out=tmp_path / "b.zarr", arch="cpu")
    md = report.write_report(tmp_path / "b.zarr", tmp_path / "r").read_text()
    for name in ("outputs_run_speed.png", "impact_factor_distributions.png"):
        assert (tmp_path / "r" / name).read_bytes().startswith(b"\x89PNG")
        assert f"]({name})" in md
    assert "## Bridge impact factors" in md and "What this comparison means" in md
    ds = open_store(tmp_path / "b.zarr")
    IF = ds["impact_factor"].values  # (case, realisation)
    smooth, rnd = IF[1, 0], IF[2, :3]
    n0 = BridgeTrack().natural_frequencies(1)[0]
    phi2 = en1991_phi_double_prime(60.0, 10.0, n0)
    row = (f"| 2 | 10.0 m, {n0:.2f} Hz, 60.0 m/s* | fra-fryba class 1 | 3 | {smooth:.4f} | "
           f"{rnd.mean():.4f} ± ")
    assert row in md
    assert f"| {rnd.mean() - smooth:.4f} |" in md and f"| {phi2:.4f} |" in md
    code40 = 1 + en1991_phi_prime(40.0, 10.0, n0) + en1991_phi_double_prime(40.0, 10.0, n0)
    assert f"| {code40:.4f} |" in md
