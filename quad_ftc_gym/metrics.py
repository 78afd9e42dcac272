"""Tracking metrics as pure functions of sampled errors (Table I of the paper and more).

All functions take times ``t`` (R,) [s] and errors ``e`` (..., R) on that grid (any leading axes,
e.g. (episodes, channels)) and reduce the last axis.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BAND", "convergence_time", "itae", "iae"]

#: Error band of Table I: abs(e) <= 0.01.
BAND = 0.01


def _check(t: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.ndim != 1 or e.shape[-1] != t.size:
        raise ValueError(f"t must be (R,) and e (..., R); got {t.shape} and {e.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    return t, e


def convergence_time(t: np.ndarray, e: np.ndarray, band: float = BAND, until: float = np.inf) -> np.ndarray:
    """First time after which ``abs(e) <= band`` holds up to ``until`` (e.g. the first fault onset).

    Returns the time of the first sample of the final in-band stretch of ``[0, until)``: 0 if the
    error starts and stays in the band, ``nan`` if it is outside the band at the last sample
    before ``until``.
    """
    t, e = _check(t, e)
    keep = t < until
    if not keep.any():
        raise ValueError(f"no samples before until={until} (t starts at {t[0]}): nothing to measure")
    tt, ee = t[keep], np.abs(e[..., keep])
    outside = ee > band
    # Index of the last sample outside the band (-1 if none).
    last_out = np.where(outside.any(axis=-1), tt.size - 1 - np.argmax(outside[..., ::-1], axis=-1), -1)
    result = np.where(last_out < 0, tt[0] if tt.size else np.nan, np.nan)
    ok = (last_out >= 0) & (last_out < tt.size - 1)
    idx = np.clip(last_out + 1, 0, tt.size - 1)
    return np.where(ok, tt[idx], result)


def itae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of ``t abs(e)`` over the grid, trapezoid rule."""
    t, e = _check(t, e)
    return np.trapezoid(t * np.abs(e), t, axis=-1)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of ``abs(e)`` over the grid, trapezoid rule."""
    t, e = _check(t, e)
    return np.trapezoid(np.abs(e), t, axis=-1)
