"""Parameters: validation, derived values and the plant/nominal split."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.params import N_PARAMS, PAPER_UNCERTAINTY, QuadParams, Uncertainty


def test_pack_order_matches_the_kernel_indices():
    q = QuadParams(m=1.0, l=2.0, Ix=3.0, Iy=4.0, Iz=5.0, kt=6.0, kr=7.0, g=8.0, bT=9.0, cD=10.0, Ir=11.0)
    p = q.pack()
    assert p.shape == (N_PARAMS,)
    assert p.dtype == np.float64
    idx = (D.P_M, D.P_L, D.P_IX, D.P_IY, D.P_IZ, D.P_KT, D.P_KR, D.P_G, D.P_BT, D.P_CD, D.P_IR)
    assert [p[i] for i in idx] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]


def test_derived_values_follow_changes():
    q = QuadParams(m=3.0)
    assert q.hover_thrust == pytest.approx(3.0 * 9.81)
    assert q.hover_rotor_speed == pytest.approx(math.sqrt(3.0 * 9.81 / (4 * 2e-5)))
    assert QuadParams().hover_rotor_speed == pytest.approx(495.2, abs=0.1)
    assert QuadParams(cD=4e-5).yaw_arm == pytest.approx(2.0)


def test_paper_uncertainty_is_additive():
    plant = QuadParams().perturbed(PAPER_UNCERTAINTY)
    assert (plant.Ix, plant.Iy, plant.Iz, plant.kt, plant.kr, plant.m) == pytest.approx(
        (1.29, 1.30, 2.44, 0.19, 0.012, 2.0)
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"m": 0.0}, "m must be a finite number > 0"),
        ({"Ix": -1.0}, "Ix must be a finite number > 0"),
        ({"g": math.inf}, "g must be a finite number > 0"),
        ({"kt": -0.1}, "kt must be finite and >= 0"),
        ({"kr": math.nan}, "kr must be finite and >= 0"),
    ],
)
def test_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        QuadParams(**kwargs)


def test_drag_may_be_zero_and_uncertainty_must_be_finite():
    assert QuadParams(kt=0.0, kr=0.0).kt == 0.0
    with pytest.raises(ValueError, match=r"Uncertainty\.dm must be a finite number"):
        Uncertainty(dm=math.nan)
    with pytest.raises(ValueError, match="Iz must be a finite number > 0"):
        QuadParams().perturbed(Uncertainty(dIz=-2.5))
