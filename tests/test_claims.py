"""The paper's claims for NPFTC, and the digital setting for all three controllers (issue 3).

Slow-ish by nature (millions of 10 us steps); every run is compiled end to end (rollout.simulate).
"""

import numpy as np
import pytest

from quad_ftc_gym.controllers import CONTROLLERS, NPFTC, NSMPDC, ImplicitNPFTC
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.metrics import BAND, itae
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


@pytest.mark.parametrize(
    ("cls", "period"),
    # the paper's NPFTC at the setting's 10 us control period takes 1-2 minutes: a long test
    [pytest.param(NPFTC, None, marks=pytest.mark.long), (ImplicitNPFTC, 1e-4)],
)
def test_predefined_time_from_200_random_initial_states(cls, period):
    """Ideal setting, disturbances and uncertainty on, no faults: every channel is inside
    abs(e) <= 0.01 from before Tc1 + Tc2 = 4 s on, from 200 random starts; for the paper's NPFTC
    and for its implicit discretization, which must keep the claim. The implicit law runs at a
    0.1 ms control period over the setting's 10 us physics (at 10 us it keeps the claim too, but
    takes 4 minutes here: docs/controllers.md)."""
    scen = make_scenario("paper-regulation", "ideal").replace(horizon=4.5)
    if period is not None:
        scen = scen.replace(control_dt=period, n_substeps=round(period / scen.control_dt))
    rng = np.random.default_rng(2024)
    n = 200
    x0 = np.zeros((n, 8))
    x0[:, 0] = 1.0 + rng.uniform(-2, 2, n)  # the reference is z = 1 m: abs(z - z_d) <= 2 m
    x0[:, 1:4] = rng.uniform(-1, 1, (n, 3))  # abs(phi), abs(theta), abs(psi) <= 1 rad
    x0[:, 4:] = rng.uniform(-2, 2, (n, 4))  # rates up to 2 rad/s or m/s
    tr = simulate(cls(scen.nominal, scen.control_dt), scen, seeds=list(range(n)),
                  options=[{"initial_state": x} for x in x0], record_every=round(1e-3 / scen.control_dt))  # fmt: skip
    assert tr.reason == [""] * n
    assert np.all(np.isfinite(tr.obs))
    e = np.abs(tr.error)  # (n, R, 4)
    assert np.all(e[:, tr.t >= 4.0 - 1e-9] <= BAND)
    latest_exit = max(tr.t[np.flatnonzero((e[i] > BAND).any(axis=1))].max() for i in range(n))
    assert latest_exit < 4.0


@pytest.mark.parametrize("setting", ["digital", "ideal"])
def test_npftc_has_lower_itae_than_nsmpdc_on_every_channel(setting):
    """paper-tracking (Table I's claim)."""
    scen = make_scenario("paper-tracking", setting)
    every = 1 if setting == "digital" else 10
    a = simulate(NPFTC(scen.nominal, scen.control_dt), scen, record_every=every)
    b = simulate(NSMPDC(scen.nominal, scen.control_dt), scen, record_every=every)
    itae_a, itae_b = itae(a.t, a.error[0].T), itae(b.t, b.error[0].T)
    assert np.all(itae_a < itae_b), (itae_a, itae_b)


def test_npftc_stays_bounded_through_every_fault_window_and_recovers():
    scen = make_scenario("paper-tracking")
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen)
    e = np.abs(tr.error[0])
    for ev in FaultSchedule.paper().events:
        ch = ("z", "phi", "theta", "psi").index(ev.target)
        inside = (tr.t >= ev.t_on) & (tr.t < ev.t_off)
        assert e[inside].max() < 5 * BAND, ev  # bounded on every channel while the fault acts
        after = (tr.t >= ev.t_off + 0.5) & (tr.t < ev.t_off + 2.0)
        assert e[after, ch].max() <= BAND, ev  # back in the band within half a second


def test_adaptive_estimates_stay_inside_their_projection_under_saturation():
    """Digital setting, rotors saturating: without projection W_hat and Phi_hat grow for ever
    (Phi_hat passed 700 in 35 s); with it they stay in |W| <= W_max, 0 <= Phi <= Phi_max."""
    scen = make_scenario("paper-tracking").replace(horizon=120.0)
    ctrl = NPFTC(scen.nominal, scen.control_dt)
    tr = simulate(ctrl, scen, record_every=1000)
    assert tr.reason == [""]
    assert np.abs(ctrl.W).max() <= ctrl.gains.W_max
    assert ctrl.Phi.min() >= 0.0 and ctrl.Phi.max() <= ctrl.gains.Phi_max


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_digital_setting_completes_paper_tracking_and_20_heldout_schedules(name):
    for scen_name, n in (("paper-tracking", 1), ("heldout-faults", 20)):
        scen = make_scenario(scen_name)
        cls = CONTROLLERS[name]
        opts = [{"fault_index": k} if scen_name == "heldout-faults" else {} for k in range(n)]
        tr = simulate(cls(scen.nominal, scen.control_dt), scen, seeds=list(range(n)), options=opts, record_every=100)
        assert tr.reason == [""] * n, (scen_name, tr.reason)
