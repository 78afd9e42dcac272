"""Shared test settings and fixtures.

Property tests are derandomised (fixed seeds) and never timed. Fixtures: ``short_scenario`` (a
registered scenario cut to a few control steps) and ``tiny_checkpoint`` (a residual agent saved
after a few hundred steps, for tests of loading, guarding and evaluating checkpoints, never of
what it learned; copy it before damaging it).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

from quad_ftc_gym.scenarios import Scenario, make_scenario

# Principle 14: fixed seeds only, no timed assertions. ``derandomize`` makes every run draw the
# same examples; ``deadline=None`` removes Hypothesis' per-example time limit (the first example
# of a test may include numba's compile or cache load).
settings.register_profile(
    "quad-ftc-gym",
    derandomize=True,
    deadline=None,
    max_examples=50,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)
settings.load_profile("quad-ftc-gym")


#: Markers whose tests run only when asked for by name (``-m "stress or long"``, as ``.ci/run``
#: does): the stress test starts dozens of processes two at a time and would only compete with the
#: suite's workers; ``long`` tests take minutes of simulation each.
ON_REQUEST = ("stress", "long")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    asked = config.option.markexpr or ""
    skip = [m for m in ON_REQUEST if m not in asked]
    dropped = [item for item in items if any(item.get_closest_marker(m) for m in skip)]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = [item for item in items if item not in dropped]


@pytest.fixture(scope="session")
def short_scenario() -> Callable[..., Scenario]:
    """``short_scenario(name, horizon, setting=None, **changes)``: the registered scenario ``name``
    in ``setting``, cut to ``horizon`` seconds, with any other ``Scenario.replace`` changes."""

    def make(name: str = "nominal", horizon: float = 0.05, setting: str | None = None, **changes: Any) -> Scenario:
        return make_scenario(name, setting).replace(horizon=horizon, **changes)

    return make


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO residual agent on NSMPDC (agent period 10, digital setting) after 128 steps on
    ``random-faults`` cut to 0.5 s, saved as a checkpoint folder (read-only use: copy to damage)."""
    pytest.importorskip("stable_baselines3")
    from agents.hyperparams import load_hyperparams
    from agents.residual import ResidualSpec, build_agent, make_train_env, save_checkpoint

    spec = ResidualSpec("ppo", "nsmpdc", agent_period=10)
    hp = {**load_hyperparams("ppo"), "n_steps": 32, "batch_size": 64, "n_epochs": 1}
    env = make_train_env(spec, 2, hp["normalize"], scenario=make_scenario("random-faults").replace(horizon=0.5))
    model = build_agent("ppo", env, hp, seed=0)
    model.learn(128)
    return save_checkpoint(tmp_path_factory.mktemp("ck") / "ppo-nsmpdc", model, env, spec)
