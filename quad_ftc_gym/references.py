"""Reference trajectories for (z, phi, theta, psi): constant setpoints and smooth C2 trajectories.

A reference gives each channel a :class:`~quad_ftc_gym.signals.Signal`, so its first and second
derivatives (which the controllers need, eq. (12)) are analytic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.signals import ChannelSignals, Signal, Sine, SmoothStep

__all__ = ["Reference"]


@dataclass(frozen=True)
class Reference(ChannelSignals):
    """One C2 signal per channel, in the order (z [m], phi, theta, psi [rad])."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, sig in zip(CHANNELS[1:3], self.channels[1:3]):
            if sig.bound >= math.pi / 2:
                raise ValueError(
                    f"Reference for {name} can reach {sig.bound:.3f} rad; it must stay below pi/2 "
                    "(the model is singular at 90 degrees of roll or pitch)"
                )

    @classmethod
    def constant(cls, z: float = 0.0, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0) -> Reference:
        """Constant setpoints [m, rad, rad, rad]."""
        return cls(tuple(Signal(offset=v) for v in (z, phi, theta, psi)))  # type: ignore[arg-type]

    @classmethod
    def paper_tracking(cls) -> Reference:
        """Our reference for the tracking figures (3-5) and Table I; the paper does not give one.

        Attitude: slow sinusoids starting at zero, phi_d = 0.1 sin(0.5 t), theta_d = 0.1 sin(0.4 t),
        psi_d = 0.2 sin(0.3 t) [rad]. Altitude: a time-varying reference z_d = 1 + 0.2 sin(0.4 t) [m]
        from the paper's z(0) = 0, so every channel starts with an error (the paper's initial state
        [pi/21, -pi/20, 0, 0]) and Table I's convergence times are meaningful.
        """
        return cls(
            (
                Signal(offset=1.0, sines=(Sine(0.2, 0.4),)),
                Signal(sines=(Sine(0.1, 0.5),)),
                Signal(sines=(Sine(0.1, 0.4),)),
                Signal(sines=(Sine(0.2, 0.3),)),
            )
        )

    @classmethod
    def steps(cls, initial: Sequence[float], changes: Sequence[tuple[str, float, float, float]]) -> Reference:
        """Setpoints ``initial`` with smooth steps ``(channel, t0 [s], duration [s], height)``."""
        if len(initial) != 4:
            raise ValueError(f"initial must have 4 values in the order {CHANNELS}")
        per: list[list[SmoothStep]] = [[], [], [], []]
        for name, t0, dur, height in changes:
            if name not in CHANNELS:
                raise ValueError(f"unknown channel {name!r}; valid channels: {CHANNELS}")
            per[CHANNELS.index(name)].append(SmoothStep(t0, dur, height))
        return cls(tuple(Signal(offset=v, steps=tuple(s)) for v, s in zip(initial, per)))  # type: ignore[arg-type]
