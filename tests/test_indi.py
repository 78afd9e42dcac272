"""INDI: the increment makes the acceleration the commanded one, with no model of the faults."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import INDI, INDIGains
from quad_ftc_gym.controllers.indi import butterworth2
from quad_ftc_gym.faults import FaultEvent, FaultSchedule
from quad_ftc_gym.metrics import trajectory_metrics
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.references import Reference
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


def test_with_a_perfect_model_and_no_delay_the_acceleration_is_the_commanded_one():
    """At rest in hover the filters measure the true acceleration (0) and the true applied input
    (hover) with no delay, so the increment gives exactly ``qddot = nu`` on the nominal plant,
    whatever ``nu`` the PD asks for."""
    p = QuadParams()
    ctrl = INDI(p, 1e-3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        ctrl.reset(1)
        obs = np.zeros((1, D.OBS_DIM))
        e, ed, rdd = rng.uniform(-0.05, 0.05, 4), rng.uniform(-0.2, 0.2, 4), rng.uniform(-1, 1, 4)
        obs[0, D.O_E : D.O_E + 4], obs[0, D.O_ED : D.O_ED + 4], obs[0, D.O_RDD : D.O_RDD + 4] = e, ed, rdd
        x = np.zeros(8)  # level, at rest: what the observation's state says (z does not enter)
        u = ctrl.command(obs)[0]
        kp, kd = ctrl.gains.pack()[:4], ctrl.gains.pack()[4:]
        nu = rdd - kp * e - kd * ed
        acc = D.accelerations(x, u, np.zeros(4), 0.0, p.pack())
        np.testing.assert_allclose(acc, nu, rtol=1e-12, atol=1e-12)


def test_the_synchronised_filter_is_a_unit_gain_butterworth():
    dt, fc = 1e-3, 15.0
    b0, b1, b2, a1, a2 = butterworth2(fc, dt)

    def gain(f: float) -> float:
        z = cmath.exp(-2j * math.pi * f * dt)
        return abs((b0 + b1 * z + b2 * z * z) / (1 + a1 * z + a2 * z * z))

    assert gain(0.0) == pytest.approx(1.0, rel=1e-12)
    assert gain(fc) == pytest.approx(1 / math.sqrt(2), rel=1e-9)  # -3 dB at the cut-off (prewarped)
    assert gain(10 * fc) < 0.02  # 2nd order: about -40 dB per decade above it
    with pytest.raises(ValueError, match="below the Nyquist frequency"):
        butterworth2(600.0, 1e-3)


def test_a_loss_of_effectiveness_and_a_bias_are_rejected_without_a_fault_model():
    """Nominal plant, constant reference, then a 50 % loss of effectiveness and a bias on roll
    and on thrust: INDI measures their effect in the acceleration and stays in the 0.01 band."""
    faults = FaultSchedule(
        (
            FaultEvent("phi", 2.0, 6.0, sigma=0.5, xi=0.5),
            FaultEvent("z", 3.0, 6.0, sigma=0.6, xi=-2.0),
        )
    )
    scen = make_scenario("nominal").replace(reference=Reference.constant(z=1.0), faults=faults, horizon=6.0)
    tr = simulate(INDI(scen.nominal, scen.control_dt), scen, options={"initial_state": [1.0, 0, 0, 0, 0, 0, 0, 0]})
    assert tr.reason == [""]
    late = tr.t >= 2.5
    assert np.abs(tr.error[0, late]).max() < 0.01


def test_it_completes_digital_paper_tracking_inside_the_band_before_the_first_fault():
    scen = make_scenario("paper-tracking")
    tr = simulate(INDI(scen.nominal, scen.control_dt), scen)
    assert tr.reason == [""]
    conv = trajectory_metrics(tr, ["convergence_time"])["convergence_time"][0]
    assert np.isfinite(conv).all() and conv.max() < 1.0, conv


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"omega": (1.0, 2.0, 3.0)}, "omega"),
        ({"omega": (1, 2, 3, -4)}, "omega"),
        ({"zeta": 0.0}, "zeta"),
        ({"f_cut": float("nan")}, "f_cut"),
    ],
)
def test_gains_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        INDIGains(**kwargs)


def test_a_cut_off_above_the_control_rates_nyquist_frequency_is_refused():
    with pytest.raises(ValueError, match=r"cut-off 800.0 Hz must be in \(0, 500\) Hz"):
        INDI(QuadParams(), 1e-3, gains=INDIGains(f_cut=800.0))
