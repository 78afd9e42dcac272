"""NPFTC: the paper's arctan predefined-time sliding mode law with RBF network and adaptive anti-fault law.

Per channel i (Ranjan & Kumari, eqs. (10)-(18)), with the control law derived from what it must
achieve (NOTES section 2; derivation in docs/npftc.md), since the G-terms printed in eq. (12) are
wrong. With ``D = 1 + g1^2 e^2``, ``k = g1 Tc1 (1 - eta1) / beta1``, ``r = 1 / (2 eta1 - 1)``,
``p = r - 1``::

    Lambda = k edot / D                                                  (11)
    s      = atan(g1 e) + |Lambda|^r sgn(Lambda)                         (10)
    M(s)   = beta2 (1 + g2^2 s^2) / (Tc2 g2 (1 - eta2)),  G6 = |atan(g2 s)|^(2 eta2 - 1) sgn(s)
    x      = |edot|^p,  Xi_rho(x) = sin(pi x / (2 rho)) for x <= rho, else 1   (13)
    eddot* = 2 g1^2 e edot^2 / D - (2 eta1 - 1) (g1 D / k^2) |Lambda|^(1-p) sgn(Lambda)
             - (2 eta1 - 1) (D / k)^r (Xi_rho(x) / x) M(s) G6(s)
    u      = (rddot - f(x) - Phi_hat tanh(s / w) - W_hat^T H(z) + eddot*) / b(x)   (18)

so that on the nominal model without adaptation ``ds/dt = -Xi_rho(x) M(s) G6(s)`` (20) and, on
``s = 0``, ``e`` obeys Lemma 2.1 with (beta1, g1, Tc1, eta1). ``Xi_rho(x) / x`` is taken at its limit
``pi / (2 rho)`` when ``edot = 0``. The RBF network (14)-(16) has inputs ``z = (e, edot)``, ``n``
Gaussian units of width ``zeta`` centred at ``(c_j, c_j)``, ``c = linspace(-c_max, c_max, n)``;
``W_hat' = Upsilon1 H s`` (16) and ``Phi_hat' = Upsilon2 s tanh(s / w) - kappa Phi_hat`` (17),
integrated by forward Euler at the control rate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from quad_ftc_gym._cache import kernel
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.controllers.base import CompiledController, check_scale_gain
from quad_ftc_gym.dynamics import O_E, O_ED, O_RDD, _affine_obs
from quad_ftc_gym.params import QuadParams

__all__ = ["NPFTC", "NPFTCGains", "beta_bound", "npftc_law", "sliding_variable", "reaching_rate"]


def beta_bound(eta: float) -> float:
    """Smallest admissible beta for exponent ``eta``: 0.5 (0.75 pi^2)^(1 - eta) (Section III).

    It implies Lemma 2.1's per-channel condition 0.5 (pi^2 / 4)^(1 - eta) (NOTES section 2).
    """
    return 0.5 * (0.75 * math.pi**2) ** (1.0 - eta)


@dataclass(frozen=True)
class NPFTCGains:
    """NPFTC design parameters (paper, Section IV), the same on every channel.

    ``beta1``/``beta2`` default to :func:`beta_bound` of ``eta1``/``eta2`` (the paper gives no
    value; the bound is the least conservative admissible choice). Validated on construction:
    eta1 in (0.75, 1) (nonsingularity, NOTES section 2), eta2 in (0.5, 1), beta at or above its
    bound, every gain positive.
    """

    g1: float = 80.0
    g2: float = 30.0
    eta1: float = 0.85
    eta2: float = 0.85
    beta1: float | None = None
    beta2: float | None = None
    Tc1: float = 2.0
    Tc2: float = 2.0
    upsilon1: float = 15.0
    upsilon2: float = 25.0
    kappa: float = 0.01
    w: float = 0.05
    rho: float = 0.001
    zeta: float = 2.0
    n: int = 7
    c_max: float = 1.5
    W0: float = 0.1
    Phi0: float = 0.02
    W_max: float = 10.0
    Phi_max: float = 20.0

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"NPFTCGains.{name} = {getattr(self, name)!r} {why}")

        for name in ("g1", "g2", "Tc1", "Tc2", "upsilon1", "upsilon2", "kappa", "w", "rho", "zeta", "c_max"):
            check_scale_gain("NPFTCGains", name, getattr(self, name))
        if not (0.75 < self.eta1 < 1.0):
            raise bad("eta1", "must be in (0.75, 1): below 0.75 the law is singular at edot = 0 (NOTES section 2)")
        if not (0.5 < self.eta2 < 1.0):
            raise bad("eta2", "must be in (0.5, 1) (Lemma 2.1)")
        for beta, eta in (("beta1", self.eta1), ("beta2", self.eta2)):
            value = getattr(self, beta)
            if value is None:
                object.__setattr__(self, beta, beta_bound(eta))
            elif not (math.isfinite(value) and value >= beta_bound(eta) * (1 - 1e-12)):
                raise bad(beta, f"must be >= 0.5 (0.75 pi^2)^(1 - eta) = {beta_bound(eta):.6g} for eta = {eta}")
        if not (isinstance(self.n, int) and self.n >= 1):
            raise bad("n", "must be an integer >= 1 (number of RBF units)")
        for name in ("W0", "Phi0"):
            if not math.isfinite(getattr(self, name)):
                raise bad(name, "must be finite")
        if not (self.W_max > 0 and self.Phi_max > 0):
            raise bad("W_max" if not self.W_max > 0 else "Phi_max", "must be > 0 (inf: no projection)")
        if abs(self.W0) > self.W_max or not (0 <= self.Phi0 <= self.Phi_max):
            raise bad("W0", f"and Phi0 = {self.Phi0!r} must lie inside the projection bounds")

    @property
    def centers(self) -> np.ndarray:
        """RBF centre coordinates c_j (each centre is (c_j, c_j) in the (e, edot) plane)."""
        return np.linspace(-self.c_max, self.c_max, self.n)

    def pack(self) -> np.ndarray:
        """The float64 vector the compiled law reads (order: see ``_G_*`` in this module)."""
        return np.array(
            [self.g1, self.g2, self.eta1, self.eta2, self.beta1, self.beta2, self.Tc1, self.Tc2,
             self.upsilon1, self.upsilon2, self.kappa, self.w, self.rho, self.zeta, self.W_max, self.Phi_max],
            dtype=np.float64,
        )  # fmt: skip

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


(_G1, _G2, _ETA1, _ETA2, _BETA1, _BETA2, _TC1, _TC2, _UPS1, _UPS2, _KAPPA, _W, _RHO, _ZETA, _WMAX, _PHIMAX) = range(16)


@kernel(inline="always")
def _sgn(v):
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@kernel(inline="always")
def _spow(v, a):
    """|v|^a sgn(v)."""
    return math.copysign(abs(v) ** a, v) if v != 0.0 else 0.0


@kernel(inline="always")
def _surface(e, ed, g):
    """(s, Lambda, D, k, r) of eqs. (10)-(11)."""
    g1 = g[_G1]
    eta1 = g[_ETA1]
    dd = 1.0 + g1 * g1 * e * e
    k = g1 * g[_TC1] * (1.0 - eta1) / g[_BETA1]
    r = 1.0 / (2.0 * eta1 - 1.0)
    lam = k * ed / dd
    return math.atan(g1 * e) + _spow(lam, r), lam, dd, k, r


@kernel(inline="always")
def _reaching(s, ed, g, r):
    """(Xi_rho(x) / x, M(s) G6(s)) with x = |edot|^p."""
    x = abs(ed) ** (r - 1.0)
    rho = g[_RHO]
    if x <= rho:
        xi_over_x = math.sin(0.5 * math.pi * x / rho) / x if x > 0.0 else 0.5 * math.pi / rho
    else:
        xi_over_x = 1.0 / x
    g2 = g[_G2]
    eta2 = g[_ETA2]
    m = g[_BETA2] * (1.0 + g2 * g2 * s * s) / (g[_TC2] * g2 * (1.0 - eta2))
    g6 = _spow(math.atan(g2 * s), 2.0 * eta2 - 1.0)
    return xi_over_x, m * g6


@kernel(inline="always")
def _eddot_star(e, ed, g):
    """Required error acceleration (NOTES section 2) and the sliding variable s."""
    s, lam, dd, k, r = _surface(e, ed, g)
    g1 = g[_G1]
    c = 2.0 * g[_ETA1] - 1.0
    xi_over_x, mg6 = _reaching(s, ed, g, r)
    acc = (
        2.0 * g1 * g1 * e * ed * ed / dd
        - c * (g1 * dd / (k * k)) * _spow(lam, 2.0 - r)
        - c * (dd / k) ** r * xi_over_x * mg6
    )
    return acc, s


@kernel()
def sliding_variable(e, ed, g):
    """s of eq. (10) for arrays ``e``, ``ed`` (any equal shapes), packed gains ``g``."""
    out = np.empty(e.shape)
    ef, edf, of = e.ravel(), ed.ravel(), out.ravel()
    for j in range(ef.size):
        of[j] = _surface(ef[j], edf[j], g)[0]
    return out


@kernel()
def reaching_rate(e, ed, g):
    """The target ds/dt = -Xi_rho(|edot|^p) M(s) G6(s) of eq. (20), elementwise."""
    out = np.empty(e.shape)
    ef, edf, of = e.ravel(), ed.ravel(), out.ravel()
    for j in range(ef.size):
        s, _, _, _, r = _surface(ef[j], edf[j], g)
        xi_over_x, mg6 = _reaching(s, edf[j], g, r)
        of[j] = -xi_over_x * abs(edf[j]) ** (r - 1.0) * mg6 if edf[j] != 0.0 else 0.0
    return out


class NPFTCParams(NamedTuple):
    """What the law reads: the *nominal* packed airframe, the packed gains, the RBF centers (n,)."""

    p: np.ndarray
    g: np.ndarray
    centers: np.ndarray


class NPFTCState(NamedTuple):
    """Per episode: the RBF weights W_hat (N, 4, n), eq. (16), and the anti-fault estimates
    Phi_hat (N, 4), eq. (17)."""

    W: np.ndarray
    Phi: np.ndarray


@kernel(inline="always")
def _rbf_term(e, ed, s, W, i, ch, centers, g, dt, adapt):
    """The RBF network's output ``W_hat^T H(e, edot)`` (14)-(15); advances W by (16), projected
    onto ``|W_j| <= W_max``, when ``adapt``."""
    zeta2 = g[_ZETA] * g[_ZETA]
    wh = 0.0
    for j in range(centers.shape[0]):
        h = math.exp(-((e - centers[j]) ** 2 + (ed - centers[j]) ** 2) / zeta2)
        wh += W[i, ch, j] * h
        if adapt:
            W[i, ch, j] = min(g[_WMAX], max(-g[_WMAX], W[i, ch, j] + dt * g[_UPS1] * h * s))
    return wh


@kernel(inline="always")
def _adapt_phi(Phi, i, ch, s, th, g, dt):
    """One forward-Euler step of the anti-fault law (17), ``th = tanh(s / w)``, projected onto
    ``[0, Phi_max]``."""
    Phi[i, ch] = min(g[_PHIMAX], max(0.0, Phi[i, ch] + dt * (g[_UPS2] * s * th - g[_KAPPA] * Phi[i, ch])))


@kernel(inline="always")
def npftc_core(obs, prm, st, dt, adapt, u_out, s_out):
    """Batched NPFTC: virtual inputs (N, 4) from observations (N, 30); advances ``st``
    (:class:`NPFTCState`) unless ``adapt`` is False, which freezes both adaptive laws (their
    current values still act). ``s_out`` (N, 4) receives the sliding variables.
    """
    p, g, centers, W, Phi = prm.p, prm.g, prm.centers, st.W, st.Phi
    w = g[_W]
    for i in range(obs.shape[0]):
        f, b = _affine_obs(obs, i, p)
        for ch in range(4):
            e = float(obs[i, O_E + ch])
            ed = float(obs[i, O_ED + ch])
            acc, s = _eddot_star(e, ed, g)
            wh = _rbf_term(e, ed, s, W, i, ch, centers, g, dt, adapt)
            th = math.tanh(s / w)
            u_out[i, ch] = (float(obs[i, O_RDD + ch]) - f[ch] - Phi[i, ch] * th - wh + acc) / b[ch]
            if adapt:
                _adapt_phi(Phi, i, ch, s, th, g, dt)
            s_out[i, ch] = s


@kernel()
def npftc_law(obs, p, g, centers, W, Phi, dt, adapt, u_out, s_out):
    """Flat entry of :func:`npftc_core` (bundle fields in order), for calls from Python."""
    npftc_core(obs, NPFTCParams(p, g, centers), NPFTCState(W, Phi), dt, adapt, u_out, s_out)


class NPFTC(CompiledController):
    """The paper's controller as a fixed policy (see the module docstring for the law).

    Parameters
    ----------
    nominal : QuadParams
        The nominal airframe (never the plant's truth).
    dt : float
        Control period [s]: the adaptive laws are integrated with it.
    action_map : ActionMap, optional
        The env's action map (default: that of ``nominal``).
    gains : NPFTCGains, optional
        Design parameters, the paper's by default.
    adapt : bool
        False freezes the RBF and anti-fault laws at their initial values.
    """

    name = "npftc"
    law = staticmethod(npftc_law)
    core = staticmethod(npftc_core)
    Params, State = NPFTCParams, NPFTCState
    gains: NPFTCGains
    state: NPFTCState

    def __init__(self, nominal: QuadParams, dt: float, action_map: ActionMap | None = None,
                 gains: NPFTCGains | None = None, adapt: bool = True) -> None:  # fmt: skip
        super().__init__(nominal, dt, action_map, gains if gains is not None else NPFTCGains(), adapt)

    def _params(self) -> NPFTCParams:
        return NPFTCParams(self.nominal.pack(), self.gains.pack(), self.gains.centers)

    def _new_state(self, n: int) -> NPFTCState:
        return NPFTCState(np.zeros((n, 4, self.gains.n)), np.zeros((n, 4)))

    def _initial_state(self, mask: np.ndarray) -> None:
        self.state.W[mask] = self.gains.W0
        self.state.Phi[mask] = self.gains.Phi0

    @property
    def W(self) -> np.ndarray:
        """RBF weights W_hat (N, 4, n), eq. (16)."""
        return self.state.W

    @property
    def Phi(self) -> np.ndarray:
        """Anti-fault estimates Phi_hat (N, 4), eq. (17)."""
        return self.state.Phi
