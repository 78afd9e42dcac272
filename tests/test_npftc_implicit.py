"""Implicit NPFTC: on its sampled model the sliding variable never crosses zero and reaches it in
finitely many steps; in closed loop it tracks without chattering."""

from __future__ import annotations

import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import ImplicitNPFTC, NPFTCGains
from quad_ftc_gym.controllers.npftc import sliding_variable
from quad_ftc_gym.controllers.npftc_implicit import reaching_step
from quad_ftc_gym.metrics import trajectory_metrics
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


def test_the_exact_reaching_step_keeps_the_sign_shrinks_and_reaches_zero():
    g = NPFTCGains().pack()
    s = np.linspace(-3.0, 3.0, 601)
    y = reaching_step(s, 1e-3, g)
    assert np.all(np.sign(y) * np.sign(s) >= 0) and np.all(np.abs(y) <= np.abs(s))
    x, steps = np.array([2.0, -0.7, 1e-3]), 0
    while x.any():  # exactly zero after finitely many steps
        x, steps = reaching_step(x, 1e-3, g), steps + 1
        assert steps < 10_000
    # Two half steps are one whole step: the map is the exact flow of the reaching law.
    np.testing.assert_allclose(reaching_step(reaching_step(s, 5e-4, g), 5e-4, g), y, rtol=1e-9, atol=1e-12)


def test_on_its_sampled_model_the_sliding_variable_never_crosses_zero_and_reaches_it():
    """The model the law is built on: e' = e + h edot, edot' = edot + h (f + b u), with no
    adaptation, no RBF term (W = 0) and the paper's Phi: s keeps its sign and reaches 0 in
    finitely many steps (to the rounding of evaluating it), and stays there."""
    p, h = QuadParams(), 1e-3
    gains = NPFTCGains(W0=0.0)
    ctrl = ImplicitNPFTC(p, h, gains=gains, adapt=False)
    rng = np.random.default_rng(1)
    for _ in range(10):
        ctrl.reset(1)
        e, ed = rng.uniform(-0.6, 0.6, 4), rng.uniform(-2.0, 2.0, 4)
        s0 = sliding_variable(e, ed, gains.pack())
        reached = np.zeros(4, dtype=bool)
        for _k in range(8000):
            obs = np.zeros((1, D.OBS_DIM))  # reference 0: the state is the error
            obs[0, D.O_Q : D.O_Q + 4], obs[0, D.O_QD : D.O_QD + 4] = e, ed
            obs[0, D.O_E : D.O_E + 4], obs[0, D.O_ED : D.O_ED + 4] = e, ed
            f, b = D.control_affine(np.concatenate([e, ed]), 0.0, p.pack())
            u = ctrl.command(obs)[0]
            e, ed = e + h * ed, ed + h * (f + b * u)
            s = sliding_variable(e, ed, gains.pack())
            # Exactly on the surface once there, up to the rounding of evaluating s (1e-12).
            assert np.all((np.sign(s) * np.sign(s0) >= 0) | (np.abs(s) < 1e-12)), (s, s0)
            reached |= np.abs(s) < 1e-12
            if reached.all():
                break
        assert reached.all()


def test_in_closed_loop_it_tracks_paper_tracking_without_chattering():
    """Digital paper-tracking: no failure, in the band before the first fault, rotors at their
    limit on at most 2 % of the steps (the paper's NPFTC: 86 %)."""
    scen = make_scenario("paper-tracking")
    tr = simulate(ImplicitNPFTC(scen.nominal, scen.control_dt), scen)
    assert tr.reason == [""]
    m = trajectory_metrics(tr, ["convergence_time", "saturated_fraction", "input_tv_rate"])
    assert np.isfinite(m["convergence_time"][0]).all()
    assert m["saturated_fraction"][0, 0] <= 0.02
    assert np.all(m["input_tv_rate"][0] < 100.0)  # the paper's NPFTC: 16,000-50,000 per second
