"""NPFTC checked against its defining properties (NOTES section 2), not against itself."""

import math

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import NPFTC, NPFTCGains
from quad_ftc_gym.controllers.npftc import beta_bound, reaching_rate, sliding_variable
from quad_ftc_gym.params import QuadParams
from quad_ftc_gym.references import Reference
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario

NO_ADAPT = NPFTCGains(W0=0.0, Phi0=0.0)


def _obs(x: np.ndarray, omega_t: float) -> np.ndarray:
    """Observation of state x for the zero reference (e = q, edot = qdot)."""
    obs = np.zeros(D.OBS_DIM)
    obs[0:8] = x
    obs[20:28] = x
    obs[28] = omega_t
    return obs


def _command(ctrl: NPFTC, x: np.ndarray, pk: np.ndarray) -> tuple[np.ndarray, float]:
    """NPFTC's command at state x, with the gyroscopic Omega_t of that command (fixed point)."""
    omega_t = 0.0
    for _ in range(4):
        u = ctrl.command(_obs(x, omega_t)[None])[0]
        omega_t = float(D.rotor_speeds(D.inverse_mixer(u, pk))[1])
    return u, omega_t


def test_reaching_law_holds_on_the_nominal_plant():
    """ds/dt by central finite differences of the plant under the held command equals
    -Xi(|edot|^p) M(s) G6(s) (eq. (20)) to 1e-6 relative, at 1000 random states."""
    p = QuadParams()
    pk = p.pack()
    ctrl = NPFTC(p, 1e-5, gains=NO_ADAPT, adapt=False)
    ctrl.reset(1)
    g = NO_ADAPT.pack()
    rng = np.random.default_rng(7)
    n = 1000
    states = np.zeros((n, 8))
    states[:, 0] = rng.uniform(-2, 2, n)
    states[:, 1:4] = rng.uniform(-1, 1, (n, 3))
    states[:, 4:8] = rng.uniform(0.05, 2, (n, 4)) * rng.choice([-1.0, 1.0], (n, 4))

    def central(x: np.ndarray, u: np.ndarray, omega_t: float, h: float) -> np.ndarray:
        xp = D.rk4_step(x, h, u, np.zeros(4), omega_t, pk)
        xm = D.rk4_step(x, -h, u, np.zeros(4), omega_t, pk)
        return (
            sliding_variable(xp[None, :4], xp[None, 4:], g)[0] - sliding_variable(xm[None, :4], xm[None, 4:], g)[0]
        ) / (2 * h)

    for x in states:
        u, omega_t = _command(ctrl, x, pk)
        target = reaching_rate(x[None, :4], x[None, 4:], g)[0]
        # The window must be short against the time to the next edot = 0 crossing (where s is only
        # C^1): a thousandth of it, at most 1e-7 s. Central differences err as h^2; Richardson's
        # combination of h and h/2 removes that term.
        acc = D.accelerations(x, u, np.zeros(4), omega_t, pk)
        fd = np.empty(4)
        for ch in range(4):  # each channel's s depends on its own (e, edot) only
            h = min(1e-7, 1e-3 * abs(x[4 + ch] / acc[ch]))
            fd[ch] = ((4 * central(x, u, omega_t, h / 2) - central(x, u, omega_t, h)) / 3)[ch]
        np.testing.assert_allclose(fd, target, rtol=1e-6, atol=1e-6, err_msg=f"state {x}")  # atol: s near 0


def test_zero_rate_is_not_an_equilibrium():
    """At edot = 0 (the paper's initial conditions) ds/dt = 0 = -Xi(0) M G6, and the plant's
    error acceleration under the law is nonzero with the sign of -s (eq. (24)): Xi(x)/x is taken
    at its limit pi/(2 rho). Reading Xi as a plain multiplier would make every such state an
    equilibrium (NOTES section 2).

    A finite difference cannot check eq. (20) here: within |edot| < rho^(1/p) = 1e-7 the
    law's acceleration falls from ~1e8 to ~1e3, so no held command stands for the continuous law
    over a step; the chain rule with the plant's acceleration can.
    """
    p = QuadParams()
    pk = p.pack()
    ctrl = NPFTC(p, 1e-5, gains=NO_ADAPT, adapt=False)
    ctrl.reset(1)
    g = NO_ADAPT.pack()
    gains = NO_ADAPT
    assert gains.beta1 is not None
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = np.zeros(8)
        x[0] = rng.uniform(-2, 2)
        x[1:4] = rng.uniform(-1, 1, 3)
        u, omega_t = _command(ctrl, x, pk)
        acc = D.accelerations(x, u, np.zeros(4), omega_t, pk)
        e, ed = x[:4], x[4:]
        dd = 1 + gains.g1**2 * e**2
        k = gains.g1 * gains.Tc1 * (1 - gains.eta1) / gains.beta1
        r = 1 / (2 * gains.eta1 - 1)
        lam = k * ed / dd
        sdot = gains.g1 * ed / dd + r * np.abs(lam) ** (r - 1) * (k / dd) * (acc - 2 * gains.g1**2 * e * ed**2 / dd)
        np.testing.assert_array_equal(sdot, reaching_rate(e[None], ed[None], g)[0])
        s = sliding_variable(e, ed, g)
        assert np.all(np.sign(acc) == -np.sign(s)), (x, acc, s)
        assert np.all(np.abs(acc) > 1.0)


def _on_surface_rate(e0: float, gains: NPFTCGains) -> float:
    """edot that puts (e0, edot) on s = 0: the Lemma 2.1 dynamics (8) with (beta1, g1, Tc1, eta1)."""
    g1, eta1, tc1, beta1 = gains.g1, gains.eta1, gains.Tc1, gains.beta1
    assert beta1 is not None
    at = math.atan(g1 * e0)
    return -beta1 / (g1 * tc1 * (1 - eta1)) * (1 + g1**2 * e0**2) * abs(at) ** (2 * eta1 - 1) * math.copysign(1, at)


def test_sliding_phase_settles_at_the_lemma_time():
    gains = NO_ADAPT
    e0 = np.array([0.8, 0.3, -0.2, 0.05])
    ed0 = np.array([_on_surface_rate(v, gains) for v in e0])
    x0 = np.concatenate([e0, ed0])
    assert np.allclose(sliding_variable(e0, ed0, gains.pack()), 0.0, atol=1e-12)
    scen = make_scenario("nominal", "ideal").replace(reference=Reference.constant(), horizon=2.0)
    ctrl = NPFTC(scen.nominal, scen.control_dt, gains=gains, adapt=False)
    tr = simulate(ctrl, scen, options={"initial_state": x0}, record_every=1)
    assert tr.reason == [""]
    e = tr.error[0]
    beta1 = gains.beta1
    assert beta1 is not None
    c = beta1 / (gains.Tc1 * (1 - gains.eta1))
    q = 2 - 2 * gains.eta1
    for ch in range(4):
        expected = gains.Tc1 * abs(math.atan(gains.g1 * e0[ch])) ** (2 * (1 - gains.eta1)) / (2 * beta1)
        assert expected < gains.Tc1  # Lemma 2.1: before Tc1 whatever e0
        # Along Lemma 2.1's solution, t + |atan(g1 e(t))|^q / (q c) stays equal to the settling time.
        live = np.abs(e[:, ch]) >= 1e-3 * abs(e0[ch])
        settle = tr.t[live] + np.abs(np.arctan(gains.g1 * e[live, ch])) ** q / (q * c)
        np.testing.assert_allclose(settle, expected, rtol=0.02, err_msg=f"channel {ch}")
        # ... and the error has settled there.
        after = tr.t >= 1.02 * expected
        assert np.abs(e[after, ch]).max() <= 1e-5 * abs(e0[ch]), f"channel {ch}"


def test_default_betas_sit_on_the_section_iii_bound_which_implies_lemma_2_1():
    gains = NPFTCGains()
    assert gains.beta1 == pytest.approx(beta_bound(0.85))
    assert beta_bound(0.85) >= 0.5 * (math.pi**2 / 4) ** (1 - 0.85)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"eta1": 0.7}, r"eta1 = 0.7 must be in \(0.75, 1\)"),
        ({"eta1": 1.0}, "eta1"),
        ({"eta2": 0.5}, r"eta2 = 0.5 must be in \(0.5, 1\)"),
        ({"beta1": 0.1}, "beta1 = 0.1 must be >="),
        ({"g1": -1.0}, r"NPFTCGains.g1 = -1.0 must be a finite number in \[1e-09, 1e\+09\]"),
        ({"g1": 1e308}, r"g1 = 1e\+308 must be a finite number in"),  # overflows the surface to NaN commands
        ({"zeta": 1e-300}, r"zeta = 1e-300 must be"),  # squares to 0, which the RBF units divide by
        ({"Tc1": 1e-300}, r"Tc1 = 1e-300 must be"),
        ({"rho": 0.0}, "rho"),
        ({"Tc2": float("nan")}, "Tc2"),
        ({"n": 0}, "n = 0"),
    ],
)
def test_gains_out_of_the_proven_range_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NPFTCGains(**kwargs)
