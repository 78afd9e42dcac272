"""Faults: eq. (4) inside the windows, identity outside, per-rotor loss of effectiveness through the
mixer, validation with clear errors, JSON round trips, random and held-out families."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.faults import (
    FAULT_PRESETS,
    FaultEvent,
    FaultSchedule,
    HeldOutFaults,
    RandomFaults,
    make_fault_source,
)
from quad_ftc_gym.params import PAPER_UNCERTAINTY, QuadParams

P = QuadParams().perturbed(PAPER_UNCERTAINTY).pack()
NO_DIST_OFF = np.zeros(4)
NO_DIST_SIN = np.zeros((4, 1, 3))
U = np.array([21.0, 0.8, -0.6, 1.3])
W = D.inverse_mixer(U, P)

# The paper's schedule, Section IV (NOTES section 3), written out independently of faults.py.
PAPER_SIGMA = (
    lambda t: 0.80 + 0.20 * math.sin(0.5 * t),
    lambda t: 0.75 + 0.20 * math.cos(0.5 * t),
    lambda t: 0.65 + 0.12 * math.cos(t),
    lambda t: 0.60 + 0.15 * math.sin(t),
)
PAPER_XI = (0.65, 0.45, 0.52, 0.55)
PAPER_WINDOWS = ((25.0, 28.0), (8.0, 11.0), (21.0, 24.0), (12.0, 15.0))


def event_sigma(event: FaultEvent, t: float) -> float:
    """sigma(t) of one event, with the same floating-point operations the kernel uses."""
    return event.sigma + event.amplitude * math.sin(event.omega * t + event.phase)


def paper_event(channel: int) -> FaultEvent:
    (event,) = [e for e in FaultSchedule.paper().events if e.channel_index == channel]
    return event


def faulty_inputs(schedule: FaultSchedule, t: float, w: np.ndarray = W) -> np.ndarray:
    uf, d = D.exogenous(w, schedule.pack(), NO_DIST_OFF, NO_DIST_SIN, t, P)
    np.testing.assert_array_equal(d, 0.0)
    return uf


# ---------------------------------------------------------------------------------------------
# Eq. (4) in the kernel
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("channel", range(4), ids=["z", "phi", "theta", "psi"])
def test_paper_faults_follow_eq_4_inside_their_window(channel):
    paper = FaultSchedule.paper()
    u_act = D.mixer(W, P)  # what the healthy rotors produce (u up to rounding)
    t_on, t_off = PAPER_WINDOWS[channel]
    event = paper_event(channel)
    assert (event.t_on, event.t_off, event.xi) == (t_on, t_off, PAPER_XI[channel])
    for t in np.linspace(t_on, t_off, 13)[:-1].tolist():
        uf = faulty_inputs(paper, t)
        # Exactly eq. (4) on the faulty channel, untouched elsewhere.
        expected = u_act.copy()
        expected[channel] = event_sigma(event, t) * u_act[channel] + event.xi
        np.testing.assert_array_equal(uf, expected)
        # And sigma(t) is the paper's profile (cos written as a phase-shifted sin).
        assert event_sigma(event, t) == pytest.approx(PAPER_SIGMA[channel](t), abs=1e-15)
        assert uf[channel] == pytest.approx(PAPER_SIGMA[channel](t) * U[channel] + PAPER_XI[channel], rel=1e-12)


@pytest.mark.parametrize("t", [0.0, 5.0, 7.999, 11.0, 11.5, 15.0, 18.0, 20.999, 24.0, 24.5, 28.0, 40.0])
def test_paper_faults_are_the_identity_outside_every_window(t):
    uf = faulty_inputs(FaultSchedule.paper(), t)
    np.testing.assert_array_equal(uf, D.mixer(W, P))
    np.testing.assert_allclose(uf, U, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("channel", range(4), ids=["z", "phi", "theta", "psi"])
def test_window_is_closed_at_t_on_and_open_at_t_off(channel):
    paper = FaultSchedule.paper()
    healthy = D.mixer(W, P)
    t_on, t_off = PAPER_WINDOWS[channel]
    at_on = faulty_inputs(paper, t_on)
    event = paper_event(channel)
    assert at_on[channel] == event_sigma(event, t_on) * healthy[channel] + event.xi
    np.testing.assert_array_equal(faulty_inputs(paper, t_off), healthy)
    np.testing.assert_array_equal(faulty_inputs(paper, math.nextafter(t_on, -math.inf)), healthy)
    assert faulty_inputs(paper, math.nextafter(t_off, -math.inf))[channel] != healthy[channel]


def test_schedule_state_agrees_with_the_kernel():
    """FaultSchedule.state (what the env reports) is what the kernel applies."""
    paper = FaultSchedule.paper()
    healthy = D.mixer(W, P)
    for t in np.linspace(0.0, 30.0, 301):
        s = paper.state(float(t))
        np.testing.assert_allclose(faulty_inputs(paper, float(t)), s["sigma"] * healthy + s["xi"], rtol=1e-14)
        np.testing.assert_array_equal(s["rotor_sigma"], 1.0)


def test_rotor_loss_of_effectiveness_goes_through_the_mixer():
    sched = FaultSchedule((FaultEvent("rotor2", 1.0, 2.0, sigma=0.5),))
    uf = faulty_inputs(sched, 1.5)
    np.testing.assert_array_equal(uf, D.mixer(W * np.array([1.0, 0.5, 1.0, 1.0]), P))
    # Rotor 2 alone couples thrust, roll and yaw; pitch (rotors 1 and 3) is untouched.
    healthy = D.mixer(W, P)
    assert uf[0] < healthy[0]
    assert uf[2] == healthy[2]
    np.testing.assert_array_equal(faulty_inputs(sched, 2.0), healthy)
    assert sched.state(1.5)["rotor_sigma"].tolist() == [1.0, 0.5, 1.0, 1.0]


def test_rotor_and_channel_faults_compose():
    """u_f = sigma * M(sigma_rotor * w) + xi."""
    sched = FaultSchedule((FaultEvent("rotor3", 0.0, 5.0, sigma=0.7), FaultEvent("psi", 0.0, 5.0, sigma=0.6, xi=0.2)))
    uf = faulty_inputs(sched, 1.0)
    ua = D.mixer(W * np.array([1.0, 1.0, 0.7, 1.0]), P)
    expected = ua.copy()
    expected[3] = 0.6 * ua[3] + 0.2
    np.testing.assert_allclose(uf, expected, rtol=1e-15)


def test_time_varying_effectiveness_is_evaluated_at_t():
    ev = FaultEvent("theta", 0.0, math.inf, sigma=0.5, amplitude=0.3, omega=2.0, phase=0.4)
    sched = FaultSchedule((ev,))
    healthy = D.mixer(W, P)
    for t in (0.0, 0.3, 1.7, 100.0):
        assert faulty_inputs(sched, t)[2] == pytest.approx((0.5 + 0.3 * math.sin(2.0 * t + 0.4)) * healthy[2])
        assert float(ev.sigma_at(t)) == pytest.approx(0.5 + 0.3 * math.sin(2.0 * t + 0.4))


def test_padding_rows_never_activate():
    packed = FaultSchedule.none().pack(6)
    for t in (0.0, 1e6):
        uf, _ = D.exogenous(W, packed, NO_DIST_OFF, NO_DIST_SIN, t, P)
        np.testing.assert_array_equal(uf, D.mixer(W, P))


def test_pack_rejects_a_too_small_capacity():
    with pytest.raises(ValueError, match="capacity"):
        FaultSchedule.paper().pack(2)


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sigma": 1.2}, r"must stay in \(0, 1\]"),
        ({"sigma": 0.0}, r"must stay in \(0, 1\]"),
        ({"sigma": -0.5}, r"must stay in \(0, 1\]"),
        ({"sigma": 0.9, "amplitude": 0.2}, r"must stay in \(0, 1\]"),
        ({"sigma": 0.15, "amplitude": -0.2}, r"must stay in \(0, 1\]"),
        ({"sigma": math.nan}, "NaN"),
        ({"xi": math.inf}, "xi must be finite"),
        ({"t_on": 3.0, "t_off": 2.0}, "empty or reversed"),
        ({"t_on": 2.0, "t_off": 2.0}, "empty or reversed"),
        ({"t_on": -1.0}, "t_on must be finite and >= 0"),
    ],
)
def test_fault_event_validation(kwargs, match):
    args = {"target": "phi", "t_on": 1.0, "t_off": 2.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        FaultEvent(**args)


def test_boundary_effectiveness_is_accepted():
    assert FaultEvent("z", 0.0, 1.0, sigma=1.0).sigma == 1.0
    assert FaultEvent("z", 0.0, 1.0, sigma=0.6, amplitude=0.4).amplitude == 0.4
    # sigma(t) touching 0 is a total loss, outside (0, 1].
    with pytest.raises(ValueError, match=r"ranges over \[0, 1\]"):
        FaultEvent("z", 0.0, 1.0, sigma=0.5, amplitude=0.5)


def test_unknown_target_names_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown fault target 'roll'.*'phi'.*'rotor4'"):
        FaultEvent("roll", 0.0, 1.0)


def test_rotor_fault_cannot_have_a_bias():
    with pytest.raises(ValueError, match="rotor fault has no bias"):
        FaultEvent("rotor1", 0.0, 1.0, sigma=0.5, xi=0.1)


def test_non_numbers_are_rejected():
    with pytest.raises(TypeError, match="must be a number"):
        FaultEvent("z", "0", 1.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="must be a number"):
        FaultEvent("z", 0.0, 1.0, sigma=True)


def test_overlapping_windows_on_one_target_are_rejected():
    with pytest.raises(ValueError, match="overlap on 'phi'"):
        FaultSchedule((FaultEvent("phi", 1.0, 3.0, 0.5), FaultEvent("phi", 2.0, 4.0, 0.6)))
    with pytest.raises(ValueError, match="overlap on 'rotor1'"):
        FaultSchedule((FaultEvent("rotor1", 5.0, math.inf, 0.5), FaultEvent("rotor1", 1.0, 6.0, 0.6)))


def test_touching_windows_and_other_targets_may_overlap_in_time():
    sched = FaultSchedule(
        (FaultEvent("phi", 2.0, 4.0, 0.6), FaultEvent("phi", 1.0, 2.0, 0.5), FaultEvent("z", 1.5, 3.0, 0.9))
    )
    # Sorted by onset; at t = 2 the second phi window has taken over.
    assert [e.t_on for e in sched.events] == [1.0, 1.5, 2.0]
    assert sched.state(2.0)["sigma"][1] == 0.6
    assert sched.state(1.99)["sigma"][1] == 0.5
    assert sched.first_onset == 1.0


def test_schedule_rejects_non_events():
    with pytest.raises(TypeError, match="must hold FaultEvent"):
        FaultSchedule(({"target": "z", "t_on": 0, "t_off": 1},))  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Serialisation
# ---------------------------------------------------------------------------------------------
def test_json_round_trip_including_a_permanent_fault():
    sched = FaultSchedule(
        (
            FaultEvent("phi", 8.0, 11.0, 0.75, 0.2, 0.5, math.pi / 2, 0.45),
            FaultEvent("rotor4", 3.0, math.inf, sigma=0.4),
        ),
        name="mine",
    )
    text = sched.to_json()
    json.loads(text)  # strict JSON: no bare Infinity
    assert "Infinity" not in text
    back = FaultSchedule.from_json(text)
    assert back == sched
    assert [math.isinf(e.t_off) for e in back.events] == [e.target == "rotor4" for e in back.events]
    np.testing.assert_array_equal(back.pack(), sched.pack())


def test_paper_schedule_round_trips():
    assert FaultSchedule.from_json(FaultSchedule.paper().to_json()) == FaultSchedule.paper()


def test_from_dict_rejects_unknown_and_missing_keys():
    with pytest.raises(ValueError, match=r"unknown keys \['gain'\]"):
        FaultEvent.from_dict({"target": "z", "t_on": 0, "t_off": 1, "gain": 2})
    with pytest.raises(ValueError, match=r"missing \['t_off'\]"):
        FaultEvent.from_dict({"target": "z", "t_on": 0})
    with pytest.raises(ValueError, match="valid: name, events"):
        FaultSchedule.from_dict({"events": [], "extra": 1})


def test_from_dict_accepts_a_bare_list_of_events():
    sched = FaultSchedule.from_dict([{"target": "psi", "t_on": 1, "t_off": 2, "sigma": 0.5}])
    assert sched.events == (FaultEvent("psi", 1.0, 2.0, 0.5),)


# ---------------------------------------------------------------------------------------------
# Sources
# ---------------------------------------------------------------------------------------------
def test_random_faults_are_deterministic_for_a_seed():
    src = RandomFaults()
    a = src.sample(np.random.default_rng(123))
    b = src.sample(np.random.default_rng(123))
    assert a == b
    assert a != src.sample(np.random.default_rng(124))


def test_random_faults_are_always_valid_and_inside_the_distribution():
    src = RandomFaults()
    counts = set()
    for seed in range(300):
        sched = src.sample(np.random.default_rng(seed))
        n = len(sched.events)
        counts.add(n)
        assert src.n_events[0] <= n <= src.n_events[1]
        targets = [e.target for e in sched.events]
        assert len(set(targets)) == n
        assert set(targets) <= set(src.targets)
        for e in sched.events:
            assert src.onset[0] <= e.t_on <= src.onset[1]
            assert src.duration[0] <= e.t_off - e.t_on <= src.duration[1] + 1e-9
            assert src.sigma[0] <= e.sigma <= src.sigma[1]
            assert abs(e.amplitude) <= src.max_amplitude
            assert src.xi[0] <= abs(e.xi) <= src.xi[1]
            s = e.sigma_at(np.linspace(e.t_on, e.t_off, 50))
            assert np.all((s > 0) & (s <= 1.0))
        # Serialisable and re-validatable.
        assert FaultSchedule.from_json(sched.to_json()) == sched
    assert counts == {1, 2, 3}


def test_random_rotor_faults_carry_no_bias():
    src = RandomFaults(targets=("rotor1", "rotor2", "rotor3", "rotor4"), n_events=(4, 4))
    for seed in range(20):
        sched = src.sample(np.random.default_rng(seed))
        assert sorted(e.target for e in sched.events) == ["rotor1", "rotor2", "rotor3", "rotor4"]
        assert all(e.xi == 0.0 for e in sched.events)


def test_random_faults_with_a_small_effectiveness_still_sample_valid_schedules():
    """RandomFaults accepts sigma down to 1e-9, so every draw from it must be a valid schedule.

    Fails while ``RandomFaults.sample`` computes the amplitude room as ``min(sigma - 1e-3, 1 - sigma)``:
    negative for sigma < 1e-3, so ``rng.uniform(0.0, negative)`` raises ``ValueError: high - low < 0``
    (and an older numpy would draw a negative amplitude larger than sigma).
    """
    src = RandomFaults(sigma=(1e-4, 1e-4))
    for seed in range(10):
        sched = src.sample(np.random.default_rng(seed))
        for e in sched.events:
            assert e.sigma - abs(e.amplitude) > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_events": (2, 1)}, "n_events"),
        ({"n_events": (1, 5)}, "exceeds the number of distinct targets"),
        ({"targets": ("z", "yaw")}, r"unknown \['yaw'\]"),
        ({"sigma": (0.5, 1.5)}, r"RandomFaults.sigma"),
        ({"onset": (5.0, 1.0)}, r"RandomFaults.onset"),
        ({"max_amplitude": 1.0}, "max_amplitude"),
    ],
)
def test_random_faults_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RandomFaults(**kwargs)


def test_held_out_schedules_are_fixed_and_distinct():
    fam = HeldOutFaults(size=50)
    first = [fam.schedule(k) for k in range(50)]
    assert first == [HeldOutFaults(size=50).schedule(k) for k in range(50)]
    assert len({s.to_json() for s in first}) == 50
    assert first[7].name == "heldout-7"
    # The env's rng does not change schedule k; without an index it picks one of the family.
    assert fam.sample(np.random.default_rng(0), index=7) == first[7]
    assert fam.sample(np.random.default_rng(1), index=7) == first[7]
    assert fam.sample(np.random.default_rng(3)) in first


def test_held_out_schedules_differ_from_training_draws_of_the_same_index():
    fam = HeldOutFaults()
    train = RandomFaults()
    for k in range(10):
        assert fam.schedule(k).events != train.sample(np.random.default_rng(k)).events


def test_held_out_index_out_of_range():
    with pytest.raises(ValueError, match=r"out of range \[0, 10\)"):
        HeldOutFaults(size=10).schedule(10)
    with pytest.raises(ValueError, match="size must be >= 1"):
        HeldOutFaults(size=0)


def test_make_fault_source_from_names_json_and_instances():
    assert make_fault_source("paper") == FaultSchedule.paper()
    assert make_fault_source("none") == FaultSchedule.none()
    assert isinstance(make_fault_source("random"), RandomFaults)
    assert isinstance(make_fault_source("heldout"), HeldOutFaults)
    assert make_fault_source(FaultSchedule.paper().to_json()) == FaultSchedule.paper()
    src = RandomFaults(n_events=(0, 1))
    assert make_fault_source(src) is src
    with pytest.raises(
        ValueError, match=re.escape(f"unknown fault schedule 'papr'; valid presets: {sorted(FAULT_PRESETS)}")
    ):
        make_fault_source("papr")
    with pytest.raises(TypeError, match="cannot make a fault schedule"):
        make_fault_source(3.0)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ([1, 2], r"a fault event must be a dict with keys .*got 1"),
        ([["z", 0, 3]], r"a fault event must be a dict with keys .*got \['z', 0, 3\]"),
        ({"events": {"target": "z", "t_on": 0, "t_off": 1}}, r"'events' must be a list of event dicts"),
        ({"events": "z"}, r"'events' must be a list of event dicts"),
        ({"name": 5}, r"FaultSchedule.name must be a string, got 5"),
    ],
)
def test_malformed_schedules_say_what_a_schedule_is(data, match):
    with pytest.raises(TypeError, match=match):
        FaultSchedule.from_dict(data)
    with pytest.raises(TypeError, match=match):
        FaultSchedule.from_json(json.dumps(data))
