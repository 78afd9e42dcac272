"""Actuators and the action map: zero action is nominal hover, +-1 is each channel's full authority
at the rotor limit, and the model's bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import DEFAULT_MAX_ROTOR_SPEED, ActionMap, ActuatorModel
from quad_ftc_gym.params import QuadParams

NOMINAL = QuadParams()
AMAP = ActionMap.for_airframe(NOMINAL)
P = NOMINAL.pack()


def test_zero_action_is_nominal_hover():
    np.testing.assert_array_equal(AMAP.to_physical(np.zeros(4)), [NOMINAL.hover_thrust, 0.0, 0.0, 0.0])


def test_half_range_is_what_the_rotors_produce_at_their_limits():
    """a_i = +1 alone asks for the most the rotors can give on channel i at +-omega_max."""
    wmax = DEFAULT_MAX_ROTOR_SPEED**2
    all_max = D.mixer(np.full(4, wmax), P)
    assert AMAP.center[0] + AMAP.half[0] == pytest.approx(all_max[0], rel=1e-12)
    assert AMAP.half[1] == pytest.approx(D.mixer(np.array([0.0, -wmax, 0.0, wmax]), P)[1], rel=1e-12)
    assert AMAP.half[2] == pytest.approx(D.mixer(np.array([wmax, 0.0, -wmax, 0.0]), P)[2], rel=1e-12)
    assert AMAP.half[3] == pytest.approx(D.mixer(np.array([-wmax, wmax, -wmax, wmax]), P)[3], rel=1e-12)


def test_full_thrust_puts_every_rotor_at_the_limit():
    w = D.inverse_mixer(AMAP.to_physical(np.array([1.0, 0.0, 0.0, 0.0])), P)
    om, omega_t = D.rotor_speeds(w)
    np.testing.assert_allclose(om, DEFAULT_MAX_ROTOR_SPEED, rtol=1e-12)
    assert omega_t == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("channel", [1, 2, 3])
def test_a_full_torque_command_from_hover_saturates_a_rotor(channel):
    """Hover plus full torque needs more than the limit: the rotor limits, not the box, bind."""
    a = np.zeros(4)
    a[channel] = 1.0
    om, _ = D.rotor_speeds(D.inverse_mixer(AMAP.to_physical(a), P))
    assert np.max(np.abs(om)) > DEFAULT_MAX_ROTOR_SPEED


@pytest.mark.parametrize("seed", range(3))
def test_to_action_inverts_to_physical(seed):
    a = np.random.default_rng(seed).uniform(-1, 1, 4)
    np.testing.assert_allclose(AMAP.to_action(AMAP.to_physical(a)), a, rtol=1e-12, atol=1e-15)


def test_actuator_models():
    assert ActuatorModel.ideal().w_bounds() == (-math.inf, math.inf)
    lo, hi = ActuatorModel.digital().w_bounds()
    assert (lo, hi) == (-(DEFAULT_MAX_ROTOR_SPEED**2), DEFAULT_MAX_ROTOR_SPEED**2)
    conv = ActuatorModel.conventional(omega_max=1000.0, omega_min=100.0)
    assert conv.w_bounds() == (1e4, 1e6)
    assert [m.name for m in (ActuatorModel.ideal(), ActuatorModel.digital(), conv)] == [
        "ideal",
        "reversible",
        "conventional",
    ]
    with pytest.raises(ValueError, match="omega_min < omega_max"):
        ActuatorModel(True, 10.0, 5.0)
    with pytest.raises(ValueError, match="must be finite"):
        ActuatorModel(True, -math.inf, 100.0)
    with pytest.raises(ValueError, match="omega_min >= 0"):
        ActuatorModel.conventional(omega_min=-1.0)
