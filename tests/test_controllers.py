"""The one controller interface: shapes, resets, SB3's predict and evaluate_policy."""

import inspect

import gymnasium as gym
import numpy as np
import pytest

import quad_ftc_gym
from quad_ftc_gym.controllers import COMPILED_LAWS, CONTROLLERS, NPFTC, CompiledController
from quad_ftc_gym.params import QuadParams

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_act_single_and_batched_observations(name):
    env = gym.make("QuadAttitudeFault-v0")
    ctrl = CONTROLLERS[name].for_env(env)
    obs, _ = env.reset(seed=0)
    a1 = ctrl.act(obs)
    assert a1.shape == (4,)
    assert a1.dtype == np.float64
    ctrl.reset(3)
    a3 = ctrl.act(np.stack([obs, obs, obs]))
    assert a3.shape == (3, 4)
    np.testing.assert_allclose(a3[0], a1)  # the same state gives the same command
    with pytest.raises(ValueError, match=r"\(30,\) or \(N, 30\)"):
        ctrl.act(np.zeros(29))


def test_predict_resets_the_adaptive_state_at_episode_starts():
    env = gym.make("QuadAttitudeFault-v0")
    ctrl = NPFTC.for_env(env)
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs, obs])
    ctrl.reset(2)
    for _ in range(5):
        ctrl.predict(batch)
    adapted = ctrl.W.copy()
    assert not np.allclose(adapted, ctrl.gains.W0)
    ctrl.predict(batch, episode_start=np.array([True, False]))
    # env 0 restarted from W0 (then adapted once), env 1 kept adapting from where it was.
    assert np.abs(ctrl.W[0] - ctrl.gains.W0).max() < np.abs(adapted[0] - ctrl.gains.W0).max()
    assert np.abs(ctrl.W[1] - ctrl.gains.W0).max() > np.abs(adapted[1] - ctrl.gains.W0).max()


def test_stable_baselines3_evaluate_policy_runs_a_controller():
    sb3 = pytest.importorskip("stable_baselines3.common.evaluation")
    scen = quad_ftc_gym.make_scenario("paper-tracking").replace(horizon=0.5)
    env = gym.make("QuadAttitudeFault-v0", scenario=scen)
    mean, _ = sb3.evaluate_policy(NPFTC.for_env(env), env, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean)


@pytest.mark.parametrize("name", sorted(COMPILED_LAWS))
def test_every_compiled_law_takes_its_own_bundles_and_a_flat_entry_in_their_order(name):
    """``law`` (flat, for Python) lists the fields of ``Params`` then ``State``: a misordered
    flat entry cannot pass, and ``core`` takes the two bundles (docs/design.md)."""
    cls = CONTROLLERS[name]
    assert issubclass(cls, CompiledController)
    fields = [*cls.Params._fields, *cls.State._fields]  # type: ignore[attr-defined]
    assert list(inspect.signature(cls.law.py_func).parameters) == ["obs", *fields, "dt", "adapt", "u_out", "s_out"]
    assert list(inspect.signature(cls.core.py_func).parameters) == [
        "obs", "prm", "st", "dt", "adapt", "u_out", "s_out",
    ]  # fmt: skip
    ctrl = cls(QuadParams(), 1e-3)  # type: ignore[call-arg]
    ctrl.reset(3)
    params, state = ctrl.law_args()
    assert type(params) is cls.Params and type(state) is cls.State
    assert all(arr.shape[0] == 3 for arr in state)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_what_crosses_into_a_compiled_law_is_checked_where_it_enters(name):
    """Complex, bool or object observations failed inside numba with a TypingError, an integer one
    compiled the law again for it, and a reset mask of the wrong length raised a bare IndexError."""
    venv = gym.make_vec("QuadAttitudeFault-v0", num_envs=4)
    obs, _ = venv.reset(seed=0)
    ctrl = CONTROLLERS[name].for_env(venv)
    for dtype in (complex, bool, object):
        with pytest.raises(TypeError, match=f"observations must be real numbers .* got dtype {np.dtype(dtype)}"):
            ctrl.act(obs.astype(dtype))
        with pytest.raises(TypeError, match="observations must be real numbers"):
            ctrl.act_where(obs.astype(dtype), np.ones(4, bool))
    ctrl.reset(4)
    for mask, error in [(np.ones(3, bool), ValueError), (np.ones(5, bool), ValueError), (np.full(4, 2), TypeError)]:
        with pytest.raises(error, match=r"mask must (have shape|be a bool array of shape) \(4,\)"):
            ctrl.reset(4, mask)
        if isinstance(ctrl, CompiledController):
            with pytest.raises(error, match=r"mask must (have shape|be a bool array of shape) \(4,\)"):
                ctrl.act_where(obs, mask)
    # A strided batch is read as the batch it is; integers are numbers; 0/1 integers are flags.
    ctrl.reset(4)
    a = ctrl.act(obs)
    ctrl.reset(4)
    np.testing.assert_array_equal(ctrl.act(np.repeat(obs, 2, axis=0)[::2]), a)
    whole = np.round(obs).astype(np.int64)
    ctrl.reset(4)
    a = ctrl.act(whole.astype(np.float64))
    ctrl.reset(4, np.array([1, 1, 1, 1]))
    np.testing.assert_array_equal(ctrl.act(whole), a)
