"""Signals: the compiled evaluator and Signal.__call__ agree, their derivatives match finite
differences, SmoothStep is C2 and reaches its height exactly, packing and serialisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.signals import Signal, Sine, SmoothStep, pack_signals

SIGNALS = (
    Signal(offset=1.0, sines=(Sine(0.2, 0.4),)),
    Signal(sines=(Sine(0.1, 0.5, 0.3), Sine(-0.05, 3.0, 1.0))),
    Signal(offset=-0.2, steps=(SmoothStep(0.5, 1.5, 0.4), SmoothStep(2.5, 0.5, -0.3))),
    Signal(offset=0.1, sines=(Sine(0.2, 0.3),), steps=(SmoothStep(1.0, 2.0, 0.25),)),
)
PACKED = pack_signals(SIGNALS, 2, 2)


def compiled(t: float) -> np.ndarray:
    """(4, 3) value, first and second derivative from the kernel's evaluator."""
    return D.eval_signal(*PACKED, t)


def test_compiled_and_python_evaluators_agree():
    for t in np.linspace(0.0, 4.0, 161):
        py = np.stack([sig(float(t)) for sig in SIGNALS])
        np.testing.assert_allclose(compiled(float(t)), py, rtol=1e-12, atol=1e-13)


def test_call_accepts_arrays_of_times():
    t = np.linspace(0.0, 3.0, 7)
    out = SIGNALS[3](t)
    assert out.shape == (3, 7)
    for k, tk in enumerate(t):
        np.testing.assert_allclose(out[:, k], SIGNALS[3](float(tk)), rtol=1e-15)


@pytest.mark.parametrize("channel", range(4))
@pytest.mark.parametrize("t", [0.2, 0.9, 1.31, 2.2, 2.7, 3.6])
def test_derivatives_match_finite_differences(channel, t):
    h = 1e-5
    for f in (lambda s: compiled(s)[channel], SIGNALS[channel]):
        v_m, v_0, v_p = f(t - h), f(t), f(t + h)
        # First derivative from values, second from first derivatives (central differences).
        assert v_0[1] == pytest.approx((v_p[0] - v_m[0]) / (2 * h), rel=1e-6, abs=1e-8)
        assert v_0[2] == pytest.approx((v_p[1] - v_m[1]) / (2 * h), rel=1e-6, abs=1e-7)


def test_sine_term_formula():
    sig = Signal(offset=0.5, sines=(Sine(2.0, 3.0, 0.25),))
    t = 0.7
    np.testing.assert_allclose(
        sig(t), [0.5 + 2.0 * math.sin(2.35), 6.0 * math.cos(2.35), -18.0 * math.sin(2.35)], rtol=1e-14
    )


# ---------------------------------------------------------------------------------------------
# SmoothStep
# ---------------------------------------------------------------------------------------------
STEP = SmoothStep(t0=1.0, duration=2.0, height=0.7)
STEP_SIGNAL = Signal(offset=0.1, steps=(STEP,))
STEP_PACKED = pack_signals((STEP_SIGNAL, Signal(), Signal(), Signal()), 1, 1)


def step_both(t: float) -> list[np.ndarray]:
    return [STEP_SIGNAL(t), D.eval_signal(*STEP_PACKED, t)[0]]


def test_smooth_step_is_flat_outside_and_reaches_its_height_exactly():
    for v in step_both(0.0) + step_both(1.0):
        np.testing.assert_array_equal(v, [0.1, 0.0, 0.0])
    for v in step_both(3.0) + step_both(10.0):
        np.testing.assert_array_equal(v, [0.1 + 0.7, 0.0, 0.0])


@pytest.mark.parametrize("edge", [1.0, 3.0])
def test_smooth_step_is_c2_at_both_ends(edge):
    """Value, first and second derivative are continuous across t0 and t0 + duration."""
    for eps in (1e-3, 1e-5, 1e-7):
        for before, after in zip(step_both(edge - eps), step_both(edge + eps)):
            # A jump in the k-th derivative would leave a gap that does not shrink with eps.
            jump = np.abs(after - before)
            assert jump[0] <= 10 * eps
            assert jump[1] <= 10 * eps
            assert jump[2] <= 100 * eps


def test_smooth_step_midpoint_and_peak_rate():
    # Half the height at the midpoint, where the rate peaks at 15/8 height/duration.
    for v in step_both(2.0):
        np.testing.assert_allclose(v, [0.1 + 0.35, 15 / 8 * 0.7 / 2.0, 0.0], rtol=1e-12, atol=1e-14)


@given(t0=st.floats(-5, 5), duration=st.floats(1e-2, 10), height=st.floats(-3, 3), s=st.floats(0, 1))
def test_smooth_step_is_monotone_and_bounded(t0, duration, height, s):
    sig = Signal(steps=(SmoothStep(t0, duration, height),))
    v, dv, _ = sig(t0 + s * duration)
    assert min(0.0, height) - 1e-12 <= v <= max(0.0, height) + 1e-12
    assert dv * height >= 0.0


def test_smooth_step_validation():
    with pytest.raises(ValueError, match="duration must be > 0"):
        SmoothStep(0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"SmoothStep.height must be finite"):
        SmoothStep(0.0, 1.0, math.inf)
    with pytest.raises(ValueError, match=r"Sine.omega must be finite"):
        Sine(1.0, math.nan)
    with pytest.raises(TypeError, match="must be a number"):
        Sine("1", 2.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="must hold Sine"):
        Signal(sines=(SmoothStep(0, 1, 1),))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Bound, packing, serialisation
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sig", SIGNALS)
def test_bound_bounds_the_value(sig):
    values = sig(np.linspace(-10.0, 40.0, 5001))[0]
    assert np.max(np.abs(values)) <= sig.bound + 1e-12


def test_pack_signals_layout_and_padding():
    off, sines, steps = pack_signals(SIGNALS, 3, 2)
    assert off.tolist() == [1.0, 0.0, -0.2, 0.1]
    assert sines.shape == (4, 3, 3)
    assert steps.shape == (4, 2, 3)
    np.testing.assert_array_equal(sines[1, :2], [[0.1, 0.5, 0.3], [-0.05, 3.0, 1.0]])
    np.testing.assert_array_equal(sines[0, 1:], 0.0)
    np.testing.assert_array_equal(steps[2], [[0.5, 1.5, 0.4], [2.5, 0.5, -0.3]])
    # Padding is inert: a larger capacity evaluates identically.
    for t in (0.0, 1.3, 2.9):
        np.testing.assert_array_equal(D.eval_signal(off, sines, steps, t), compiled(t))


def test_pack_signals_errors():
    with pytest.raises(ValueError, match="expected 4 channel signals"):
        pack_signals(SIGNALS[:3], 2, 2)
    with pytest.raises(ValueError, match="capacity smaller"):
        pack_signals(SIGNALS, 1, 2)


@pytest.mark.parametrize("sig", SIGNALS)
def test_dict_round_trip(sig):
    assert Signal.from_dict(sig.to_dict()) == sig


def test_from_dict_accepts_a_number_and_rejects_unknown_keys():
    assert Signal.from_dict(2.5) == Signal(offset=2.5)
    with pytest.raises(ValueError, match="valid: offset, sines, steps"):
        Signal.from_dict({"offset": 1.0, "ramps": []})
