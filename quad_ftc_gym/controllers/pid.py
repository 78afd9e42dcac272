"""Classical baseline: per-channel PID on the nominal model (computed torque), with gravity and
tilt compensation and a clamped integral.

Per channel::

    u = (rddot - f(x) - kp e - kd edot - ki int(e)) / b(x)

``f`` and ``b`` (eq. (3), nominal parameters) cancel gravity, drag, the Euler and gyroscopic
coupling and, in the z channel, the tilt of the thrust (``b1 = cos(phi) cos(theta) / m``).
Gains come from placing all three closed-loop poles of the error dynamics at ``-omega``:
``kp = 3 omega^2``, ``kd = 3 omega``, ``ki = omega^3``; the error then answers a disturbance d as
``e = d s / (s + omega)^3``. The reference acceleration is fed forward (``rddot``).

Defaults, chosen on the digital setting (1 kHz, rotor limits; docs/controllers.md has the numbers):

- ``omega = 12 rad/s`` on every channel. The paper's 1 Hz disturbance (up to 3.2 m/s^2 or
  rad/s^2) then leaves at most ``3.2 * 2 pi / |2 pi j + 12|^3 = 8 mm`` (or mrad) of ripple, inside
  Table I's 0.01 band; 5 rad/s on altitude and 10 on yaw (the old defaults) left 30 and 12, so
  those channels never entered the band. At 15 rad/s roll and pitch lose the vehicle once the
  rotors saturate.
- ``acc_max = (30, 60, 60, 60)``: the commanded error acceleration is clipped [m/s^2, rad/s^2].
  Without it the 1 m altitude step asks for 300 m/s^2 at 12 rad/s, which takes every rotor to its
  limit and loses the attitude. 30 m/s^2 still holds hover through a thrust loss to sigma = 0.3
  (``g / 0.3 - g = 23 m/s^2``); 10 m/s^2 did not (held-out schedule 71).
- The integral is clamped to ``|int(e)| <= i_max`` and integrated by forward Euler at the control
  rate only while the clipped feedback is not pushed further into its clip (conditional
  integration: anti-windup against ``acc_max`` and through faults).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from quad_ftc_gym._cache import kernel
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.controllers.base import CompiledController, check_channel_gains
from quad_ftc_gym.dynamics import O_E, O_ED, O_RDD, _affine_obs
from quad_ftc_gym.params import QuadParams

__all__ = ["PID", "PIDGains", "pid_law"]


@dataclass(frozen=True)
class PIDGains:
    """Pole location ``omega`` [rad/s] per channel (z, phi, theta, psi) and the integral clamp."""

    omega: tuple[float, float, float, float] = (12.0, 12.0, 12.0, 12.0)
    i_max: tuple[float, float, float, float] = (0.5, 0.1, 0.1, 0.1)
    acc_max: tuple[float, float, float, float] = (30.0, 60.0, 60.0, 60.0)

    def __post_init__(self) -> None:
        check_channel_gains("PIDGains", "omega", self.omega, "rad/s")  # omega cubed is a gain: 1e200 overflows it
        if len(self.i_max) != 4 or not all(math.isfinite(v) and v >= 0 for v in self.i_max):
            raise ValueError(f"PIDGains.i_max = {self.i_max!r} must be 4 finite numbers >= 0")
        if len(self.acc_max) != 4 or not all(v > 0 for v in self.acc_max):
            raise ValueError(f"PIDGains.acc_max = {self.acc_max!r} must be 4 numbers > 0 (inf: no limit)")

    def pack(self) -> np.ndarray:
        w = np.asarray(self.omega, dtype=float)
        return np.concatenate(
            [3 * w**2, 3 * w, w**3, np.asarray(self.i_max, dtype=float), np.asarray(self.acc_max, dtype=float)]
        )

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class PIDParams(NamedTuple):
    """The *nominal* packed airframe and ``g`` = (kp(4), kd(4), ki(4), i_max(4), acc_max(4))."""

    p: np.ndarray
    g: np.ndarray


class PIDState(NamedTuple):
    """Per episode: the error integrals (N, 4)."""

    integral: np.ndarray


@kernel(inline="always")
def pid_core(obs, prm, st, dt, adapt, u_out, s_out):
    """Batched PID: virtual inputs (N, 4); advances the integrals of ``st`` when ``adapt``."""
    p, g, integrals = prm.p, prm.g, st.integral
    for i in range(obs.shape[0]):
        f, b = _affine_obs(obs, i, p)
        for ch in range(4):
            e = float(obs[i, O_E + ch])
            ed = float(obs[i, O_ED + ch])
            integral = integrals[i, ch]
            lim_a = g[16 + ch]
            raw = -g[ch] * e - g[4 + ch] * ed - g[8 + ch] * integral
            fb = min(lim_a, max(-lim_a, raw))
            u_out[i, ch] = (float(obs[i, O_RDD + ch]) + fb - f[ch]) / b[ch]
            s_out[i, ch] = e
            # Conditional integration (anti-windup): while the feedback is clipped, integrate only
            # in the direction that brings it back inside (d int / dt = e lowers raw when e > 0).
            if adapt and (raw == fb or (raw > fb and e > 0.0) or (raw < fb and e < 0.0)):
                lim = g[12 + ch]
                integrals[i, ch] = min(lim, max(-lim, integral + dt * e))


@kernel()
def pid_law(obs, p, g, integral, dt, adapt, u_out, s_out):
    """Flat entry of :func:`pid_core` (bundle fields in order), for calls from Python."""
    pid_core(obs, PIDParams(p, g), PIDState(integral), dt, adapt, u_out, s_out)


class PID(CompiledController):
    """The classical baseline as a fixed policy (see the module docstring)."""

    name = "pid"
    law = staticmethod(pid_law)
    core = staticmethod(pid_core)
    Params, State = PIDParams, PIDState
    gains: PIDGains
    state: PIDState

    def __init__(self, nominal: QuadParams, dt: float, action_map: ActionMap | None = None,
                 gains: PIDGains | None = None) -> None:  # fmt: skip
        super().__init__(nominal, dt, action_map, gains if gains is not None else PIDGains(), adapt=True)

    @property
    def integral(self) -> np.ndarray:
        """Error integrals (N, 4)."""
        return self.state.integral

    def _params(self) -> PIDParams:
        return PIDParams(self.nominal.pack(), self.gains.pack())

    def _new_state(self, n: int) -> PIDState:
        return PIDState(np.zeros((n, 4)))
