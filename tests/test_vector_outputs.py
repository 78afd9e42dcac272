"""The vector env returns arrays it steps into (no copies): what a caller keeps stays as it was."""

from __future__ import annotations

import numpy as np

from quad_ftc_gym.envs import QuadAttitudeFaultVectorEnv


def test_kept_results_are_never_written_again():
    vec = QuadAttitudeFaultVectorEnv(num_envs=3, scenario="paper-tracking", setting="realistic")
    vec.reset(seed=1)
    kept = []
    actions = np.full((3, 4), 0.05)
    for k in range(12):
        obs, rew, term, trunc, info = vec.step(actions)
        if k % 3 == 0:  # keep some steps' results, drop the others (their arrays are reused)
            copies = (obs.copy(), rew.copy(), term.copy(), trunc.copy(), {key: np.copy(v) for key, v in info.items()})
            kept.append(((obs, rew, term, trunc, info), copies))
    for (obs, rew, term, trunc, info), (obs_c, rew_c, term_c, trunc_c, info_c) in kept:
        np.testing.assert_array_equal(obs, obs_c)
        np.testing.assert_array_equal(rew, rew_c)
        np.testing.assert_array_equal(term, term_c)
        np.testing.assert_array_equal(trunc, trunc_c)
        for key, value in info_c.items():
            np.testing.assert_array_equal(info[key], value)
    assert len({id(o) for (o, *_), _ in kept}) == len(kept)


def test_stepping_into_reused_arrays_gives_the_bits_of_fresh_ones():
    """The same steps, once dropping every result (arrays reused) and once keeping every result
    (new arrays each step), give the same observations and info."""
    a, b = (QuadAttitudeFaultVectorEnv(num_envs=4, scenario="random-faults", setting="realistic") for _ in range(2))
    a.reset(seed=7)
    b.reset(seed=7)
    rng = np.random.default_rng(0)
    held = []
    for _ in range(40):
        act = rng.uniform(-0.3, 0.3, (4, 4))
        ra = a.step(act)
        rb = b.step(act)
        held.append(rb)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
        for key in ("t", "u_applied", "rotor_speed", "state", "measurement"):
            np.testing.assert_array_equal(ra[4][key], rb[4][key])


def test_a_reset_or_the_batch_interface_after_a_step_leaves_the_returned_arrays_alone():
    """The arrays a step returned are the batch's own until the next step: a reset, ``advance``
    or ``restart`` must not write into them."""
    vec = QuadAttitudeFaultVectorEnv(num_envs=3, scenario="paper-tracking")
    vec.reset(seed=0)
    actions = np.full((3, 4), 0.05)
    for call in (
        lambda: vec.reset(seed=5),
        lambda: vec.advance(actions, np.ones(3, dtype=bool)),
        lambda: vec.restart(np.ones(3, dtype=bool)),
    ):
        obs, rew, term, _, info = vec.step(actions)
        copies = obs.copy(), rew.copy(), term.copy(), info["t"].copy(), info["u_applied"].copy()
        call()
        for kept, copy in zip((obs, rew, term, info["t"], info["u_applied"]), copies):
            np.testing.assert_array_equal(kept, copy)
