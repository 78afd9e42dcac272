"""Settings: what the hardware and the flight computer fix, as registered, validated data.

A :class:`Setting` is everything about an episode that is not the task: the actuator model, the
control period, the physics substeps and the rate limit that ends a tumbling episode. Every
:class:`~quad_ftc_gym.scenarios.Scenario` holds one; ``scenario.with_setting("ideal")`` swaps it.
The CLIs' choices, the order of the tables and the figures' preferences read this registry, so a
new setting is one :func:`register_setting` call (plus whatever new physics it needs).

=========  ===================================================================================
name       what it is
=========  ===================================================================================
ideal      the paper's continuous-time claims: no actuator limits, control and physics at 10 us
digital    a flight computer at 1 kHz with reversible rotors limited to 1400 rad/s (default)
realistic  digital plus what decides whether a controller would fly: rotors with a 50 ms time
           constant (``RotorDynamics``), measured rather than true states (``SensorModel``:
           gyro noise and bias, attitude-estimate error, a 50 Hz barometer) and the command
           applied one control period late (``delay=1``)
=========  ===================================================================================

The step sizes are derived in ``docs/integration.md``, the rotor limit and the rotor dynamics in
``docs/actuators.md``, the sensor model in ``docs/sensors.md``.

A setting's :meth:`~Setting.record` is what an agent trained in it depends on (``n_substeps`` is
integration accuracy and is not in it). Effects beyond the paper's (``delay``, ``rotor``,
``sensor``) are fields marked ``record=True`` that default to ``None`` (absent); an absent
effect is left out of the record, so adding one does not invalidate the checkpoints trained
without it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_ftc_gym.actuators import ActuatorModel, RotorDynamics
from quad_ftc_gym.sensors import SensorModel

__all__ = [
    "Setting",
    "make_setting",
    "register_setting",
    "setting_names",
    "main_evaluation_settings",
    "DIGITAL_DT",
    "DIGITAL_SUBSTEPS",
    "DIGITAL_RATE_LIMIT",
    "IDEAL_DT",
    "IDEAL_RATE_LIMIT",
    "MAX_DELAY",
]

#: Default digital setting: 1 kHz control, 10 RK4 substeps of 0.1 ms (docs/integration.md).
DIGITAL_DT = 1e-3
DIGITAL_SUBSTEPS = 10
#: Rates above this [rad/s, m/s] end a digital episode (a tumbling vehicle).
DIGITAL_RATE_LIMIT = 50.0
#: Ideal (continuous-time) setting: control and physics step [s] (docs/integration.md).
IDEAL_DT = 1e-5
#: Ideal setting's rate limit: a blow-up detector only. The predefined-time laws drive transient
#: rates past 70 rad/s there (docs/integration.md); the digital setting keeps 50 rad/s.
IDEAL_RATE_LIMIT = 1e4
#: Longest command delay [control periods]: 1 s at the digital rate. Each env keeps a ring of this
#: many commands (``dynamics.SimState.abuf``), so the bound also bounds a batch's memory.
MAX_DELAY = 1000


#: Field metadata: the field is part of :meth:`Setting.record` (what a trained agent depends on).
RECORD = {"record": True}


@dataclass(frozen=True)
class Setting:
    """The hardware and computer an episode runs on. Validated on construction.

    Attributes
    ----------
    name : str
        Registry name (also written into every result row and checkpoint).
    actuator : ActuatorModel
        Rotor speed limits (``ActuatorModel.ideal()``: none).
    control_dt : float
        Control period [s]: one env step, one controller update.
    n_substeps : int
        RK4 substeps per control period (integration accuracy only).
    rate_limit : float
        Any rate above this [rad/s or m/s] ends the episode (``"rate_limit"``).
    continuous_time : bool
        The setting stands for continuous time (the paper's claims): evaluation runs scenarios
        whose initial errors no fixed step resolves on the continuous-time yardstick
        (``quad_ftc_gym.continuous``), and figures of the paper's continuous-time claims prefer it.
    description : str
        One line for tables and ``--help``.
    in_main_evaluation : bool
        ``python -m eval`` runs it by default (:func:`main_evaluation_settings`); the others on
        request (``--settings``).
    delay : int or None
        Computation and transport delay [control periods]: the action applied in a period is
        the one commanded ``delay`` periods earlier (hover, action 0, before the first ones
        arrive). ``None`` (or 0): applied in the period it is commanded.
    rotor : RotorDynamics or None
        Rotors that lag their command (``actuators.RotorDynamics``); ``None``: the commanded
        speeds act at once.
    sensor : SensorModel or None
        What the flight computer measures (``sensors.SensorModel``); ``None``: the observation
        is the true state.
    """

    name: str
    actuator: ActuatorModel = field(default_factory=ActuatorModel.digital, metadata=RECORD)
    control_dt: float = field(default=DIGITAL_DT, metadata=RECORD)
    n_substeps: int = DIGITAL_SUBSTEPS
    rate_limit: float = field(default=DIGITAL_RATE_LIMIT, metadata=RECORD)
    continuous_time: bool = False
    description: str = ""
    in_main_evaluation: bool = True
    delay: int | None = field(default=None, metadata=RECORD)
    rotor: RotorDynamics | None = field(default=None, metadata=RECORD)
    sensor: SensorModel | None = field(default=None, metadata=RECORD)

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"a setting needs a non-empty name, got {self.name!r}")
        where = f"Setting {self.name!r}"
        if not isinstance(self.actuator, ActuatorModel):
            raise TypeError(f"{where}: actuator must be an ActuatorModel, got {self.actuator!r}")
        if not (isinstance(self.control_dt, (int, float)) and math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ValueError(f"{where}: control_dt must be > 0 s, got {self.control_dt!r}")
        if not (isinstance(self.n_substeps, (int, np.integer)) and self.n_substeps >= 1):
            raise ValueError(f"{where}: n_substeps must be an integer >= 1, got {self.n_substeps!r}")
        if not (isinstance(self.rate_limit, (int, float)) and math.isfinite(self.rate_limit) and self.rate_limit > 0):
            raise ValueError(f"{where}: rate_limit must be > 0 (rad/s, m/s), got {self.rate_limit!r}")
        if self.delay is not None:
            if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
                raise ValueError(
                    f"{where}: delay must be a whole number of control periods >= 0 (or None), got {self.delay!r}"
                )
            if self.delay > MAX_DELAY:
                raise ValueError(
                    f"{where}: delay = {self.delay} control periods ({self.delay * self.control_dt:g} s) is longer than "
                    f"the {MAX_DELAY} periods supported; use a delay of 0 to {MAX_DELAY}"
                )
            # 0 is no delay: stored as None, so its record equals a setting without the field.
            object.__setattr__(self, "delay", int(self.delay) if self.delay > 0 else None)
        if self.rotor is not None:
            if not isinstance(self.rotor, RotorDynamics):
                raise TypeError(f"{where}: rotor must be a RotorDynamics or None, got {self.rotor!r}")
            if self.rotor.tau < self.physics_dt:
                raise ValueError(
                    f"{where}: the rotor time constant tau = {self.rotor.tau} s is shorter than the physics step "
                    f"{self.physics_dt} s, which RK4 does not resolve; raise n_substeps to at least "
                    f"{self._substeps_for(self.rotor.tau)} or use rotor=None (no rotor dynamics)"
                )
        if self.sensor is not None and not isinstance(self.sensor, SensorModel):
            raise TypeError(f"{where}: sensor must be a SensorModel or None, got {self.sensor!r}")

    @property
    def physics_dt(self) -> float:
        return self.control_dt / self.n_substeps

    def _substeps_for(self, tau: float) -> int:
        """The fewest substeps whose physics step is at most ``tau`` (as the check computes it)."""
        n = max(1, math.floor(self.control_dt / tau))
        while self.control_dt / n > tau:
            n += 1
        return n

    def replace(self, **changes: Any) -> Setting:
        return dataclasses.replace(self, **changes)

    def record(self) -> dict[str, Any]:
        """What an agent trained in this setting depends on, as JSON-able data: the name and every
        field marked ``record`` that is not ``None``. ``agents.residual`` refuses a checkpoint
        whose record differs from the scenario's."""
        out: dict[str, Any] = {"setting": self.name}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.metadata.get("record") and value is not None:
                out[f.name] = value.to_dict() if hasattr(value, "to_dict") else value
        return out

    def to_dict(self) -> dict[str, Any]:
        """Every field, JSON-able (``describe``, result files); :meth:`from_dict` reads it back."""
        return {
            f.name: (v.to_dict() if hasattr(v, "to_dict") else v)
            for f in dataclasses.fields(self)
            if (v := getattr(self, f.name)) is not None
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Setting:
        """The setting :meth:`to_dict` wrote (after a JSON round trip); validated like any other."""
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(
                f"unknown setting field(s) {sorted(unknown)}; fields: {[f.name for f in dataclasses.fields(cls)]}"
            )
        kw = dict(d)
        if "actuator" in kw:
            kw["actuator"] = ActuatorModel(**kw["actuator"])
        if "rotor" in kw:
            kw["rotor"] = RotorDynamics.from_dict(kw["rotor"])
        if "sensor" in kw:
            kw["sensor"] = SensorModel.from_dict(kw["sensor"])
        return cls(**kw)


_SETTINGS: dict[str, Setting] = {}


def register_setting(setting: Setting) -> Setting:
    """Add a setting under ``setting.name``; the CLIs, tables and figures pick it up."""
    if not isinstance(setting, Setting):
        raise TypeError(f"register_setting takes a Setting, got {setting!r}")
    if setting.name in _SETTINGS:
        raise ValueError(f"setting {setting.name!r} is already registered")
    _SETTINGS[setting.name] = setting
    return setting


def setting_names() -> list[str]:
    """Registered settings in registration order: the order of every table and CLI choice."""
    return list(_SETTINGS)


def main_evaluation_settings() -> list[str]:
    """The settings ``python -m eval`` runs by default, in registration order."""
    return [name for name, s in _SETTINGS.items() if s.in_main_evaluation]


def make_setting(spec: str | Setting) -> Setting:
    """A registered setting by name (a :class:`Setting` is returned as is)."""
    if isinstance(spec, Setting):
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"setting must be a name or a Setting, got {spec!r}")
    if spec not in _SETTINGS:
        raise ValueError(f"unknown setting {spec!r}; valid settings: {setting_names()}")
    return _SETTINGS[spec]


IDEAL = register_setting(
    Setting(
        "ideal",
        actuator=ActuatorModel.ideal(),
        control_dt=IDEAL_DT,
        n_substeps=1,
        rate_limit=IDEAL_RATE_LIMIT,
        continuous_time=True,
        description="the paper's continuous-time claims: no actuator limits, 10 us control and physics",
    )
)
DIGITAL = register_setting(
    Setting(
        "digital",
        description="1 kHz control, 10 RK4 substeps, reversible rotors limited to 1400 rad/s",
    )
)
REALISTIC = register_setting(
    Setting(
        "realistic",
        rotor=RotorDynamics(),
        sensor=SensorModel(),
        delay=1,
        description="digital plus rotors that lag (50 ms), noisy and biased sensors, the command one period late",
        in_main_evaluation=False,  # on request: python -m eval --settings realistic
    )
)
