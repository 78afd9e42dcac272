"""A command delay of k control periods (``Setting.delay``): the applied action is the one
commanded k periods earlier, hover before that, in every path that steps the env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from quad_ftc_gym.batch import SimBatch
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.settings import make_setting


def _run(scen, actions, seed=3):
    env = gym.make("QuadAttitudeFault-v0", scenario=scen)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    infos = []
    for a in actions:
        obs, _, term, trunc, info = env.step(a)
        out.append(obs)
        infos.append(info)
        assert not (term or trunc)
    return np.array(out), infos


@pytest.mark.parametrize("k", [1, 3])
def test_a_delay_of_k_periods_applies_the_command_of_k_steps_before_and_hover_first(k):
    """The delayed env fed a_0, a_1, ... is, bit for bit, the undelayed env fed k hover actions
    and then a_0, a_1, ...: the applied command is shifted by exactly k steps."""
    scen = make_scenario("paper-tracking").replace(horizon=0.2)
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (60, 4))
    delayed, info_d = _run(scen.replace(delay=k), actions)
    shifted = np.concatenate([np.zeros((k, 4)), actions[:-k]])
    plain, info_p = _run(scen, shifted)
    assert np.array_equal(delayed, plain)
    for a, b in zip(info_d, info_p):
        assert a["u_applied"].tolist() == b["u_applied"].tolist()


def test_no_delay_is_the_digital_setting_and_its_record():
    digital = make_setting("digital")
    assert digital.replace(delay=0) == digital and digital.replace(delay=0).record() == digital.record()
    assert digital.replace(delay=2).record() == {**digital.record(), "delay": 2}


@pytest.mark.parametrize("bad", [-1, 1.5, True, "1"])
def test_a_delay_that_is_not_a_whole_number_of_periods_is_an_error_naming_it(bad):
    with pytest.raises(ValueError, match=f"delay must be a whole number of control periods >= 0.*{bad!r}"):
        make_setting("digital").replace(delay=bad)


def test_reset_forgets_the_commands_still_in_flight():
    scen = make_scenario("paper-tracking").replace(horizon=0.2, delay=2)
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (10, 4))
    first, _ = _run(scen, actions)
    env = gym.make("QuadAttitudeFault-v0", scenario=scen)
    env.reset(seed=3)
    for a in np.random.default_rng(2).uniform(-1, 1, (5, 4)):
        env.step(a)  # leaves two commands in flight
    obs, _ = env.reset(seed=3)
    again = [obs] + [env.step(a)[0] for a in actions]
    assert np.array_equal(first, np.array(again))


def test_batched_envs_with_different_delays_each_follow_their_own():
    """One batch, envs reset into scenarios with delays 0, 1 and 4: each equals its own single env."""
    base = make_scenario("paper-tracking").replace(horizon=0.2)
    scens = [base, base.replace(delay=1), base.replace(delay=4)]
    actions = np.random.default_rng(4).uniform(-0.3, 0.3, (30, 3, 4))
    sim = SimBatch(3, base)
    for i, s in enumerate(scens):
        sim.reset_one(i, np.random.default_rng(3), {"scenario": s})
    rows = [sim.obs.copy()]
    for a in actions:
        sim.step(a)
        rows.append(sim.obs.copy())
    batched = np.array(rows)
    for i, s in enumerate(scens):
        single, _ = _run(s, actions[:, i])
        assert np.array_equal(batched[:, i], single), i


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_compiled_loop_and_the_python_path_agree_under_a_delay(name):
    scen = make_scenario("paper-tracking").replace(horizon=0.3, delay=2)
    cls = CONTROLLERS[name]
    a = simulate(cls(scen.nominal, scen.control_dt), scen, seeds=[0, 1], record_every=3)
    c = cls(scen.nominal, scen.control_dt)
    b = simulate(c, scen, seeds=[0, 1], record_every=3, policy=c.act)
    assert np.array_equal(a.obs, b.obs) and np.array_equal(a.info, b.info)
    assert a.reason == ["", ""]


def test_gym_make_and_reset_options_take_a_delay():
    scen = make_scenario("paper-tracking").replace(horizon=0.2)
    actions = np.random.default_rng(5).uniform(-0.3, 0.3, (20, 4))
    want, _ = _run(scen.replace(delay=2), actions)
    env = gym.make("QuadAttitudeFault-v0", scenario=scen, delay=2)
    obs, _ = env.reset(seed=3)
    assert np.array_equal(np.array([obs] + [env.step(a)[0] for a in actions]), want)
    plain = gym.make("QuadAttitudeFault-v0", scenario=scen)
    obs, info = plain.reset(seed=3, options={"delay": 2})  # for this episode only
    assert info["delay"] == 2 and plain.reset(seed=3)[1]["delay"] == 0
    obs, _ = plain.reset(seed=3, options={"delay": 2})
    assert np.array_equal(np.array([obs] + [plain.step(a)[0] for a in actions]), want)
    envs = gym.make_vec("QuadAttitudeFault-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=scen,
                        delay=2)  # fmt: skip
    obs, _ = envs.reset(seed=[3, 3])
    rows = [obs[0]] + [envs.step(np.stack([a, a]))[0][0] for a in actions]
    assert np.array_equal(np.array(rows), want)
    with pytest.raises(ValueError, match="delay must be a whole number"):
        gym.make("QuadAttitudeFault-v0", delay=-2)


def test_a_longer_delay_after_steps_without_one_is_the_fresh_envs():
    """A reset that needs a larger command buffer than the env has stepped with grows its arrays:
    the steps after it use the new ones (the same bits as a new env with that delay)."""
    scen = make_scenario("paper-tracking").replace(horizon=0.2)
    actions = np.random.default_rng(6).uniform(-0.3, 0.3, (20, 4))
    want, _ = _run(scen.replace(delay=3), actions)
    env = gym.make("QuadAttitudeFault-v0", scenario=scen)
    env.reset(seed=1)
    for a in actions[:5]:
        env.step(a)
    before = env.unwrapped._sim.abuf
    obs, _ = env.reset(seed=3, options={"delay": 3})
    assert env.unwrapped._sim.abuf is not before  # grown
    assert np.array_equal(np.array([obs] + [env.step(a)[0] for a in actions]), want)


def test_a_delay_is_bounded_by_name_and_the_bound_is_accepted():
    from quad_ftc_gym.settings import MAX_DELAY

    scen = make_scenario("paper-tracking")
    assert scen.replace(delay=MAX_DELAY).setting.delay == MAX_DELAY
    with pytest.raises(
        ValueError, match=rf"delay = {MAX_DELAY + 1} control periods .* use a delay of 0 to {MAX_DELAY}"
    ):
        scen.replace(delay=MAX_DELAY + 1)
    env = gym.make("QuadAttitudeFault-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="longer than the 1000 periods supported"):
        env.reset(options={"delay": 10**12})  # refused before anything is allocated or written


def test_the_kernel_refuses_a_delay_longer_than_its_ring_instead_of_reading_past_it():
    from quad_ftc_gym import dynamics as D

    sim = SimBatch(2, make_scenario("paper-tracking").replace(delay=2))
    rng = np.random.default_rng(0)
    for i in range(2):
        sim.reset_one(i, rng)
    sim.cfg[1, D.C_DELAY] = 3.0  # what a row written without growing the ring would say
    x = sim.x.copy()
    with pytest.raises(ValueError, match="longer than its ring abuf"):
        sim.step(np.zeros((2, 4)))
    np.testing.assert_array_equal(sim.x, x)
