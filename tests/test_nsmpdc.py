"""The NSMPDC reconstruction checked against its defining properties."""

import math

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.controllers import NSMPDC, NSMPDCGains
from quad_ftc_gym.controllers.nsmpdc import surface_function
from quad_ftc_gym.params import QuadParams


def test_surface_is_odd_c1_and_the_exponential_law_outside_the_patch():
    g = NSMPDCGains()
    for e in (g.eps * (1 + 1e-9), 0.1, 1.0, 2.5):
        v, dv = surface_function(e, g.p1, g.Tc1, g.eps)
        assert v == pytest.approx(math.exp(e**g.p1) * e ** (1 - g.p1) / (g.p1 * g.Tc1), rel=1e-12)
        assert surface_function(-e, g.p1, g.Tc1, g.eps)[0] == -v
        h = 1e-7 * e
        fd = (surface_function(e + h, g.p1, g.Tc1, g.eps)[0] - surface_function(e - h, g.p1, g.Tc1, g.eps)[0]) / (2 * h)
        assert dv == pytest.approx(fd, rel=1e-5)
    # C^1 at the patch edge: value and slope agree from both sides.
    lo = surface_function(g.eps * (1 - 1e-12), g.p1, g.Tc1, g.eps)
    hi = surface_function(g.eps * (1 + 1e-12), g.p1, g.Tc1, g.eps)
    np.testing.assert_allclose(lo, hi, rtol=1e-8)
    # Nonsingular: the slope at e = 0 is finite.
    assert math.isfinite(surface_function(0.0, g.p1, g.Tc1, g.eps)[1])


def test_reaching_law_on_the_nominal_plant():
    """Chain rule with the plant's acceleration under the law: ds/dt = -rho(s)."""
    p = QuadParams()
    pk = p.pack()
    g = NSMPDCGains()
    ctrl = NSMPDC(p, 1e-3)
    ctrl.reset(1)
    rng = np.random.default_rng(5)
    for _ in range(500):
        x = np.concatenate([rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)])
        obs = np.zeros((1, D.OBS_DIM))
        obs[0, :8] = x
        obs[0, 20:28] = x
        u = ctrl.command(obs)[0]
        acc = D.accelerations(x, u, np.zeros(4), 0.0, pk)
        for ch in range(4):
            e, ed = x[ch], x[4 + ch]
            ph, dph = surface_function(e, g.p1, g.Tc1, g.eps)
            s = ed + ph
            rho = math.copysign(math.exp(abs(s) ** g.p2) * abs(s) ** (1 - g.p2) / (g.p2 * g.Tc2), s) + g.k * math.tanh(
                s / g.w
            )
            assert acc[ch] + dph * ed == pytest.approx(-rho, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"p1": 0.0}, "p1"),
        ({"p2": 1.5}, "p2"),
        ({"Tc1": -1.0}, "Tc1"),
        ({"k": -1.0}, "k"),
        ({"eps": 1e-300}, r"NSMPDCGains.eps = 1e-300 must be a finite number in \[1e-09, 1e\+09\]"),  # divided by 0
        ({"Tc1": 1e-300}, "Tc1 = 1e-300"),
        ({"k": 1e308}, r"k = 1e\+308 must be a finite number in \[0, 1e\+09\]"),
    ],
)
def test_gains_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NSMPDCGains(**kwargs)
