"""Tracking metrics as pure functions of sampled errors (Table I of the paper and more).

All functions take times ``t`` (R,) [s] and errors ``e`` (..., R) on that grid (any leading axes,
e.g. (episodes, channels)) and reduce the last axis. Every one has a value on a grid of any length,
0 and 1 samples included (an episode that ends on its first step has one): an integral over no time
span is 0, and a metric that has nothing to measure (no time span to average over, no samples
before a fault's onset) is ``nan``, as each docstring says. A ``nan`` in ``e`` or ``u`` propagates
to the integrals and is outside the error band.

``EPISODE_METRICS`` is the one table of per-episode, per-channel metrics: name -> function of an
:class:`EpisodeSamples`. Evaluation (its ``results.csv`` columns) and training validation read
it through :func:`episode_metrics`; a new metric is one entry here and its test.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "BAND",
    "EPISODE_METRICS",
    "EpisodeSamples",
    "episode_samples",
    "control_energy",
    "convergence_time",
    "episode_metrics",
    "iae",
    "itae",
    "max_abs_within",
    "recovery_time",
    "rmse",
    "total_variation_rate",
    "high_frequency_share",
    "HF_CUTOFF",
    "trajectory_metrics",
]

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
    before ``until`` (a ``nan`` error is outside it) or if no sample is before ``until`` (e.g. a
    fault at the first sample).
    """
    t, e = _check(t, e)
    keep = t < until
    if not keep.any():
        return np.full(e.shape[:-1], np.nan)
    tt, ee = t[keep], np.abs(e[..., keep])
    outside = ~(ee <= band)  # nan is outside
    # Index of the last sample outside the band (-1 if none).
    last_out = np.where(outside.any(axis=-1), tt.size - 1 - np.argmax(outside[..., ::-1], axis=-1), -1)
    result = np.where(last_out < 0, tt[0] if tt.size else np.nan, np.nan)
    ok = (last_out >= 0) & (last_out < tt.size - 1)
    idx = np.clip(last_out + 1, 0, tt.size - 1)
    return np.where(ok, tt[idx], result)


def itae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of ``t abs(e)`` over the grid, trapezoid rule (0 on fewer than two samples)."""
    t, e = _check(t, e)
    return np.trapezoid(t * np.abs(e), t, axis=-1)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of ``abs(e)`` over the grid, trapezoid rule (0 on fewer than two samples)."""
    t, e = _check(t, e)
    return np.trapezoid(np.abs(e), t, axis=-1)


def rmse(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Root mean square of ``e`` over the grid (time-weighted, trapezoid rule); ``nan`` on fewer
    than two samples (no time span to average over)."""
    t, e = _check(t, e)
    if t.size < 2:
        return np.full(e.shape[:-1], np.nan)
    span = t[-1] - t[0]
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
    0 if the error never leaves the band; nan if it has not recovered by ``until``, or if no
    sample is in [onset, until) (an onset after the last sample)."""
    t, e = _check(t, e)
    keep = (t >= onset) & (t < until)
    if not keep.any():
        return np.full(e.shape[:-1], np.nan)
    return convergence_time(t[keep], e[..., keep], band) - t[keep][0]


def control_energy(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Integral of ``u^2`` over the grid, trapezoid rule (u in its physical unit; 0 on fewer than two samples)."""
    t, u = _check(t, u)
    return np.trapezoid(u**2, t, axis=-1)


def total_variation_rate(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Total variation of ``u`` per second, ``sum abs(u[k+1] - u[k]) / (t[-1] - t[0])``: how much
    the input moves, whatever its frequency (a bang-bang input between the limits every step has
    ``2 u_max / dt``; a smooth one about ``4 A f`` for a sine of amplitude A and frequency f).
    ``nan`` on fewer than two samples (no time span)."""
    t, u = _check(t, u)
    if t.size < 2:
        return np.full(u.shape[:-1], np.nan)
    span = t[-1] - t[0]
    return np.abs(np.diff(u, axis=-1)).sum(axis=-1) / span


#: Input power above this frequency counts as chatter [Hz] (``high_frequency_share``).
HF_CUTOFF = 50.0


def high_frequency_share(t: np.ndarray, u: np.ndarray, cutoff: float = HF_CUTOFF) -> np.ndarray:
    """Share of the power of ``u`` (its mean removed) at frequencies above ``cutoff`` [Hz], from
    the periodogram on the uniform grid ``t``: 0 for an input slower than ``cutoff``, near 1 for
    one that switches every sample. 0 for a constant input; nan if the grid's Nyquist frequency
    is not above ``cutoff`` or it has fewer than three samples (no spectrum to split). A grid
    that is not uniform is refused (ValueError): the periodogram needs one."""
    t, u = _check(t, u)
    if t.size < 3:
        return np.full(u.shape[:-1], np.nan)
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-6, atol=0.0):
        raise ValueError("high_frequency_share needs a uniform time grid")
    if 0.5 / dt[0] <= cutoff:
        return np.full(u.shape[:-1], np.nan)
    x = u - u.mean(axis=-1, keepdims=True)
    power = np.abs(np.fft.rfft(x, axis=-1)) ** 2
    freq = np.fft.rfftfreq(t.size, dt[0])
    total = power[..., 1:].sum(axis=-1)
    high = power[..., freq > cutoff].sum(axis=-1)
    return np.divide(high, total, out=np.zeros_like(total), where=total > 0)


@dataclass(frozen=True)
class EpisodeSamples:
    """One episode on its own grid, up to its end.

    ``t`` (R,) [s]; ``e`` (4, R) tracking errors per channel; ``u`` (4, R) applied inputs [N, N m]
    (nan where not recorded, e.g. the continuous-time yardstick); ``windows`` the fault windows
    ``[(t_on, t_off), ...]``; ``saturated`` (R,) the rotor-limit flag of each sample's step.
    """

    t: np.ndarray
    e: np.ndarray
    u: np.ndarray
    windows: list[tuple[float, float]] = field(default_factory=list)
    saturated: np.ndarray | None = None
    """(R,) 1 where a rotor was at its limit during the step of that sample (None: not recorded)."""

    @property
    def onsets(self) -> list[float]:
        return sorted(on for on, _ in self.windows)


def episode_samples(
    t: np.ndarray,
    e: np.ndarray,
    u: np.ndarray,
    end_time: float,
    windows: Iterable[tuple[Any, ...]],
    saturated: np.ndarray | None = None,
) -> EpisodeSamples:
    """One episode of a recording on the grid ``t`` (R,): its samples at times up to its end
    ``end_time`` (later ones repeat the last observation), ``e`` and ``u`` (R, 4) transposed, the
    (t_on, t_off) of its fault ``windows`` (``FaultSchedule.windows``: (target, t_on, t_off)) and
    the rotor-limit flags ``saturated`` (R,)."""
    keep = t <= end_time + 1e-12
    sat = None if saturated is None else np.asarray(saturated, dtype=float)[keep]
    return EpisodeSamples(t[keep], e[keep].T, u[keep].T, [(w[-2], w[-1]) for w in windows], sat)


def _convergence(ep: EpisodeSamples) -> np.ndarray:
    """Table I's convergence time: into the band for good before the first fault onset."""
    onsets = ep.onsets
    return convergence_time(ep.t, ep.e, until=onsets[0] if onsets else math.inf)


def _recovery(ep: EpisodeSamples) -> np.ndarray:
    """Worst recovery time over the fault onsets before the episode's last sample, per channel;
    nan if it never recovered (or no fault began before the end). Faults that begin together
    are one onset."""
    onsets = sorted(set(ep.onsets))
    end = ep.t[-1] if ep.t.size else -math.inf
    recs = [recovery_time(ep.t, ep.e, on, until=nxt) for on, nxt in zip(onsets, [*onsets[1:], math.inf]) if on < end]
    return np.max(recs, axis=0) if recs else np.full(ep.e.shape[0], math.nan)  # nan (not recovered) wins


def _energy(ep: EpisodeSamples) -> np.ndarray:
    return control_energy(ep.t, ep.u) if np.isfinite(ep.u).all() else np.full(ep.u.shape[0], np.nan)


def _on_inputs(metric: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Callable[[EpisodeSamples], np.ndarray]:
    """``metric(t, u)`` of the applied inputs after the reset sample (which repeats the first
    step's input); nan where the inputs were not recorded."""

    def of(ep: EpisodeSamples) -> np.ndarray:
        if not np.isfinite(ep.u).all() or ep.t.size < 4:
            return np.full(ep.u.shape[0], np.nan)
        return metric(ep.t[1:], ep.u[:, 1:])

    return of


def _saturated(ep: EpisodeSamples) -> np.ndarray:
    """Fraction of the episode's steps with a rotor at its limit (the same for every channel)."""
    if ep.saturated is None or ep.saturated.size < 2:
        return np.full(ep.e.shape[0], np.nan)
    return np.full(ep.e.shape[0], float(np.mean(ep.saturated[1:] != 0)))


#: Per-episode metrics (4,) per channel, by the name of their results.csv column.
EPISODE_METRICS: dict[str, Callable[[EpisodeSamples], np.ndarray]] = {
    "convergence_time": _convergence,
    "itae": lambda ep: itae(ep.t, ep.e),
    "iae": lambda ep: iae(ep.t, ep.e),
    "rmse": lambda ep: rmse(ep.t, ep.e),
    "max_abs_in_faults": lambda ep: max_abs_within(ep.t, ep.e, ep.windows),
    "recovery_time": _recovery,
    "control_energy": _energy,
    "input_tv_rate": _on_inputs(total_variation_rate),
    "input_hf_share": _on_inputs(high_frequency_share),
    "saturated_fraction": _saturated,
}


def episode_metrics(ep: EpisodeSamples, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """The metrics ``names`` (default: all of ``EPISODE_METRICS``) of one episode, (4,) each."""
    chosen = list(EPISODE_METRICS) if names is None else list(names)
    unknown = sorted(set(chosen) - set(EPISODE_METRICS))
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; the metrics are {list(EPISODE_METRICS)}")
    return {name: EPISODE_METRICS[name](ep) for name in chosen}


def trajectory_metrics(traj: Any, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """``episode_metrics`` of every episode of a ``rollout.Trajectory``, each on its own grid up
    to its end (the samples at times <= its last step's end): (E, 4) per metric."""
    per_episode = []
    error, u, sat = traj.error, traj.u_applied, traj.saturated
    for i in range(len(traj.end_step)):
        ep = episode_samples(traj.t, error[i], u[i], traj.end_step[i] * traj.dt, traj.schedules[i].windows, sat[i])
        per_episode.append(episode_metrics(ep, names))
    return {name: np.array([m[name] for m in per_episode]) for name in per_episode[0]}
