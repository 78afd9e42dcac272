"""External disturbances d_i of eq. (1): accelerations added to each channel [m/s^2, rad/s^2].

A :class:`Disturbance` is fixed data (a constant plus sums of sines per channel). Random families
(seeded random sinusoids, band-limited noise) are *sources*: frozen descriptions whose
``sample(rng)`` draws a :class:`Disturbance` from the env's ``np_random``. Band-limited noise is
realised as a random-phase multisine (equal-amplitude sines on a frequency grid inside the band),
which is exactly band-limited, reproducible from the seed, and evaluated by the same compiled code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.signals import ChannelSignals, Signal, Sine

__all__ = ["Disturbance", "DisturbanceSource", "RandomSinusoids", "BandLimitedNoise", "make_disturbance"]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Disturbance(ChannelSignals):
    """Per-channel disturbance signals in the order (z, phi, theta, psi)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if any(c.steps for c in self.channels):
            raise ValueError("Disturbance signals are constants plus sines; steps are not supported")

    @classmethod
    def none(cls) -> Disturbance:
        return cls((Signal(), Signal(), Signal(), Signal()))

    @classmethod
    def paper(cls) -> Disturbance:
        """Section IV: d = [2.5 sin(2 pi t), 2.5 cos(2 pi t), 2.8 sin(2 pi t), 3.2 cos(2 pi t)]."""
        half_pi = math.pi / 2
        return cls(
            (
                Signal(sines=(Sine(2.5, TWO_PI),)),
                Signal(sines=(Sine(2.5, TWO_PI, half_pi),)),
                Signal(sines=(Sine(2.8, TWO_PI),)),
                Signal(sines=(Sine(3.2, TWO_PI, half_pi),)),
            )
        )

    @classmethod
    def constant(cls, values: Sequence[float]) -> Disturbance:
        if len(values) != 4:
            raise ValueError(f"constant disturbance needs 4 values in the order {CHANNELS}")
        return cls(tuple(Signal(offset=float(v)) for v in values))  # type: ignore[arg-type]

    def sample(self, rng: np.random.Generator) -> Disturbance:
        """A fixed disturbance is its own source."""
        return self

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Values (4,) + shape(t) at ``t``."""
        return np.stack([sig(t)[0] for sig in self.channels])


class DisturbanceSource(Protocol):
    def sample(self, rng: np.random.Generator) -> Disturbance: ...


def _amplitudes(value: float | Sequence[float], what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (4,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{what} must be finite and >= 0 per channel, got {value!r}")
    return arr


@dataclass(frozen=True)
class RandomSinusoids:
    """Seeded random sinusoids: per channel ``n`` sines with amplitudes uniform in
    [0, max_amplitude], frequencies uniform in [f_min, f_max] Hz and uniform phases."""

    max_amplitude: float | tuple[float, float, float, float] = (2.5, 2.5, 2.8, 3.2)
    f_min: float = 0.1
    f_max: float = 2.0
    n: int = 2

    def __post_init__(self) -> None:
        _amplitudes(self.max_amplitude, "RandomSinusoids.max_amplitude")
        if not (0 < self.f_min <= self.f_max) or not math.isfinite(self.f_max):
            raise ValueError(f"RandomSinusoids needs 0 < f_min <= f_max, got {self.f_min}, {self.f_max}")
        if self.n < 1:
            raise ValueError(f"RandomSinusoids.n must be >= 1, got {self.n}")

    def sample(self, rng: np.random.Generator) -> Disturbance:
        amax = _amplitudes(self.max_amplitude, "max_amplitude")
        chans = []
        for ch in range(4):
            amp = rng.uniform(0.0, amax[ch], self.n) / self.n
            freq = rng.uniform(self.f_min, self.f_max, self.n)
            phase = rng.uniform(0.0, TWO_PI, self.n)
            chans.append(Signal(sines=tuple(Sine(a, TWO_PI * f, p) for a, f, p in zip(amp, freq, phase))))
        return Disturbance(tuple(chans))  # type: ignore[arg-type]


@dataclass(frozen=True)
class BandLimitedNoise:
    """Band-limited noise with a given RMS per channel, as a random-phase multisine.

    ``n`` sines of equal amplitude ``rms * sqrt(2 / n)`` on an even grid of frequencies in
    [f_low, f_high] Hz with independent uniform phases: a flat spectrum inside the band, nothing
    outside it, RMS exactly ``rms`` on average over time.
    """

    rms: float | tuple[float, float, float, float] = (0.5, 0.5, 0.5, 0.5)
    f_low: float = 0.1
    f_high: float = 5.0
    n: int = 16

    def __post_init__(self) -> None:
        _amplitudes(self.rms, "BandLimitedNoise.rms")
        if not (0 < self.f_low < self.f_high) or not math.isfinite(self.f_high):
            raise ValueError(f"BandLimitedNoise needs 0 < f_low < f_high, got {self.f_low}, {self.f_high}")
        if self.n < 2:
            raise ValueError(f"BandLimitedNoise.n must be >= 2, got {self.n}")

    def sample(self, rng: np.random.Generator) -> Disturbance:
        rms = _amplitudes(self.rms, "rms")
        freq = np.linspace(self.f_low, self.f_high, self.n)
        chans = []
        for ch in range(4):
            amp = rms[ch] * math.sqrt(2.0 / self.n)
            phase = rng.uniform(0.0, TWO_PI, self.n)
            chans.append(Signal(sines=tuple(Sine(amp, TWO_PI * f, p) for f, p in zip(freq, phase)) if amp else ()))
        return Disturbance(tuple(chans))  # type: ignore[arg-type]


_NAMED: dict[str, Any] = {
    "none": Disturbance.none,
    "paper": Disturbance.paper,
    "random-sinusoids": RandomSinusoids,
    "band-limited": BandLimitedNoise,
}


def make_disturbance(spec: Any) -> Disturbance | DisturbanceSource:
    """A disturbance or source from a name, a dict (see ``Disturbance.to_dict``) or an instance."""
    if isinstance(spec, (Disturbance, RandomSinusoids, BandLimitedNoise)):
        return spec
    if isinstance(spec, str):
        if spec not in _NAMED:
            raise ValueError(f"unknown disturbance {spec!r}; valid names: {sorted(_NAMED)}")
        return _NAMED[spec]()
    if isinstance(spec, Mapping):
        return Disturbance.from_dict(spec)
    if hasattr(spec, "sample"):
        return spec  # a user-defined source
    raise TypeError(f"cannot make a disturbance from {spec!r}: pass a name {sorted(_NAMED)}, a dict or a Disturbance")
