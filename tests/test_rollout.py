"""rollout.simulate: the compiled closed loop equals stepping the env, and records what it says."""

import re

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._cache import kernel
from quad_ftc_gym.controllers import COMPILED_LAWS, CONTROLLERS, NPFTC, NSMPDC, NoState
from quad_ftc_gym.controllers.nsmpdc import NSMPDCParams
from quad_ftc_gym.envs import QuadAttitudeFaultEnv
from quad_ftc_gym.rollout import closed_loop, simulate
from quad_ftc_gym.scenarios import make_scenario


@pytest.mark.parametrize("name", sorted(COMPILED_LAWS))
@pytest.mark.parametrize("episodes", [2, 64], ids=["serial", "parallel"])
def test_compiled_and_python_paths_agree_bit_for_bit(name, episodes):
    """Every law's own compiled loop runs that law (serial and parallel env kernel)."""
    scen = make_scenario("paper-tracking").replace(horizon=0.3)
    cls = CONTROLLERS[name]
    seeds = list(range(episodes))
    a = simulate(cls(scen.nominal, scen.control_dt), scen, seeds=seeds, record_every=3)
    c = cls(scen.nominal, scen.control_dt)
    b = simulate(c, scen, seeds=seeds, record_every=3, policy=c.act)
    assert np.array_equal(a.obs, b.obs)
    assert np.array_equal(a.info, b.info)
    assert a.obs.shape == (episodes, 101, D.OBS_DIM)
    np.testing.assert_allclose(a.t, np.arange(101) * 3e-3)


@pytest.mark.parametrize("episodes", [2, 64], ids=["serial", "parallel"])
def test_both_paths_record_the_same_true_state_and_hold_it_after_the_end(episodes, short_scenario):
    scen = short_scenario("nominal", 0.4)
    start = {"initial_state": np.array([scen.z_floor + 0.05, 0, 0, 0, -5.0, 0, 0, 0])}  # ends early
    opts = [start if i % 2 == 0 else {} for i in range(episodes)]
    c = NPFTC(scen.nominal, scen.control_dt)
    a = simulate(c, scen, seeds=list(range(episodes)), options=opts, record_every=2)
    b = simulate(c, scen, seeds=list(range(episodes)), options=opts, record_every=2, policy=c.act)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.tracking, b.tracking)
    assert a.state.dtype == a.tracking.dtype == np.float64
    k = int(a.end_step[0]) // 2 + 1  # the first row after the end holds the last state
    assert a.reason[0] == "ground" and k < a.t.size - 1
    assert np.all(a.state[0, k:] == a.state[0, k]) and np.all(a.tracking[0, k:] == a.tracking[0, k])
    assert not np.array_equal(a.state[0, k - 1], a.state[0, k])


def test_an_unknown_compiled_law_raises():
    names = re.escape(str(sorted(COMPILED_LAWS)))
    with pytest.raises(ValueError, match=f"unknown compiled law 'lqr'; the compiled laws are {names}"):
        closed_loop("lqr")


@kernel(inline="always")
def _zero_core(obs, prm, st, dt, adapt, u_out, s_out):
    u_out[:] = 0.0
    s_out[:] = 0.0


@kernel()
def _zero_law(obs, p, g, dt, adapt, u_out, s_out):
    _zero_core(obs, NSMPDCParams(p, g), NoState(), dt, adapt, u_out, s_out)


class _Unlisted(NSMPDC):
    law = staticmethod(_zero_law)
    core = staticmethod(_zero_core)


def test_a_compiled_controller_outside_the_table_is_an_error_not_a_slow_path(short_scenario):
    scen = short_scenario("nominal", 0.01)
    with pytest.raises(
        TypeError, match=r"_Unlisted's compiled law '_zero_core' is not in quad_ftc_gym.controllers.CONTROLLERS"
    ):
        simulate(_Unlisted(scen.nominal, scen.control_dt), scen)
    c = _Unlisted(scen.nominal, scen.control_dt)
    assert simulate(c, scen, policy=c.act).reason == [""]  # an explicit Python policy still runs


def test_simulate_equals_the_gymnasium_env_loop(short_scenario):
    scen = short_scenario("random-faults", 0.2)
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=7)
    env = QuadAttitudeFaultEnv(scen)
    ctrl = NPFTC.for_env(env)
    obs, _ = env.reset(seed=7)
    ctrl.reset(1)
    rows = [obs]
    for _ in range(scen.max_steps):
        obs, *_ = env.step(ctrl.act(obs))
        rows.append(obs)
    assert np.array_equal(tr.obs[0], np.array(rows))


def test_an_episode_that_ends_early_is_recorded_with_its_reason(short_scenario):
    scen = short_scenario("nominal", 1.0)
    start = np.array([scen.z_floor + 0.05, 0, 0, 0, -5.0, 0, 0, 0])  # falling through the floor
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=[0, 0], options=[{"initial_state": start}, {}])
    assert tr.reason == ["ground", ""]
    assert 0 < tr.end_step[0] < scen.max_steps
    assert tr.end_step[1] == scen.max_steps
    k = int(tr.end_step[0])
    assert np.all(tr.obs[0, k:] == tr.obs[0, k])  # the last observation is held after the end


def test_each_episode_stops_at_its_own_scenarios_horizon(short_scenario):
    base = short_scenario("nominal", 0.5)
    short = base.replace(name="nominal-short", horizon=0.1)
    tr = simulate(NPFTC(base.nominal, base.control_dt), base, seeds=[0, 0], options=[{"scenario": short}, {}])
    assert list(tr.end_step) == [100, 500]
    assert tr.reason == ["", ""]
    assert [s.horizon for s in tr.scenarios] == [0.1, 0.5]
    assert tr.obs[0, -1, D.O_T] == np.float32(0.1)  # held after its end


def test_a_command_that_is_not_finite_ends_its_episode_and_no_other_in_both_loops():
    """A law that blows up for one episode (here: its adaptive weights are NaN from the start)
    ends that episode with reason non_finite_action before its first step; the other episodes fly
    on as they would alone, in the compiled loop and the Python one alike."""

    class Poisoned(NPFTC):
        def reset(self, n_envs=1, mask=None):
            super().reset(n_envs, mask)
            self.state.W[1] = np.nan

    scen = make_scenario("nominal").replace(horizon=0.05)
    compiled = simulate(Poisoned.for_scenario(scen), scen, seeds=[0, 1, 2])
    ctrl = Poisoned.for_scenario(scen)
    python = simulate(ctrl, scen, seeds=[0, 1, 2], policy=ctrl.act)
    alone = simulate(NPFTC.for_scenario(scen), scen, seeds=[0, 2])
    for tr in (compiled, python):
        assert tr.end_step.tolist() == [50, 0, 50]
        assert tr.reason == ["", "non_finite_action", ""]
        np.testing.assert_array_equal(tr.state[[0, 2]], alone.state)
        np.testing.assert_array_equal(tr.state[1], np.broadcast_to(tr.state[1, 0], tr.state[1].shape))  # never moved
    np.testing.assert_array_equal(compiled.obs, python.obs)


def test_the_python_loop_never_writes_into_a_policys_actions_and_takes_one_envs_four():
    """A read-only answer with a NaN row ends that episode (it was written into and raised), the
    policy's array stays as it returned it, and one env's (4,) is checked like a batch's."""
    scen = make_scenario("nominal").replace(horizon=0.01)
    kept = []

    def read_only(obs):
        a = np.zeros((obs.shape[0], 4))
        a[1] = np.nan
        a.flags.writeable = False
        kept.append(a)
        return a

    tr = simulate(NPFTC.for_scenario(scen), scen, seeds=[0, 1], policy=read_only)
    assert tr.end_step.tolist() == [10, 0] and tr.reason == ["", "non_finite_action"]
    assert all(np.isnan(a[1]).all() for a in kept)
    one = simulate(NPFTC.for_scenario(scen), scen, seeds=[0], policy=lambda obs: np.full(4, np.nan))
    assert one.end_step.tolist() == [0] and one.reason == ["non_finite_action"]


def test_an_indexed_initial_state_source_of_ones_own_takes_initial_index():
    class Grid:
        states = (np.zeros(8), np.array([0.0, 0.1, 0, 0, 0, 0, 0, 0]))

        def sample(self, rng, index=None):
            return self.states[0 if index is None else index].copy()

    env = QuadAttitudeFaultEnv(make_scenario("nominal").replace(initial_state=Grid()))
    _, info = env.reset(seed=0, options={"initial_index": 1})
    np.testing.assert_array_equal(info["initial_state"], Grid.states[1])


def test_bad_seeds_record_steps_and_policy_outputs_are_refused_by_name(short_scenario):
    """Seeds and record_every got numpy's own errors (``expected non-negative integer``,
    ``SeedSequence expects int``, ``'float' object cannot be interpreted as an integer``) or, for
    no seeds, one about a "number of envs"; a policy's complex actions lost their imaginary part."""
    scen = short_scenario("nominal", 0.02)
    pid = CONTROLLERS["pid"].for_scenario(scen)
    for seeds in ([], -1, [0, -3], [1.5], True):
        with pytest.raises(ValueError, match=r"seeds must be one or more whole numbers >= 0"):
            simulate(pid, scen, seeds=seeds)  # type: ignore[arg-type]
    for every in (0, 1.5, True):
        with pytest.raises(ValueError, match=r"record_every must be a whole number >= 1"):
            simulate(pid, scen, record_every=every)  # type: ignore[arg-type]
    for out, error, match in [
        (lambda o: np.zeros((len(o), 4), complex), TypeError, "got dtype complex128; pass the real part"),
        (lambda o: None, TypeError, "got dtype object"),
        (lambda o: np.zeros((3, 4)), ValueError, r"actions must have shape \(2, 4\)"),
    ]:
        with pytest.raises(error, match=match):
            simulate(pid, scen, seeds=[0, 1], policy=out)  # type: ignore[arg-type]
