"""What a flight computer measures: noisy, biased, late.

A :class:`SensorModel` turns the true state into the observation a policy gets:

=================  ==========================================================================
quantity           measurement
=================  ==========================================================================
phi, theta, psi    attitude estimate: true + a slowly wandering error (first-order
                   Gauss-Markov, ``attitude_drift`` rad stationary std, correlation time
                   ``attitude_tau``) + white noise (``attitude_noise`` rad per sample)
rates              gyro: true + bias + white noise of density ``gyro_noise`` [rad/s/sqrt(Hz)]
                   (per sample ``gyro_noise * sqrt(f_s)``, f_s the control rate); the bias starts
                   at a turn-on value (``gyro_bias`` rad/s std per axis, drawn at reset) and
                   random-walks (``gyro_walk`` rad/s/sqrt(s))
z                  barometer: true + white noise (``altitude_noise`` m), sampled at
                   ``altitude_rate`` Hz and held in between (a stale sample, as on a vehicle)
zdot               vertical-speed estimate: true + white noise (``climb_noise`` m/s per sample)
=================  ==========================================================================

The tracking errors in the observation are the measured ones (measurement minus reference); the
true state, the true errors and the measurement are in ``info``; every metric uses the true
state. The defaults and their sources are in ``docs/sensors.md``. Noise comes from each env's own
counter of a SplitMix64 generator, seeded from the env's ``np_random`` at reset, and Gaussian
draws use the ziggurat method, so the same seed gives the same bits in the single env, the vector
env and ``rollout.simulate``, serial or parallel.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quad_ftc_gym._cache import kernel

__all__ = ["SensorModel", "standard_normals", "sensor_rows", "S_DIM"]

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class SensorModel:
    """Sensor noise and bias of the realistic setting. Validated on construction; every field
    >= 0, zero switches that effect off. Units in brackets; sources in ``docs/sensors.md``.

    Attributes
    ----------
    gyro_noise : float
        Gyro white-noise density [rad/s/sqrt(Hz)]. Default: Bosch BMI088, 0.014 deg/s/sqrt(Hz).
    gyro_bias : float
        Standard deviation of the turn-on bias per axis [rad/s], drawn at reset. Default:
        Gazebo's ADIS16448 turn-on bias, 8.7e-3 rad/s (0.5 deg/s).
    gyro_walk : float
        Bias random walk [rad/s/sqrt(s)]. Default: Gazebo's ADIS16448 value, 3.8785e-5.
    attitude_noise : float
        White noise of the attitude estimate per sample [rad]. Default 0.05 deg.
    attitude_drift : float
        Stationary standard deviation of its slowly wandering error [rad]. Default 0.5 deg
        (below the 0.8 deg static RMS of Madgwick's filter).
    attitude_tau : float
        Correlation time of that error [s], > 0. Default 2 s.
    altitude_noise : float
        Barometer noise per sample [m]. Default: MS5611, 1.2 Pa RMS = 0.1 m.
    altitude_rate : float
        Barometer sample rate [Hz], > 0; held between samples. Default 50 Hz (Gazebo's Iris).
    climb_noise : float
        White noise of the vertical-speed estimate per sample [m/s]. Default 0.05 m/s (judgement:
        no sourced figure; see ``docs/sensors.md``).
    """

    gyro_noise: float = 0.014 * _DEG
    gyro_bias: float = 8.7e-3
    gyro_walk: float = 3.8785e-5
    attitude_noise: float = 0.05 * _DEG
    attitude_drift: float = 0.5 * _DEG
    attitude_tau: float = 2.0
    altitude_noise: float = 0.1
    altitude_rate: float = 50.0
    climb_noise: float = 0.05

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorModel: {f.name} must be a finite number >= 0 (0: no such effect), got {v!r}")
            object.__setattr__(self, f.name, float(v))
        for name in ("attitude_tau", "altitude_rate"):
            if getattr(self, name) <= 0:
                raise ValueError(f"SensorModel: {name} must be > 0, got {getattr(self, name)!r}")

    @classmethod
    def perfect(cls) -> SensorModel:
        """Every noise and bias zero (measurement = truth, up to the barometer's sample and hold)."""
        return cls(**{f.name: 0.0 for f in dataclasses.fields(cls) if f.name not in ("attitude_tau", "altitude_rate")})

    @property
    def is_perfect(self) -> bool:
        """No noise, no bias (the barometer's hold alone is not modelled without noise)."""
        return all(getattr(self, f.name) == 0 for f in dataclasses.fields(self)
                   if f.name not in ("attitude_tau", "altitude_rate"))  # fmt: skip

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SensorModel:
        names = {f.name for f in dataclasses.fields(cls)}
        if set(d) - names:
            raise ValueError(f"unknown SensorModel field(s) {sorted(set(d) - names)}; fields: {sorted(names)}")
        return cls(**d)

    def hold_steps(self, control_dt: float) -> int:
        """Control periods between barometer samples (at least one)."""
        return max(1, round(1.0 / (self.altitude_rate * control_dt)))


# ---------------------------------------------------------------------------------------------
# Per-env noise in the kernel
# ---------------------------------------------------------------------------------------------
#: Columns of a sensor row (``sensor_rows``, ``dynamics.C_S*``): per-sample standard deviations
#: and the Gauss-Markov factor, written into the config row.
S_GYRO, S_WALK, S_ATT, S_DRIFT_A, S_DRIFT_B, S_ALT, S_CLIMB, S_HOLD = range(8)
S_DIM = 8


def sensor_rows(model: SensorModel, control_dt: float) -> np.ndarray:
    """The per-sample numbers the kernel uses (``S_*``), for a control period ``control_dt``."""
    a = math.exp(-control_dt / model.attitude_tau)
    row = np.zeros(S_DIM)
    row[S_GYRO] = model.gyro_noise / math.sqrt(control_dt)
    row[S_WALK] = model.gyro_walk * math.sqrt(control_dt)
    row[S_ATT] = model.attitude_noise
    row[S_DRIFT_A] = a  # exact discretisation of the Gauss-Markov error over one period
    row[S_DRIFT_B] = model.attitude_drift * math.sqrt(1.0 - a * a)
    row[S_ALT] = model.altitude_noise
    row[S_CLIMB] = model.climb_noise
    row[S_HOLD] = model.hold_steps(control_dt)
    return row


# SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): a 64-bit state advanced by a Weyl constant and
# a finalising mix; every env has its own state (``dynamics.SimState.rng``).
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_U7 = np.uint64(0x7F)
_U11, _U27, _U30, _U31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_TWO_M53 = 2.0**-53


@kernel(inline="always")
def _mix(s):
    """The 64-bit output of SplitMix64 for the (already advanced) state ``s``."""
    z = (s ^ (s >> _U30)) * _MIX1
    z = (z ^ (z >> _U27)) * _MIX2
    return z ^ (z >> _U31)


@kernel(inline="always")
def _uniform(s):
    """(Uniform on (0, 1), next state)."""
    s = s + _GAMMA
    return (float(_mix(s) >> _U11) + 0.5) * _TWO_M53, s


def _ziggurat_tables(n: int = 128, r: float = 3.442619855899, v: float = 9.91256303526217e-3):
    """Strip edges x (n + 1,) and fast-accept ratios x[j + 1] / x[j] (n,) of the ziggurat for the
    unnormalised density f(x) = exp(-x^2 / 2) with ``n`` strips of area ``v`` each, the base strip
    (index 0) holding the tail beyond ``r`` (Marsaglia and Tsang, J. Stat. Softw. 5(8), 2000;
    the layout of Doornik's ZIGNOR, 2005)."""
    x = np.zeros(n + 1)
    f = math.exp(-0.5 * r * r)
    x[0] = v / f
    x[1] = r
    for j in range(2, n):
        x[j] = math.sqrt(-2.0 * math.log(v / x[j - 1] + f))
        f = math.exp(-0.5 * x[j] * x[j])
    return x, x[1:] / x[:-1]


_ZX, _ZR = _ziggurat_tables()
_ZIG_R = float(_ZX[1])


@kernel()
def _normal_slow(s, z):
    """The rest of the ziggurat for a draw ``z`` that missed the fast accept (about 1 % of draws):
    (a standard normal draw, next state)."""
    while True:
        j = int(z & _U7)
        u = 2.0 * (float(z >> _U11) * _TWO_M53) - 1.0
        if abs(u) < _ZR[j]:
            return u * _ZX[j], s
        if j == 0:  # the tail beyond R (Marsaglia 1964)
            while True:
                ua, s = _uniform(s)
                ub, s = _uniform(s)
                a = -math.log(ua) / _ZIG_R
                if -2.0 * math.log(ub) > a * a:
                    return (-(_ZIG_R + a) if u < 0.0 else _ZIG_R + a), s
        x = u * _ZX[j]
        # the wedge: is a uniform height between the strip's two edges below the density at x?
        g0 = math.exp(-0.5 * (_ZX[j] * _ZX[j] - x * x))  # f(x_j) / f(x) < 1
        g1 = math.exp(-0.5 * (_ZX[j + 1] * _ZX[j + 1] - x * x))  # f(x_j+1) / f(x) > 1
        uw, s = _uniform(s)
        if g0 + uw * (g1 - g0) < 1.0:
            return x, s
        s = s + _GAMMA
        z = _mix(s)


@kernel(inline="always")
def _normal(s):
    """(A standard normal draw, next state) from SplitMix64 state ``s`` (ziggurat, 128 strips):
    one 64-bit draw gives the strip (low 7 bits) and the abscissa (top 53 bits); about 99 % of
    draws return at the first comparison, inlined where the draw is made; the rest is a call.
    The state is a value, not an array element, so a kernel keeps it in a register across draws."""
    s = s + _GAMMA
    z = _mix(s)
    j = int(z & _U7)
    u = 2.0 * (float(z >> _U11) * _TWO_M53) - 1.0
    if abs(u) < _ZR[j]:
        return u * _ZX[j], s
    return _normal_slow(s, z)


@kernel()
def standard_normals(state, n):
    """``n`` standard normal draws from a SplitMix64 ``state`` (a uint64 array of one element,
    advanced in place): the kernel's generator, for tests and users."""
    out = np.empty(n)
    s = state[0]
    for k in range(n):
        out[k], s = _normal(s)
    state[0] = s
    return out
