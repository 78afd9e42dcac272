"""Actuator faults: loss of effectiveness and bias, eq. (4), on time windows; per-rotor LOE.

A :class:`FaultEvent` acts on one target, a virtual channel (``"z"``, ``"phi"``, ``"theta"``,
``"psi"``: ``u_f = sigma(t) u + xi`` inside ``[t_on, t_off)``) or a rotor (``"rotor1"`` ...
``"rotor4"``: that rotor's thrust and drag torque scaled by ``sigma(t)``, through the mixer).
``sigma(t) = sigma + amplitude sin(omega t + phase)`` must stay in (0, 1] for all t; this is checked
when the event is built. A :class:`FaultSchedule` is a validated list of events, serialisable to
JSON, which the env reports in ``info``. :class:`RandomFaults` draws schedules for training;
:class:`HeldOutFaults` is a fixed, indexed family drawn from other seeds, for evaluation.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from quad_ftc_gym.channels import CHANNELS, ROTORS
from quad_ftc_gym.dynamics import EV_DIM

__all__ = [
    "FAULT_PRESETS",
    "FaultEvent",
    "FaultSchedule",
    "FaultSource",
    "HeldOutFaults",
    "RandomFaults",
    "make_fault_source",
]

TARGETS: tuple[str, ...] = CHANNELS + ROTORS


def _num(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{owner}: {name} must be a number, got {value!r}")
    value = float(value)
    if math.isnan(value):
        raise ValueError(f"{owner}: {name} is NaN")
    return value


@dataclass(frozen=True)
class FaultEvent:
    """One fault on one target during ``[t_on, t_off)`` seconds.

    Attributes
    ----------
    target : str
        ``"z"``, ``"phi"``, ``"theta"``, ``"psi"`` (virtual channels u1..u4) or ``"rotor1"`` ..
        ``"rotor4"``.
    t_on, t_off : float
        Window [s]; ``t_off`` may be ``inf`` (permanent fault).
    sigma : float
        Mean effectiveness (1 = healthy).
    amplitude, omega, phase : float
        Time variation: ``sigma(t) = sigma + amplitude sin(omega t + phase)`` (omega [rad/s]).
    xi : float
        Additive bias of a virtual channel [N for z, N m otherwise]; must be 0 for rotor faults.
    """

    target: str
    t_on: float
    t_off: float
    sigma: float = 1.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0
    xi: float = 0.0

    def __post_init__(self) -> None:
        if self.target not in TARGETS:
            raise ValueError(f"unknown fault target {self.target!r}; valid targets: {TARGETS}")
        owner = f"FaultEvent({self.target!r})"
        for name in ("t_on", "t_off", "sigma", "amplitude", "omega", "phase", "xi"):
            object.__setattr__(self, name, _num(owner, name, getattr(self, name)))
        if not (math.isfinite(self.t_on) and self.t_on >= 0):
            raise ValueError(f"{owner}: t_on must be finite and >= 0 s, got {self.t_on}")
        if not self.t_off > self.t_on:
            raise ValueError(f"{owner}: window [{self.t_on}, {self.t_off}) is empty or reversed; t_off must be > t_on")
        for name in ("sigma", "amplitude", "omega", "phase", "xi"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{owner}: {name} must be finite")
        lo, hi = self.sigma - abs(self.amplitude), self.sigma + abs(self.amplitude)
        if not (lo > 0.0 and hi <= 1.0 + 1e-12):
            raise ValueError(
                f"{owner}: effectiveness sigma(t) ranges over [{lo:.4g}, {hi:.4g}]; it must stay in (0, 1] "
                "(sigma - |amplitude| > 0 and sigma + |amplitude| <= 1)"
            )
        if self.target in ROTORS and self.xi != 0.0:
            raise ValueError(f"{owner}: a rotor fault has no bias; set xi=0 (bias faults act on z, phi, theta, psi)")

    @property
    def channel_index(self) -> int:
        """0-3 for the virtual channels, 4-7 for rotors 1-4 (the kernel's target code)."""
        return TARGETS.index(self.target)

    def sigma_at(self, t: float | np.ndarray) -> np.ndarray:
        return np.asarray(self.sigma + self.amplitude * np.sin(self.omega * np.asarray(t) + self.phase))

    def active(self, t: float) -> bool:
        return self.t_on <= t < self.t_off

    def to_dict(self) -> dict[str, Any]:
        return {
            "target": self.target,
            "t_on": self.t_on,
            "t_off": self.t_off if math.isfinite(self.t_off) else "inf",
            "sigma": self.sigma,
            "amplitude": self.amplitude,
            "omega": self.omega,
            "phase": self.phase,
            "xi": self.xi,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FaultEvent:
        fields = {"target", "t_on", "t_off", "sigma", "amplitude", "omega", "phase", "xi"}
        if not isinstance(data, Mapping):
            raise TypeError(
                f"a fault event must be a dict with keys {sorted(fields)} (target, t_on and t_off required), got {data!r}"
            )
        unknown = set(data) - fields
        if unknown:
            raise ValueError(f"FaultEvent got unknown keys {sorted(unknown)}; valid keys: {sorted(fields)}")
        missing = {"target", "t_on", "t_off"} - set(data)
        if missing:
            raise ValueError(f"FaultEvent is missing {sorted(missing)}")
        kwargs = dict(data)
        if kwargs["t_off"] in ("inf", "Infinity"):
            kwargs["t_off"] = math.inf
        return cls(**kwargs)


@dataclass(frozen=True)
class FaultSchedule:
    """A validated set of fault events; at most one event per target at any time."""

    events: tuple[FaultEvent, ...] = field(default_factory=tuple)
    name: str = "custom"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise TypeError(f"FaultSchedule.name must be a string, got {self.name!r}")
        events = tuple(self.events)
        for e in events:
            if not isinstance(e, FaultEvent):
                raise TypeError(f"FaultSchedule.events must hold FaultEvent, got {e!r}")
        events = tuple(sorted(events, key=lambda e: (e.t_on, e.channel_index)))
        by_target: dict[str, list[FaultEvent]] = {}
        for e in events:
            by_target.setdefault(e.target, []).append(e)
        for target, evs in by_target.items():
            for a, b in itertools.pairwise(evs):
                if b.t_on < a.t_off:
                    raise ValueError(
                        f"fault windows overlap on {target!r}: [{a.t_on}, {a.t_off}) and [{b.t_on}, {b.t_off}); "
                        "merge them into one event or move one window"
                    )
        object.__setattr__(self, "events", events)

    # Presets -----------------------------------------------------------------------------------
    @classmethod
    def none(cls) -> FaultSchedule:
        return cls((), name="none")

    @classmethod
    def paper(cls) -> FaultSchedule:
        """Section IV exactly (NOTES section 3), in the channel order (z, phi, theta, psi).

        sigma = [0.80 + 0.20 sin(0.5 t), 0.75 + 0.20 cos(0.5 t), 0.65 + 0.12 cos(t), 0.60 + 0.15 sin(t)],
        xi = [0.65, 0.45, 0.52, 0.55]; windows u_z [25, 28], u_phi [8, 11], u_theta [21, 24],
        u_psi [12, 15] s. cos is written as sin with phase pi/2.
        """
        hp = math.pi / 2
        return cls(
            (
                FaultEvent("z", 25.0, 28.0, 0.80, 0.20, 0.5, 0.0, 0.65),
                FaultEvent("phi", 8.0, 11.0, 0.75, 0.20, 0.5, hp, 0.45),
                FaultEvent("theta", 21.0, 24.0, 0.65, 0.12, 1.0, hp, 0.52),
                FaultEvent("psi", 12.0, 15.0, 0.60, 0.15, 1.0, 0.0, 0.55),
            ),
            name="paper",
        )

    # Queries -------------------------------------------------------------------------------------
    def state(self, t: float) -> dict[str, np.ndarray]:
        """sigma (4,), xi (4,) of the virtual channels and rotor sigma (4,) at time ``t``."""
        sigma, xi, rotor = np.ones(4), np.zeros(4), np.ones(4)
        for e in self.events:
            if e.active(t):
                k = e.channel_index
                if k < 4:
                    sigma[k] = float(e.sigma_at(t))
                    xi[k] = e.xi
                else:
                    rotor[k - 4] = float(e.sigma_at(t))
        return {"sigma": sigma, "xi": xi, "rotor_sigma": rotor}

    @property
    def first_onset(self) -> float:
        """Earliest ``t_on`` [s] (``inf`` without events): where convergence metrics stop."""
        return min((e.t_on for e in self.events), default=math.inf)

    @property
    def windows(self) -> list[tuple[str, float, float]]:
        return [(e.target, e.t_on, e.t_off) for e in self.events]

    def pack(self, capacity: int | None = None) -> np.ndarray:
        """Event rows (capacity, 8) for the kernels; padding rows never activate."""
        n = len(self.events) if capacity is None else capacity
        if n < len(self.events):
            raise ValueError("FaultSchedule.pack: capacity smaller than the schedule")
        rows = np.zeros((max(n, 1), EV_DIM))
        rows[:, 1] = math.inf
        rows[:, 2] = math.inf
        for r, e in enumerate(self.events):
            rows[r] = (e.channel_index, e.t_on, e.t_off, e.sigma, e.amplitude, e.omega, e.phase, e.xi)
        return rows

    def sample(self, rng: np.random.Generator, index: int | None = None) -> FaultSchedule:
        """A fixed schedule is its own source."""
        return self

    # Serialisation -------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "events": [e.to_dict() for e in self.events]}

    def to_json(self, **kwargs: Any) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> FaultSchedule:
        if isinstance(data, Mapping):
            unknown = set(data) - {"name", "events"}
            if unknown:
                raise ValueError(f"FaultSchedule got unknown keys {sorted(unknown)}; valid: name, events")
            events = data.get("events", ())
            if isinstance(events, (Mapping, str, bytes)) or not isinstance(events, Sequence):
                raise TypeError(f"FaultSchedule 'events' must be a list of event dicts, got {events!r}")
            return cls(tuple(FaultEvent.from_dict(e) for e in events), name=data.get("name", "custom"))
        return cls(tuple(FaultEvent.from_dict(e) for e in data))

    @classmethod
    def from_json(cls, text: str) -> FaultSchedule:
        return cls.from_dict(json.loads(text))


class FaultSource(Protocol):
    def sample(self, rng: np.random.Generator, index: int | None = None) -> FaultSchedule: ...


def _interval(name: str, value: Sequence[float], lo: float = -math.inf, hi: float = math.inf) -> tuple[float, float]:
    a, b = (float(v) for v in value)
    if not (lo <= a <= b <= hi):
        raise ValueError(
            f"RandomFaults.{name} must be an interval (low, high) with {lo} <= low <= high <= {hi}, got {value!r}"
        )
    return a, b


@dataclass(frozen=True)
class RandomFaults:
    """A distribution over fault schedules (training).

    Each draw has ``n_events`` events (uniform integer in the range), each on a distinct target
    drawn from ``targets``; onset uniform in ``onset`` [s], duration uniform in ``duration`` [s];
    mean effectiveness uniform in ``sigma``, a time variation with amplitude up to
    ``max_amplitude`` (kept inside (0, 1]) and frequency in ``omega`` [rad/s]; bias uniform in
    ``xi`` with a random sign (virtual channels only).
    """

    n_events: tuple[int, int] = (1, 3)
    targets: tuple[str, ...] = CHANNELS
    onset: tuple[float, float] = (2.0, 20.0)
    duration: tuple[float, float] = (1.0, 5.0)
    sigma: tuple[float, float] = (0.5, 0.95)
    max_amplitude: float = 0.2
    omega: tuple[float, float] = (0.5, 2.0)
    xi: tuple[float, float] = (0.0, 0.7)

    def __post_init__(self) -> None:
        lo, hi = self.n_events
        if not (0 <= lo <= hi):
            raise ValueError(f"RandomFaults.n_events must be (low, high) with 0 <= low <= high, got {self.n_events}")
        unknown = set(self.targets) - set(TARGETS)
        if unknown or not self.targets:
            raise ValueError(f"RandomFaults.targets has unknown {sorted(unknown)}; valid targets: {TARGETS}")
        if hi > len(set(self.targets)):
            raise ValueError(
                f"RandomFaults.n_events high ({hi}) exceeds the number of distinct targets ({len(set(self.targets))})"
            )
        _interval("onset", self.onset, 0.0)
        _interval("duration", self.duration, 1e-9)
        _interval("sigma", self.sigma, 1e-9, 1.0)
        _interval("omega", self.omega, 0.0)
        _interval("xi", self.xi, 0.0)
        if not (0 <= self.max_amplitude < 1):
            raise ValueError(f"RandomFaults.max_amplitude must be in [0, 1), got {self.max_amplitude}")

    def sample(self, rng: np.random.Generator, index: int | None = None) -> FaultSchedule:
        n = int(rng.integers(self.n_events[0], self.n_events[1] + 1))
        targets = rng.choice(np.array(self.targets), size=n, replace=False)
        events = []
        for target in targets:
            t_on = float(rng.uniform(*self.onset))
            dur = float(rng.uniform(*self.duration))
            sig = float(rng.uniform(*self.sigma))
            room = max(0.0, min(sig - 1e-3, 1.0 - sig))
            amp = float(rng.uniform(0.0, min(self.max_amplitude, room)))
            om = float(rng.uniform(*self.omega))
            phase = float(rng.uniform(0.0, 2.0 * math.pi))
            xi = 0.0 if target in ROTORS else float(rng.uniform(*self.xi) * rng.choice([-1.0, 1.0]))
            events.append(FaultEvent(str(target), t_on, t_on + dur, sig, amp, om, phase, xi))
        return FaultSchedule(tuple(events), name="random")


#: Entropy of the held-out evaluation family; training draws come from the env's own seeds.
HELDOUT_ENTROPY = 0x5EED_4E1D_0117


@dataclass(frozen=True)
class HeldOutFaults:
    """A fixed, indexed family of ``size`` schedules drawn from ``distribution`` with seeds of its own.

    Schedule ``k`` is drawn from ``np.random.default_rng([HELDOUT_ENTROPY, k])``: independent of any
    training seed, identical on every machine. ``sample(rng, index=k)`` returns it; without an
    index the env's ``rng`` picks one.
    """

    distribution: RandomFaults = field(default_factory=RandomFaults)
    size: int = 1000

    def __post_init__(self) -> None:
        if self.size < 1:
            raise ValueError(f"HeldOutFaults.size must be >= 1, got {self.size}")

    def schedule(self, index: int) -> FaultSchedule:
        if not (0 <= index < self.size):
            raise ValueError(f"held-out schedule index {index} out of range [0, {self.size})")
        sched = self.distribution.sample(np.random.default_rng([HELDOUT_ENTROPY, index]))
        return FaultSchedule(sched.events, name=f"heldout-{index}")

    def sample(self, rng: np.random.Generator, index: int | None = None) -> FaultSchedule:
        k = int(rng.integers(self.size)) if index is None else index
        return self.schedule(k)


#: Fault sources by name (``make_fault_source``, the ``fault_schedule`` reset option).
FAULT_PRESETS: dict[str, Callable[[], Any]] = {
    "paper": FaultSchedule.paper,
    "none": FaultSchedule.none,
    "random": RandomFaults,
    "heldout": HeldOutFaults,
}


def make_fault_source(spec: Any) -> FaultSchedule | RandomFaults | HeldOutFaults | FaultSource:
    """A fault source from a preset name (``"paper"``, ``"none"``), a JSON-like dict or list of
    events, a JSON string, or an instance."""
    if isinstance(spec, (FaultSchedule, RandomFaults, HeldOutFaults)):
        return spec
    if isinstance(spec, str):
        if spec in FAULT_PRESETS:
            return FAULT_PRESETS[spec]()
        if spec.lstrip().startswith(("{", "[")):
            return FaultSchedule.from_json(spec)
        raise ValueError(f"unknown fault schedule {spec!r}; valid presets: {sorted(FAULT_PRESETS)} (or pass JSON)")
    if isinstance(spec, Mapping) or (isinstance(spec, Iterable) and not isinstance(spec, (bytes, str))):
        return FaultSchedule.from_dict(spec)  # type: ignore[arg-type]
    if hasattr(spec, "sample"):
        return spec
    raise TypeError(f"cannot make a fault schedule from {spec!r}")
