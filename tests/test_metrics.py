"""Metrics against analytic answers."""

import re

import numpy as np
import pytest

from quad_ftc_gym.metrics import (
    EPISODE_METRICS,
    EpisodeSamples,
    control_energy,
    convergence_time,
    episode_metrics,
    high_frequency_share,
    iae,
    itae,
    max_abs_within,
    recovery_time,
    rmse,
    total_variation_rate,
)


def test_itae_of_exponential_decay_matches_closed_form():
    # e(t) = e0 exp(-t) on [0, T]: ITAE = e0 (1 - (T + 1) exp(-T)), IAE = e0 (1 - exp(-T)).
    e0, horizon = 0.3, 5.0
    t = np.linspace(0.0, horizon, 20001)
    e = e0 * np.exp(-t)
    assert itae(t, e) == pytest.approx(e0 * (1 - (horizon + 1) * np.exp(-horizon)), rel=1e-7)
    assert iae(t, -e) == pytest.approx(e0 * (1 - np.exp(-horizon)), rel=1e-7)


def test_itae_reduces_the_last_axis_only():
    t = np.linspace(0.0, 2.0, 2001)
    e = np.stack([np.ones_like(t), 2 * np.ones_like(t)])[None]  # (1, 2, R)
    out = itae(t, e)
    assert out.shape == (1, 2)
    np.testing.assert_allclose(out[0], [2.0, 4.0], rtol=1e-12)  # integral of t over [0, 2] is 2


def test_convergence_time_is_the_start_of_the_final_in_band_stretch():
    t = np.linspace(0.0, 10.0, 10001)
    e = 0.5 * np.exp(-t)  # enters 0.01 at ln(50)
    assert convergence_time(t, e) == pytest.approx(np.log(50.0), abs=1.5e-3)
    # Leaves the band again at t = 6 s for a moment: convergence is after that excursion.
    bump = e + 0.05 * ((t > 6.0) & (t < 6.5))
    assert convergence_time(t, bump) == pytest.approx(6.5, abs=1.5e-3)
    # ... unless we stop looking at the first fault onset (5 s).
    assert convergence_time(t, bump, until=5.0) == pytest.approx(np.log(50.0), abs=1.5e-3)


def test_convergence_time_edge_cases():
    t = np.linspace(0.0, 1.0, 11)
    assert convergence_time(t, np.zeros(11)) == 0.0
    assert np.isnan(convergence_time(t, np.ones(11)))
    with pytest.raises(ValueError, match="strictly increasing"):
        convergence_time(t[::-1], np.zeros(11))
    with pytest.raises(ValueError, match=r"\(\.\.\., R\)"):
        itae(t, np.zeros(5))


def test_rmse_energy_windows_and_recovery_against_closed_forms():
    t = np.linspace(0.0, 2 * np.pi, 200001)
    e = np.sin(t)
    assert rmse(t, e) == pytest.approx(1 / np.sqrt(2), rel=1e-8)
    assert control_energy(t, 3 * e) == pytest.approx(9 * np.pi, rel=1e-8)
    assert max_abs_within(t, e, [(0.0, 1.0), (3.0, 3.2)]) == pytest.approx(np.sin(1.0), abs=1e-4)
    assert np.isnan(max_abs_within(t, e, [(10.0, 11.0)]))
    # A fault at t = 5 kicks the error to 0.5 and it decays as exp(-(t - 5)): back in 0.01 after ln(50).
    t = np.linspace(0.0, 10.0, 100001)
    err = np.where(t < 5.0, 0.0, 0.5 * np.exp(-(t - 5.0)))
    assert recovery_time(t, err, onset=5.0) == pytest.approx(np.log(50.0), abs=2e-4)
    assert recovery_time(t, err, onset=5.0, until=6.0) != recovery_time(t, err, onset=5.0)  # not recovered by 6 s
    assert np.isnan(recovery_time(t, err, onset=5.0, until=6.0))
    assert recovery_time(t, np.zeros_like(t), onset=5.0) == 0.0


def synthetic_episode():
    """Channel c: e = (c + 1) 0.5 exp(-t) on [0, 10], a fault window [6, 7) on which channel 0
    jumps out of the band (its recovery takes until the error is back in), u = c + 1."""
    t = np.linspace(0.0, 10.0, 10001)
    e = np.stack([(c + 1) * 0.5 * np.exp(-t) for c in range(4)])
    e[0, (t >= 6.0) & (t < 6.5)] = 0.05
    u = np.stack([np.full_like(t, c + 1.0) for c in range(4)])
    return EpisodeSamples(t, e, u, [(6.0, 7.0)])


def test_every_episode_metric_against_its_closed_form():
    ep = synthetic_episode()
    m = episode_metrics(ep)
    assert list(m) == list(EPISODE_METRICS)
    amp = 0.5 * np.arange(1, 5)
    np.testing.assert_allclose(m["convergence_time"], np.log(amp / 0.01), atol=1.5e-3)  # before the onset at 6 s
    assert m["recovery_time"][0] == pytest.approx(0.5, abs=1.5e-3)  # back in the band at 6.5 s
    np.testing.assert_allclose(m["recovery_time"][1:], 0.0)  # never left it after the onset
    np.testing.assert_allclose(m["max_abs_in_faults"][1:], amp[1:] * np.exp(-6.0), rtol=1e-12)
    assert m["max_abs_in_faults"][0] == 0.05
    np.testing.assert_allclose(m["control_energy"], np.arange(1, 5) ** 2 * 10.0, rtol=1e-12)  # u^2 T
    clean = EpisodeSamples(ep.t, np.stack([a * np.exp(-ep.t) for a in amp]), ep.u)
    mc = episode_metrics(clean, ["itae", "iae", "rmse"])
    np.testing.assert_allclose(mc["itae"], amp * (1 - 11 * np.exp(-10.0)), rtol=1e-7)
    np.testing.assert_allclose(mc["iae"], amp * (1 - np.exp(-10.0)), rtol=1e-7)
    np.testing.assert_allclose(mc["rmse"], amp * np.sqrt((1 - np.exp(-20.0)) / 20.0), rtol=1e-6)
    np.testing.assert_allclose(m["input_tv_rate"], 0.0)  # constant inputs
    np.testing.assert_allclose(m["input_hf_share"], 0.0)
    assert np.isnan(m["saturated_fraction"]).all()  # not recorded
    sat = np.zeros(ep.t.size)
    sat[1:2501] = 1.0  # the first quarter of the steps (sample 0 is the reset)
    ms = episode_metrics(EpisodeSamples(ep.t, ep.e, ep.u, [], sat), ["saturated_fraction"])
    np.testing.assert_allclose(ms["saturated_fraction"], 0.25)


def test_chatter_metrics_against_closed_forms():
    # 1 kHz grid over 2 s: a 5 Hz sine of amplitude 2 and a 250 Hz one of amplitude 0.5 (whole
    # periods, sampled at their peaks): total variation 4 A f per second, power A^2 / 2 each.
    t = np.arange(2001) * 1e-3
    slow, fast = 2.0 * np.sin(2 * np.pi * 5 * t), 0.5 * np.sin(2 * np.pi * 250 * t + np.pi / 2)
    u = np.stack([slow, fast, slow + fast, np.where(np.arange(t.size) % 2 == 0, 3.0, -3.0)])
    tv = total_variation_rate(t, u)
    np.testing.assert_allclose(tv[:2], [4 * 2.0 * 5, 4 * 0.5 * 250], rtol=1e-9)
    assert tv[3] == pytest.approx(6.0 * 2000 / 2.0)  # bang-bang every step: 2 u_max / dt
    hf = high_frequency_share(t[:-1], u[:, :-1])  # 2000 samples: whole periods of both
    np.testing.assert_allclose(hf[:2], [0.0, 1.0], atol=1e-12)
    assert hf[2] == pytest.approx(0.5**2 / (2.0**2 + 0.5**2), rel=1e-9)
    assert hf[3] == pytest.approx(1.0)
    assert np.isnan(high_frequency_share(t[::20], u[:, ::20])).all()  # 50 Hz grid: Nyquist 25 Hz
    with pytest.raises(ValueError, match="uniform time grid"):
        high_frequency_share(np.array([0.0, 1.0, 3.0, 4.0]), np.zeros((1, 4)))
    # On an episode: the metrics skip the reset sample (which repeats the first step's input).
    ep = EpisodeSamples(t, np.zeros((4, t.size)), np.concatenate([u[:, :1], u[:, :-1]], axis=1))
    m = episode_metrics(ep, ["input_tv_rate", "input_hf_share"])
    np.testing.assert_allclose(m["input_tv_rate"], total_variation_rate(t[1:], u[:, :-1]), rtol=1e-12)
    np.testing.assert_allclose(m["input_hf_share"], hf, rtol=1e-9, atol=1e-12)


def test_energy_is_nan_where_the_inputs_were_not_recorded():
    ep = synthetic_episode()
    u = ep.u.copy()
    u[:, 5] = np.nan
    assert np.isnan(episode_metrics(EpisodeSamples(ep.t, ep.e, u), ["control_energy"])["control_energy"]).all()


def test_an_unknown_metric_names_the_table():
    with pytest.raises(
        ValueError, match=re.escape(f"unknown metrics ['itea']; the metrics are {list(EPISODE_METRICS)}")
    ):
        episode_metrics(synthetic_episode(), ["itae", "itea"])


def test_metrics_read_the_true_state_not_the_observation():
    """A trajectory whose observation differs from the state (as a noisy sensor's will): the
    metrics, ``error`` and the evaluation's rows follow the state."""
    import gymnasium as gym

    import quad_ftc_gym
    from quad_ftc_gym import dynamics as D
    from quad_ftc_gym.controllers import NPFTC
    from quad_ftc_gym.metrics import trajectory_metrics
    from quad_ftc_gym.rollout import simulate

    scen = quad_ftc_gym.make_scenario("paper-tracking").replace(horizon=0.05)
    ctrl = NPFTC(scen.nominal, scen.control_dt)
    tr = simulate(ctrl, scen, seeds=[0, 1])
    # The true state and errors are float64, recorded beside the observation: equal to what a
    # single env holds step by step, and to the observation up to its float32 rounding.
    env = gym.make("QuadAttitudeFault-v0", scenario=scen).unwrapped
    env.reset(seed=1)
    sim, ctrl1 = env._sim, NPFTC(scen.nominal, scen.control_dt)
    ctrl1.reset(1)
    for k in range(1, 6):
        env.step(ctrl1.act(sim.obs)[0])
        np.testing.assert_array_equal(tr.state[1, k], sim.x[0])
        np.testing.assert_array_equal(tr.tracking[1, k], sim.ebuf[0, :8])
    assert tr.error.dtype == np.float64
    np.testing.assert_allclose(tr.error, tr.obs[:, :, D.O_E : D.O_E + 4], rtol=1e-6, atol=1e-7)
    before = trajectory_metrics(tr)
    tr.obs[:, :, D.O_Q : D.O_ED + 4] += 0.5  # a measurement that is off by 0.5 everywhere
    after = trajectory_metrics(tr)
    for name in before:
        np.testing.assert_array_equal(after[name], before[name])
    e = tr.error[0].T
    np.testing.assert_allclose(before["itae"][0], itae(tr.t, e), rtol=1e-12)


def test_the_saturation_metric_reads_the_kernels_flags():
    """``saturated_fraction`` of a trajectory is the share of its steps whose info row says a rotor
    was at its limit, up to the episode's end."""
    import quad_ftc_gym
    from quad_ftc_gym import dynamics as D
    from quad_ftc_gym.controllers import NPFTC
    from quad_ftc_gym.metrics import trajectory_metrics
    from quad_ftc_gym.rollout import simulate

    scen = quad_ftc_gym.make_scenario("paper-tracking").replace(horizon=3.0)
    tr = simulate(NPFTC(scen.nominal, scen.control_dt), scen, seeds=[0])
    m = trajectory_metrics(tr, ["saturated_fraction"])["saturated_fraction"][0]
    flags = tr.info[0, 1:, D.I_SAT]
    assert 0.0 < flags.mean() < 1.0  # NPFTC saturates on many steps, not all
    np.testing.assert_allclose(m, flags.mean())


@pytest.mark.parametrize("samples", [0, 1, 2])
def test_every_episode_metric_has_a_value_on_an_episode_of_any_length(samples):
    """An episode whose policy's first action is not finite ends at t = 0 with one sample: rmse
    raised after the simulation, and ``python -m eval`` lost every policy's results (issue 27).
    A fault at the first sample and one after the end have nothing to measure either."""
    t = np.arange(samples) * 1e-3
    e = np.full((4, samples), 0.5)
    ep = EpisodeSamples(t, e, np.ones((4, samples)), [(0.0, 1.0), (5.0, 6.0)], np.zeros(samples))
    m = episode_metrics(ep)
    assert list(m) == list(EPISODE_METRICS) and all(v.shape == (4,) for v in m.values())
    span = 1e-3 if samples == 2 else 0.0
    np.testing.assert_allclose(m["itae"], 0.5 * span**2 / 2)
    np.testing.assert_allclose(m["iae"], 0.5 * span)
    np.testing.assert_allclose(m["control_energy"], span)
    if samples < 2:
        assert np.isnan(m["rmse"]).all()
    else:
        np.testing.assert_allclose(m["rmse"], 0.5)
    assert np.isnan(m["convergence_time"]).all()  # no sample before the first onset (t = 0)
    assert np.isnan(m["recovery_time"]).all()  # outside the band since the onset
    expected_in_faults = np.full(4, 0.5) if samples else np.full(4, np.nan)
    np.testing.assert_array_equal(m["max_abs_in_faults"], expected_in_faults)
    for name in ("input_tv_rate", "input_hf_share"):
        assert np.isnan(m[name]).all(), name  # too few steps after the reset sample
    expected_saturated = np.zeros(4) if samples == 2 else np.full(4, np.nan)  # one step, or none
    np.testing.assert_array_equal(m["saturated_fraction"], expected_saturated)


def test_degenerate_grids_and_signals_give_the_documented_values():
    one, none = np.zeros(1), np.zeros(0)
    assert np.isnan(rmse(one, np.ones(1))) and np.isnan(total_variation_rate(one, np.ones(1)))
    assert np.isnan(high_frequency_share(np.arange(2) * 1e-3, np.ones(2)))
    assert itae(none, none) == 0.0 and iae(one, np.ones(1)) == 0.0 and control_energy(one, np.ones(1)) == 0.0
    assert np.isnan(convergence_time(none, none))
    t = np.linspace(0.0, 1.0, 11)
    assert np.isnan(convergence_time(t, np.zeros(11), until=0.0))  # a fault at the first sample
    assert np.isnan(recovery_time(t, np.zeros(11), onset=2.0))  # a fault after the end
    # A nan error is outside the band: it is not a converged (or recovered) one.
    blown = np.where(t < 0.5, 0.0, np.nan)
    assert np.isnan(convergence_time(t, blown)) and np.isnan(recovery_time(t, blown, onset=0.2))
    assert np.isnan(itae(t, blown)) and np.isnan(max_abs_within(t, blown, [(0.0, 1.0)]))
    assert np.isinf(itae(t, np.where(t < 0.5, 0.0, np.inf)))
    # A constant error: in the band from the start, or never.
    assert convergence_time(t, np.full(11, 0.005)) == 0.0 and np.isnan(convergence_time(t, np.full(11, 0.5)))
    # A non-uniform grid: the integrals take it; the periodogram refuses it by name.
    uneven = np.array([0.0, 0.1, 0.3, 0.35])
    assert itae(uneven, np.ones(4)) == pytest.approx(0.35**2 / 2)
    assert rmse(uneven, np.full(4, 2.0)) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="uniform time grid"):
        high_frequency_share(uneven, np.ones(4))


def test_faults_that_begin_together_are_one_onset_for_the_recovery_time():
    """Two faults with the same onset made an empty stretch between them, and recovery_time raised."""
    ep = synthetic_episode()
    both = EpisodeSamples(ep.t, ep.e, ep.u, [(6.0, 7.0), (6.0, 8.0)])
    np.testing.assert_array_equal(episode_metrics(both)["recovery_time"], episode_metrics(ep)["recovery_time"])


def test_the_worst_recovery_is_not_recovered_whichever_fault_it_follows():
    """Python's max of (0.5, nan) is 0.5: a channel that recovered from the first fault and never
    from the second read as recovered in 0.5 s."""
    ep = synthetic_episode()  # channel 0 leaves the band at 6 s and is back at 6.5 s
    e = ep.e.copy()
    e[0, ep.t >= 8.0] = 0.05  # ... and leaves it for good at the second fault, 8 s
    m = episode_metrics(EpisodeSamples(ep.t, e, ep.u, [(6.0, 7.0), (8.0, 9.0)]), ["recovery_time"])
    assert np.isnan(m["recovery_time"][0])
    np.testing.assert_allclose(m["recovery_time"][1:], 0.0)
