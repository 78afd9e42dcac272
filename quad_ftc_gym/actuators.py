"""Actuator model and the action map.

Rotors are limited in *speed*; thrust and torques follow through the mixer (2), so saturation
happens where it does on a real vehicle, per rotor, and couples the channels. The default digital
airframe has reversible ("3D") rotors, |Omega| <= 1400 rad/s (39.2 N per rotor). Why reversible, and
why this limit, is derived in ``docs/actuators.md``: with l = 0.2 m and Ix = Iy = 1.25 kg m^2 the
paper's disturbances need negative rotor thrust at hover, so a conventional quadrotor with these
parameters cannot reject them at all. ``ActuatorModel.conventional()`` gives that airframe for
anyone who wants to see it fail; ``ActuatorModel.ideal()`` removes every limit (the paper's
continuous-time setting).

The action map is one affine map per channel, ``u_cmd = center + half * a`` with ``a`` in
[-1, 1]^4: ``center`` is level hover of the *nominal* model (m g, 0, 0, 0) and ``half`` the
authority of each channel alone at the default rotor limit. Digital actuators clip ``a`` to the box
and the rotor speeds to their limits; ideal actuators apply any finite ``a`` as given.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from quad_ftc_gym.params import QuadParams

__all__ = ["ActuatorModel", "ActionMap", "RotorDynamics", "DEFAULT_MAX_ROTOR_SPEED", "DEFAULT_ROTOR_TAU"]

#: Default rotor speed limit [rad/s] (13,400 rpm): 39.2 N per rotor with bT = 2e-5 N s^2 (docs/actuators.md).
DEFAULT_MAX_ROTOR_SPEED = 1400.0
#: Default rotor time constant [s] of the realistic setting: PX4 SIH's ``SIH_T_TAU`` default and the
#: 47.8 ms identified for a 3DR Iris with its ESCs in Paparazzi's INDI airframe (docs/actuators.md).
DEFAULT_ROTOR_TAU = 0.05


@dataclass(frozen=True)
class ActuatorModel:
    """Rotor speed limits.

    Attributes
    ----------
    limited : bool
        False: ideal actuators, no limit anywhere (``omega_*`` ignored).
    omega_min, omega_max : float
        Signed rotor speed range [rad/s]; ``omega_min = -omega_max`` for reversible rotors,
        ``>= 0`` for conventional ones.
    """

    limited: bool = True
    omega_min: float = -DEFAULT_MAX_ROTOR_SPEED
    omega_max: float = DEFAULT_MAX_ROTOR_SPEED

    def __post_init__(self) -> None:
        if self.limited:
            if not (math.isfinite(self.omega_min) and math.isfinite(self.omega_max)):
                raise ValueError(
                    "ActuatorModel: rotor speed limits must be finite (use ActuatorModel.ideal() for none)"
                )
            if not (self.omega_max > 0 and self.omega_min < self.omega_max):
                raise ValueError(
                    f"ActuatorModel: need omega_min < omega_max and omega_max > 0 rad/s, got [{self.omega_min}, {self.omega_max}]"
                )

    @classmethod
    def ideal(cls) -> ActuatorModel:
        return cls(limited=False)

    @classmethod
    def digital(cls, omega_max: float = DEFAULT_MAX_ROTOR_SPEED) -> ActuatorModel:
        """Reversible rotors limited to |Omega| <= omega_max (the default)."""
        return cls(True, -omega_max, omega_max)

    @classmethod
    def conventional(cls, omega_max: float = DEFAULT_MAX_ROTOR_SPEED, omega_min: float = 0.0) -> ActuatorModel:
        """Rotors that spin one way only, omega_min <= Omega <= omega_max."""
        if omega_min < 0:
            raise ValueError("a conventional rotor has omega_min >= 0; use digital() for reversible rotors")
        return cls(True, omega_min, omega_max)

    @property
    def name(self) -> str:
        if not self.limited:
            return "ideal"
        return "reversible" if self.omega_min < 0 else "conventional"

    def w_bounds(self) -> tuple[float, float]:
        """Bounds of the signed squared speed w = Omega |Omega| [rad^2/s^2]."""
        if not self.limited:
            return -math.inf, math.inf
        return self.omega_min * abs(self.omega_min), self.omega_max * abs(self.omega_max)

    def to_dict(self) -> dict[str, object]:
        return {"limited": self.limited, "omega_min": self.omega_min, "omega_max": self.omega_max}


@dataclass(frozen=True)
class ActionMap:
    """``u_cmd = center + half * a`` per channel (z, phi, theta, psi) [N, N m, N m, N m]."""

    center: tuple[float, float, float, float]
    half: tuple[float, float, float, float]

    @classmethod
    def for_airframe(cls, nominal: QuadParams, max_rotor_speed: float = DEFAULT_MAX_ROTOR_SPEED) -> ActionMap:
        """Hover of the nominal model at ``a = 0``; ``a_i = +1`` alone is the full authority of channel
        i at rotor speed ``max_rotor_speed``: thrust 4 T_max - m g above hover, torques 2 l T_max
        (roll, pitch) and 4 (cD/bT) T_max (yaw), with T_max = bT max_rotor_speed^2."""
        t_max = nominal.bT * max_rotor_speed**2
        return cls(
            center=(nominal.hover_thrust, 0.0, 0.0, 0.0),
            half=(
                4 * t_max - nominal.hover_thrust,
                2 * nominal.l * t_max,
                2 * nominal.l * t_max,
                4 * nominal.yaw_arm * t_max,
            ),
        )

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        return np.asarray(self.center) + np.asarray(self.half) * np.asarray(action, dtype=float)

    def to_action(self, u: np.ndarray) -> np.ndarray:
        """The (float64) action that commands ``u``; controllers use it to emit actions."""
        return (np.asarray(u, dtype=float) - np.asarray(self.center)) / np.asarray(self.half)


@dataclass(frozen=True)
class RotorDynamics:
    """Rotors that take time to change speed: ``tau dOmega/dt = Omega_cmd - Omega`` per rotor, the
    commanded speed ``Omega_cmd`` already within the :class:`ActuatorModel` limits, the rotor
    acceleration limited to ``slew``. The rotor speeds are states of the plant, integrated in the
    same RK4 as the airframe (``dynamics._rk4_rotors``); a reset starts them at the speeds of
    the action 0 (hover).

    Attributes
    ----------
    tau : float
        Time constant [s], > 0 (``Setting(rotor=None)``: no rotor dynamics). Default 0.05 s
        (``DEFAULT_ROTOR_TAU``; sources in docs/actuators.md).
    slew : float or None
        Largest rotor acceleration abs(dOmega/dt) [rad/s^2], > 0; ``None`` (the default, as
        PX4's ``MOT_SLEW_MAX`` and ArduPilot's ``MOT_SLEW_UP_TIME``): no limit.
    """

    tau: float = DEFAULT_ROTOR_TAU
    slew: float | None = None

    def __post_init__(self) -> None:
        if (
            isinstance(self.tau, bool)
            or not isinstance(self.tau, (int, float))
            or not (math.isfinite(self.tau) and self.tau > 0)
        ):
            raise ValueError(
                f"RotorDynamics: tau must be a time constant > 0 s, got {self.tau!r} "
                "(for rotors without dynamics leave the setting's rotor at None)"
            )
        if self.slew is not None and (
            isinstance(self.slew, bool)
            or not isinstance(self.slew, (int, float))
            or not (self.slew > 0 and not math.isnan(self.slew))
        ):
            raise ValueError(f"RotorDynamics: slew must be > 0 rad/s^2 or None (no limit), got {self.slew!r}")
        object.__setattr__(self, "tau", float(self.tau))
        if self.slew is not None:
            object.__setattr__(self, "slew", None if math.isinf(self.slew) else float(self.slew))

    def step_response(self, t: np.ndarray, omega0: float, omega_cmd: float) -> np.ndarray:
        """The closed-form speed after a step of the command at t = 0 (no slew limit)."""
        return omega_cmd + (omega0 - omega_cmd) * np.exp(-np.asarray(t, dtype=float) / self.tau)

    def to_dict(self) -> dict[str, object]:
        return {"tau": self.tau, "slew": self.slew}

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> RotorDynamics:
        names = {f.name for f in dataclasses.fields(cls)}
        if set(d) - names:
            raise ValueError(f"unknown RotorDynamics field(s) {sorted(set(d) - names)}; fields: {sorted(names)}")
        return cls(**d)  # type: ignore[arg-type]
