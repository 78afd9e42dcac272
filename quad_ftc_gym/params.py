"""Quadrotor parameters: the airframe, its model uncertainty and the plant/nominal split.

Every number carries its unit and its source. The paper (Ranjan & Kumari, "Neural Network-Based
Predefined-Time Robust Control for Quadrotors with Actuator Faults") takes its airframe "from [10]",
which is not available; we use the widely used benchmark set of Xu & Ozguner-type studies for the
rigid body and *assume* the rotor coefficients (see ``docs/conventions.md`` and
``docs/actuators.md`` for why each assumed value is what it is).

The plant a simulation integrates is ``nominal.perturbed(uncertainty)``; a controller is only ever
given the nominal :class:`QuadParams` (the prior/truth split of safe-control-gym).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["QuadParams", "Uncertainty", "PAPER_UNCERTAINTY", "NO_UNCERTAINTY", "N_PARAMS"]

#: Length of the packed parameter vector handed to the compiled kernels (see :meth:`QuadParams.pack`).
N_PARAMS = 11


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"QuadParams.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class QuadParams:
    """Rigid-body and rotor parameters of eqs. (1)-(2).

    Attributes
    ----------
    m : float
        Mass [kg]. Source: benchmark set (Xu & Ozguner 2006-type), NOTES section 1.
    l : float
        Arm length, centre to rotor axis [m]. Source: benchmark set.
    Ix, Iy, Iz : float
        Principal moments of inertia [kg m^2]. Source: benchmark set.
    kt : float
        Translational drag coefficient of the z channel [N s/m]. Source: benchmark set.
    kr : float
        Rotational drag coefficient [N m s/rad]. Source: benchmark set.
    g : float
        Gravitational acceleration [m/s^2]. Standard value.
    bT : float
        Rotor thrust coefficient, thrust = bT * Omega^2 [N s^2/rad^2]. Assumed: gives a hover
        rotor speed of 495 rad/s (4730 rpm), typical of a 10-inch propeller.
    cD : float
        Rotor yaw-torque coefficient, reaction torque = cD * Omega^2 [N m s^2/rad^2]. The paper
        calls c_D a ratio, which would make u4 not a torque; we read it as a torque coefficient
        (NOTES section 1). Assumed: cD / bT = 1 m, so the yaw channel has authority over the
        paper's yaw disturbance (3.2 rad/s^2 * Iz = 8 N m); see ``docs/actuators.md``.
    Ir : float
        Rotor (motor + propeller) inertia about its spin axis [kg m^2]. Assumed: 6e-5, the order of
        the OS4 quadrotor of Bouabdallah & Siegwart (2007).
    """

    m: float = 2.0
    l: float = 0.2
    Ix: float = 1.25
    Iy: float = 1.25
    Iz: float = 2.5
    kt: float = 0.01
    kr: float = 0.012
    g: float = 9.81
    bT: float = 2.0e-5
    cD: float = 2.0e-5
    Ir: float = 6.0e-5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("kt", "kr"):
                if not (math.isfinite(value) and value >= 0):
                    raise ValueError(f"QuadParams.{f.name} must be finite and >= 0, got {value!r}")
            else:
                _positive(f.name, value)

    # Derived values are properties, never stored defaults.
    @property
    def hover_thrust(self) -> float:
        """Total thrust that holds level hover, m g [N]."""
        return self.m * self.g

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at level hover with four equal rotors [rad/s]."""
        return math.sqrt(self.hover_thrust / (4.0 * self.bT))

    @property
    def yaw_arm(self) -> float:
        """Yaw torque per newton of thrust difference, cD / bT [m]."""
        return self.cD / self.bT

    @property
    def inertia(self) -> np.ndarray:
        """(Ix, Iy, Iz) [kg m^2]."""
        return np.array([self.Ix, self.Iy, self.Iz])

    def perturbed(self, uncertainty: Uncertainty) -> QuadParams:
        """The plant: these (nominal) parameters changed additively by ``uncertainty``."""
        return dataclasses.replace(
            self,
            Ix=self.Ix + uncertainty.dIx,
            Iy=self.Iy + uncertainty.dIy,
            Iz=self.Iz + uncertainty.dIz,
            kt=self.kt + uncertainty.dkt,
            kr=self.kr + uncertainty.dkr,
            m=self.m + uncertainty.dm,
        )

    def pack(self) -> np.ndarray:
        """Parameters as the float64 vector the compiled kernels read.

        Order: m, l, Ix, Iy, Iz, kt, kr, g, bT, cD, Ir (index constants in ``dynamics``).
        """
        return np.array(
            [self.m, self.l, self.Ix, self.Iy, self.Iz, self.kt, self.kr, self.g, self.bT, self.cD, self.Ir],
            dtype=np.float64,
        )

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Uncertainty:
    """Additive model uncertainty of the plant (the controllers keep the nominal values).

    Attributes
    ----------
    dIx, dIy, dIz : float
        Changes of the moments of inertia [kg m^2]. Paper, Section IV: diag(0.04, 0.05, -0.06).
    dkt : float
        Change of the translational drag coefficient [N s/m]. Paper, Section IV: 0.18.
    dkr : float
        Change of the rotational drag coefficient [N m s/rad]. Not in the paper; 0 by default.
    dm : float
        Change of the mass [kg]. Not in the paper; 0 by default.
    """

    dIx: float = 0.0
    dIy: float = 0.0
    dIz: float = 0.0
    dkt: float = 0.0
    dkr: float = 0.0
    dm: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"Uncertainty.{f.name} must be a finite number, got {value!r}")

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


#: Section IV of the paper: delta I = diag(0.04, 0.05, -0.06), delta k_t = 0.18 (NOTES section 2).
PAPER_UNCERTAINTY = Uncertainty(dIx=0.04, dIy=0.05, dIz=-0.06, dkt=0.18)
NO_UNCERTAINTY = Uncertainty()
