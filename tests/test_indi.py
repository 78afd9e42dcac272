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
        kp, kd = ctrl.gains.pack()[:4], ctrl.gains.pack()[4:8]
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
        ({"omega": (1e200,) * 4}, r"omega = .* must be 4 numbers in \[1e-09, 1e\+09\]"),  # NaN commands
    ],
)
def test_gains_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        INDIGains(**kwargs)


def test_a_cut_off_above_the_control_rates_nyquist_frequency_is_refused():
    with pytest.raises(ValueError, match=r"cut-off 800.0 Hz must be in \(0, 500\) Hz"):
        INDI(QuadParams(), 1e-3, gains=INDIGains(f_cut=800.0))


@pytest.mark.parametrize("delay, tau", [(0, 0.0), (1, 0.0), (3, 0.0), (1, 0.05), (2, 0.02)])
def test_the_modelled_applied_input_is_the_delayed_command_through_a_first_order_lag(delay, tau):
    """After each step the model holds what the vehicle applied over it: the command of ``delay``
    periods before (hover before the first), clipped to the box, through the lag
    ``tau du/dt = u_cmd - u`` held over a period (exact: ``1 - exp(-dt / tau)`` of the gap)."""
    p, dt = QuadParams(), 1e-3
    ctrl = INDI(p, dt, gains=INDIGains(actuator_tau=tau, delay=delay))
    ctrl.reset(1)
    lo = np.asarray(ctrl.action_map.center) - np.asarray(ctrl.action_map.half)
    hi = np.asarray(ctrl.action_map.center) + np.asarray(ctrl.action_map.half)
    rng = np.random.default_rng(1)
    sent: list[np.ndarray] = []
    model = np.asarray(ctrl.action_map.center, dtype=float).copy()
    lag = 1.0 if tau == 0 else 1.0 - math.exp(-dt / tau)
    for k in range(40):
        obs = np.zeros((1, D.OBS_DIM))
        obs[0, D.O_E : D.O_E + 4] = rng.uniform(-0.3, 0.3, 4)  # large errors: some commands clip
        obs[0, D.O_QD : D.O_QD + 4] = rng.uniform(-1, 1, 4)
        arrived = np.clip(sent[k - 1 - delay], lo, hi) if k - 1 - delay >= 0 else np.asarray(ctrl.action_map.center)
        model = arrived if tau == 0 else model + lag * (arrived - model)
        sent.append(ctrl.command(obs)[0].copy())
        np.testing.assert_allclose(ctrl.state.u_act[0], model, rtol=1e-12, atol=1e-9)
    assert any((s < lo).any() or (s > hi).any() for s in sent)  # the clip was exercised


def test_bad_actuator_model_values_are_refused_with_the_value():
    with pytest.raises(ValueError, match=r"actuator_tau = -0\.01"):
        INDIGains(actuator_tau=-0.01)
    with pytest.raises(ValueError, match=r"delay = 1\.5"):
        INDIGains(delay=1.5)  # type: ignore[arg-type]


def test_for_the_realistic_setting_it_models_the_rotors_and_flies_where_the_default_gains_crash():
    """The default gains assume rotors that act at once: with 50 ms rotors and a period of delay
    they crash. ``INDI.for_scenario`` models both and keeps its poles at 1 / (2 tau) = 10 rad/s."""
    scen = make_scenario("heldout-faults", "realistic").replace(horizon=20.0)
    gains = INDI.gains_for(scen)
    assert gains.actuator_tau == 0.05 and gains.delay == 1 and gains.omega == (10.0,) * 4
    assert INDI.gains_for(make_scenario("paper-tracking", "digital")) == INDIGains()
    seeds = [0, 1, 2, 3]
    tuned = simulate(INDI.for_scenario(scen), scen, seeds=seeds)
    assert tuned.reason == [""] * len(seeds)
    default = simulate(INDI(scen.nominal, scen.control_dt), scen, seeds=seeds)
    assert any(default.reason)
