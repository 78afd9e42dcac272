"""The native vector env: step-for-step equal to single envs (serial and multi-core kernels),
autoreset modes, bad actions, reset masks and seeds, make_vec."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import quad_ftc_gym  # noqa: F401  (registers the env)
from quad_ftc_gym import batch
from quad_ftc_gym.envs import QuadAttitudeFaultEnv, QuadAttitudeFaultVectorEnv
from quad_ftc_gym.faults import RandomFaults
from quad_ftc_gym.scenarios import make_scenario
from quad_ftc_gym.signals import pack_signals

N = 3
INFO_KEYS = ("fault_sigma", "fault_xi", "rotor_sigma", "disturbance", "u_cmd", "u_applied", "rotor_speed")

#: Training scenario with faults early enough to be active within a short test run.
EARLY_FAULTS = make_scenario("random-faults").replace(
    faults=RandomFaults(
        onset=(0.0, 0.1), duration=(0.05, 0.2), targets=("z", "phi", "theta", "psi", "rotor1", "rotor3")
    )
)
SHORT = make_scenario("nominal").replace(horizon=0.05)


def actions_for(step: int, rng: np.random.Generator, scale: float = 0.4) -> np.ndarray:
    a = rng.uniform(-scale, scale, (N, 4))
    if step % 50 == 0:
        a[step // 50 % N] = 1.0  # now and then a saturating command
    return a.astype(np.float32)


def compare_with_single_envs(vec: QuadAttitudeFaultVectorEnv, scenario, n_steps: int, seed: int = 10) -> int:
    """Step ``vec`` and N single envs side by side; returns how many episodes ended."""
    singles = [QuadAttitudeFaultEnv(scenario=scenario) for _ in range(N)]
    vobs, vinfo = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=seed + i)
        assert np.array_equal(vobs[i], obs)
        # Reset info in Gymnasium's batched form: one entry per sub-env plus a "_key" mask.
        assert vinfo["_fault_schedule"][i]
        assert vinfo["fault_schedule"][i] == info["fault_schedule"]
        assert np.array_equal(vinfo["initial_state"][i], info["initial_state"])
    rng = np.random.default_rng(0)
    pending = [False] * N
    ended = 0
    for step in range(n_steps):
        actions = actions_for(step, rng)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:  # NEXT_STEP: the vector env resets this sub-env now
                obs, info = env.reset()
                assert np.array_equal(vobs[i], obs)
                assert vrew[i] == 0.0
                assert not (vterm[i] or vtrunc[i])
                assert not vinfo["_u_cmd"][i]
                assert vinfo["_fault_schedule"][i]
                assert vinfo["fault_schedule"][i] == info["fault_schedule"]
                pending[i] = False
                continue
            obs, rew, term, trunc, info = env.step(actions[i])
            assert np.array_equal(vobs[i], obs), (step, i)
            assert vrew[i] == rew
            assert (vterm[i], vtrunc[i]) == (term, trunc)
            assert vinfo["_u_cmd"][i]
            assert not vinfo.get("_fault_schedule", np.zeros(N, bool))[i]
            assert vinfo["termination_reason"][i] == info["termination_reason"]
            assert vinfo["t"][i] == info["t"]
            for key in INFO_KEYS:
                assert np.array_equal(vinfo[key][i], info[key]), key
            if term or trunc:
                pending[i] = True
                ended += 1
    return ended


@pytest.mark.parametrize("parallel", [False, True], ids=["serial", "parallel"])
def test_vector_env_equals_single_envs_on_random_faults(parallel):
    vec = QuadAttitudeFaultVectorEnv(num_envs=N, scenario="random-faults", parallel=parallel)
    assert vec.sim.parallel is parallel
    compare_with_single_envs(vec, "random-faults", 300)


@pytest.mark.parametrize("parallel", [False, True], ids=["serial", "parallel"])
def test_vector_env_equals_single_envs_with_active_faults_and_resets(parallel):
    vec = QuadAttitudeFaultVectorEnv(num_envs=N, scenario=EARLY_FAULTS, parallel=parallel)
    compare_with_single_envs(vec, EARLY_FAULTS, 300)
    assert any(s.events for s in vec.sim.schedules)
    short = QuadAttitudeFaultVectorEnv(num_envs=N, scenario=SHORT, parallel=parallel)
    assert compare_with_single_envs(short, SHORT, 120) == 2 * N


def test_parallel_kernel_equals_the_serial_one_on_a_large_batch():
    n = 70
    serial = QuadAttitudeFaultVectorEnv(num_envs=n, scenario=EARLY_FAULTS, parallel=False)
    parallel = QuadAttitudeFaultVectorEnv(num_envs=n, scenario=EARLY_FAULTS)
    assert parallel.sim.parallel  # 70 >= the threshold: the multi-core kernel by default
    a, b = serial.reset(seed=0)[0], parallel.reset(seed=0)[0]
    assert np.array_equal(a, b)
    rng = np.random.default_rng(1)
    for _ in range(200):
        act = rng.uniform(-1, 1, (n, 4))
        out_s, out_p = serial.step(act), parallel.step(act)
        for x, y in zip(out_s[:4], out_p[:4]):
            assert np.array_equal(x, y)
    assert np.array_equal(serial.sim.x, parallel.sim.x)


# ---------------------------------------------------------------------------------------------
# Autoreset
# ---------------------------------------------------------------------------------------------
def test_next_step_autoreset():
    vec = QuadAttitudeFaultVectorEnv(num_envs=2, scenario=SHORT)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    first, _ = vec.reset(seed=0)
    zero = np.zeros((2, 4), dtype=np.float32)
    for _ in range(SHORT.max_steps - 1):
        _, _, term, trunc, _ = vec.step(zero)
        assert not (term.any() or trunc.any())
    last, reward, term, trunc, _ = vec.step(zero)
    assert trunc.all()
    assert not term.any()
    assert not np.array_equal(last, first)
    obs, reward, term, trunc, info = vec.step(np.full((2, 4), 0.5, dtype=np.float32))
    assert np.array_equal(obs, first)  # the fixed initial state of the scenario, at t = 0
    np.testing.assert_array_equal(reward, 0.0)
    assert not (term.any() or trunc.any())
    assert not info["_u_cmd"].any()
    assert np.array_equal(vec.sim.steps, [0, 0])
    # And the new episode runs normally.
    obs, reward, *_ = vec.step(zero)
    assert (reward != 0).all()
    assert obs[0, -1] == pytest.approx(vec.dt)


def test_same_step_autoreset():
    vec = QuadAttitudeFaultVectorEnv(num_envs=2, scenario=SHORT, autoreset_mode=AutoresetMode.SAME_STEP)
    single = QuadAttitudeFaultEnv(scenario=SHORT)
    first, _ = vec.reset(seed=0)
    single.reset(seed=0)
    zero = np.zeros((2, 4), dtype=np.float32)
    for _ in range(SHORT.max_steps - 1):
        _, _, _, _, info = vec.step(zero)
        single.step(zero[0])
        assert "final_obs" not in info
    obs, reward, term, trunc, info = vec.step(zero)
    assert not term.any()
    last, last_reward, _, last_trunc, last_info = single.step(zero[0])
    assert last_trunc
    assert trunc.all()
    assert info["_final_obs"].all()
    assert np.array_equal(info["final_obs"][0], last)
    assert not np.array_equal(info["final_obs"][0], first[0])
    assert np.array_equal(obs, first)  # already reset within the step
    assert reward[0] == last_reward  # the reward of the last step, not of the reset
    assert info["final_info"]["t"][0] == pytest.approx(last_info["t"])
    assert info["final_info"]["_t"].all()
    obs, *_ = vec.step(zero)
    assert obs[0, -1] == pytest.approx(vec.dt)


def test_only_the_ended_sub_env_resets():
    vec = QuadAttitudeFaultVectorEnv(num_envs=2, scenario=SHORT, autoreset_mode=AutoresetMode.SAME_STEP)
    vec.reset(seed=0, options={"initial_state": np.zeros(8)})
    vec.reset(seed=0, options={"initial_state": [-1.5, 0, 0, 0], "reset_mask": np.array([True, False])})
    obs, _, term, trunc, info = vec.step(np.zeros((2, 4), dtype=np.float32))
    assert term.tolist() == [True, False]
    assert not trunc.any()
    assert info["termination_reason"][0] == "ground"
    assert info["_final_obs"].tolist() == [True, False]
    assert info["final_obs"][0][0] < -1.0
    assert obs[1, -1] == pytest.approx(vec.dt)  # env 1 just stepped
    assert obs[0, -1] == 0.0  # env 0 restarted from the scenario's own initial state


@pytest.mark.parametrize(
    ("name", "mode"),
    [
        ("NextStep", AutoresetMode.NEXT_STEP),
        ("SameStep", AutoresetMode.SAME_STEP),
        ("next_step", AutoresetMode.NEXT_STEP),
        ("same_step", AutoresetMode.SAME_STEP),
    ],
)
def test_autoreset_mode_strings(name, mode):
    """The class docstring documents ``"next_step"`` and ``"same_step"``.

    The snake-case spellings fail while ``QuadAttitudeFaultVectorEnv.__init__`` converts the string
    with ``AutoresetMode(value)``, whose values are "NextStep" / "SameStep" / "Disabled".
    """
    vec = QuadAttitudeFaultVectorEnv(num_envs=1, autoreset_mode=name)
    assert vec.autoreset_mode == mode
    assert vec.metadata["autoreset_mode"] == mode


def test_unsupported_autoreset_mode():
    with pytest.raises(ValueError, match="not supported"):
        QuadAttitudeFaultVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.DISABLED)


def test_max_episode_steps_truncates_earlier():
    vec = QuadAttitudeFaultVectorEnv(num_envs=2, scenario="nominal", max_episode_steps=7)
    vec.reset(seed=0)
    for k in range(1, 8):
        _, _, term, trunc, _ = vec.step(np.zeros((2, 4)))
        assert trunc.all() == (k == 7)
        assert not term.any()
    for bad in (0, 2.5, True):  # True was taken as a limit of one step
        with pytest.raises(ValueError, match="an episode step limit must be an integer >= 1"):
            QuadAttitudeFaultVectorEnv(num_envs=2, max_episode_steps=bad)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Bad actions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_action_raises_and_changes_nothing(bad):
    vec, twin = (QuadAttitudeFaultVectorEnv(num_envs=N, scenario="paper-tracking") for _ in range(2))
    for v in (vec, twin):
        v.reset(seed=4)
        for _ in range(5):
            v.step(np.full((N, 4), 0.05))
    x, steps, obs = vec.sim.x.copy(), vec.sim.steps.copy(), vec.sim.obs.copy()
    actions = np.full((N, 4), 0.1)
    actions[1, 2] = bad
    with pytest.raises(ValueError, match="for env 1 is not finite"):
        vec.step(actions)
    assert np.array_equal(vec.sim.x, x)
    assert np.array_equal(vec.sim.steps, steps)
    assert np.array_equal(vec.sim.obs, obs)
    good = np.full((N, 4), 0.02)
    for a, b in zip(vec.step(good)[:4], twin.step(good)[:4]):
        assert np.array_equal(a, b)


def test_non_finite_action_in_a_batch_of_one():
    vec = QuadAttitudeFaultVectorEnv(num_envs=1, scenario="paper-tracking")
    vec.reset(seed=0)
    x = vec.sim.x.copy()
    with pytest.raises(ValueError, match="not finite"):
        vec.step(np.array([[0.0, math.nan, 0.0, 0.0]]))
    assert np.array_equal(vec.sim.x, x)


def test_action_shape_is_checked():
    vec = QuadAttitudeFaultVectorEnv(num_envs=N)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 4\), .* got \(4,\)"):
        vec.step(np.zeros(4))
    one = QuadAttitudeFaultVectorEnv(num_envs=1)  # one env's (4,) is not a batch of one either
    one.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 4\), .* got \(4,\)"):
        one.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 4\), .* got \(4,\)"):
        one.advance(np.zeros(4), np.ones(1, bool))


# ---------------------------------------------------------------------------------------------
# Reset
# ---------------------------------------------------------------------------------------------
def test_seed_list_and_int_seed_agree():
    a = QuadAttitudeFaultVectorEnv(num_envs=N, scenario="random-faults")
    b = QuadAttitudeFaultVectorEnv(num_envs=N, scenario="random-faults")
    assert np.array_equal(a.reset(seed=20)[0], b.reset(seed=[20, 21, 22])[0])
    obs, _ = a.reset(seed=[5, 5, 5])
    assert np.array_equal(obs[0], obs[1])
    assert np.array_equal(obs[1], obs[2])
    with pytest.raises(ValueError, match="got 2 seeds for 3 envs"):
        a.reset(seed=[1, 2])
    assert np.array_equal(a.reset(seed=np.array([20, 21, 22]))[0], b.reset(seed=20)[0])
    for bad in (1.5, "abc", True):  # a float raised "'float' object is not iterable"; a string was a list of seeds
        with pytest.raises(TypeError, match="seed must be a whole number"):
            a.reset(seed=bad)  # type: ignore[arg-type]


def test_reset_mask_resets_only_the_chosen_sub_envs():
    vec = QuadAttitudeFaultVectorEnv(num_envs=N, scenario="random-faults")
    vec.reset(seed=0)
    for _ in range(10):
        vec.step(np.full((N, 4), 0.05))
    x, steps = vec.sim.x.copy(), vec.sim.steps.copy()
    obs, info = vec.reset(options={"reset_mask": np.array([False, True, False]), "initial_state": np.zeros(8)})
    assert info["_fault_schedule"].tolist() == [False, True, False]
    assert info["_initial_state"].tolist() == [False, True, False]
    np.testing.assert_array_equal(info["initial_state"][1], np.zeros(8))
    assert np.array_equal(vec.sim.x[[0, 2]], x[[0, 2]])
    assert np.array_equal(vec.sim.steps, [steps[0], 0, steps[2]])
    assert np.array_equal(vec.sim.x[1], np.zeros(8))
    assert obs[1, -1] == 0.0
    with pytest.raises(ValueError, match=r"reset_mask must have shape \(3,\)"):
        vec.reset(options={"reset_mask": [True, False]})


def test_reset_options_are_validated_like_the_single_env():
    vec = QuadAttitudeFaultVectorEnv(num_envs=N)
    with pytest.raises(ValueError, match="valid options"):
        vec.reset(seed=0, options={"initial_sate": np.zeros(8)})
    with pytest.raises(ValueError, match="valid scenarios"):
        vec.reset(seed=0, options={"scenario": "hover"})


def test_make_vec_returns_the_native_vector_env():
    envs = gym.make_vec("QuadAttitudeFault-v0", num_envs=4, scenario="nominal")
    assert type(envs) is QuadAttitudeFaultVectorEnv
    assert envs.num_envs == 4
    assert envs.scenario.name == "nominal"
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 30)
    assert envs.observation_space.contains(obs)
    obs, reward, *_ = envs.step(envs.action_space.sample())
    assert reward.shape == (4,)
    envs.close()


def test_same_step_top_level_info_of_an_ended_env_is_its_reset_info_only():
    from quad_ftc_gym import QuadAttitudeFaultVectorEnv, make_scenario

    scen = make_scenario("nominal").replace(horizon=1.0)
    envs = QuadAttitudeFaultVectorEnv(2, scenario=scen, autoreset_mode="same_step")
    envs.reset(seed=0, options={"initial_state": [scen.z_floor - 0.5, 0, 0, 0, 0, 0, 0, 0]})
    envs.reset(seed=0, options={"reset_mask": np.array([False, True])})  # env 1 starts normally
    _, _, terminated, _, info = envs.step(np.zeros((2, 4)))
    assert list(terminated) == [True, False]
    assert not info["_termination_reason"][0] and info["_termination_reason"][1]
    assert info["final_info"]["termination_reason"][0] == "ground"
    assert info["_fault_schedule"][0]  # the new episode's reset info
    assert info["t"][0] == 0.0 and info["_t"][0]


def test_the_kernel_decides_the_end_and_leaves_unstepped_envs_unended():
    """``terminated`` and ``truncated`` come from the step kernel (reason, horizon); a sub-env
    the step did not advance reads as neither, whatever it read before."""
    vec = QuadAttitudeFaultVectorEnv(num_envs=3, scenario=make_scenario("nominal").replace(horizon=0.004))
    vec.reset(seed=0)
    falling = np.array([vec.scenario.z_floor + 1e-4, 0, 0, 0, -5.0, 0, 0, 0])
    vec.reset(options={"initial_state": falling, "reset_mask": np.array([True, False, False])})
    term, trunc = vec.advance(np.zeros((3, 4)), np.array([True, True, False]))
    assert term.tolist() == [True, False, False] and not trunc.any()
    assert vec.reasons[0] != 0 and vec.sim.terminated.tolist() == term.tolist()
    for _ in range(3):
        term, trunc = vec.advance(np.zeros((3, 4)), np.array([False, True, True]))
    assert trunc.tolist() == [False, True, False] and not term.any()  # sub-env 1: 4 steps = 4 ms
    with pytest.raises(ValueError, match="read-only"):
        vec.observations[0, 0] = 1.0


def test_spaces_are_defined_once_and_batched_by_gymnasium():
    from gymnasium.vector.utils import batch_space

    from quad_ftc_gym.batch import action_space, observation_space
    from quad_ftc_gym.residual import ResidualVectorEnv, agent_observation_space

    env, vec = QuadAttitudeFaultEnv(), QuadAttitudeFaultVectorEnv(num_envs=5)
    assert env.observation_space == vec.single_observation_space == observation_space()
    assert env.action_space == vec.single_action_space == action_space()
    assert vec.observation_space == batch_space(observation_space(), 5)
    assert vec.action_space == batch_space(action_space(), 5)
    res = ResidualVectorEnv(5, "pid")
    assert isinstance(res, gym.vector.VectorWrapper) and isinstance(res.unwrapped, QuadAttitudeFaultVectorEnv)
    assert res.observation_space == batch_space(agent_observation_space(), 5)
    assert res.action_space == vec.action_space and res.num_envs == 5


def test_info_fields_take_one_envs_rows_or_a_batchs_and_refuse_more_axes():
    from quad_ftc_gym.batch import info_fields
    from quad_ftc_gym.dynamics import INFO_DIM

    inf, rew, sat = np.arange(3.0 * INFO_DIM).reshape(3, INFO_DIM), np.arange(15.0).reshape(3, 5), np.zeros(3, bool)
    batch = info_fields(inf, rew, sat)
    one = info_fields(inf[1], rew[1], False)
    assert batch["reward_termination"].tolist() == [4.0, 9.0, 14.0] and one["reward_termination"] == 9.0
    assert batch["t"][1] == one["t"] and batch["u_cmd"][1].tolist() == one["u_cmd"].tolist()
    with pytest.raises(ValueError, match="got 3-D"):
        info_fields(inf[None], rew[None], sat[None])


def test_a_batch_packs_what_every_reset_shares_once_while_the_drawn_schedules_age_out():
    """Random sources draw a new schedule and disturbance per episode: they must not push the
    scenario's packed rows (which every reset uses) out of the batch's cache."""
    sim = batch.SimBatch(2, make_scenario("random-faults"))
    rng = np.random.default_rng(0)
    sim.reset_one(0, rng)
    rows = sim._scenario_rows(sim.base)
    for _ in range(3 * batch._PACK_CACHE_SIZE):
        sim.reset_one(1, rng)
    assert sim._scenario_rows(sim.base) is rows  # packed at the first reset, never again
    assert len(sim._cache) <= batch._PACK_CACHE_SIZE
    off, sines, _ = pack_signals(sim.disturbances[1].channels, sim.dist_sin.shape[2], 0)
    np.testing.assert_array_equal(sim.dist_off[1], off)  # the last episode's own disturbance
    np.testing.assert_array_equal(sim.dist_sin[1], sines)
    np.testing.assert_array_equal(sim.events[1], sim.schedules[1].pack(sim.events.shape[1]))


def test_the_vector_env_steps_only_after_a_reset_that_reset_every_sub_env():
    vec = QuadAttitudeFaultVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        vec.step(np.zeros((2, 4)))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        vec.advance(np.zeros((2, 4)), np.ones(2, dtype=np.bool_))
    with pytest.raises(ValueError, match="the first reset"):
        vec.reset(seed=0, options={"reset_mask": np.array([True, False])})
    vec.reset(seed=0)
    vec.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="fault"):
        vec.reset(options={"fault_schedule": "no-such-schedule"})
    with pytest.raises(RuntimeError, match="a reset that raised"):
        vec.step(np.zeros((2, 4)))
    vec.reset(seed=1)
    obs, *_ = vec.step(np.zeros((2, 4)))
    assert np.isfinite(obs).all()


# ---------------------------------------------------------------------------------------------
# What crosses into the kernel is checked at the boundary (SimBatch.step, check_mask)
# ---------------------------------------------------------------------------------------------
def test_the_batch_interface_refuses_a_mask_of_the_wrong_length_dtype_or_type_and_changes_nothing():
    """A mask shorter than the batch was read past its end by the compiled kernel (a 3-long
    all-True mask on 4 envs stepped env 3 too), a longer one was accepted, and ``restart`` of the
    wrong length raised a bare IndexError."""
    vec = QuadAttitudeFaultVectorEnv(num_envs=4)
    vec.reset(seed=0)
    times, x = vec.times.copy(), vec.sim.x.copy()
    act = np.full((4, 4), 0.3, np.float32)
    for mask, error, match in [
        (np.ones(3, bool), ValueError, r"mask must have shape \(4,\).*got \(3,\)"),
        (np.ones(4000, bool), ValueError, r"mask must have shape \(4,\).*got \(4000,\)"),
        (np.ones((4, 1), bool), ValueError, r"mask must have shape \(4,\)"),
        (np.array([0, 2, 1, 0]), TypeError, r"mask must be a bool array .* got dtype int64"),
        (np.ones(4), TypeError, "got dtype float64"),
    ]:
        with pytest.raises(error, match=match):
            vec.advance(act, mask)
        with pytest.raises(error, match=match):
            vec.restart(mask)
        np.testing.assert_array_equal(vec.times, times)
        np.testing.assert_array_equal(vec.sim.x, x)
    with pytest.raises(ValueError, match=r"actions must have shape \(4, 4\)"):
        vec.advance(np.zeros((3, 4)), np.ones(4, bool))
    # A strided mask is read as the mask it is, not as the memory under it.
    strided = np.zeros(8, bool)
    strided[::2] = [True, False, True, False]
    assert not strided[::2].flags.c_contiguous
    vec.advance(act, strided[::2])
    assert (vec.times > times).tolist() == [True, False, True, False]


def test_reset_mask_must_be_one_flag_per_sub_env():
    vec = QuadAttitudeFaultVectorEnv(num_envs=N)
    vec.reset(seed=0)
    with pytest.raises(TypeError, match=r"reset_mask must be a bool array .* got dtype int64"):
        vec.reset(options={"reset_mask": np.array([0, 2, 0])})
    vec.reset(options={"reset_mask": [False, True, False]})  # a list of bools is a bool array
    vec.reset(options={"reset_mask": np.array([0, 1, 0])})  # and 0/1 integers are flags


@pytest.mark.parametrize("num_envs", [2.7, 2.0, "4", True, 0, -1, None])
def test_num_envs_must_be_a_whole_number_of_at_least_one(num_envs):
    with pytest.raises(ValueError, match=rf"num_envs must be a whole number >= 1, got {re.escape(repr(num_envs))}"):
        QuadAttitudeFaultVectorEnv(num_envs=num_envs)
    with pytest.raises(ValueError, match="num_envs must be a whole number"):
        gym.make_vec("QuadAttitudeFault-v0", num_envs=num_envs)


def test_num_envs_may_be_a_numpy_integer():
    assert QuadAttitudeFaultVectorEnv(num_envs=np.int64(2)).num_envs == 2  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [np.zeros((N, 4), complex), np.zeros((N, 4), bool), np.full((N, 4), "0.1")])
def test_an_action_that_is_not_real_numbers_is_refused_and_changes_nothing(bad):
    """A complex action was accepted with only numpy's ComplexWarning (its imaginary part dropped)."""
    vec = QuadAttitudeFaultVectorEnv(num_envs=N)
    vec.reset(seed=0)
    x = vec.sim.x.copy()
    with pytest.raises(TypeError, match=f"actions must be real numbers .* got dtype {bad.dtype}"):
        vec.step(bad)
    with pytest.raises(TypeError, match="actions must be real numbers"):
        vec.advance(bad, np.ones(N, bool))
    np.testing.assert_array_equal(vec.sim.x, x)
    vec.step(np.zeros((N, 4), np.int32))  # integers are real numbers
