"""NSMPDC: the paper's baseline [19], *reconstructed* (the reference is not available; NOTES section 1).

A nonsingular predefined-time sliding mode controller with a *piecewise* sliding surface, the kind
the paper's arctan surface replaces. Per channel, with Sanchez-Torres et al.'s exponential
predefined-time function (IMA J. Math. Control Inf. 35(1), 2018)::

    Phi(e)  = exp(|e|^p1) sig(e)^(1 - p1) / (p1 Tc1)       for |e| > eps
            = a1 e + a3 e^3                                 for |e| <= eps (C^1 patch)
    s       = edot + Phi(e)
    rho(s)  = exp(|s|^p2) sig(s)^(1 - p2) / (p2 Tc2) + k tanh(s / w)
    u       = (rddot - f(x) - Phi'(e) edot - rho(s)) / b(x)

so that on the nominal model ``ds/dt = -rho(s)``: s reaches 0 before Tc2 (the exponential law alone
settles from any s0 in at most Tc2), and on s = 0, ``edot = -Phi(e)`` settles before Tc1, the same
predefined times as NPFTC. ``Phi'`` is singular at e = 0 without the patch (|e|^-p1); the odd cubic
matches Phi and Phi' at eps, so the law is nonsingular and Phi is C^1 (piecewise: not C^2 at eps,
which is what the arctan surface of NPFTC avoids). The robust term ``k tanh(s / w)`` (k = 4, above
the paper's largest disturbance 3.2 rad/s^2) is our choice: a fixed-gain stand-in for the
reference's robustness, with no adaptation and no fault estimate. Everything here is a
reconstruction, not the reference's controller.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from quad_ftc_gym._cache import kernel
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.controllers.base import GAIN_RANGE, CompiledController, NoState, check_scale_gain
from quad_ftc_gym.dynamics import O_E, O_ED, O_RDD, _affine_obs
from quad_ftc_gym.params import QuadParams

__all__ = ["NSMPDC", "NSMPDCGains", "nsmpdc_law"]


@dataclass(frozen=True)
class NSMPDCGains:
    """Design parameters of the NSMPDC reconstruction (same Tc1, Tc2 as NPFTC).

    Attributes
    ----------
    p1, p2 : float
        Exponents of the surface and reaching functions, in (0, 1].
    Tc1, Tc2 : float
        Predefined times of the sliding phase and the reaching phase [s].
    eps : float
        Half-width of the C^1 cubic patch of the surface at e = 0 (in the error's unit).
    k : float
        Robust gain of ``k tanh(s / w)`` [m/s^2 or rad/s^2].
    w : float
        Boundary layer of the robust term.
    """

    p1: float = 0.5
    p2: float = 0.5
    Tc1: float = 2.0
    Tc2: float = 2.0
    eps: float = 0.005
    k: float = 4.0
    w: float = 0.05

    def __post_init__(self) -> None:
        for name in ("p1", "p2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v <= 1):
                raise ValueError(f"NSMPDCGains.{name} = {v!r} must be in (0, 1]")
        for name in ("Tc1", "Tc2", "eps", "w"):
            check_scale_gain("NSMPDCGains", name, getattr(self, name))
        if not (math.isfinite(self.k) and 0 <= self.k <= GAIN_RANGE[1]):
            raise ValueError(f"NSMPDCGains.k = {self.k!r} must be a finite number in [0, {GAIN_RANGE[1]:g}]")

    def pack(self) -> np.ndarray:
        return np.array([self.p1, self.p2, self.Tc1, self.Tc2, self.eps, self.k, self.w], dtype=np.float64)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@kernel(inline="always")
def _phi(e, p, tc):
    """Phi(|e|) and Phi'(|e|) of the exponential predefined-time function, e > 0."""
    ep = e**p
    c = math.exp(ep) / (p * tc)
    return c * e ** (1.0 - p), c * (p + (1.0 - p) * e ** (-p))


@kernel(inline="always")
def surface_function(e, p, tc, eps):
    """Phi(e) and dPhi/de with the odd C^1 cubic patch on |e| <= eps."""
    a = abs(e)
    if a > eps:
        v, dv = _phi(a, p, tc)
        return math.copysign(v, e), dv
    ve, dve = _phi(eps, p, tc)
    a3 = (dve - ve / eps) / (2.0 * eps * eps)
    a1 = ve / eps - a3 * eps * eps
    return a1 * e + a3 * e * e * e, a1 + 3.0 * a3 * e * e


class NSMPDCParams(NamedTuple):
    """What the law reads: the *nominal* packed airframe and the packed gains."""

    p: np.ndarray
    g: np.ndarray


@kernel(inline="always")
def nsmpdc_core(obs, prm, st, dt, adapt, u_out, s_out):
    """Batched NSMPDC: virtual inputs (N, 4) from observations (N, 30); no state (``st`` is a
    :class:`~quad_ftc_gym.controllers.base.NoState`)."""
    p, g = prm.p, prm.g
    p1, p2, tc1, tc2, eps, k, w = g[0], g[1], g[2], g[3], g[4], g[5], g[6]
    for i in range(obs.shape[0]):
        f, b = _affine_obs(obs, i, p)
        for ch in range(4):
            e = float(obs[i, O_E + ch])
            ed = float(obs[i, O_ED + ch])
            ph, dph = surface_function(e, p1, tc1, eps)
            s = ed + ph
            a = abs(s)
            rho = math.copysign(math.exp(a**p2) * a ** (1.0 - p2) / (p2 * tc2), s) if a > 0.0 else 0.0
            rho += k * math.tanh(s / w)
            u_out[i, ch] = (float(obs[i, O_RDD + ch]) - f[ch] - dph * ed - rho) / b[ch]
            s_out[i, ch] = s


@kernel()
def nsmpdc_law(obs, p, g, dt, adapt, u_out, s_out):
    """Flat entry of :func:`nsmpdc_core` (bundle fields in order), for calls from Python."""
    nsmpdc_core(obs, NSMPDCParams(p, g), NoState(), dt, adapt, u_out, s_out)


class NSMPDC(CompiledController):
    """The NSMPDC reconstruction as a fixed policy (see the module docstring); no internal state."""

    name = "nsmpdc"
    law = staticmethod(nsmpdc_law)
    core = staticmethod(nsmpdc_core)
    Params = NSMPDCParams
    gains: NSMPDCGains

    def __init__(self, nominal: QuadParams, dt: float, action_map: ActionMap | None = None,
                 gains: NSMPDCGains | None = None) -> None:  # fmt: skip
        super().__init__(nominal, dt, action_map, gains if gains is not None else NSMPDCGains(), adapt=False)

    def _params(self) -> NSMPDCParams:
        return NSMPDCParams(self.nominal.pack(), self.gains.pack())
