"""Named, versioned scenarios: everything an episode needs except the policy.

A :class:`Scenario` fixes the nominal airframe and the plant's uncertainty, the fault source, the
disturbance, the reference, the initial state and the horizon, and holds the
:class:`~quad_ftc_gym.settings.Setting` it runs in (actuators, control period, physics substeps,
rate limit). ``make_scenario("paper-tracking")`` returns the registered one (digital setting);
``scenario.with_setting("ideal")`` switches to the paper's continuous-time setting (ideal
actuators, control and physics at ``IDEAL_DT``, see ``docs/integration.md``).

==================  ====================================================================
name                what it is
==================  ====================================================================
paper-regulation    Fig. 2: regulation from a fixed set of initial states, no faults
paper-tracking      Figs. 3-5 and Table I: Section IV faults, disturbances, uncertainty
nominal             the tracking task on the nominal plant: no faults, no disturbance
random-faults       training: random fault schedules, random sinusoidal disturbances
heldout-faults      evaluation: a fixed family of 1000 schedules drawn from other seeds
==================  ====================================================================
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_ftc_gym.actuators import ActuatorModel
from quad_ftc_gym.disturbances import Disturbance, RandomSinusoids
from quad_ftc_gym.faults import FaultSchedule, HeldOutFaults, RandomFaults
from quad_ftc_gym.params import NO_UNCERTAINTY, PAPER_UNCERTAINTY, QuadParams, Uncertainty
from quad_ftc_gym.references import Reference
from quad_ftc_gym.settings import DIGITAL_DT, DIGITAL_SUBSTEPS, IDEAL_DT, Setting, make_setting

__all__ = [
    "Scenario",
    "InitialStates",
    "UniformInitialState",
    "RewardWeights",
    "make_scenario",
    "scenario_names",
    "register_scenario",
    "DIGITAL_DT",
    "DIGITAL_SUBSTEPS",
    "IDEAL_DT",
]

#: The fields of a Setting that ``Scenario.replace`` forwards to the scenario's setting.
_SETTING_FIELDS = frozenset(f.name for f in dataclasses.fields(Setting)) - {"name"}


def _state8(value: Any, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == (4,):
        arr = np.concatenate([arr, np.zeros(4)])
    if arr.shape != (8,):
        raise ValueError(
            f"{what} must have 8 entries [z, phi, theta, psi, zdot, phidot, thetadot, psidot] "
            f"(or 4 positions, rates zero), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {arr}")
    for k, name in ((1, "roll phi"), (2, "pitch theta")):
        if abs(arr[k]) >= 0.5 * np.pi:  # cos(phi) cos(theta) = 0: the thrust has no vertical part
            raise ValueError(
                f"{what} has {name} = {float(arr[k])!r} rad, at or beyond the model's singularity at pi/2 "
                "(eq. (1) uses Euler angles); use |roll|, |pitch| < pi/2"
            )
    return arr


@dataclass(frozen=True)
class InitialStates:
    """A fixed set of initial states (8 each); ``index`` picks one, else the env's rng does."""

    states: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if not self.states:
            raise ValueError("InitialStates needs at least one state")
        object.__setattr__(self, "states", tuple(tuple(_state8(s, "initial state")) for s in self.states))

    def __len__(self) -> int:
        return len(self.states)

    def sample(self, rng: np.random.Generator, index: int | None = None) -> np.ndarray:
        if index is None:
            index = int(rng.integers(len(self.states))) if len(self.states) > 1 else 0
        if not (0 <= index < len(self.states)):
            raise ValueError(f"initial state index {index} out of range [0, {len(self.states)})")
        return np.array(self.states[index])


@dataclass(frozen=True)
class UniformInitialState:
    """Initial state uniform in the box [low, high] (8 entries each)."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        lo, hi = _state8(self.low, "low"), _state8(self.high, "high")
        if np.any(lo > hi):
            raise ValueError(f"UniformInitialState needs low <= high, got {lo} and {hi}")
        object.__setattr__(self, "low", tuple(lo))
        object.__setattr__(self, "high", tuple(hi))

    def sample(self, rng: np.random.Generator, index: int | None = None) -> np.ndarray:
        return rng.uniform(np.array(self.low), np.array(self.high))


@dataclass(frozen=True)
class RewardWeights:
    """``reward = tracking + rate + effort + termination`` per step, each term in ``info``:

    tracking = -sum_i track_i |e_i|, rate = -rate * sum_i edot_i^2, effort = -effort * |a|^2
    (``a`` the normalised action after clipping), and termination = -failure * (control steps
    left in the horizon) on the step where a failure (``attitude_limit``, ``ground``,
    ``rate_limit``, ``non_finite_state``) ends the episode, 0 on every other step.

    The termination term makes a crash cost what flying the rest of the horizon with a total
    weighted error of ``failure`` (1 rad or 1 m) per step would: without it every reward is
    negative and an episode ended early by a crash returns about what a poor controller that
    flies the whole horizon returns (on ``random-faults``, tipping over at full roll torque in
    0.5 s and PID flying 30 s both return about -1,000), so a learner is pulled toward crashing.
    ``failure=0`` gives the reward of the first release.
    """

    track: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    rate: float = 0.01
    effort: float = 0.001
    failure: float = 1.0

    def __post_init__(self) -> None:
        vals = (*self.track, self.rate, self.effort, self.failure)
        if len(self.track) != 4 or not all(math.isfinite(v) and v >= 0 for v in vals):
            raise ValueError(f"RewardWeights must be finite and >= 0 (track has 4 entries), got {self}")


@dataclass(frozen=True)
class Scenario:
    """Everything that defines an episode. Validated on construction; see the module table."""

    name: str
    version: int = 0
    nominal: QuadParams = field(default_factory=QuadParams)
    uncertainty: Uncertainty = PAPER_UNCERTAINTY
    faults: Any = field(default_factory=FaultSchedule.none)
    disturbance: Any = field(default_factory=Disturbance.paper)
    reference: Reference = field(default_factory=Reference.paper_tracking)
    initial_state: Any = field(default_factory=lambda: InitialStates(((0.0, math.pi / 21, -math.pi / 20, 0.0),)))
    horizon: float = 35.0
    attitude_limit: float = math.radians(80.0)
    z_floor: float = -1.0
    reward: RewardWeights = field(default_factory=RewardWeights)
    setting: Setting = field(default_factory=lambda: make_setting("digital"))
    """The setting (a registered name is accepted and looked up)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "setting", make_setting(self.setting))
        if not (math.isfinite(self.horizon) and self.horizon >= self.control_dt):
            raise ValueError(f"Scenario {self.name!r}: horizon must be >= control_dt, got {self.horizon}")
        if not (0 < self.attitude_limit < math.pi / 2):
            raise ValueError(
                f"Scenario {self.name!r}: attitude_limit must be in (0, pi/2) rad, got {self.attitude_limit}"
            )
        for what, obj in (
            ("faults", self.faults),
            ("disturbance", self.disturbance),
            ("initial_state", self.initial_state),
        ):
            if not hasattr(obj, "sample"):
                raise TypeError(f"Scenario {self.name!r}: {what} must have a sample(rng) method, got {obj!r}")
        self.plant  # noqa: B018  (validates nominal + uncertainty: the plant must be physical)

    @property
    def plant(self) -> QuadParams:
        """The true (uncertain) airframe the simulator integrates."""
        return self.nominal.perturbed(self.uncertainty)

    # The setting's fields, read through the scenario (``replace`` writes them the same way).
    @property
    def actuator(self) -> ActuatorModel:
        return self.setting.actuator

    @property
    def control_dt(self) -> float:
        return self.setting.control_dt

    @property
    def n_substeps(self) -> int:
        return self.setting.n_substeps

    @property
    def rate_limit(self) -> float:
        return self.setting.rate_limit

    @property
    def max_steps(self) -> int:
        """Episode length in control steps (truncation)."""
        return round(self.horizon / self.control_dt)

    @property
    def physics_dt(self) -> float:
        return self.setting.physics_dt

    @property
    def id(self) -> str:
        return f"{self.name}-v{self.version}"

    def with_setting(self, setting: str | Setting) -> Scenario:
        """The same task in another setting: a registered name (``settings.setting_names()``) or a
        :class:`~quad_ftc_gym.settings.Setting`."""
        return dataclasses.replace(self, setting=make_setting(setting))

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes``; the setting's fields (``control_dt``, ``n_substeps``,
        ``actuator``, ``rate_limit``, ...) change the scenario's setting, which keeps its name."""
        own = {k: v for k, v in changes.items() if k not in _SETTING_FIELDS}
        of_setting = {k: v for k, v in changes.items() if k in _SETTING_FIELDS}
        if of_setting:
            own["setting"] = make_setting(own.get("setting", self.setting)).replace(**of_setting)
        return dataclasses.replace(self, **own)

    def setting_record(self) -> dict[str, Any]:
        """``self.setting.record()``: what an agent trained in this setting depends on."""
        return self.setting.record()

    def sample_faults(self, rng: np.random.Generator, index: int | None = None) -> FaultSchedule:
        return self.faults.sample(rng, index)

    def sample_disturbance(self, rng: np.random.Generator) -> Disturbance:
        return self.disturbance.sample(rng)

    def sample_initial_state(self, rng: np.random.Generator, index: int | None = None) -> np.ndarray:
        return self.initial_state.sample(rng, index)

    def describe(self) -> dict[str, Any]:
        """A JSON-serialisable summary (what evaluation writes beside its results)."""
        return {
            "id": self.id,
            "setting": self.setting.name,
            "nominal": self.nominal.to_dict(),
            "uncertainty": self.uncertainty.to_dict(),
            "actuator": self.actuator.to_dict(),
            "faults": self.faults.to_dict() if hasattr(self.faults, "to_dict") else repr(self.faults),
            "disturbance": self.disturbance.to_dict()
            if hasattr(self.disturbance, "to_dict")
            else repr(self.disturbance),
            "reference": self.reference.to_dict(),
            "control_dt": self.control_dt,
            "n_substeps": self.n_substeps,
            "horizon": self.horizon,
            "setting_fields": self.setting.to_dict(),  # delay, rotor and sensor among them, where set
        }


# ------------------------------------------------------------------------------------------------
# Registry
# ------------------------------------------------------------------------------------------------
def _paper_regulation() -> Scenario:
    # Fig. 2: initial attitudes up to 1 rad and altitude errors up to 1.5 m, regulation to
    # (z, phi, theta, psi) = (1 m, 0, 0, 0); rates zero. The paper does not list its initial states.
    states = (
        (0.0, math.pi / 21, -math.pi / 20, 0.0),
        (0.0, 0.5, -0.4, 0.3),
        (2.0, -0.8, 0.6, -0.5),
        (0.5, 1.0, 1.0, 1.0),
        (2.5, -1.0, -1.0, -1.0),
        (-0.5, 0.3, 0.8, -0.9),
    )
    return Scenario(
        "paper-regulation",
        faults=FaultSchedule.none(),
        reference=Reference.constant(z=1.0),
        initial_state=InitialStates(states),
        horizon=8.0,
    )


def _paper_tracking() -> Scenario:
    return Scenario("paper-tracking", faults=FaultSchedule.paper(), horizon=35.0)


def _nominal() -> Scenario:
    return Scenario(
        "nominal",
        uncertainty=NO_UNCERTAINTY,
        faults=FaultSchedule.none(),
        disturbance=Disturbance.none(),
        horizon=20.0,
    )


_RANDOM_START = UniformInitialState(
    low=(-0.5, -0.3, -0.3, -0.3, -0.5, -0.5, -0.5, -0.5), high=(0.5, 0.3, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5)
)


def _random_faults() -> Scenario:
    return Scenario(
        "random-faults",
        faults=RandomFaults(),
        disturbance=RandomSinusoids(),
        initial_state=_RANDOM_START,
        horizon=30.0,
    )


def _heldout_faults() -> Scenario:
    return Scenario("heldout-faults", faults=HeldOutFaults(RandomFaults(), size=1000), horizon=30.0)


_REGISTRY: dict[str, Callable[[], Scenario]] = {
    "paper-regulation": _paper_regulation,
    "paper-tracking": _paper_tracking,
    "nominal": _nominal,
    "random-faults": _random_faults,
    "heldout-faults": _heldout_faults,
}


def register_scenario(name: str, factory: Callable[[], Scenario]) -> None:
    """Add a named scenario (a factory, so every use gets a fresh, frozen object)."""
    if name in _REGISTRY:
        raise ValueError(f"scenario {name!r} is already registered")
    _REGISTRY[name] = factory


def scenario_names() -> list[str]:
    return sorted(_REGISTRY)


def make_scenario(spec: str | Scenario, setting: str | Setting | None = None) -> Scenario:
    """A registered scenario by name (``"paper-tracking"`` or ``"paper-tracking-v0"``), optionally
    switched to ``setting`` (a name from ``settings.setting_names()`` or a ``Setting``)."""
    if isinstance(spec, Scenario):
        scen = spec
    elif isinstance(spec, str):
        name, version = spec, None
        if "-v" in spec and spec.rsplit("-v", 1)[1].isdigit():
            name, v = spec.rsplit("-v", 1)
            version = int(v)
        if name not in _REGISTRY:
            raise ValueError(f"unknown scenario {spec!r}; valid scenarios: {scenario_names()}")
        scen = _REGISTRY[name]()
        if version is not None and version != scen.version:
            raise ValueError(f"scenario {name!r} has version v{scen.version}, not v{version}")
    else:
        raise TypeError(f"scenario must be a name or a Scenario, got {spec!r}")
    return scen if setting is None else scen.with_setting(setting)
