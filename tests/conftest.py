"""Shared test settings: property tests are derandomised (fixed seeds) and never timed."""

from __future__ import annotations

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
