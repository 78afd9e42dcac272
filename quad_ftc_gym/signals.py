"""Smooth scalar signals of time: a constant, sums of sines and C2 (quintic) steps.

References, disturbances and time-varying loss-of-effectiveness profiles are all built from these,
and all are evaluated by one compiled function (``dynamics._signal3``) with analytic first and
second derivatives. A :class:`Signal` is small, frozen, validated data that serialises to JSON.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from typing_extensions import Self

from quad_ftc_gym.channels import CHANNELS

__all__ = ["Sine", "SmoothStep", "Signal", "ChannelSignals", "pack_signals"]


def _finite(owner: str, name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{owner}.{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Sine:
    """``amplitude * sin(omega * t + phase)``; omega in rad/s, phase in rad."""

    amplitude: float
    omega: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "phase"):
            object.__setattr__(self, name, _finite("Sine", name, getattr(self, name)))


@dataclass(frozen=True)
class SmoothStep:
    """A C2 transition by ``height`` from ``t0`` to ``t0 + duration`` [s].

    Uses the quintic ``10 s^3 - 15 s^4 + 6 s^5`` of ``s = (t - t0) / duration``, whose first and
    second derivatives vanish at both ends, so a reference built from it is twice differentiable.
    """

    t0: float
    duration: float
    height: float

    def __post_init__(self) -> None:
        for name in ("t0", "duration", "height"):
            object.__setattr__(self, name, _finite("SmoothStep", name, getattr(self, name)))
        if self.duration <= 0:
            raise ValueError(f"SmoothStep.duration must be > 0 s, got {self.duration}")


@dataclass(frozen=True)
class Signal:
    """``offset + sum(sines) + sum(steps)`` as a function of time."""

    offset: float = 0.0
    sines: tuple[Sine, ...] = field(default_factory=tuple)
    steps: tuple[SmoothStep, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _finite("Signal", "offset", self.offset))
        object.__setattr__(self, "sines", tuple(self.sines))
        object.__setattr__(self, "steps", tuple(self.steps))
        for s in self.sines:
            if not isinstance(s, Sine):
                raise TypeError(f"Signal.sines must hold Sine terms, got {s!r}")
        for st in self.steps:
            if not isinstance(st, SmoothStep):
                raise TypeError(f"Signal.steps must hold SmoothStep terms, got {st!r}")

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Value, first and second derivative at ``t``: array of shape ``(3,) + shape(t)``."""
        t = np.asarray(t, dtype=float)
        v = np.full(t.shape, self.offset)
        dv = np.zeros(t.shape)
        ddv = np.zeros(t.shape)
        for s in self.sines:
            arg = s.omega * t + s.phase
            v = v + s.amplitude * np.sin(arg)
            dv = dv + s.amplitude * s.omega * np.cos(arg)
            ddv = ddv - s.amplitude * s.omega**2 * np.sin(arg)
        for st in self.steps:
            tau = np.clip((t - st.t0) / st.duration, 0.0, 1.0)
            v = v + st.height * tau**3 * (10 - 15 * tau + 6 * tau**2)
            dv = dv + st.height * 30 * tau**2 * (1 - tau) ** 2 / st.duration
            ddv = ddv + st.height * 60 * tau * (1 - 3 * tau + 2 * tau**2) / st.duration**2
        return np.stack([v, dv, ddv])

    @property
    def bound(self) -> float:
        """An upper bound of ``|value|`` over all time."""
        return abs(self.offset) + sum(abs(s.amplitude) for s in self.sines) + sum(abs(s.height) for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        return {
            "offset": self.offset,
            "sines": [[s.amplitude, s.omega, s.phase] for s in self.sines],
            "steps": [[s.t0, s.duration, s.height] for s in self.steps],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | float) -> Signal:
        if isinstance(data, (int, float)):
            return cls(offset=float(data))
        unknown = set(data) - {"offset", "sines", "steps"}
        if unknown:
            raise ValueError(f"Signal got unknown keys {sorted(unknown)}; valid: offset, sines, steps")
        return cls(
            offset=data.get("offset", 0.0),
            sines=tuple(Sine(*row) for row in data.get("sines", ())),
            steps=tuple(SmoothStep(*row) for row in data.get("steps", ())),
        )


@dataclass(frozen=True)
class ChannelSignals:
    """One :class:`Signal` per channel, in the order (z, phi, theta, psi); base of references and
    disturbances (validation and the JSON form live here once)."""

    channels: tuple[Signal, Signal, Signal, Signal]

    def __post_init__(self) -> None:
        chans = tuple(self.channels)
        if len(chans) != 4 or not all(isinstance(c, Signal) for c in chans):
            raise ValueError(f"{type(self).__name__} needs 4 Signals in the order {CHANNELS}, got {self.channels!r}")
        object.__setattr__(self, "channels", chans)

    def to_dict(self) -> dict[str, Any]:
        return {name: sig.to_dict() for name, sig in zip(CHANNELS, self.channels)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Self:
        unknown = set(data) - set(CHANNELS)
        if unknown:
            raise ValueError(f"{cls.__name__} got unknown channels {sorted(unknown)}; valid: {CHANNELS}")
        return cls(tuple(Signal.from_dict(data.get(name, 0.0)) for name in CHANNELS))  # type: ignore[arg-type]


def pack_signals(signals: Sequence[Signal], n_sines: int, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pack four channel signals into the arrays the kernels read.

    Returns ``offset`` (4,), ``sines`` (4, n_sines, 3) rows ``(amplitude, omega, phase)`` and
    ``steps`` (4, n_steps, 3) rows ``(t0, duration, height)``; unused rows are zero (ignored).
    """
    if len(signals) != 4:
        raise ValueError(f"expected 4 channel signals (z, phi, theta, psi), got {len(signals)}")
    offset = np.zeros(4)
    sines = np.zeros((4, max(n_sines, 1), 3))
    steps = np.zeros((4, max(n_steps, 1), 3))
    steps[:, :, 1] = 1.0  # a harmless duration for the padding rows
    for ch, sig in enumerate(signals):
        if len(sig.sines) > n_sines or len(sig.steps) > n_steps:
            raise ValueError("pack_signals: capacity smaller than the signal")
        offset[ch] = sig.offset
        for k, s in enumerate(sig.sines):
            sines[ch, k] = (s.amplitude, s.omega, s.phase)
        for k, st in enumerate(sig.steps):
            steps[ch, k] = (st.t0, st.duration, st.height)
    return offset, sines, steps
