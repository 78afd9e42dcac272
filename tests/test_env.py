"""The single env: hover, the step is the shared physics, checkers and registration, robustness
(property test), bad actions, reset options, episode end, info contents, rewards, determinism."""

from __future__ import annotations

import functools
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.disturbances import Disturbance
from quad_ftc_gym.envs import QuadAttitudeFaultEnv
from quad_ftc_gym.faults import FaultEvent, FaultSchedule
from quad_ftc_gym.references import Reference
from quad_ftc_gym.scenarios import make_scenario

ZERO8 = np.zeros(8)
ZERO_ACTION = np.zeros(4, dtype=np.float32)


def hover_scenario():
    return make_scenario("nominal").replace(reference=Reference.constant(z=0.0))


def pd_action(env: QuadAttitudeFaultEnv) -> np.ndarray:
    """A gentle PD regulator to the origin on the nominal model (keeps long rollouts alive)."""
    q = env.unwrapped.scenario.nominal
    x = env.unwrapped.state
    u = np.array(
        [
            q.m * (q.g - 4.0 * x[0] - 4.0 * x[4]),
            q.Ix * (-25.0 * x[1] - 10.0 * x[5]),
            q.Iy * (-25.0 * x[2] - 10.0 * x[6]),
            q.Iz * (-25.0 * x[3] - 10.0 * x[7]),
        ]
    )
    return env.unwrapped.action_map.to_action(u)


# ---------------------------------------------------------------------------------------------
# Hover and the physics
# ---------------------------------------------------------------------------------------------
def test_zero_action_holds_hover():
    env = QuadAttitudeFaultEnv(scenario=hover_scenario())
    obs, info = env.reset(seed=0, options={"initial_state": ZERO8})
    np.testing.assert_array_equal(obs, 0.0)
    assert info["t"] == 0.0
    n = 1000
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(ZERO_ACTION)
        assert not (terminated or truncated)
    np.testing.assert_allclose(env.state, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.delete(obs, D.O_T), 0.0, atol=1e-12)
    assert obs[D.O_T] == pytest.approx(n * env.dt, rel=1e-6)
    assert reward == pytest.approx(0.0, abs=1e-10)
    assert not info["saturated"]
    np.testing.assert_allclose(info["u_applied"], [env.scenario.nominal.hover_thrust, 0, 0, 0], atol=1e-12)


def test_one_step_is_n_substeps_of_the_shared_rk4():
    """Physics exists once: without faults or disturbance, a step is nsub RK4 steps with the
    rotor-realised input held."""
    scen = make_scenario("nominal")
    env = QuadAttitudeFaultEnv(scenario=scen)
    x0 = np.array([0.2, 0.1, -0.05, 0.3, 0.4, -0.2, 0.3, 0.1])
    env.reset(seed=0, options={"initial_state": x0})
    action = np.array([0.05, -0.1, 0.2, 0.03], dtype=np.float32)
    _, _, _, _, info = env.step(action)

    p = scen.plant.pack()
    u_cmd = env.action_map.to_physical(action.astype(np.float64))
    np.testing.assert_allclose(info["u_cmd"], u_cmd, rtol=1e-15)
    w = D.inverse_mixer(u_cmd, p)
    _, omega_t = D.rotor_speeds(w)
    u = D.mixer(w, p)
    x = x0.copy()
    for _ in range(scen.n_substeps):
        x = D.rk4_step(x, scen.physics_dt, u, np.zeros(4), omega_t, p)
    np.testing.assert_allclose(env.state, x, rtol=1e-14, atol=1e-16)
    assert env.unwrapped._sim.obs[0, D.O_OMEGA_T] == np.float32(omega_t)


def test_observation_layout():
    env = QuadAttitudeFaultEnv("paper-tracking")
    env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([0.01, 0.02, -0.01, 0.0], dtype=np.float32))
    ref = env.scenario.reference
    t = info["t"]
    r = np.array([sig(t) for sig in ref.channels])  # (4, 3)
    x = env.state
    np.testing.assert_allclose(obs[D.O_Q : D.O_Q + 4], x[:4], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_QD : D.O_QD + 4], x[4:], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_R : D.O_R + 4], r[:, 0], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_RD : D.O_RD + 4], r[:, 1], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_RDD : D.O_RDD + 4], r[:, 2], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_E : D.O_E + 4], x[:4] - r[:, 0], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[D.O_ED : D.O_ED + 4], x[4:] - r[:, 1], rtol=1e-6, atol=1e-7)
    assert obs[D.O_T] == pytest.approx(50 * env.dt, rel=1e-6)
    assert t == pytest.approx(50 * env.dt, rel=1e-12)
    assert obs.dtype == np.float32
    assert env.observation_space.contains(obs)


def test_docstring_action_table_matches_the_action_map():
    """The env docstring is its spec: its half-range column is the real map."""
    doc = QuadAttitudeFaultEnv.__doc__ or ""
    rows = re.findall(r"^\s*\| (\d) \| [^|]+\| [^|]+\| ([\d.]+) \|", doc, flags=re.MULTILINE)
    assert [int(i) for i, _ in rows] == [0, 1, 2, 3]
    half = QuadAttitudeFaultEnv().action_map.half
    np.testing.assert_allclose([float(v) for _, v in rows], half, rtol=5e-3)


# ---------------------------------------------------------------------------------------------
# Checkers and registration
# ---------------------------------------------------------------------------------------------
def test_gymnasium_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("QuadAttitudeFault-v0")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", ["QuadAttitudeFault-v0", "QuadAttitudeFaultResidual-v0"])
def test_a_first_reset_that_raised_leaves_a_gym_make_env_that_resets_and_steps(env_id):
    """Through gym.make's wrappers, a first reset with a bad option raised, and the next reset and
    step then failed inside Gymnasium 1.4's passive checker (TypeError: cannot unpack
    non-iterable NoneType object). The registration leaves that checker out (docs/design.md,
    "Upstream"); test_gymnasium_env_checker_passes runs Gymnasium's full checker instead."""
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"bogus": 1})
    obs, _ = env.reset(seed=0)
    for _ in range(2):
        obs, reward, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert np.isfinite(obs).all() and math.isfinite(reward)
    env.close()


@pytest.mark.xfail(strict=True, raises=TypeError, reason="Gymnasium's PassiveEnvChecker after a failed first reset")
def test_gymnasiums_passive_checker_still_breaks_after_a_first_reset_that_raised():
    """The upstream bug behind the registration's disable_env_checker=True: when this starts to
    pass (a Gymnasium that fixed it), put the checker back (quad_ftc_gym/__init__.py)."""
    env = gym.make("QuadAttitudeFault-v0", disable_env_checker=False)
    with pytest.raises(ValueError):
        env.reset(seed=0, options={"bogus": 1})
    env.reset(seed=0)
    env.step(np.zeros(4, np.float32))


def test_an_action_that_is_not_real_numbers_is_refused():
    """A complex action was accepted with numpy's ComplexWarning only (the imaginary part dropped)."""
    env = QuadAttitudeFaultEnv()
    env.reset(seed=0)
    x = env.state
    with pytest.raises(TypeError, match=r"actions must be real numbers .* got dtype complex128"):
        env.step(np.array([0.1 + 0.5j, 0, 0, 0]))
    np.testing.assert_array_equal(env.state, x)


def test_stable_baselines3_env_checker_passes():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(QuadAttitudeFaultEnv(), warn=True)


@pytest.mark.parametrize("env_id", ["QuadAttitudeFault-v0", "quad_ftc_gym:QuadAttitudeFault-v0"])
def test_gym_make(env_id):
    env = gym.make(env_id, scenario="nominal")
    assert isinstance(env.unwrapped, QuadAttitudeFaultEnv)
    assert env.unwrapped.scenario.name == "nominal"
    obs, _ = env.reset(seed=1)
    obs2, *_ = env.step(env.action_space.sample())
    assert obs.shape == obs2.shape == (D.OBS_DIM,)
    env.close()


def test_render_rgb_array():
    env = QuadAttitudeFaultEnv("paper-tracking", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(ZERO_ACTION)
    frame = env.render()
    assert frame is not None
    assert frame.dtype == np.uint8
    assert frame.ndim == 3
    assert frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    with pytest.raises(ValueError, match="valid: \\['rgb_array'\\]"):
        QuadAttitudeFaultEnv(render_mode="human")


# ---------------------------------------------------------------------------------------------
# Robustness (property test)
# ---------------------------------------------------------------------------------------------
@functools.cache
def robust_env(setting: str) -> QuadAttitudeFaultEnv:
    return QuadAttitudeFaultEnv("paper-tracking", setting=setting)


box = st.floats(-1.0, 1.0, allow_nan=False, width=32)


@settings(max_examples=30)
@given(
    action=st.tuples(box, box, box, box),
    x0=st.tuples(
        st.floats(-0.9, 5.0),
        st.floats(-1.2, 1.2),
        st.floats(-1.2, 1.2),
        st.floats(-3.0, 3.0),
        st.floats(-5.0, 5.0),
        st.floats(-5.0, 5.0),
        st.floats(-5.0, 5.0),
        st.floats(-5.0, 5.0),
    ),
    n_steps=st.integers(1, 200),
    faulty=st.booleans(),
    setting=st.sampled_from(["digital", "ideal"]),
)
def test_any_action_from_any_start_stays_finite_or_terminates_with_a_reason(action, x0, n_steps, faulty, setting):
    env = robust_env(setting)
    options: dict[str, object] = {"initial_state": np.array(x0)}
    if faulty:
        options["fault_schedule"] = FaultSchedule(
            (FaultEvent("rotor2", 0.0, math.inf, sigma=0.2), FaultEvent("phi", 0.0, math.inf, 0.5, 0.3, 5.0, 0.0, 0.45))
        )
    obs, _ = env.reset(seed=0, options=options)
    assert np.all(np.isfinite(obs))
    a = np.array(action, dtype=np.float32)
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(a)
        assert terminated == (info["termination_reason"] != "")
        assert np.all(np.isfinite(env.state))
        if terminated:
            assert info["termination_reason"] in D.REASONS[1:]
            break
        assert np.all(np.isfinite(obs))
        assert math.isfinite(reward)
        assert not truncated


# ---------------------------------------------------------------------------------------------
# Bad actions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_raises_and_leaves_the_env_as_it_was(bad):
    env, twin = QuadAttitudeFaultEnv("paper-tracking"), QuadAttitudeFaultEnv("paper-tracking")
    for e in (env, twin):
        e.reset(seed=3)
        for _ in range(5):
            e.step(np.full(4, 0.01, dtype=np.float32))
    before = env.state
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([0.0, bad, 0.0, 0.0]))
    np.testing.assert_array_equal(env.state, before)
    # The next good step is the one the env would have taken anyway.
    good = np.array([0.02, -0.01, 0.0, 0.01], dtype=np.float32)
    out, ref = env.step(good), twin.step(good)
    np.testing.assert_array_equal(out[0], ref[0])
    assert out[1:4] == ref[1:4]
    assert out[4]["t"] == ref[4]["t"]


@pytest.mark.parametrize(
    "action", [0.1, [0.1], [0.1, 0.0, 0.0], [[0.1, 0.0, 0.0, 0.0]]], ids=["scalar", "(1,)", "(3,)", "(1, 4)"]
)
def test_a_wrongly_shaped_action_raises_and_names_the_shape(action):
    """numpy would broadcast a scalar or a (1,) action to all four channels without a word."""
    env = QuadAttitudeFaultEnv()
    env.reset(seed=0)
    before = env.state
    with pytest.raises(
        ValueError, match=rf"action must have shape \(4,\) .* got shape {re.escape(str(np.shape(action)))}"
    ):
        env.step(np.asarray(action, dtype=np.float32))
    np.testing.assert_array_equal(env.state, before)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="call reset"):
        QuadAttitudeFaultEnv().step(ZERO_ACTION)


def test_digital_actions_are_clipped_to_the_box_and_ideal_ones_are_not():
    digital = QuadAttitudeFaultEnv("nominal")
    infos = []
    for a in ([1.0, 0, 0, 0], [3.0, 0, 0, 0]):
        digital.reset(seed=0)
        infos.append(digital.step(np.array(a, dtype=np.float32))[4])
    np.testing.assert_array_equal(infos[0]["u_cmd"], infos[1]["u_cmd"])
    assert infos[0]["reward_effort"] == infos[1]["reward_effort"] == pytest.approx(-0.001)

    ideal = QuadAttitudeFaultEnv("nominal", setting="ideal")
    ideal.reset(seed=0)
    info = ideal.step(np.array([3.0, 0, 0, 0]))[4]
    assert info["u_cmd"][0] == pytest.approx(ideal.action_map.to_physical(np.array([3.0, 0, 0, 0]))[0])
    assert not info["saturated"]


def test_rotor_saturation_is_reported_and_limits_the_applied_input():
    env = QuadAttitudeFaultEnv(scenario=hover_scenario())
    env.reset(seed=0, options={"initial_state": ZERO8})
    info = env.step(np.array([0.0, 0.05, 0.0, 0.0], dtype=np.float32))[4]
    assert not info["saturated"]
    np.testing.assert_allclose(info["u_applied"], info["u_cmd"], rtol=1e-12, atol=1e-12)
    env.reset(seed=0, options={"initial_state": ZERO8})
    info = env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))[4]
    assert info["saturated"]
    assert 0.0 < info["u_applied"][1] < info["u_cmd"][1]
    assert np.max(np.abs(info["rotor_speed"])) == pytest.approx(env.scenario.actuator.omega_max)


# ---------------------------------------------------------------------------------------------
# Reset options
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "match"),
    [
        (
            {"initial_sate": ZERO8},
            r"unknown reset option\(s\) \['initial_sate'\]; valid options: \[.*'initial_state'.*\]",
        ),
        ({"scenario": "hover"}, r"unknown scenario 'hover'; valid scenarios: \[.*'nominal'.*\]"),
        ({"fault_schedule": "paperr"}, r"unknown fault schedule 'paperr'; valid presets: \[.*'paper'.*\]"),
        ({"disturbance": "gusts"}, r"unknown disturbance 'gusts'; valid names: \[.*'paper'.*\]"),
        ({"initial_state": np.zeros(5)}, r"must have 8 entries \[z, phi, theta, psi, zdot, phidot, thetadot, psidot\]"),
        ({"initial_state": [0.0, math.nan, 0.0, 0.0]}, "must be finite"),
        ({"scenario": make_scenario("nominal").replace(control_dt=2e-3)}, "control_dt=0.002.*make a new env"),
        ({"scenario": "paper-tracking-v0", "initial_index": 3}, r"out of range \[0, 1\)"),
        ({"initial_index": 1.5}, r"'initial_index' must be a whole number >= 0 \(an index\), got 1.5"),
        ({"fault_index": True}, r"'fault_index' must be a whole number >= 0 \(an index\), got True"),
        ({"fault_index": -1}, r"'fault_index' must be a whole number >= 0"),
        ({"fault_index": 3}, r"'fault_index' picks a schedule of a held-out family.*FaultSchedule.*'heldout'"),
        ({"scenario": "random-faults", "fault_index": 3}, r"RandomFaults, which has no index"),
        ({"scenario": "random-faults", "initial_index": 0}, r"draws them from UniformInitialState; leave it out"),
    ],
)
def test_bad_reset_options_raise_and_name_the_valid_choices(options, match):
    env = QuadAttitudeFaultEnv()
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_ideal_scenario_in_a_digital_env_raises():
    env = QuadAttitudeFaultEnv()
    with pytest.raises(ValueError, match="n_substeps"):
        env.reset(options={"scenario": make_scenario("paper-tracking", setting="ideal")})


def test_options_must_be_a_dict():
    with pytest.raises(TypeError, match="must be a dict"):
        QuadAttitudeFaultEnv().reset(options=["initial_state"])  # type: ignore[arg-type]


PHI_HALF = {"events": [{"target": "phi", "t_on": 0.0, "t_off": 1.0, "sigma": 0.5}], "name": "half-phi"}


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("none", FaultSchedule.none()),
        ("paper", FaultSchedule.paper()),
        (FaultSchedule.paper(), FaultSchedule.paper()),
        (PHI_HALF, FaultSchedule.from_dict(PHI_HALF)),
        (FaultSchedule.from_dict(PHI_HALF).to_json(), FaultSchedule.from_dict(PHI_HALF)),
    ],
    ids=["none", "paper-name", "instance", "dict", "json"],
)
def test_fault_schedule_option_is_used_and_reported(spec, expected):
    env = QuadAttitudeFaultEnv("paper-tracking")
    _, info = env.reset(seed=0, options={"fault_schedule": spec})
    assert info["fault_schedule"] == expected.to_dict()
    assert FaultSchedule.from_dict(info["fault_schedule"]) == expected
    assert env.fault_schedule == expected
    # What the step reports is what the schedule says at t = 0.
    step_info = env.step(np.array([0.0, 0.05, 0.0, 0.0], dtype=np.float32))[4]
    np.testing.assert_array_equal(step_info["fault_sigma"], expected.state(0.0)["sigma"])
    # The next plain reset goes back to the scenario's own schedule.
    _, info = env.reset(seed=0)
    assert info["fault_schedule"] == FaultSchedule.paper().to_dict()


def test_channel_fault_from_options_scales_the_applied_input():
    env = QuadAttitudeFaultEnv("nominal")
    env.reset(seed=0, options={"fault_schedule": PHI_HALF, "initial_state": ZERO8})
    info = env.step(np.array([0.0, 0.1, 0.0, 0.0], dtype=np.float32))[4]
    assert info["fault_sigma"].tolist() == [1.0, 0.5, 1.0, 1.0]
    assert info["u_applied"][1] == pytest.approx(0.5 * info["u_cmd"][1], rel=1e-12)
    assert env.state[5] > 0


def test_other_reset_options():
    env = QuadAttitudeFaultEnv("paper-regulation")
    _, info = env.reset(seed=0, options={"initial_index": 2})
    np.testing.assert_array_equal(info["initial_state"], [2.0, -0.8, 0.6, -0.5, 0, 0, 0, 0])
    _, info = env.reset(seed=0, options={"scenario": "heldout-faults", "fault_index": 4})
    assert info["scenario"] == "heldout-faults-v0"
    assert info["fault_schedule"]["name"] == "heldout-4"
    assert env.active_scenario.name == "heldout-faults"
    env.reset(seed=0, options={"disturbance": "none", "initial_state": ZERO8})
    assert env.step(ZERO_ACTION)[4]["disturbance"].tolist() == [0.0, 0.0, 0.0, 0.0]
    _, info = env.reset(seed=0, options={"initial_state": [0.5, 0.1, 0.0, 0.0]})
    np.testing.assert_array_equal(info["initial_state"], [0.5, 0.1, 0, 0, 0, 0, 0, 0])


# ---------------------------------------------------------------------------------------------
# Episode end
# ---------------------------------------------------------------------------------------------
def test_truncation_at_the_horizon():
    scen = make_scenario("nominal").replace(horizon=0.05)
    env = QuadAttitudeFaultEnv(scenario=scen)
    env.reset(seed=0)
    n = round(0.05 / env.dt)
    assert n == scen.max_steps == 50
    for k in range(1, n + 1):
        _, _, terminated, truncated, info = env.step(ZERO_ACTION)
        assert not terminated
        assert truncated == (k == n)
    assert info["t"] == pytest.approx(0.05)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(ZERO_ACTION)
    env.reset()
    assert not env.step(ZERO_ACTION)[3]


def test_starting_below_the_floor_terminates_on_the_ground():
    env = QuadAttitudeFaultEnv(scenario=hover_scenario())
    env.reset(seed=0, options={"initial_state": [-1.5, 0.0, 0.0, 0.0]})
    _, _, terminated, truncated, info = env.step(ZERO_ACTION)
    assert terminated
    assert not truncated
    assert info["termination_reason"] == "ground"


def test_pushing_down_terminates_on_the_ground():
    env = QuadAttitudeFaultEnv(scenario=hover_scenario())
    env.reset(seed=0, options={"initial_state": ZERO8})
    down = np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32)
    steps = 0
    while steps < 2000:
        obs, _, terminated, truncated, info = env.step(down)
        steps += 1
        assert not truncated
        if terminated:
            break
    assert terminated
    assert info["termination_reason"] == "ground"
    assert obs[0] < env.scenario.z_floor <= obs[0] + abs(obs[4]) * env.dt + 1e-6
    # Reversible rotors at full reverse thrust: z = -a t^2 / 2 reaches -1 m in sqrt(2 / a) s.
    a = env.scenario.nominal.g - (env.action_map.center[0] - env.action_map.half[0]) / env.scenario.nominal.m
    assert steps * env.dt == pytest.approx(math.sqrt(2.0 / a), abs=0.01)


@pytest.mark.parametrize(
    ("x0", "reason"),
    [
        ([0.0, 1.45, 0.0, 0.0], "attitude_limit"),
        ([0.0, 0.0, -1.45, 0.0], "attitude_limit"),
        ([0, 0, 0, 0, 0, 0, 0, 60.0], "rate_limit"),
    ],
)
def test_other_termination_reasons(x0, reason):
    env = QuadAttitudeFaultEnv(scenario=hover_scenario())
    env.reset(seed=0, options={"initial_state": x0})
    _, _, terminated, _, info = env.step(ZERO_ACTION)
    assert terminated
    assert info["termination_reason"] == reason


@pytest.mark.parametrize("a", [1e306, 1e155, 1e100, -1e100])
@pytest.mark.parametrize("channel", [0, 1, 2, 3])
def test_blow_up_terminates_and_keeps_the_last_finite_state(a, channel):
    """The ideal setting applies any finite action; one too large to integrate ends the episode
    with "non_finite_state", the last finite state, and (documented) never a NaN or inf in the
    observation or the reward.

    1e306 failed while ``dynamics._step_one`` built ``omega_t`` from infinite rotor speeds (``w``
    overflows for |u_cmd| > ~3e303, and ``-inf + inf`` is NaN); 1e155 while the effort term
    (a squared) overflowed to a reward of -inf; 1e100 while a state past float32's range made the
    observation inf; a yaw action of 1e100 while the commanded Omega_t (1e50 and more) went into
    the observation of the step it ended.
    """
    env = QuadAttitudeFaultEnv("nominal", setting="ideal")
    x0 = np.array([0.5, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    env.reset(seed=0, options={"initial_state": x0})
    action = np.zeros(4)
    action[channel] = a
    obs, reward, terminated, _, info = env.step(action)
    assert terminated
    assert info["termination_reason"] == "non_finite_state"
    np.testing.assert_array_equal(env.state, x0)
    assert np.all(np.isfinite(obs)), obs
    assert math.isfinite(reward) and all(math.isfinite(info[k]) for k in ("reward_effort", "reward_rate"))


# ---------------------------------------------------------------------------------------------
# Info and rewards
# ---------------------------------------------------------------------------------------------
def test_info_in_the_papers_phi_window():
    env = QuadAttitudeFaultEnv("paper-tracking")
    env.reset(seed=0, options={"initial_state": ZERO8})
    paper_faults, paper_dist = FaultSchedule.paper(), Disturbance.paper()
    checked, roll_commands = 0, []
    while True:
        _, _, terminated, truncated, info = env.step(pd_action(env))
        assert not (terminated or truncated), info["termination_reason"]
        t_start = info["t"] - env.unwrapped.dt
        np.testing.assert_allclose(info["disturbance"], paper_dist(t_start), rtol=1e-12, atol=1e-12)
        if 8.0 <= t_start < 11.0 and round(t_start / env.dt) % 97 == 0:
            assert not info["saturated"]
            state = paper_faults.state(t_start)
            sigma = 0.75 + 0.20 * math.cos(0.5 * t_start)
            assert info["fault_sigma"][1] == pytest.approx(sigma, abs=1e-14)
            np.testing.assert_allclose(info["fault_sigma"], state["sigma"], rtol=1e-15)
            np.testing.assert_array_equal(info["fault_xi"], [0.0, 0.45, 0.0, 0.0])
            expected = info["u_cmd"].copy()
            expected[1] = sigma * info["u_cmd"][1] + 0.45
            np.testing.assert_allclose(info["u_applied"], expected, rtol=1e-12, atol=1e-12)
            roll_commands.append(abs(info["u_cmd"][1]))
            checked += 1
        if info["t"] > 11.5:
            break
        if t_start < 8.0 and round(t_start / env.dt) % 97 == 0:
            np.testing.assert_array_equal(info["fault_sigma"], 1.0)
            np.testing.assert_allclose(info["u_applied"], info["u_cmd"], rtol=1e-12, atol=1e-12)
    assert checked >= 25
    assert max(roll_commands) > 1.0  # sigma really multiplied something
    np.testing.assert_array_equal(info["fault_sigma"], 1.0)  # healthy again after 11 s


def test_reward_is_the_sum_of_its_named_terms():
    env = QuadAttitudeFaultEnv("paper-tracking")
    env.reset(seed=0)
    w = env.scenario.reward
    a = np.array([0.3, -0.2, 0.1, 0.05], dtype=np.float32)
    _, reward, _, _, info = env.step(a)
    terms = (info["reward_tracking"], info["reward_rate"], info["reward_effort"])
    assert reward == pytest.approx(sum(terms), rel=1e-15)
    x = env.state
    ref = np.array([sig(info["t"]) for sig in env.scenario.reference.channels])
    e, edot = x[:4] - ref[:, 0], x[4:] - ref[:, 1]
    assert info["reward_tracking"] == pytest.approx(-np.dot(w.track, np.abs(e)), rel=1e-9)
    assert info["reward_rate"] == pytest.approx(-w.rate * np.sum(edot**2), rel=1e-9)
    assert info["reward_effort"] == pytest.approx(-w.effort * float(np.sum(a.astype(np.float64) ** 2)), rel=1e-12)
    # The initial attitude error of the paper (pi/21, -pi/20) is what dominates the first reward.
    assert info["reward_tracking"] == pytest.approx(-(1.0 + math.pi / 21 + math.pi / 20), rel=1e-3)


@pytest.mark.parametrize("setting", ["digital", "realistic"])
def test_info_values_are_copies(setting):
    env = QuadAttitudeFaultEnv("paper-tracking", setting)
    env.reset(seed=0)
    first = env.step(ZERO_ACTION)[4]
    kept = {k: v.copy() for k, v in first.items() if isinstance(v, np.ndarray)}
    assert {"u_cmd", "rotor_speed"} <= set(kept) and (
        setting == "digital" or {"state", "error", "measurement"} <= set(kept)
    )
    for _ in range(3):
        env.step(np.full(4, 0.2, dtype=np.float32))
    for key, value in kept.items():
        np.testing.assert_array_equal(first[key], value, err_msg=key)


@pytest.mark.parametrize("setting", ["digital", "realistic"])
def test_step_returns_python_scalars_and_the_documented_info_types(setting):
    env = QuadAttitudeFaultEnv("paper-tracking", setting)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(ZERO_ACTION)
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    for key in ("t", "reward_tracking", "reward_rate", "reward_effort", "reward_termination"):
        assert type(info[key]) is float, key
    assert type(info["saturated"]) is bool and info["termination_reason"] == ""
    assert info["t"] == pytest.approx(env.dt)
    for key in ("fault_sigma", "fault_xi", "rotor_sigma", "disturbance", "u_cmd", "u_applied", "rotor_speed"):
        assert info[key].shape == (4,) and info[key].dtype == np.float64, key
    if setting == "realistic":
        assert info["state"].shape == info["error"].shape == info["measurement"].shape == (8,)


# ---------------------------------------------------------------------------------------------
# Determinism
# ---------------------------------------------------------------------------------------------
def rollout(env_seed: int, action_seed: int = 99, n: int = 3000, scenario: str = "random-faults"):
    env = QuadAttitudeFaultEnv(scenario)
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=env_seed)
    observations, rewards, flags, faults = [obs], [], [], [info["fault_schedule"]]
    for _ in range(n):
        a = rng.uniform(-0.3, 0.3, 4).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        flags.append((terminated, truncated, info["termination_reason"]))
        faults.append(info["fault_sigma"])
        if terminated or truncated:
            obs, info = env.reset()
            observations.append(obs)
            faults.append(info["fault_schedule"])
    return np.array(observations), np.array(rewards), flags, faults


def test_same_seed_same_rollout_bit_for_bit():
    a, b = rollout(7), rollout(7)
    assert np.array_equal(a[0], b[0])
    assert np.array_equal(a[1], b[1])
    assert a[2] == b[2]
    assert all(np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y for x, y in zip(a[3], b[3]))


def test_different_seed_different_rollout():
    a, b = rollout(7), rollout(8)
    assert not np.array_equal(a[0][0], b[0][0])  # initial state
    assert a[3][0] != b[3][0]  # fault schedule
    assert not np.array_equal(a[1], b[1])


def test_reset_without_seed_continues_the_generator():
    env = QuadAttitudeFaultEnv("random-faults")
    first, _ = env.reset(seed=5)
    second, _ = env.reset()
    again = QuadAttitudeFaultEnv("random-faults")
    np.testing.assert_array_equal(again.reset(seed=5)[0], first)
    np.testing.assert_array_equal(again.reset()[0], second)
    assert not np.array_equal(first, second)


def _episode_return(scenario: str, seed: int, act) -> tuple[float, str, float]:
    """(return, termination reason, end time) of one episode of ``act(obs)``, on the vector env
    (30 s episodes at 1 kHz: the single env's Python loop would take seconds per episode)."""
    env = gym.make_vec("QuadAttitudeFault-v0", num_envs=1, scenario=scenario)
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        total += float(reward[0])
        if terminated[0] or truncated[0]:
            return total, D.REASONS[int(env.unwrapped.reasons[0])], float(info["t"][0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crashing_early_returns_less_than_flying_the_horizon_with_a_modest_error(seed):
    """Issue 13: every step's reward is negative, so without a termination penalty tipping over
    at full roll torque (about 0.5 s, -1,074 on seed 0) returned about what a poor controller
    flying all 30 s returns. A crash must cost more than surviving with a modest error (PID)."""
    from quad_ftc_gym.controllers import PID

    tip_over = np.array([[0.0, 1.0, 0.0, 0.0]], dtype=np.float32)
    crash, reason, t_crash = _episode_return("random-faults", seed, lambda obs: tip_over)
    assert reason == "attitude_limit" and t_crash < 1.0
    scen = make_scenario("random-faults")
    pid = PID.for_scenario(scen)
    pid.reset(1)
    fly, reason, t_end = _episode_return("random-faults", seed, pid.act)
    assert reason == "" and t_end == pytest.approx(scen.horizon)
    # the crash costs at least the failure weight per step left, and PID's modest error costs less
    steps_left = round((scen.horizon - t_crash) / scen.control_dt)
    assert crash < -scen.reward.failure * steps_left + 1e-9 < fly


def test_the_termination_term_is_in_info_and_zero_at_truncation():
    env = QuadAttitudeFaultEnv(make_scenario("paper-tracking").replace(horizon=0.01))
    env.reset(seed=0)
    for _ in range(9):
        _, r, terminated, truncated, info = env.step(ZERO_ACTION)
        assert info["reward_termination"] == 0.0 and not terminated
    _, r, terminated, truncated, info = env.step(ZERO_ACTION)
    assert truncated and not terminated and info["reward_termination"] == 0.0
    env = QuadAttitudeFaultEnv("paper-tracking")
    env.reset(seed=0)
    a = np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32)
    steps = 0
    while True:
        steps += 1
        _, r, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert terminated and info["termination_reason"] == "attitude_limit"
    left = env.unwrapped.active_scenario.max_steps - steps
    assert info["reward_termination"] == -1.0 * left
    terms = (info["reward_tracking"], info["reward_rate"], info["reward_effort"], info["reward_termination"])
    assert r == pytest.approx(sum(terms), rel=1e-15)


@pytest.mark.parametrize("setting", ["digital", "realistic"])
def test_a_stepped_env_pickles_and_its_copy_steps_as_it_would(setting):
    import pickle

    env = QuadAttitudeFaultEnv("paper-tracking", setting)
    env.reset(seed=4)
    for _ in range(3):
        env.step(np.full(4, 0.1, dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    a = np.array([0.2, -0.1, 0.05, 0.0], dtype=np.float32)
    for _ in range(3):
        want, got = env.step(a), copy.step(a)
        assert np.array_equal(want[0], got[0]) and want[1:4] == got[1:4]


def test_a_reset_that_fails_leaves_the_episode_as_it_was_and_the_env_refuses_to_step(monkeypatch):
    """A reset that fails half way (here: the delay ring does not fit in memory) must not leave a
    config row that promises arrays the batch does not have (the kernel would read past them)."""
    from quad_ftc_gym.batch import SimBatch

    env = QuadAttitudeFaultEnv()
    env.reset(seed=0)
    env.step(np.zeros(4))
    sim = env._sim
    names = ("cfg", "plant", "abuf", "x", "steps", "events", "dist_sin", "rotor", "max_steps")
    before = {name: getattr(sim, name).copy() for name in names}
    grow = SimBatch._grow

    def no_room(self, name, axis, size, pad_inf=False):
        if name == "abuf" and size > self.abuf.shape[1]:
            raise MemoryError("no room for the delay ring")
        return grow(self, name, axis, size, pad_inf)

    monkeypatch.setattr(SimBatch, "_grow", no_room)
    with pytest.raises(MemoryError):
        env.reset(options={"delay": 5})
    for name, arr in before.items():
        np.testing.assert_array_equal(getattr(sim, name), arr, err_msg=name)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(4))
    monkeypatch.undo()
    env.reset(seed=0, options={"delay": 5})
    assert sim.abuf.shape[1] == 5 and np.isfinite(env.step(np.zeros(4))[0]).all()


def test_an_action_whose_weighted_effort_overflows_ends_the_episode_with_a_finite_reward():
    from quad_ftc_gym.scenarios import RewardWeights

    scen = make_scenario("nominal", "ideal").replace(reward=RewardWeights(effort=10.0))
    env = QuadAttitudeFaultEnv(scen)
    env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.array([0.0, 1e154, 0.0, 0.0]))  # its square is finite
    assert terminated and info["termination_reason"] == "non_finite_state"
    assert math.isfinite(reward) and math.isfinite(info["reward_effort"]) and np.all(np.isfinite(obs))
