"""Wheel flats and dipped joints on every track (docs/campaign.md,
"defect"; docs/model.md §6), through the campaign path (load, plan, realisation inputs, run):

* on the discrete masses the Taichi kernel gives the same impacts as the numpy reference
  integrator (a worn and a new flat on the two wheels, a random dipped joint);
* on the rigid track, the peak force of a worn flat against an independent solution of the
  same 2-DOF wheel-on-Hertz-spring model (scipy's DOP853), and a small dipped joint under
  linear contact against the linear oscillator's response to it;
* on the bridge, the flat's first impact falls at its ``phase`` past the deck's start, the
  realisations are not flagged unstable, and the recorded statistics and outputs are the
  numpy reference's;
* on ``fe-discrete`` at 10 m/s, a new flat gives a larger peak force than the worn flat of
  the same length.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ensembles.case_plan import plan_case
from ensembles.runner import run_case
from ensembles.spec import load_campaign
from taichi_rail import reference
from taichi_rail.defects import DippedJoint, WheelFlat
from taichi_rail.vehicles import VEHICLE_PRESETS

CAMPAIGN = """
[campaign]
name = "d"
seed = 5
[vehicle]
preset = "{vehicle}"
[track]
model = "{track}"
{track_keys}
[contact]
model = "{contact}"
[irregularity]
{irregularity}
[run]
speed = {speed}
distance = {distance}
warmup = {warmup}
{run_keys}
[ensemble]
size = {size}
[record]
histories = {size}
every = 1
{defects}
"""


def _campaign(*, vehicle="flat-wagon", track="rigid", track_keys="", contact="hertz",
              irregularity='psd = "none"', speed=20.0, distance=8.0, warmup=1.0, run_keys="",
              size=1, defects=""):
    return load_campaign(CAMPAIGN.format(**locals()))


def _flat(wheel=0, phase=0.2, extra=""):
    return f'[[defect]]\nkind = "wheel-flat"\nwheel = {wheel}\nphase = {phase}\n{extra}\n'


def _close(a, b, rtol):
    for key in ("max", "min", "rms", "rail_max", "loss_of_contact_time"):
        scale = max(float(np.max(np.abs(b.summaries[key]))), 1e-300)
        assert np.max(np.abs(a.summaries[key] - b.summaries[key])) <= rtol * scale, key
    for key in b.outputs:
        scale = max(float(np.max(np.abs(b.outputs[key]))), 1e-300)
        assert np.max(np.abs(a.outputs[key] - b.outputs[key])) <= rtol * scale, key


# ------------------------------------------------------------------ kernel vs numpy reference
@pytest.mark.filterwarnings("ignore:case 0. the recording window")
def test_discrete_masses_flats_and_joint_match_the_reference():
    """Flat wagon on ``discrete-masses`` at 20 m/s over a class-4 profile: a worn flat on
    the front wheel (its phase drawn per realisation over one period), a new flat on the
    rear one (0.3 m), a dipped joint drawn over the recorded stretch; two realisations. The
    kernel and the numpy reference agree to 1e-9 of each statistic's scale (measured 1e-14:
    round-off), both flats hit (peaks > 1.4 static), the new flat harder, and the draws
    differ."""
    camp = _campaign(track="discrete-masses",
                     irregularity='psd = "fra-fryba"\ntrack_class = 4', distance=6.2,
                     warmup=0.2, size=2,
                     defects=_flat(0, '"uniform"') + _flat(1, 0.3, 'shape = "new"')
                     + '[[defect]]\nkind = "dipped-joint"\nposition = "uniform"\n')
    case = camp.cases[0]
    a = run_case(case, camp.seed)
    b = run_case(case, camp.seed, advance=reference.advance)
    _close(a, b, 1e-9)
    peaks = a.summaries["max"] / a.static
    assert np.all(peaks > 1.4) and np.all(peaks[:, 1] > peaks[:, 0])
    assert peaks[0, 0] != peaks[1, 0] and not np.any(a.unstable)


# ------------------------------------------------------------------ rigid track: physics
def _two_dof_reference(plan, profile, speed, linear):
    """The loco-2dof preset (bogie, suspension, wheelset) on a rigid rail through a Hertz
    spring (or its linearisation) driven by ``profile(x)`` [m] at the wheel's travel
    ``x = c t``, written out here from the preset's parameters; deviations from static
    equilibrium. Returns the contact force [N] at times ``t`` (a function)."""
    p = {k: v.value for k, v in VEHICLE_PRESETS["loco-2dof"].parameters.items()}
    mb, mw, kb, cb, Ps = p["m_b"], p["m_w"], p["k_b"], p["c_b"], p["static_load"]
    cH, kH = plan.model.c_H, float(plan.model.k_H[0])
    ds = (Ps / cH) ** (2.0 / 3.0)

    def force(w, t):
        d = ds + w - profile(speed * t)
        return Ps + kH * (d - ds) if linear else cH * max(d, 0.0) ** 1.5

    def rhs(t, y):
        b, w, vb, vw = y
        s = kb * (b - w) + cb * (vb - vw)
        return [vb, vw, -s / mb, (s + Ps - force(w, t)) / mw]

    sol = solve_ivp(rhs, (0.0, plan.steps * plan.dt), [0.0, 0.0, 0.0, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-15, dense_output=True, max_step=plan.dt)
    return lambda t: np.array([force(sol.sol(s)[1], s) for s in np.atleast_1d(t)])


def test_rigid_track_flat_peak_against_the_wheel_model():
    """A worn 90 mm x 0.93 mm flat on loco-2dof's wheel on the rigid track, 10 m/s, first
    impact 0.2 m past the start of recording (0.7 m of rolling from the start): the peak
    contact force equals the independent solution's at the same instants within 0.3 %
    (measured 0.05 %: RK4 at the defect rule's step, 2.25e-4 s; the wheel loses contact and
    lands at 14 times the static load)."""
    camp = _campaign(vehicle="loco-2dof", speed=10.0, distance=1.5, warmup=0.5,
                     defects=_flat(0, 0.2))
    case = camp.cases[0]
    plan = plan_case(case)
    r = run_case(case, camp.seed)
    flat = WheelFlat(phase=0.7)
    ref = _two_dof_reference(plan, lambda x: float(flat.depth_at(x)), 10.0, linear=False)
    ours = r.history[0, :, 0]
    theirs = ref(r.history_time)
    assert ours.max() == pytest.approx(theirs.max(), rel=3e-3)
    assert r.summaries["max"][0, 0] == ours.max()
    assert ours.max() > 5.0 * r.static[0] and r.summaries["loss_of_contact_time"][0, 0] > 0
    assert np.argmax(ours) == np.argmax(theirs)


def test_rigid_track_joint_against_the_linear_oscillator():
    """A shallow dipped joint (mean ramp slope 1e-3, 0.3 mm deep) at 0.5 m on the rigid track,
    loco-2dof with linearised Hertz contact at 30 m/s: the contact-force history follows the
    linear model's response to the exact dip within 1.5 % of its largest deviation from
    static, and its peak and trough within 0.5 % (measured 0.62 %, 0.10 %, 0.10 %: the dip
    enters on the 2 cm profile grid, whose Catmull-Rom curvature smooths the ramp ends; at
    10 m/s, where the contact resonance's wavelength is 8.5 cm, the same grid gives 6 %)."""
    camp = _campaign(vehicle="loco-2dof", contact="hertz-linear", speed=30.0, distance=1.5,
                     warmup=0.5,
                     defects='[[defect]]\nkind = "dipped-joint"\nposition = 0.5\n'
                             'slope = 0.001\n')
    case = camp.cases[0]
    plan = plan_case(case)
    r = run_case(case, camp.seed)
    joint = DippedJoint(0.5, 0.001)
    # the wheel's track position is x − warmup (recording starts with it at 0)
    ref = _two_dof_reference(plan, lambda x: float(joint.xi(x - 0.5)), 30.0, linear=True)
    ours, theirs = r.history[0, :, 0], ref(r.history_time)
    Ps = r.static[0]
    amp = np.max(np.abs(theirs - Ps))
    assert amp > 0.2 * Ps
    assert np.max(np.abs(ours - theirs)) < 0.015 * amp
    assert ours.max() - Ps == pytest.approx(theirs.max() - Ps, rel=5e-3)
    assert ours.min() - Ps == pytest.approx(theirs.min() - Ps, rel=5e-3)


# ------------------------------------------------------------------ the bridge
BRIDGE = dict(track="bridge", speed=30.0, distance=9.5, warmup=2.0)


def test_bridge_flat_phase_and_flags():
    """Flat wagon over the bare bridge at 30 m/s, a worn flat on the rear wheel with phase
    1.0 m: its first impact begins where the rear wheel passes 1.0 m past the deck's start
    (the first instant its force departs from the same run without the flat, within one
    step), no realisation is flagged unstable (newmark, the accuracy step) and the flat
    raises the peak force and the mid-span moment."""
    kw = dict(BRIDGE)
    dt = plan_case(_campaign(defects=_flat(1, 1.0), **kw).cases[0]).dt
    kw["run_keys"] = f"dt = {dt!r}"
    smooth = _campaign(**kw)
    flat = _campaign(defects=_flat(1, 1.0), **kw)
    r0 = run_case(smooth.cases[0], smooth.seed)
    r = run_case(flat.cases[0], flat.seed)
    off = np.abs(r.history[0, :, 1] - r0.history[0, :, 1]) > 1e-6 * r.static[1]
    k = int(np.argmax(off))
    wheel_x = plan_case(flat.cases[0]).model.wheel_x[1]
    x_rear = -2.0 + 30.0 * r.history_time[k] + wheel_x  # its track position then
    assert 1.0 < x_rear <= 1.0 + 30.0 * dt + 1e-9
    assert not np.any(r.unstable)
    assert r.summaries["max"][0, 1] > 2.0 * r.static[1]
    assert r.outputs["bridge_moment_max"][0] > r0.outputs["bridge_moment_max"][0]


@pytest.mark.slow
def test_bridge_flat_statistics_match_the_reference():
    """The same flatted crossing (a new flat this time): the statistics and outputs the
    kernel records over the crossing are the numpy reference's (1e-9; measured 2e-11 for
    the worn flat). Slow: the reference takes ~15 s."""
    camp = _campaign(defects=_flat(1, 1.0, 'shape = "new"'), **BRIDGE)
    r = run_case(camp.cases[0], camp.seed)
    assert not np.any(r.unstable)
    _close(r, run_case(camp.cases[0], camp.seed, advance=reference.advance), 1e-9)


# ------------------------------------------------------------------ new vs worn flat
def test_new_flat_hits_harder_than_the_worn_flat_at_low_speed():
    """bogie-ch6 on ``fe-discrete`` at 10 m/s, a 90 mm flat on the leading wheel, first
    impact 0.15 m past a sleeper: the new flat (chord depth 2.54 mm, sharp corners) gives a
    peak contact force more than 1.5 times the worn flat's (0.93 mm haversine, the thesis's
    flat); measured 3.80 and 1.75 times static (docs/model.md §6 has a speed sweep)."""
    peaks = {}
    for shape in ("worn", "new"):
        camp = _campaign(vehicle="bogie-ch6", track="fe-discrete", speed=10.0, distance=2.2,
                         warmup=0.5, defects=_flat(0, 0.15, f'shape = "{shape}"'))
        r = run_case(camp.cases[0], camp.seed)
        assert not np.any(r.unstable)
        peaks[shape] = r.summaries["max"][0, 0] / r.static[0]
    assert peaks["worn"] > 1.3
    assert peaks["new"] > 1.5 * peaks["worn"]
    assert math.isfinite(peaks["new"])
