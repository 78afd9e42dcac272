"""References: the attitude bound below pi/2, the paper-tracking reference, steps, serialisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_ftc_gym.references import Reference
from quad_ftc_gym.signals import Signal, Sine, SmoothStep


@pytest.mark.parametrize("channel", [1, 2], ids=["phi", "theta"])
@pytest.mark.parametrize(
    "signal",
    [
        Signal(sines=(Sine(math.pi / 2, 1.0),)),
        Signal(offset=1.0, sines=(Sine(0.6, 1.0),)),
        Signal(steps=(SmoothStep(0.0, 1.0, 1.6),)),
        Signal(offset=-1.6),
    ],
)
def test_attitude_reference_must_stay_below_pi_over_2(channel, signal):
    chans = [Signal(), Signal(), Signal(), Signal()]
    chans[channel] = signal
    with pytest.raises(ValueError, match="must stay below pi/2"):
        Reference(tuple(chans))  # type: ignore[arg-type]


def test_just_below_pi_over_2_is_accepted_and_z_psi_are_unbounded():
    ok = Reference.constant(z=50.0, phi=math.pi / 2 - 1e-6, theta=-(math.pi / 2 - 1e-6), psi=10.0)
    assert ok.channels[1].offset == pytest.approx(math.pi / 2)


def test_reference_needs_four_signals():
    with pytest.raises(ValueError, match=r"4 Signals in the order \('z', 'phi', 'theta', 'psi'\)"):
        Reference((Signal(), Signal(), Signal()))  # type: ignore[arg-type]


def test_paper_tracking_reference_values():
    ref = Reference.paper_tracking()
    t = 1.7
    values = np.array([sig(t)[0] for sig in ref.channels])
    np.testing.assert_allclose(
        values,
        [1.0 + 0.2 * math.sin(0.4 * t), 0.1 * math.sin(0.5 * t), 0.1 * math.sin(0.4 * t), 0.2 * math.sin(0.3 * t)],
    )
    # Starts at zero attitude (the paper's initial attitude is then an error).
    np.testing.assert_allclose([sig(0.0)[0] for sig in ref.channels], [1.0, 0.0, 0.0, 0.0], atol=1e-15)


def test_steps_builds_smooth_setpoint_changes():
    ref = Reference.steps([0.0, 0.0, 0.0, 0.0], [("z", 1.0, 2.0, 1.5), ("psi", 0.0, 1.0, 0.3)])
    assert ref.channels[0](3.0)[0] == 1.5
    assert ref.channels[0](1.0)[0] == 0.0
    assert ref.channels[3](1.0)[0] == pytest.approx(0.3)
    with pytest.raises(ValueError, match="unknown channel 'yaw'"):
        Reference.steps([0, 0, 0, 0], [("yaw", 0.0, 1.0, 0.1)])
    with pytest.raises(ValueError, match="initial must have 4 values"):
        Reference.steps([0, 0, 0], [])


def test_dict_round_trip_and_unknown_channels():
    ref = Reference.paper_tracking()
    assert Reference.from_dict(ref.to_dict()) == ref
    assert Reference.from_dict({"z": 2.0}) == Reference.constant(z=2.0)
    with pytest.raises(ValueError, match="unknown channels"):
        Reference.from_dict({"roll": 0.1})
