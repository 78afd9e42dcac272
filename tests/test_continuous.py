"""The continuous-time yardstick and the ideal setting's fixed step agree where they should."""

import numpy as np
import pytest

from quad_ftc_gym.continuous import simulate_continuous
from quad_ftc_gym.controllers import NPFTC
from quad_ftc_gym.metrics import convergence_time, itae
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario


def test_ideal_fixed_step_matches_continuous_time_on_the_tracking_task():
    scen = make_scenario("paper-tracking", "ideal").replace(horizon=1.0)
    cont = simulate_continuous(NPFTC(scen.nominal, scen.control_dt), scen, sample=1e-4)
    fixed = simulate(NPFTC(scen.nominal, scen.control_dt), scen, record_every=10)
    e_fixed = fixed.error[0].T
    np.testing.assert_allclose(fixed.t, cont.t, atol=1e-12)
    np.testing.assert_allclose(convergence_time(fixed.t, e_fixed), convergence_time(cont.t, cont.error.T), atol=2e-4)
    np.testing.assert_allclose(itae(fixed.t, e_fixed), itae(cont.t, cont.error.T), rtol=2e-3)


def test_continuous_needs_ideal_actuators_and_a_compiled_law():
    scen = make_scenario("paper-tracking")
    with pytest.raises(ValueError, match="ideal actuators"):
        simulate_continuous(NPFTC(scen.nominal, scen.control_dt), scen)


def test_continuous_refuses_a_command_delay_it_cannot_model():
    scen = make_scenario("paper-tracking", "ideal").replace(delay=1)
    with pytest.raises(
        ValueError, match=r"no command delay \(the law acts inside the ODE\), but the episode has delay=1;"
    ):
        simulate_continuous(NPFTC(scen.nominal, scen.control_dt), scen)
    plain = make_scenario("paper-tracking", "ideal")
    with pytest.raises(
        ValueError, match=r"no command delay \(the law acts inside the ODE\), but the episode has delay=3;"
    ):
        simulate_continuous(NPFTC(plain.nominal, plain.control_dt), plain, options={"delay": 3})


def test_compiled_for_hands_back_a_dispatcher_that_may_not_compile_new_types():
    """A law given explicit signatures (numba converts C arrays to them) keeps its dispatcher."""
    import numba

    from quad_ftc_gym._cache import compiled_for

    @numba.njit("float64(float64[:, :])")
    def total(a):
        return a.sum()

    assert compiled_for(total, np.ones((2, 3))) is total
    assert compiled_for(total, np.ones((2, 3)))(np.ones((2, 3))) == 6.0
