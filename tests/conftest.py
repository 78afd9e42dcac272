"""Shared test settings: property tests are derandomised (fixed seeds) and never timed."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings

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


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The stress test runs only when asked for by name (``-m stress``, as ``.ci/run`` does): it
    starts dozens of processes two at a time and would only compete with the suite's workers."""
    if "stress" in (config.option.markexpr or ""):
        return
    keep = [item for item in items if item.get_closest_marker("stress") is None]
    if len(keep) < len(items):
        config.hook.pytest_deselected(items=[item for item in items if item.get_closest_marker("stress")])
        items[:] = keep
