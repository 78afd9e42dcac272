"""The classical PID baseline: computed torque on the nominal model, clamped integral."""

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import PID, PIDGains
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.references import Reference
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


def test_error_dynamics_are_the_placed_third_order_poles():
    """On the nominal plant, eddot = -kp e - kd edot - ki int(e) exactly (gravity, tilt and coupling
    cancelled), inside the feedback clip (none here)."""
    p = QuadParams()
    gains = PIDGains(acc_max=(np.inf,) * 4)
    w = np.asarray(gains.omega)
    ctrl = PID(p, 1e-3, gains=gains)
    ctrl.reset(1)
    ctrl.integral[:] = [0.05, -0.02, 0.01, 0.03]
    integral = ctrl.integral[0].copy()
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.uniform(-0.5, 0.5, 4), rng.uniform(-1, 1, 4)])
    obs = np.zeros((1, D.OBS_DIM))
    obs[0, :8] = x
    obs[0, 20:28] = x
    u = ctrl.command(obs)[0]
    acc = D.accelerations(x, u, np.zeros(4), 0.0, p.pack())
    np.testing.assert_allclose(acc, -3 * w**2 * x[:4] - 3 * w * x[4:] - w**3 * integral, rtol=1e-12, atol=1e-12)


def test_regulates_the_nominal_plant_and_clamps_its_integral():
    scen = make_scenario("nominal").replace(reference=Reference.constant(z=1.0), horizon=10.0)
    ctrl = PID(scen.nominal, scen.control_dt, gains=PIDGains(i_max=(0.05, 0.01, 0.01, 0.01)))
    tr = simulate(ctrl, scen, options={"initial_state": [0.0, 0.3, -0.2, 0.4, 0, 0, 0, 0]})
    assert tr.reason == [""]
    assert np.abs(tr.error[0, -1]).max() < 1e-3
    assert np.all(np.abs(ctrl.integral) <= np.array([0.05, 0.01, 0.01, 0.01]) + 1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"omega": (1.0, 2.0, 3.0)}, "omega"),
        ({"omega": (1, 2, 3, -4)}, "omega"),
        ({"i_max": (1, 1, 1, -1)}, "i_max"),
        ({"omega": (1e200,) * 4}, r"omega = .* must be 4 numbers in \[1e-09, 1e\+09\]"),  # omega cubed overflows
    ],
)
def test_gains_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PIDGains(**kwargs)


def test_the_clip_holds_and_the_integral_does_not_wind_up_into_it():
    """A large constant error: the feedback acceleration is the clip, and the integral only moves
    in the direction that brings the feedback back inside it."""
    p = QuadParams()
    ctrl = PID(p, 1e-3, gains=PIDGains(acc_max=(5.0, 5.0, 5.0, 5.0)))
    ctrl.reset(1)
    obs = np.zeros((1, D.OBS_DIM))
    obs[0, D.O_E : D.O_E + 4] = [-1.0, 0.5, -0.5, 0.5]  # raw feedback far beyond +-5 on every channel
    f, b = D.control_affine(np.zeros(8), 0.0, p.pack())
    for _ in range(50):
        u = ctrl.command(obs.astype(np.float32))[0]
        np.testing.assert_allclose(b * u + f, [5.0, -5.0, 5.0, -5.0], rtol=1e-12)  # +-acc_max
    np.testing.assert_array_equal(ctrl.integral, 0.0)  # e pushes raw further into the clip: frozen
    # A small positive error with an integral that drives the feedback into the upper clip:
    # integrating the error lowers the feedback, so it goes on.
    obs[0, D.O_E : D.O_E + 4] = 0.01
    ctrl.integral[:] = -0.05
    ctrl.command(obs.astype(np.float32))
    np.testing.assert_allclose(ctrl.integral[0], -0.05 + 1e-3 * 0.01, rtol=1e-9)


@pytest.mark.parametrize("setting", ["digital", "ideal"])
def test_every_channel_enters_the_band_on_paper_tracking(setting):
    """Issue 11: with the default gains the PID converges on every channel before the first fault
    (altitude and yaw never did with the first defaults)."""
    from quad_ftc_gym.metrics import trajectory_metrics

    scen = make_scenario("paper-tracking", setting)
    tr = simulate(PID(scen.nominal, scen.control_dt), scen, record_every=1 if setting == "digital" else 10)
    assert tr.reason == [""]
    conv = trajectory_metrics(tr, ["convergence_time"])["convergence_time"][0]
    assert np.isfinite(conv).all() and conv.max() < 2.0, conv
