"""Implicit NPFTC: the paper's NPFTC with its sliding dynamics discretized so that it cannot chatter.

The explicit NPFTC at 1 kHz switches its inputs between the rotor limits on most steps
(docs/controllers.md, docs/gain_study.md): its reaching law and its robust term
``Phi tanh(s / w)`` are steep enough that one sample of them overshoots the sliding surface. This
controller keeps NPFTC's surface (10), reaching law (20), RBF network and adaptive laws
(``NPFTCGains``) and changes only how one control step realises them (derivation in
docs/controllers.md, "Implicit NPFTC"):

1. **Reaching, discretized exactly.** In ``z = atan(g2 s)`` the reaching law (20) (with
   ``Xi = 1``) is the power law ``dz/dt = -K2 |z|^a2 sgn z``, ``K2 = beta2 / (Tc2 (1 - eta2))``,
   ``a2 = 2 eta2 - 1``, whose flow is known in closed form: ``|z|^(1 - a2)`` falls linearly at
   ``K2 (1 - a2)``. One step of it gives the nominal target ``y0 = tan(z_{k+1}) / g2``: it has the
   sign of ``s_k``, is smaller, and is exactly 0 after finitely many steps (Jimenez-Rodriguez et
   al. 2020's consistent discretization of predefined-time systems does the same with a time
   scaling).
2. **The robust and adaptive terms, implicitly.** Their effect on ``s`` over a step,
   ``-h beta (Phi tanh(y / w) + W^T H)`` with ``beta = ds/d(edot)``, is evaluated at the new
   ``y`` (backward Euler): ``y + h beta Phi tanh(y / w) = y0 - h beta W^T H``, a scalar monotone
   equation solved by bisection (60 halvings at most). The ``tanh`` term can then slow the
   approach to the surface but never cross it (Acary & Brogliato 2010's point).
3. **Inversion.** The next rate ``v`` is the one that puts the predicted error
   ``e' = e_k + h edot_k`` on the level ``s = y`` of the surface (10), in closed form:
   ``v = (D(e') / k) |y - atan(g1 e')|^(2 eta1 - 1) sgn(.)``. The input is the nominal model's
   for the error acceleration ``(v - edot_k) / h``: ``u = (rddot + (v - edot_k) / h - f(x)) / b(x)``.

The adaptive laws (16)-(17) are NPFTC's, forward Euler at the control rate. As ``h -> 0`` every
step is consistent with NPFTC's continuous-time law, so the two converge
(``tests/test_npftc_implicit.py``).
"""

from __future__ import annotations

import math

import numpy as np

from quad_ftc_gym._cache import kernel
from quad_ftc_gym.controllers.npftc import (
    _BETA2,
    _ETA2,
    _G1,
    _G2,
    _TC2,
    _W,
    NPFTC,
    NPFTCParams,
    NPFTCState,
    _adapt_phi,
    _rbf_term,
    _spow,
    _surface,
)
from quad_ftc_gym.dynamics import O_E, O_ED, O_RDD, _affine_obs

__all__ = ["ImplicitNPFTC", "implicit_npftc_law", "reaching_step"]

#: Bisection halvings of the implicit robust term (the bracket shrinks 2^60-fold).
BISECTION_STEPS = 60


@kernel(inline="always")
def _reaching_step(s, h, g):
    """One exact step of the reaching law (20) with Xi = 1: the nominal next sliding variable."""
    g2 = g[_G2]
    a2 = 2.0 * g[_ETA2] - 1.0
    k2 = g[_BETA2] / (g[_TC2] * (1.0 - g[_ETA2]))
    z = math.atan(g2 * s)
    q = abs(z) ** (1.0 - a2) - h * k2 * (1.0 - a2)
    if q <= 0.0:
        return 0.0
    return math.tan(math.copysign(q ** (1.0 / (1.0 - a2)), z)) / g2


@kernel()
def reaching_step(s, h, g):
    """:func:`_reaching_step` elementwise over an array ``s`` (tests, docs)."""
    out = np.empty(s.shape)
    sf, of = s.ravel(), out.ravel()
    for j in range(sf.size):
        of[j] = _reaching_step(sf[j], h, g)
    return out


@kernel(inline="always")
def _robust_target(c, hb_phi, w):
    """The root y of ``y + hb_phi tanh(y / w) = c`` (hb_phi >= 0): between 0 and c, by bisection."""
    if c == 0.0 or hb_phi == 0.0:
        return c
    lo, hi = (0.0, c) if c > 0.0 else (c, 0.0)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if mid + hb_phi * math.tanh(mid / w) > c:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


@kernel(inline="always")
def implicit_npftc_core(obs, prm, st, dt, adapt, u_out, s_out):
    """Batched implicit NPFTC (see the module docstring); advances ``st`` (NPFTC's
    :class:`~quad_ftc_gym.controllers.npftc.NPFTCState`) unless ``adapt`` is False. ``s_out``
    (N, 4) receives the sliding variables."""
    p, g, centers, W, Phi = prm.p, prm.g, prm.centers, st.W, st.Phi
    w = g[_W]
    g1 = g[_G1]
    for i in range(obs.shape[0]):
        f, b = _affine_obs(obs, i, p)
        for ch in range(4):
            e = float(obs[i, O_E + ch])
            ed = float(obs[i, O_ED + ch])
            s, lam, dd, k, r = _surface(e, ed, g)
            beta = r * abs(lam) ** (r - 1.0) * k / dd if lam != 0.0 else 0.0  # ds / d(edot)
            wh = _rbf_term(e, ed, s, W, i, ch, centers, g, dt, adapt)
            y0 = _reaching_step(s, dt, g)
            y = _robust_target(y0 - dt * beta * wh, dt * beta * Phi[i, ch], w)
            e_next = e + dt * ed
            v = (1.0 + g1 * g1 * e_next * e_next) / k * _spow(y - math.atan(g1 * e_next), 1.0 / r)
            u_out[i, ch] = (float(obs[i, O_RDD + ch]) + (v - ed) / dt - f[ch]) / b[ch]
            if adapt:
                _adapt_phi(Phi, i, ch, s, math.tanh(s / w), g, dt)
            s_out[i, ch] = s


@kernel()
def implicit_npftc_law(obs, p, g, centers, W, Phi, dt, adapt, u_out, s_out):
    """Flat entry of :func:`implicit_npftc_core` (bundle fields in order), for calls from Python."""
    implicit_npftc_core(obs, NPFTCParams(p, g, centers), NPFTCState(W, Phi), dt, adapt, u_out, s_out)


class ImplicitNPFTC(NPFTC):
    """NPFTC with its sliding dynamics discretized exactly and implicitly (module docstring).

    Everything but the law is NPFTC's: the parameters (``NPFTCGains``, the paper's by default),
    the bundles, the initial state and the ``W``/``Phi`` views; ``dt`` is the step the
    discretization is exact for.
    """

    name = "npftc-implicit"
    law = staticmethod(implicit_npftc_law)
    core = staticmethod(implicit_npftc_core)
