"""The benchmark tasks and score (quad_ftc_gym.benchmark, docs/benchmark.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_ftc_gym.benchmark import FAILED, FLOOR, TASKS, episode_scores, geometric_mean, make_task, task_score

#: Each task version's fingerprint (Task.digest). A task whose episodes, setting or references
#: change must get a new version and a new line here, never a changed line: docs/benchmark.md,
#: "Versions".
LOCKED = {
    "paper-tracking-digital-v1": "b10db1d0935fd81cd1a666319b9247f462c5623ead7b4a0888eaeaeb9e81cb57",
    "heldout-faults-digital-v1": "802b46c98a99793227553b80e12a8dd6ad187ac51e1bffa76d7f07e523419b61",
    "paper-tracking-realistic-v1": "354724078fc5cdc7c67e986cccd29973d78518be5c6561a45eae5e23cb2a0539",
    "heldout-faults-realistic-v1": "39cc0e62cf1d44c276c21fa7a5c6e19da33d9b720ae3cd5733950ec994226871",
}


@pytest.mark.parametrize("name", list(TASKS))
def test_a_task_changes_only_with_a_new_version(name):
    task = TASKS[name]
    assert task.id in LOCKED, f"new task version {task.id}: add its digest {task.digest()} to LOCKED"
    assert task.digest() == LOCKED[task.id], (
        f"task {task.id} changed (its episodes, setting or references) without a version bump: bump "
        f"{name}'s version and add the new digest to LOCKED (docs/benchmark.md, 'Versions')"
    )


def test_the_digest_sees_a_changed_episode():
    task = TASKS["heldout-faults-digital"]
    changed = type(task)(task.name, task.version, task.scenario, task.setting,
                         ((0, {"fault_index": 0}), (1, {"fault_index": 101})), task.description)  # fmt: skip
    same_length = type(task)(task.name, task.version, task.scenario, task.setting,
                             ((0, {"fault_index": 0}), (1, {"fault_index": 1})), task.description)  # fmt: skip
    assert changed.digest() != same_length.digest()


def test_tasks_are_named_with_their_version_and_refuse_unknown_names():
    assert make_task("heldout-faults-digital") is make_task("heldout-faults-digital-v1")
    with pytest.raises(ValueError, match=r"unknown task 'heldout-faults'.*heldout-faults-digital-v1"):
        make_task("heldout-faults")


def test_validation_and_test_schedules_are_disjoint():
    from quad_ftc_gym.residual import VALIDATION_START

    for task in TASKS.values():
        idx = [int(o["fault_index"]) for _, o in task.episodes if "fault_index" in o]
        assert all(k < VALIDATION_START for k in idx)


def _reference_itae(task):
    return (np.asarray(task.references[p]["itae"]) for p in task.reference_policies)


@pytest.mark.parametrize("name", ["heldout-faults-digital", "heldout-faults-realistic"])
def test_the_references_score_zero_and_one_and_a_factor_is_one_unit(name):
    task = TASKS[name]
    zero, one = _reference_itae(task)
    itae = np.stack([zero, one, one * (one / zero), zero * (zero / one)])
    s = episode_scores(itae, [False] * 4, task)
    np.testing.assert_allclose(s, [0.0, 1.0, 2.0, -1.0], atol=1e-12)


def test_failures_score_below_every_flown_episode_and_scores_fall_with_itae():
    task = TASKS["heldout-faults-digital"]
    zero, one = _reference_itae(task)
    worse = np.stack([zero * 10.0**k for k in range(6)])
    s = episode_scores(np.vstack([worse, one]), [False] * 6 + [True], task)
    assert np.all(np.diff(s[:6]) <= 0) and s[5] == FLOOR
    assert s[6] == FAILED < s[:6].min()
    # a failed episode's (short, small) ITAE does not matter: it scores FAILED
    assert episode_scores(one[None] * 1e-6, [True], task)[0] == FAILED


def test_task_score_has_the_spread_and_the_failures():
    task = TASKS["heldout-faults-digital"]
    zero, one = _reference_itae(task)
    out = task_score(np.stack([zero, one, one]), [False, False, True], task)
    assert out["score"] == pytest.approx((0.0 + 1.0 + FAILED) / 3)
    assert out["score_std"] == pytest.approx(np.std([0.0, 1.0, FAILED], ddof=1))
    assert out["failures"] == 1 and out["episodes"] == 3


def test_episode_scores_refuse_wrong_shapes():
    with pytest.raises(ValueError, match=r"ITAE \(E, 4\)"):
        episode_scores(np.ones((3, 3)), [False] * 3, TASKS["heldout-faults-digital"])


def test_geometric_mean_over_flown_episodes():
    v = np.array([[1.0, 2.0, 4.0, 8.0], [4.0, 8.0, 16.0, 32.0], [1e9] * 4])
    np.testing.assert_allclose(geometric_mean(v, [True, True, False]), [2.0, 4.0, 8.0, 16.0])
    assert all(math.isnan(x) for x in geometric_mean(v, [False] * 3))


@pytest.mark.parametrize("name", ["paper-tracking-digital"])
def test_the_stored_references_are_what_the_reference_policies_score(name):
    """The references are measured (python -m eval.scores --write-references), not typed: the
    evaluation reproduces them. (The 100-episode tasks' check is ``long``: a minute or more each.)"""
    from eval.scores import measure_references

    task = TASKS[name]
    fresh = measure_references([task], jobs=1)[task.id]
    for policy in task.reference_policies:
        assert fresh[policy]["failures"] == task.references[policy]["failures"]
        np.testing.assert_allclose(fresh[policy]["itae"], task.references[policy]["itae"], rtol=1e-9)


@pytest.mark.long
@pytest.mark.parametrize("name", ["heldout-faults-digital", "paper-tracking-realistic", "heldout-faults-realistic"])
def test_the_stored_long_references_are_what_the_reference_policies_score(name):
    test_the_stored_references_are_what_the_reference_policies_score(name)
