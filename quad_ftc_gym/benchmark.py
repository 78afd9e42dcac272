"""The benchmark: named, versioned tasks and one normalised score (docs/benchmark.md).

A :class:`Task` is a scenario in a setting with a fixed list of test episodes (seed and reset
options each) and the ITAE of the two reference policies on them. Its definition is data: a task
is named with its version (``heldout-faults-digital-v1``) and :meth:`Task.digest` fingerprints
everything an episode of it contains (airframe, plant, fault schedule, disturbance, reference,
initial state, horizon, setting), so that ``tests/test_benchmark.py`` fails when a task's
episodes change without a version bump.

The score (:func:`episode_scores`, :func:`task_score`), per episode and channel ``c``::

    s_c = log(R0_c / ITAE_c) / log(R0_c / R1_c)

with ``R0`` and ``R1`` the geometric-mean ITAE of the task's two reference policies on the
task's episodes that they fly: ``pid`` = 0 and ``npftc`` = 1 in the digital setting; in the
realistic setting ``pid`` = 0 and ``indi`` = 1, since NPFTC at the paper's gains fails every
realistic episode (docs/realistic.md) and INDI with its actuator model flies them all. An episode scores the mean of its channels, each floored at
``FLOOR`` (-2); a failed episode (a physical failure ended it) scores ``FAILED`` (-3), below any
flown one. The task score is the mean over episodes. One unit of score is one factor R0/R1 of
ITAE: 2 is as much better than NPFTC as NPFTC is than PID.

Splits: agents train on ``random-faults`` (schedules drawn from the training seeds), select models
on held-out schedules 900-999 (``quad_ftc_gym.residual.VALIDATION_START``) and are tested on the
tasks, whose held-out schedules are 0-99.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.channels import CHANNELS

__all__ = [
    "FAILED",
    "FLOOR",
    "REALISTIC_REFERENCE_POLICIES",
    "REFERENCE_POLICIES",
    "TASKS",
    "Task",
    "episode_scores",
    "geometric_mean",
    "make_task",
    "task_names",
    "task_score",
]

#: The policies that define the scale of a digital task: score 0 and score 1.
REFERENCE_POLICIES = ("pid", "npftc")
#: ... and of a realistic one (NPFTC at the paper's gains fails every realistic episode).
REALISTIC_REFERENCE_POLICIES = ("pid", "indi")
#: Score of a flown episode's channel is floored here: ITAE (R0/R1)^2 times PID's or worse.
FLOOR = -2.0
#: Score of an episode that a physical failure ended (below every flown episode).
FAILED = -3.0

#: The references' ITAE per task id, written by ``python -m eval.scores --write-references``
#: (``itae`` None for a reference that flew none of the episodes).
REFERENCES_FILE = Path(__file__).with_name("task_references.json")
REFERENCES: dict[str, dict[str, dict[str, Any]]] = json.loads(REFERENCES_FILE.read_text())


@dataclass(frozen=True)
class Task:
    """A benchmark task: ``scenario`` in ``setting`` on ``episodes`` (seed, reset options)."""

    name: str
    version: int
    scenario: str
    setting: str
    episodes: tuple[tuple[int, Mapping[str, Any]], ...]
    description: str
    reference_policies: tuple[str, str] = REFERENCE_POLICIES
    """The fixed controllers of score 0 and score 1."""

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    @property
    def references(self) -> dict[str, dict[str, Any]]:
        """Per reference policy: ``itae`` (geometric mean per channel over flown episodes) and
        ``failures``, as measured by ``python -m eval.scores --write-references``
        (``task_references.json``)."""
        try:
            return REFERENCES[self.id]
        except KeyError:
            raise KeyError(
                f"task {self.id} has no reference ITAE yet: run python -m eval.scores --write-references"
            ) from None

    def make_scenario(self) -> Any:
        from quad_ftc_gym.scenarios import make_scenario

        return make_scenario(self.scenario, self.setting)

    def record(self) -> dict[str, Any]:
        """What every result file holds of the task (JSON)."""
        return {
            "id": self.id,
            "name": self.name,
            "version": self.version,
            "scenario": self.scenario,
            "setting": self.setting,
            "episodes": [[seed, dict(opts)] for seed, opts in self.episodes],
            "references": self.references,
            "reference_policies": list(self.reference_policies),
            "digest": self.digest(),
        }

    def digest(self) -> str:
        """sha256 of the task's episodes as the simulator builds them: the per-env arrays of a
        batch reset with every episode (plant, config without the reward weights, fault events,
        disturbance, reference, horizon, initial state and observation, the sensors' initial
        states and noise seeds), rounded to 10 digits, with the setting's record and the
        reference numbers."""
        from quad_ftc_gym.batch import SimBatch

        scen = self.make_scenario()
        sim = SimBatch(len(self.episodes), scen, parallel=False)
        for i, (seed, opts) in enumerate(self.episodes):
            sim.reset_one(i, np.random.default_rng(seed), dict(opts))
        cfg = sim.cfg.copy()
        cfg[:, D.C_W_TRACK : D.C_W_EFFORT + 1] = 0.0  # the reward is not part of a task
        cfg[:, D.C_W_FAIL] = 0.0
        ep = sim.episode()
        h = hashlib.sha256()
        head = {"name": self.name, "version": self.version, "scenario": self.scenario, "setting": scen.setting_record(),
                "reference_policies": list(self.reference_policies)}  # fmt: skip
        h.update(json.dumps(head, sort_keys=True).encode())
        h.update(json.dumps([[s, dict(o)] for s, o in self.episodes], sort_keys=True).encode())
        h.update(json.dumps(REFERENCES.get(self.id), sort_keys=True).encode())
        for a in (
            ep.plant,
            cfg,
            ep.events,
            ep.dist_off,
            ep.dist_sin,
            ep.ref_off,
            ep.ref_sin,
            ep.ref_step,
            sim.x,
            sim.obs,
        ):
            h.update(np.round(np.asarray(a, dtype=np.float64), 10).tobytes())
        h.update(np.asarray(ep.max_steps, dtype=np.int64).tobytes())
        h.update(np.round(sim.sens, 10).tobytes())  # the sensors' initial biases and errors
        h.update(sim.rng.tobytes())  # and the seed of their noise
        return h.hexdigest()


def _heldout(n: int) -> tuple[tuple[int, Mapping[str, Any]], ...]:
    return tuple((k, {"fault_index": k}) for k in range(n))


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        Task(
            "paper-tracking-digital",
            1,
            "paper-tracking",
            "digital",
            ((0, {}),),
            "Table I's tracking episode (Section IV faults, disturbance, uncertainty) at 1 kHz with rotor limits",
        ),
        Task(
            "heldout-faults-digital",
            1,
            "heldout-faults",
            "digital",
            _heldout(100),
            "held-out fault schedules 0-99 (random loss of effectiveness and bias, 1-3 events), 30 s each",
        ),
        Task(
            "paper-tracking-realistic",
            1,
            "paper-tracking",
            "realistic",
            tuple((s, {}) for s in range(10)),
            "the tracking episode with rotors that lag, measured states and a late command, sensor seeds 0-9",
            REALISTIC_REFERENCE_POLICIES,
        ),
        Task(
            "heldout-faults-realistic",
            1,
            "heldout-faults",
            "realistic",
            _heldout(100),
            "held-out fault schedules 0-99 in the realistic setting",
            REALISTIC_REFERENCE_POLICIES,
        ),
    )
}


def task_names() -> list[str]:
    return list(TASKS)


def make_task(name: str) -> Task:
    """The task of that name (with or without its ``-v<version>`` suffix)."""
    for task in TASKS.values():
        if name in (task.name, task.id):
            return task
    raise ValueError(f"unknown task {name!r}; valid tasks: {[t.id for t in TASKS.values()]}")


def episode_scores(itae: npt.ArrayLike, failed: npt.ArrayLike, task: Task) -> np.ndarray:
    """Score (E,) of each episode from its per-channel ITAE (E, 4) and failure flags (E,)."""
    i = np.asarray(itae, dtype=np.float64)
    f = np.asarray(failed, dtype=np.bool_)
    if i.ndim != 2 or i.shape[1] != len(CHANNELS) or f.shape != (i.shape[0],):
        raise ValueError(f"episode_scores takes ITAE (E, 4) and failure flags (E,), got {i.shape} and {f.shape}")
    refs = [task.references[p]["itae"] for p in task.reference_policies]
    if any(r is None or None in r for r in refs):
        raise ValueError(f"task {task.id}: a reference policy of {task.reference_policies} flew none of its episodes")
    zero, one = (np.asarray(r, dtype=np.float64) for r in refs)
    with np.errstate(divide="ignore", invalid="ignore"):
        per_channel = np.log(zero / i) / np.log(zero / one)
    per_channel = np.where(np.isnan(per_channel), FLOOR, np.maximum(per_channel, FLOOR))
    scores = per_channel.mean(axis=1)
    return np.where(f, FAILED, scores)


def task_score(itae: npt.ArrayLike, failed: npt.ArrayLike, task: Task) -> dict[str, float]:
    """``score`` (mean over episodes), ``score_std`` (their standard deviation), ``failures``."""
    s = episode_scores(itae, failed, task)
    return {
        "score": float(s.mean()),
        "score_std": float(s.std(ddof=1)) if s.size > 1 else 0.0,
        "failures": int(np.sum(np.asarray(failed, dtype=bool))),
        "episodes": int(s.size),
    }


def geometric_mean(values: npt.ArrayLike, flown: npt.ArrayLike) -> list[float]:
    """Per-channel geometric mean of ``values`` (E, 4) over the ``flown`` episodes (E,)."""
    v = np.asarray(values, dtype=np.float64)[np.asarray(flown, dtype=bool)]
    if v.size == 0:
        return [math.nan] * len(CHANNELS)
    return [float(x) for x in np.exp(np.log(v).mean(axis=0))]
