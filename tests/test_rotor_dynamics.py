"""Rotors that lag their command (``actuators.RotorDynamics``, issue 12 item 1): the rotor speeds are
plant states, ``tau dOmega/dt = Omega_cmd - Omega`` with an optional acceleration limit, integrated in
the airframe's RK4."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import ActionMap, RotorDynamics
from quad_ftc_gym.batch import SimBatch, hover_rotor_speeds
from quad_ftc_gym.disturbances import Disturbance
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.settings import Setting, make_setting

ACTION = np.array([0.1, 0.02, -0.01, 0.005])


def commanded_speeds(scen, action):
    """The rotor speeds ``action`` commands on ``scen``'s plant (none of them at a limit here)."""
    u = ActionMap.for_airframe(scen.nominal).to_physical(action)
    w = D.inverse_mixer(u, scen.plant.pack())
    wmin, wmax = scen.actuator.w_bounds()
    assert np.all((wmin < w) & (w < wmax))
    return np.sign(w) * np.sqrt(np.abs(w))


def run(scen, actions, seed=0):
    """States, rotor speeds (both after each step) and info rows of one episode under ``actions``."""
    sim = SimBatch(1, scen)
    sim.reset_one(0, np.random.default_rng(seed))
    xs, rotors, infos = [sim.x[0].copy()], [sim.rotor[0].copy()], []
    for a in actions:
        sim.step(np.asarray(a)[None])
        assert sim.reason[0] == 0, D.REASONS[sim.reason[0]]
        xs.append(sim.x[0].copy())
        rotors.append(sim.rotor[0].copy())
        infos.append(sim.info[0].copy())
    return np.array(xs), np.array(rotors), np.array(infos)


def calm(tau=0.05, slew=None, **changes):
    """paper-tracking without faults or disturbance, rotors with dynamics."""
    scen = make_scenario("paper-tracking").replace(faults=FaultSchedule.none(), disturbance=Disturbance.none())
    return scen.replace(rotor=RotorDynamics(tau, slew), **changes)


def test_a_reset_starts_the_rotors_at_hover_and_the_first_step_reports_them():
    scen = calm()
    _, rotors, infos = run(scen, [np.zeros(4)])
    hover = hover_rotor_speeds(scen)
    np.testing.assert_array_equal(rotors[0], hover)
    np.testing.assert_array_equal(infos[0, D.I_ROTOR_SPEED : D.I_ROTOR_SPEED + 4], hover)
    np.testing.assert_allclose(rotors[1], hover, rtol=1e-14)  # hover commands hover


@pytest.mark.parametrize("tau", [0.0125, 0.05])
def test_the_step_response_is_the_first_order_closed_form(tau):
    scen = calm(tau)
    steps = 300
    _, rotors, infos = run(scen, [ACTION] * steps)
    t = np.arange(steps + 1) * scen.control_dt
    expected = np.stack([RotorDynamics(tau).step_response(t, w0, wc) for w0, wc in
                         zip(hover_rotor_speeds(scen), commanded_speeds(scen, ACTION))], axis=1)  # fmt: skip
    # RK4's amplification per 0.1 ms substep differs from exp(-h / tau) by (h / tau)^5 / 120:
    # over the 0.3 s, under 1e-10 of the speed change here
    np.testing.assert_allclose(rotors, expected, rtol=1e-10)
    # info reports the speeds at each step's start; the observation's Omega_t those at its end
    np.testing.assert_array_equal(infos[:, D.I_ROTOR_SPEED : D.I_ROTOR_SPEED + 4], rotors[:-1])


def test_the_slew_limit_caps_the_rotor_acceleration():
    slew = 2000.0  # rad/s^2: 2 rad/s per 1 ms control period
    scen = calm(0.05, slew)
    _, rotors, _ = run(scen, [np.array([0.6, 0.0, 0.0, 0.0])] * 200)
    change = np.diff(rotors, axis=0)
    assert np.all(np.abs(change) <= slew * scen.control_dt * (1 + 1e-12))
    # far from the command the limit binds: a straight ramp, exact under RK4
    np.testing.assert_allclose(change[:20], slew * scen.control_dt, rtol=1e-9)
    free = run(calm(0.05), [np.array([0.6, 0.0, 0.0, 0.0])] * 200)[1]
    assert np.all(free[20] > rotors[20] + 10.0)


def test_rk4_with_rotor_states_is_fourth_order():
    """The step-halving test of docs/integration.md with the rotors as states: a fixed command
    sequence replayed at 1, 2 and 4 substeps of a 20 ms control period against 64."""
    rng = np.random.default_rng(7)
    actions = rng.uniform(-0.08, 0.08, (40, 4))
    base = make_scenario("paper-tracking").replace(control_dt=0.02, horizon=1.0)

    def states(nsub):
        xs, rotors, _ = run(base.replace(n_substeps=nsub, rotor=RotorDynamics(0.05)), actions)
        return np.concatenate([xs, rotors / 100.0], axis=1)

    ref = states(64)
    errors = [float(np.max(np.abs(states(n) - ref))) for n in (1, 2, 4)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (errors, ratios)
    assert errors[0] > 1e-8  # the rotors' lag is resolved: the test measures something


def test_lagging_rotors_change_the_flight_and_fast_ones_approach_instant_ones():
    actions = [ACTION] * 300
    instant = run(calm().replace(rotor=None), actions)[0]
    lagging = run(calm(0.05), actions)[0]
    fast = run(calm(1e-4), actions)[0]
    assert np.max(np.abs(lagging - instant)) > 1e-3
    # the lag's effect is first order in tau: 1e-4 s is 1/500 of 0.05 s
    assert np.max(np.abs(fast - instant)) < 5e-3 * np.max(np.abs(lagging - instant))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"tau": -0.01}, "tau must be a time constant > 0 s, got -0.01"),
        ({"tau": 0.0}, "leave the setting's rotor at None"),
        ({"tau": float("nan")}, "tau must be"),
        ({"slew": 0.0}, "slew must be > 0 rad/s\\^2 or None"),
        ({"slew": -5.0}, "slew must be"),
    ],
)
def test_bad_rotor_dynamics_name_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RotorDynamics(**kwargs)


def test_a_time_constant_below_the_physics_step_is_refused_with_the_fix():
    with pytest.raises(ValueError, match="raise n_substeps to at least 20"):
        make_setting("digital").replace(rotor=RotorDynamics(5e-5))
    make_setting("digital").replace(rotor=RotorDynamics(1e-4))  # one substep per time constant: fine


def test_a_setting_with_rotor_dynamics_survives_a_json_round_trip():
    setting = make_setting("digital").replace(rotor=RotorDynamics(0.03, 5e4), delay=2)
    again = Setting.from_dict(json.loads(json.dumps(setting.to_dict())))
    assert again == setting
    assert again.record()["rotor"] == {"tau": 0.03, "slew": 5e4}
    assert "rotor" not in make_setting("digital").record()  # absent: old checkpoints stay valid
