"""Tracking metrics as pure functions of sampled errors (Table I of the paper and more).

All functions take times ``t`` (R,) [s] and errors ``e`` (..., R) on that grid (any leading axes,
e.g. (episodes, channels)) and reduce the last axis.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BAND", "control_energy", "convergence_time", "iae", "itae", "max_abs_within", "recovery_time", "rmse"]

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


def rmse(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Root mean square of ``e`` over the grid (time-weighted, trapezoid rule)."""
    t, e = _check(t, e)
    span = t[-1] - t[0]
    if span <= 0:
        raise ValueError("rmse needs at least two distinct times")
    return np.sqrt(np.trapezoid(e**2, t, axis=-1) / span)


def max_abs_within(t: np.ndarray, e: np.ndarray, windows: list[tuple[float, float]]) -> np.ndarray:
    """Largest ``abs(e)`` on samples inside any of the ``[t_on, t_off)`` windows (nan if none)."""
    t, e = _check(t, e)
    inside = np.zeros(t.size, dtype=bool)
    for t_on, t_off in windows:
        inside |= (t >= t_on) & (t < t_off)
    if not inside.any():
        return np.full(e.shape[:-1], np.nan)
    return np.abs(e[..., inside]).max(axis=-1)


def recovery_time(t: np.ndarray, e: np.ndarray, onset: float, until: float = np.inf, band: float = BAND) -> np.ndarray:
    """Time from a fault ``onset`` until ``abs(e)`` is back in the band for good (up to ``until``,
    e.g. the next onset): ``convergence_time`` of the stretch [onset, until) minus the onset.
    0 if the error never leaves the band; nan if it has not recovered by ``until``."""
    t, e = _check(t, e)
    keep = (t >= onset) & (t < until)
    if not keep.any():
        raise ValueError(f"no samples in [{onset}, {until})")
    return convergence_time(t[keep], e[..., keep], band) - t[keep][0]


def control_energy(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Integral of ``u^2`` over the grid, trapezoid rule (u in its physical unit)."""
    t, u = _check(t, u)
    return np.trapezoid(u**2, t, axis=-1)
