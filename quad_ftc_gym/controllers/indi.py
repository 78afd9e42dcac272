"""INDI: incremental nonlinear dynamic inversion, the practitioners' fault-tolerant baseline.

Smeur, Chu & de Croon 2016 (JGCD 39(3), doi 10.2514/1.G001490); for rotor faults, Sun, Wang, Chu &
de Visser 2020. Per channel i (z, phi, theta, psi), every control step::

    nu      = rddot - kp e - kd edot                       desired acceleration (PD on the error)
    acc_f   = (y_k - y_{k-1}) / dt,  y = LPF(measured rate) the acceleration, estimated
    u_f     = LPF(u applied at the previous step)           the input that produced it, same filter
    u       = u_f + (nu - acc_f) / b_i(x)                   the increment

``b`` is the nominal control effectiveness of eq. (3) (``cos(phi) cos(theta) / m`` for thrust,
``1 / I`` for the torques). Nothing else of the model is used: gravity, drag, the coupling, the
disturbance and any fault are all in the measured ``acc_f``. So a loss of effectiveness sigma
only slows the increment loop (``acc_{k+1} - nu ~ (1 - sigma)(acc_k - nu)``, stable for
0 < sigma < 2) and a bias is measured and cancelled: no fault model, no fault detection.

**Rotors that lag, a command that is late.** INDI's increment is relative to the input that
produced the measured acceleration. With slow rotors or a late command that is not the last
command, and an increment on top of the command keeps adding what the rotors have not delivered
yet. Smeur et al. therefore put a model of the actuator in front of the input filter; here:
``actuator_tau`` (a first-order lag of the applied input, exact over one period:
``u_a <- u_a + (1 - exp(-dt / tau)) (u_arrived - u_a)``) and ``delay`` (the command arrives that
many periods late, as the env's ``delay``). Both 0 by default (the command acts at once, the
filter gets it exactly as above); :meth:`INDI.for_scenario` sets them from the scenario's rotor
time constant and delay, what a practitioner identifies on the vehicle.

Both filters are the same second-order Butterworth low-pass (bilinear transform, prewarped to
``f_cut``), so ``acc_f`` and ``u_f`` carry the same delay (synchronised filtering, Smeur et al.).
The applied input is estimated as the command clipped to the action box (``center +- half``, the
authority of each channel, which the digital env enforces); the controller does not see the
rotors. Defaults: ``f_cut = 15 Hz`` (Indiflight's 2nd-order 15 Hz sync filter), poles
``omega = 15 rad/s``, ``zeta = 0.8`` (Paparazzi's flown attitude gains are 7-17 rad/s with zeta
0.8-1.0; ``../shared/paper/DIGITAL.md``, section 2.2).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import NamedTuple

import numpy as np
from typing_extensions import Self

from quad_ftc_gym._cache import kernel
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.controllers.base import CompiledController, check_channel_gains
from quad_ftc_gym.dynamics import O_E, O_ED, O_QD, O_RDD, _affine_obs
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.scenarios import Scenario

__all__ = ["INDI", "INDIGains", "butterworth2", "indi_law"]


@dataclass(frozen=True)
class INDIGains:
    """Design parameters of INDI.

    Attributes
    ----------
    omega : 4 floats
        Natural frequency of the error dynamics ``eddot + 2 zeta omega edot + omega^2 e = 0``
        per channel (z, phi, theta, psi) [rad/s].
    zeta : float
        Their damping ratio.
    f_cut : float
        Cut-off of the synchronised 2nd-order Butterworth filters [Hz]; below the Nyquist
        frequency of the control rate.
    actuator_tau : float
        Time constant of the first-order model of how the applied input follows the command [s];
        0: at once.
    delay : int
        Control periods between a command and its application (the env's ``delay``).
    """

    omega: tuple[float, float, float, float] = (20.0, 20.0, 20.0, 20.0)
    zeta: float = 0.8
    f_cut: float = 15.0
    actuator_tau: float = 0.0
    delay: int = 0

    def __post_init__(self) -> None:
        check_channel_gains("INDIGains", "omega", self.omega, "rad/s")  # the gains are omega squared
        if not (isinstance(self.zeta, (int, float)) and math.isfinite(self.zeta) and self.zeta > 0):
            raise ValueError(f"INDIGains.zeta = {self.zeta!r} must be a finite number > 0")
        if not (isinstance(self.f_cut, (int, float)) and math.isfinite(self.f_cut) and self.f_cut > 0):
            raise ValueError(f"INDIGains.f_cut = {self.f_cut!r} must be a finite number > 0 [Hz]")
        tau = self.actuator_tau
        if isinstance(tau, bool) or not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau >= 0):
            raise ValueError(
                f"INDIGains.actuator_tau = {tau!r} must be a finite number >= 0 [s] (0: no actuator model)"
            )
        if isinstance(self.delay, bool) or not (isinstance(self.delay, (int, np.integer)) and self.delay >= 0):
            raise ValueError(f"INDIGains.delay = {self.delay!r} must be a whole number of control periods >= 0")

    def pack(self) -> np.ndarray:
        """(kp(4), kd(4), actuator_tau, delay) for the compiled law."""
        w = np.asarray(self.omega, dtype=float)
        return np.concatenate([w**2, 2 * self.zeta * w, [float(self.actuator_tau), float(self.delay)]])

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def butterworth2(f_cut: float, dt: float) -> np.ndarray:
    """``(b0, b1, b2, a1, a2)`` of the 2nd-order Butterworth low-pass at ``f_cut`` [Hz] sampled at
    ``dt`` [s] (bilinear transform with prewarping; unit DC gain):
    ``y_k = b0 x_k + b1 x_{k-1} + b2 x_{k-2} - a1 y_{k-1} - a2 y_{k-2}``."""
    if not (0 < f_cut < 0.5 / dt):
        raise ValueError(
            f"INDI filter cut-off {f_cut} Hz must be in (0, {0.5 / dt:g}) Hz, below the Nyquist frequency of dt={dt} s"
        )
    k = math.tan(math.pi * f_cut * dt)
    q = math.sqrt(2.0)
    norm = 1.0 / (1.0 + q * k + k * k)
    b0 = k * k * norm
    return np.array([b0, 2 * b0, b0, 2 * (k * k - 1) * norm, (1 - q * k + k * k) * norm])


class INDIParams(NamedTuple):
    """What the law reads: the *nominal* packed airframe, the packed gains, the filter
    coefficients (5,) and the action box (centre (4,), half range (4,))."""

    p: np.ndarray
    g: np.ndarray
    filt: np.ndarray
    center: np.ndarray
    half: np.ndarray


class INDIState(NamedTuple):
    """Per episode (N, 4, ...): the rate filter's two states, its last output, the input
    filter's two states, the last commands, the modelled applied input, the steps taken."""

    rate_z: np.ndarray  # (N, 4, 2) transposed direct form II states of LPF(rate)
    rate_y: np.ndarray  # (N, 4) its last output
    u_z: np.ndarray  # (N, 4, 2) states of LPF(u)
    cmd: np.ndarray  # (N, delay + 1, 4) the last commands, clipped to the box (a ring)
    u_act: np.ndarray  # (N, 4) the modelled applied input over the last period
    steps: np.ndarray  # (N,) steps taken; 0: the first step starts the filters at rest


@kernel(inline="always")
def _biquad(f, z, i, ch, x):
    """One sample of the filter ``f`` on input ``x`` with states ``z[i, ch]``; returns y."""
    y = f[0] * x + z[i, ch, 0]
    z[i, ch, 0] = f[1] * x - f[3] * y + z[i, ch, 1]
    z[i, ch, 1] = f[2] * x - f[4] * y
    return y


@kernel(inline="always")
def _rest(f, z, i, ch, x):
    """States of the filter ``f`` at rest on a constant input ``x`` (output x)."""
    z[i, ch, 0] = (1.0 - f[0]) * x
    z[i, ch, 1] = (f[2] - f[4]) * x


@kernel(inline="always")
def indi_core(obs, prm, st, dt, adapt, u_out, s_out):
    """Batched INDI: virtual inputs (N, 4) from observations (N, 30); advances the filters in
    ``st`` (:class:`INDIState`). ``adapt`` has no role (INDI adapts nothing) and is ignored.
    ``s_out`` (N, 4) receives the acceleration error ``nu - acc_f``."""
    p, g, f, center, half = prm.p, prm.g, prm.filt, prm.center, prm.half
    tau = g[8]
    lag = 1.0 if tau == 0.0 else 1.0 - math.exp(-dt / tau)  # the actuator model over one period
    ring = st.cmd.shape[1]  # delay + 1
    for i in range(obs.shape[0]):
        _, b = _affine_obs(obs, i, p)
        k = int(st.steps[i])
        slot = k % ring  # holds the command of `delay` periods before the last: applied over it
        for ch in range(4):
            rate = float(obs[i, O_QD + ch])
            if k == 0:  # at rest on the current rate and the hover input
                _rest(f, st.rate_z, i, ch, rate)
                st.rate_y[i, ch] = rate
                _rest(f, st.u_z, i, ch, center[ch])
                for j in range(ring):
                    st.cmd[i, j, ch] = center[ch]
                st.u_act[i, ch] = center[ch]
            arrived = st.cmd[i, slot, ch]
            if tau == 0.0:
                st.u_act[i, ch] = arrived
            else:
                st.u_act[i, ch] += lag * (arrived - st.u_act[i, ch])
            y = _biquad(f, st.rate_z, i, ch, rate)
            acc_f = (y - st.rate_y[i, ch]) / dt
            st.rate_y[i, ch] = y
            u_f = _biquad(f, st.u_z, i, ch, st.u_act[i, ch])
            nu = float(obs[i, O_RDD + ch]) - g[ch] * float(obs[i, O_E + ch]) - g[4 + ch] * float(obs[i, O_ED + ch])
            u = u_f + (nu - acc_f) / b[ch]
            u_out[i, ch] = u
            s_out[i, ch] = nu - acc_f
            st.cmd[i, slot, ch] = min(center[ch] + half[ch], max(center[ch] - half[ch], u))
        st.steps[i] = k + 1


@kernel()
def indi_law(obs, p, g, filt, center, half, rate_z, rate_y, u_z, cmd, u_act, steps, dt, adapt, u_out, s_out):
    """Flat entry of :func:`indi_core` (bundle fields in order), for calls from Python."""
    indi_core(
        obs, INDIParams(p, g, filt, center, half), INDIState(rate_z, rate_y, u_z, cmd, u_act, steps), dt, adapt,
        u_out, s_out,
    )  # fmt: skip


class INDI(CompiledController):
    """INDI as a fixed policy (see the module docstring).

    Parameters
    ----------
    nominal : QuadParams
        The nominal airframe: only its control effectiveness is used.
    dt : float
        Control period [s]: the filters are designed for it.
    action_map : ActionMap, optional
        The env's action map; its box is the authority the applied-input estimate is clipped to.
    gains : INDIGains, optional
    """

    name = "indi"
    law = staticmethod(indi_law)
    core = staticmethod(indi_core)
    Params, State = INDIParams, INDIState
    gains: INDIGains
    state: INDIState

    def __init__(self, nominal: QuadParams, dt: float, action_map: ActionMap | None = None,
                 gains: INDIGains | None = None) -> None:  # fmt: skip
        super().__init__(nominal, dt, action_map, gains if gains is not None else INDIGains(), adapt=False)

    def _params(self) -> INDIParams:
        amap = self.action_map
        return INDIParams(
            self.nominal.pack(), self.gains.pack(), butterworth2(self.gains.f_cut, self.dt),
            np.asarray(amap.center, dtype=float), np.asarray(amap.half, dtype=float),
        )  # fmt: skip

    @classmethod
    def for_scenario(cls, scenario: Scenario, gains: INDIGains | None = None) -> Self:  # type: ignore[override]
        """INDI for ``scenario``'s vehicle: its nominal airframe, control period and action map and,
        unless ``gains`` are given, :meth:`gains_for` its setting."""
        gains = cls.gains_for(scenario) if gains is None else gains
        return cls(scenario.nominal, scenario.control_dt, ActionMap.for_airframe(scenario.nominal), gains)

    @staticmethod
    def gains_for(scenario: Scenario) -> INDIGains:
        """The default gains with the actuator model a practitioner identifies on the vehicle: the
        rotor time constant ``tau`` and the command delay of ``scenario``'s setting; with rotors that
        lag, the error poles at most ``1 / (2 tau)`` (half the actuator's bandwidth: 10 rad/s for
        50 ms rotors, where the default 20 rad/s crashes; docs/controllers.md, "INDI")."""
        rotor, default = scenario.setting.rotor, INDIGains()
        if rotor is None:
            return replace(default, delay=scenario.setting.delay or 0)
        cap = 0.5 / rotor.tau
        w0, w1, w2, w3 = default.omega
        omega = (min(w0, cap), min(w1, cap), min(w2, cap), min(w3, cap))
        return replace(default, omega=omega, actuator_tau=rotor.tau, delay=scenario.setting.delay or 0)

    def _new_state(self, n: int) -> INDIState:
        return INDIState(
            np.zeros((n, 4, 2)), np.zeros((n, 4)), np.zeros((n, 4, 2)), np.zeros((n, self.gains.delay + 1, 4)),
            np.zeros((n, 4)), np.zeros(n),
        )  # fmt: skip
