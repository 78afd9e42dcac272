"""Disturbances: the paper's d(t), what the kernel adds to eq. (1), seeded random families (bounds,
band, RMS, determinism) and the constructors' errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from quad_ftc_gym import disturbances
from quad_ftc_gym import dynamics as D
from quad_ftc_gym.disturbances import (
    BandLimitedNoise,
    Disturbance,
    RandomSinusoids,
    make_disturbance,
)
from quad_ftc_gym.faults import FaultSchedule
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.signals import Signal, Sine, SmoothStep, pack_signals

TIMES = np.linspace(0.0, 3.0, 31)


def paper_by_hand(t: float) -> np.ndarray:
    w = 2 * math.pi * t
    return np.array([2.5 * math.sin(w), 2.5 * math.cos(w), 2.8 * math.sin(w), 3.2 * math.cos(w)])


def kernel_disturbance(dist: Disturbance, t: float) -> np.ndarray:
    """The disturbance the compiled step adds, through ``dynamics.exogenous``."""
    n = max(1, *(len(c.sines) for c in dist.channels))
    off, sines, _ = pack_signals(dist.channels, n, 0)
    p = QuadParams().pack()
    _, d = D.exogenous(np.full(4, 2.0e5), FaultSchedule.none().pack(), off, sines, t, p)
    return d


def test_paper_disturbance_is_section_iv():
    dist = Disturbance.paper()
    for t in TIMES:
        np.testing.assert_allclose(dist(float(t)), paper_by_hand(float(t)), atol=1e-14)


def test_kernel_adds_the_same_disturbance():
    for dist in (
        Disturbance.paper(),
        RandomSinusoids().sample(np.random.default_rng(3)),
        Disturbance.constant([1, 2, 3, 4]),
    ):
        for t in TIMES:
            np.testing.assert_allclose(kernel_disturbance(dist, float(t)), dist(float(t)), rtol=1e-12, atol=1e-13)


def test_disturbance_enters_the_accelerations_additively():
    p = QuadParams().pack()
    x = np.array([0.0, 0.1, -0.1, 0.2, 0.3, 0.2, -0.1, 0.4])
    u = np.array([20.0, 0.1, 0.2, -0.3])
    d = paper_by_hand(0.3)
    diff = D.accelerations(x, u, d, 40.0, p) - D.accelerations(x, u, np.zeros(4), 40.0, p)
    np.testing.assert_allclose(diff, d, rtol=1e-12)


def test_array_times_give_one_column_per_time():
    out = Disturbance.paper()(TIMES)
    assert out.shape == (4, len(TIMES))
    np.testing.assert_allclose(out[:, 7], paper_by_hand(float(TIMES[7])), atol=1e-14)


def test_none_and_constant():
    np.testing.assert_array_equal(Disturbance.none()(1.3), 0.0)
    np.testing.assert_array_equal(Disturbance.constant([0.1, -0.2, 0.3, 0.0])(5.0), [0.1, -0.2, 0.3, 0.0])
    with pytest.raises(ValueError, match="4 values"):
        Disturbance.constant([1.0, 2.0])


def test_disturbance_validation():
    with pytest.raises(ValueError, match="4 Signals"):
        Disturbance((Signal(), Signal()))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="steps are not supported"):
        Disturbance((Signal(steps=(SmoothStep(0, 1, 1),)), Signal(), Signal(), Signal()))


def test_dict_round_trip():
    d = Disturbance.paper()
    assert Disturbance.from_dict(d.to_dict()) == d
    with pytest.raises(ValueError, match="unknown channels"):
        Disturbance.from_dict({"x": 1.0})


# ---------------------------------------------------------------------------------------------
# Random families
# ---------------------------------------------------------------------------------------------
def test_random_sinusoids_are_seeded_and_bounded():
    src = RandomSinusoids(max_amplitude=(2.5, 2.5, 2.8, 3.2), f_min=0.2, f_max=1.5, n=3)
    a = src.sample(np.random.default_rng(0))
    assert a == src.sample(np.random.default_rng(0))
    assert a != src.sample(np.random.default_rng(1))
    for seed in range(50):
        dist = src.sample(np.random.default_rng(seed))
        for ch, (sig, amax) in enumerate(zip(dist.channels, (2.5, 2.5, 2.8, 3.2))):
            assert len(sig.sines) == 3
            assert sig.bound <= amax, ch
            for s in sig.sines:
                assert 2 * math.pi * 0.2 <= s.omega <= 2 * math.pi * 1.5
                assert 0.0 <= s.phase <= 2 * math.pi


def test_band_limited_noise_has_its_rms_and_band():
    src = BandLimitedNoise(rms=(0.5, 1.0, 0.0, 2.0), f_low=0.5, f_high=4.0, n=16)
    dist = src.sample(np.random.default_rng(7))
    assert dist == src.sample(np.random.default_rng(7))
    assert dist.channels[2].sines == ()
    # The frequency grid spans [0.5, 4] Hz with spacing 7/30 Hz, so 30 s is a common period of
    # every sine and the time average of d^2 is exactly rms^2.
    t = np.linspace(0.0, 30.0, 30 * 400, endpoint=False)
    values = dist(t)
    np.testing.assert_allclose(np.sqrt(np.mean(values**2, axis=1)), [0.5, 1.0, 0.0, 2.0], rtol=1e-6, atol=1e-12)
    # Nothing outside the band: the spectrum of each channel is zero there.
    spectrum = np.abs(np.fft.rfft(values[3])) / len(t)
    freqs = np.fft.rfftfreq(len(t), t[1] - t[0])
    outside = (freqs < 0.5 - 1e-9) | (freqs > 4.0 + 1e-9)
    assert spectrum[outside].max() < 1e-9 * spectrum.max()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: RandomSinusoids(max_amplitude=-1.0), "finite and >= 0"),
        (lambda: RandomSinusoids(f_min=2.0, f_max=1.0), "0 < f_min <= f_max"),
        (lambda: RandomSinusoids(n=0), "n must be >= 1"),
        (lambda: BandLimitedNoise(f_low=3.0, f_high=3.0), "0 < f_low < f_high"),
        (lambda: BandLimitedNoise(n=1), "n must be >= 2"),
        (lambda: BandLimitedNoise(rms=(1.0, math.nan, 1.0, 1.0)), "finite and >= 0"),
    ],
)
def test_source_validation(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_make_disturbance():
    assert make_disturbance("paper") == Disturbance.paper()
    assert make_disturbance("none") == Disturbance.none()
    assert isinstance(make_disturbance("random-sinusoids"), RandomSinusoids)
    assert isinstance(make_disturbance("band-limited"), BandLimitedNoise)
    d = {"z": {"sines": [[1.0, 2.0, 0.0]]}}
    assert make_disturbance(d) == Disturbance((Signal(sines=(Sine(1.0, 2.0),)), Signal(), Signal(), Signal()))
    with pytest.raises(
        ValueError,
        match=re.escape(f"unknown disturbance 'wind'; valid names: {sorted(disturbances._NAMED)}"),
    ):
        make_disturbance("wind")
    with pytest.raises(TypeError, match="cannot make a disturbance"):
        make_disturbance(1.0)
