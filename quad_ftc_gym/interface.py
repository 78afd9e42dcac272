"""The learning interface: what an agent trained from scratch commands, sees and is paid.

The fixed controllers and the residual agents act on ``QuadAttitudeFault-v0``'s action box, the
whole rotor range, and are scored on the benchmark's metrics. A learner needs a task built for
learning (docs/from-scratch.md has the why and the measurements). An :class:`Interface` is that
task's definition, independent of the episodes it is trained on (:class:`Episodes`):

Action modes (the agent's action ``a`` is Box(-1, 1, (4,)) in every mode; ``a = 0`` is hover)
=========  ==================================================================================
mode       the env's normalised action ``a_env`` (``dynamics``' action map: thrust, torques)
=========  ==================================================================================
raw        ``a_env = a``: ``QuadAttitudeFault-v0``'s box (thrust 19.6 +- 137.2 N, roll and
           pitch torque +- 15.7 N m, yaw torque +- 156.8 N m on the default airframe)
hover      ``a_env = scale * a``: hover-centred thrust and torques at the authority the task
           needs (default ``scale`` (0.25, 0.3, 0.3, 0.1): thrust -0.75 to 2.75 m g (the rotors
           reverse), so that a 50 % loss of thrust still leaves 1.375 m g; roll and pitch
           +- 4.7 N m, yaw +- 15.7 N m,
           twice the paper's disturbance torques, for 50 % losses of effectiveness)
ctbr       collective thrust and body rates: thrust as ``hover``; ``a[1:]`` are body-rate
           setpoints ``rate_max * a[1:]`` [rad/s] tracked by an onboard rate loop at the control
           rate (PX4's and Betaflight's interface; Kaufmann et al. 2022). The loop inverts the
           nominal rate dynamics (eq. (1) with the nominal inertia, damping and rotor inertia) and
           closes a first-order loop of bandwidth ``rate_bandwidth`` [rad/s] on the measured
           rates, so ``omega' = K (omega_set - omega)`` on the nominal plant until the torques
           saturate; the rates are the Euler-angle rates of the paper's model
=========  ==================================================================================

The observation (float32, no raw time; the layout is :meth:`Interface.obs_layout`):

- ``e_z``, ``edot_z``: altitude error [m] and its rate [m/s], saturated at +-2 m and +-4 m/s;
- attitude errors: ``sincos`` (default) sin and cos of the roll, pitch and yaw errors (a wrapped
  yaw error has no jump), or ``euler``: the errors wrapped to [-pi, pi) [rad];
- the attitude (gravity's direction): sin and cos of roll and pitch (``sincos``), or roll and
  pitch [rad] (``euler``);
- the roll, pitch and yaw rate errors [rad/s], the reference's rates and accelerations (4 + 4:
  feedforward), and Omega_t / 1000 [krad/s] (the gyroscopic term);
- with ``fine`` (``fine_rate``): ``tanh`` of the altitude and attitude errors (their rates) at
  small scales: precision near the reference (with ``altitude_filter`` a time constant tau [s],
  the altitude entry reads a filtered error, ``e_f' = edot + (e - e_f) / tau`` on the measured
  error and its rate, every control step from the first measurement: a complementary filter
  that keeps the climb rate's bandwidth and averages a barometer's noise over tau);
- the integrals of the measured errors, saturated and scaled to [-1, 1] (``integral``);
- the agent's last ``history`` actions, newest first (a hold of 0: hover at the start);
- with ``privileged``: the fault state (sigma and xi per virtual channel), the disturbance and the
  rotor speeds / 1000 [krad/s], for an asymmetric critic: what a policy on a vehicle cannot see.

The reward, per control step of length ``dt`` (so a second of flight is worth the same at any
control rate), with ``rho(x) = x / (1 + x)``, which rises like ``x`` and is bounded by 1::

    r = dt * (1 - sum_k w_k (rho(|e_k| / s_k) + rho(|e_k| / (10 s_k))) / 2 - w_rate rho(|edot| / s_rate)
             - w_effort |a|^2 / 4 - w_smooth |a - a_prev|^2 / 16)  -  failure  (once, if it fails)

(with ``pull``, ``min(1, |e_k| / pull_k)`` in place of the second ``rho``; ``|edot|`` weighs each
channel's error rate by ``rate_channels``)

with the roll, pitch and yaw errors wrapped: half of a channel's weight asks for precision near
``s_k``, half pulls back from errors ten times larger, where the first term is flat. The weights sum to at most 1, so every step flown
earns at least 0 and a crash forfeits the rest: crashing never pays. ``failure`` [s of perfect
flight] is a bounded price for the crash itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._cache import kernel
from quad_ftc_gym.actuators import ActionMap
from quad_ftc_gym.params import QuadParams

__all__ = [
    "ACTION_MODES",
    "ATTITUDE_ENCODINGS",
    "EPISODES",
    "Episodes",
    "INTERFACES",
    "Interface",
    "LearnedPolicy",
    "env_actions",
    "features",
    "integrate",
    "make_episodes",
    "make_interface",
]

ACTION_MODES = ("raw", "hover", "ctbr")
ATTITUDE_ENCODINGS = ("sincos", "euler")
MODE_RAW, MODE_HOVER, MODE_CTBR = range(3)


def _slots(*sizes: tuple[str, int]) -> tuple[dict[str, int], int]:
    """Start index of each named slot of a packed row, and the row's length."""
    out, start = {}, 0
    for name, size in sizes:
        out[name] = start
        start += size
    return out, start


#: The length of packed nominal parameters (``QuadParams.pack``), which the CTBR rate loop reads.
N_PARAMS = D.P_IR + 1
# The packed interface row the kernels read (``Interface.pack``); built here, not numbered by hand.
_L, L_DIM = _slots(
    ("mode", 1), ("scale", 4), ("rate_max", 3), ("rate_k", 3), ("params", N_PARAMS),
    ("half", 4), ("w_track", 4), ("s_track", 4), ("w_rate", 1), ("s_rate", 1), ("w_effort", 1),
    ("w_smooth", 1), ("failure", 1), ("history", 1), ("attitude", 1), ("privileged", 1), ("dt", 1),
    ("integral", 4), ("integral_clip", 4), ("pull", 4), ("rate_channels", 4), ("fine", 4),
    ("fine_rate", 4), ("altitude_filter", 1),
)  # fmt: skip
L_MODE, L_SCALE, L_RATE_MAX, L_RATE_K, L_PARAMS = (_L[k] for k in ("mode", "scale", "rate_max", "rate_k", "params"))
L_HALF, L_W_TRACK, L_S_TRACK, L_W_RATE, L_S_RATE, L_W_EFFORT, L_W_SMOOTH, L_FAILURE = (
    _L[k] for k in ("half", "w_track", "s_track", "w_rate", "s_rate", "w_effort", "w_smooth", "failure")
)
L_HISTORY, L_ATTITUDE, L_PRIVILEGED, L_DT, L_INTEGRAL, L_ICLIP, L_PULL, L_RATE_MASK = (
    _L[k] for k in ("history", "attitude", "privileged", "dt", "integral", "integral_clip", "pull", "rate_channels")
)
L_FINE, L_FINE_RATE, L_ZFILTER = _L["fine"], _L["fine_rate"], _L["altitude_filter"]
#: The interface's state per env (``integ``): the 4 error integrals, the filtered altitude error
#: [m] and whether that filter has started (``Interface.altitude_filter``).
_S, STATE_DIM = _slots(("integral", 4), ("zfilter", 1), ("zfilter_on", 1))
S_INTEGRAL, S_ZFILTER, S_ZFILTER_ON = _S["integral"], _S["zfilter"], _S["zfilter_on"]
#: The tracking cost's second scale, in units of the first: half of each channel's weight is on
#: errors near ``track_scale`` (precision), half on errors ten times larger (a pull back from afar).
TAIL = 10.0
#: Where the observation's altitude error [m] and climb-rate error [m/s] saturate: beyond what
#: training episodes visit, a policy sees the edge of what it learned on, not an unseen value.
E_Z_MAX, EDOT_Z_MAX = 2.0, 4.0
#: Privileged entries (critic only): fault sigma (4), fault xi (4), disturbance (4), rotor speeds (4).
PRIVILEGED_DIM = 16


def _positive(name: str, values: tuple[float, ...], size: int) -> tuple[float, ...]:
    v = tuple(float(x) for x in values)
    if len(v) != size or not all(math.isfinite(x) and x > 0 for x in v):
        raise ValueError(f"Interface.{name} must be {size} finite numbers > 0, got {values!r}")
    return v


@dataclass(frozen=True)
class Interface:
    """A learning task's action mode, observation and reward (see the module docstring).

    Attributes
    ----------
    action_mode : str
        ``"raw"``, ``"hover"`` or ``"ctbr"``.
    scale : 4 floats
        ``hover`` and ``ctbr``: the env action per unit of agent action, per channel (z, phi,
        theta, psi) in normalised units (``ctbr`` uses only the thrust's).
    rate_max : 3 floats
        ``ctbr``: the roll, pitch and yaw rate setpoints at ``a = +-1`` [rad/s].
    rate_bandwidth : 3 floats
        ``ctbr``: the rate loop's bandwidth per axis [rad/s]: a first-order response on the
        nominal plant (20 rad/s: a 50 ms time constant, 5 agent periods at the default 10 control
        steps of 1 ms per decision; a 1 rad/s step then asks for 25 N m of roll torque at
        first, so larger steps saturate and respond slower).
    attitude : str
        ``"sincos"`` or ``"euler"`` (see the module docstring).
    history : int
        How many of the agent's last actions it sees (0 to 32).
    integral : 4 floats or None
        The integrals of the measured tracking errors, each saturated at these [m s, rad s] and
        seen divided by them (in [-1, 1]), or None: none. A static policy has no integral action
        of its own; with these it can learn one, and hold a biased fault or a constant
        disturbance with no error left.
    integral_clip : 4 floats or None
        Integrate each error clipped at +- these [m, rad] (None: unclipped). A start 1 m off, or a
        tilt recovery, winds an unclipped integral to its limit within a second, and what it then
        holds is the transient, not the fault; clipped, it takes a steady offset to fill it.
    fine : 4 floats or None
        Append ``tanh(e_k / fine_k)`` of the altitude, roll, pitch and yaw errors (wrapped) at these
        scales [m, rad], or None: none. Exploring starts spread the raw errors over metres and
        tens of degrees, so once the observation is normalised by its spread (VecNormalize) an
        error of a centimetre is a few hundredths of it; these entries resolve the errors the
        benchmark's ITAE is made of, late in an episode near the reference. A network's gain on
        an input grows by about one learning rate per gradient step, so a gain the raw entries
        would need tens of times over is one these give from the start.
    fine_rate : 4 floats or None
        The same for the climb-rate and attitude-rate errors [m/s, rad/s]: ``tanh(edot_k /
        fine_rate_k)``.
    altitude_filter : float or None
        Time constant [s] of a complementary filter of the measured altitude error and climb
        rate whose output the fine altitude entry reads, or None: the measured error. A 0.1 m
        barometer held at 50 Hz swamps a 2 cm fine entry (its tanh then mostly reads noise); the
        filter averages it over tau while following the climb rate's changes at once, as a
        flight computer's altitude estimate does. Without noise it is the error itself (to
        ``dt`` times the climb rate).
    privileged : bool
        Append the privileged entries (faults, disturbance, rotor speeds) for a critic.
    track, track_scale : 4 floats each
        Tracking weights and error scales [m, rad] per channel.
    pull : 4 floats or None
        The second half of each channel's tracking cost: None, ``rho`` at ten times
        ``track_scale``; or linear in the error, reaching the channel's weight at these [m, rad]
        (``Episodes.error_limit``'s box). ``rho`` is flat far out (at 1 m of altitude error it
        falls by 0.03 per second and metre), so closing a large error pays little; linear, the
        pull is the same everywhere in the box, as it is in the benchmark's ITAE.
    rate, rate_scale : float
        Weight of the rate-error term and its scale [rad/s, m/s].
    rate_channels : 4 floats
        Each error rate's factor in the rate term's norm (z, phi, theta, psi): 0 leaves a
        channel's rate unpaid (on z, climbing back to the reference then costs nothing).
    effort, smooth : float
        Weights of the action's size and of its change between decisions (agent units).
    failure : float
        What a failure costs once [s of perfect flight].
    """

    action_mode: str = "ctbr"
    scale: tuple[float, float, float, float] = (0.25, 0.3, 0.3, 0.1)
    rate_max: tuple[float, float, float] = (2.0, 2.0, 1.0)
    rate_bandwidth: tuple[float, float, float] = (20.0, 20.0, 10.0)
    attitude: str = "sincos"
    history: int = 2
    integral: tuple[float, float, float, float] | None = (0.5, 0.2, 0.2, 0.5)
    integral_clip: tuple[float, float, float, float] | None = None
    privileged: bool = False
    fine: tuple[float, float, float, float] | None = None
    fine_rate: tuple[float, float, float, float] | None = None
    altitude_filter: float | None = None
    track: tuple[float, float, float, float] = (0.2, 0.15, 0.15, 0.1)
    track_scale: tuple[float, float, float, float] = (0.05, 0.02, 0.02, 0.05)
    pull: tuple[float, float, float, float] | None = None
    rate: float = 0.1
    rate_channels: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    rate_scale: float = 1.0
    effort: float = 0.05
    smooth: float = 0.05
    failure: float = 1.0

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {self.action_mode!r}; valid: {ACTION_MODES}")
        if self.attitude not in ATTITUDE_ENCODINGS:
            raise ValueError(f"unknown attitude encoding {self.attitude!r}; valid: {ATTITUDE_ENCODINGS}")
        if (
            isinstance(self.history, bool)
            or not isinstance(self.history, (int, np.integer))
            or not 0 <= self.history <= 32
        ):
            raise ValueError(f"Interface.history must be a whole number in [0, 32], got {self.history!r}")
        if not isinstance(self.privileged, (bool, np.bool_)):
            raise ValueError(f"Interface.privileged must be True or False, got {self.privileged!r}")
        object.__setattr__(self, "history", int(self.history))
        object.__setattr__(self, "privileged", bool(self.privileged))
        names = [("scale", 4), ("rate_max", 3), ("rate_bandwidth", 3), ("track_scale", 4)]
        optional = [
            (n, 4) for n in ("integral", "integral_clip", "pull", "fine", "fine_rate") if getattr(self, n) is not None
        ]
        for name, size in names + optional:
            object.__setattr__(self, name, _positive(name, getattr(self, name), size))
        if any(s > 2 for s in self.scale):
            raise ValueError(f"Interface.scale must be in (0, 2] per channel (normalised units), got {self.scale}")
        track = tuple(float(w) for w in self.track)
        weights = (*track, self.rate, self.effort, self.smooth)
        if len(track) != 4 or not all(math.isfinite(w) and w >= 0 for w in weights):
            raise ValueError(f"Interface reward weights must be finite and >= 0 (track has 4), got {weights}")
        if sum(weights) > 1.0 + 1e-12:
            raise ValueError(
                f"Interface reward weights sum to {sum(weights):.3g} > 1: a step flown could earn less than 0, and "
                "then crashing would pay; scale them down"
            )
        object.__setattr__(self, "track", track)
        mask = tuple(float(w) for w in self.rate_channels)
        if len(mask) != 4 or not all(math.isfinite(w) and w >= 0 for w in mask):
            raise ValueError(f"Interface.rate_channels must be 4 finite numbers >= 0, got {self.rate_channels!r}")
        object.__setattr__(self, "rate_channels", mask)
        if self.altitude_filter is not None:
            tau = self.altitude_filter
            if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (math.isfinite(tau) and tau > 0):
                raise ValueError(f"Interface.altitude_filter must be a time constant > 0 [s] or None, got {tau!r}")
            object.__setattr__(self, "altitude_filter", float(tau))
        for name in ("rate", "rate_scale", "effort", "smooth", "failure"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if not (self.rate_scale > 0 and math.isfinite(self.failure) and self.failure >= 0):
            raise ValueError(f"Interface.rate_scale must be > 0 and failure finite and >= 0, got {self}")

    # -- observation layout --------------------------------------------------------------------
    def obs_layout(self) -> tuple[tuple[str, int], ...]:
        """(name, size) of each field of the agent's observation, in order."""
        att = (("sin_cos_error", 6), ("sin_cos_tilt", 4)) if self.attitude == "sincos" else (("error", 3), ("tilt", 2))
        out = (
            ("e_z", 1), ("edot_z", 1), *att, ("rate_error", 3), ("ref_rate", 4), ("ref_accel", 4),
            ("omega_t", 1), ("fine_error", 0 if self.fine is None else 4),
            ("fine_rate_error", 0 if self.fine_rate is None else 4),
            ("error_integral", 0 if self.integral is None else 4), ("last_actions", 4 * self.history),
        )  # fmt: skip
        return (*out, ("privileged", PRIVILEGED_DIM)) if self.privileged else out

    @property
    def obs_dim(self) -> int:
        return sum(size for _, size in self.obs_layout())

    @property
    def actor_dim(self) -> int:
        """The observation entries a policy on a vehicle may use (all but the privileged ones)."""
        return self.obs_dim - (PRIVILEGED_DIM if self.privileged else 0)

    def pack(self, nominal: QuadParams, control_dt: float) -> np.ndarray:
        """The row the kernels read, for an airframe's nominal model and control period."""
        amap = ActionMap.for_airframe(nominal)
        row = np.zeros(L_DIM)
        row[L_MODE] = ACTION_MODES.index(self.action_mode)
        row[L_SCALE : L_SCALE + 4] = self.scale
        row[L_RATE_MAX : L_RATE_MAX + 3] = self.rate_max
        row[L_RATE_K : L_RATE_K + 3] = self.rate_bandwidth
        row[L_PARAMS : L_PARAMS + N_PARAMS] = nominal.pack()
        row[L_HALF : L_HALF + 4] = amap.half
        row[L_W_TRACK : L_W_TRACK + 4] = self.track
        row[L_S_TRACK : L_S_TRACK + 4] = self.track_scale
        row[L_W_RATE] = self.rate
        row[L_S_RATE] = self.rate_scale
        row[L_W_EFFORT] = self.effort
        row[L_W_SMOOTH] = self.smooth
        row[L_FAILURE] = self.failure
        row[L_HISTORY] = self.history
        row[L_ATTITUDE] = ATTITUDE_ENCODINGS.index(self.attitude)
        row[L_PRIVILEGED] = 1.0 if self.privileged else 0.0
        row[L_DT] = control_dt
        row[L_INTEGRAL : L_INTEGRAL + 4] = 0.0 if self.integral is None else self.integral
        row[L_ICLIP : L_ICLIP + 4] = math.inf if self.integral_clip is None else self.integral_clip
        row[L_PULL : L_PULL + 4] = 0.0 if self.pull is None else self.pull
        row[L_RATE_MASK : L_RATE_MASK + 4] = self.rate_channels
        row[L_FINE : L_FINE + 4] = 0.0 if self.fine is None else self.fine
        row[L_FINE_RATE : L_FINE_RATE + 4] = 0.0 if self.fine_rate is None else self.fine_rate
        row[L_ZFILTER] = 0.0 if self.altitude_filter is None else self.altitude_filter
        return row

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Interface:
        return make_interface(dict(d))


#: ``ctbr-fine2``'s fine entries, and the realistic recipes' altitude weight and linear pull.
_FINE2: dict[str, Any] = {"fine": (0.02, 0.01, 0.01, 0.01), "fine_rate": (0.1, 0.1, 0.1, 0.1)}
_PULL_Z: dict[str, Any] = {"track": (0.35, 0.15, 0.15, 0.1), "pull": (1.0, 0.4, 0.4, 1.0)}
#: Named interfaces (``python -m train --interface NAME``).
INTERFACES: dict[str, Interface] = {
    "ctbr": Interface(),
    "hover": Interface(action_mode="hover"),
    "raw": Interface(action_mode="raw"),
    "ctbr-privileged": Interface(privileged=True),  # for agents.policies.AsymmetricActorCriticPolicy
    # ablations of the default's observation (docs/from-scratch.md, the pilots table)
    "ctbr-no-history": Interface(history=0),
    "ctbr-no-integral": Interface(integral=None),
    # options tried on the default (the same table): the fine error entries, errors alone and
    # errors and their rates (ctbr-fine2: the recipe of docs/from-scratch.md's results) ...
    "ctbr-fine": Interface(fine=(0.01, 0.01, 0.01, 0.01)),
    "ctbr-fine2": Interface(**_FINE2),
    # for the realistic setting (a 0.1 m barometer): the fine altitude entries at 0.2 m, or at
    # 2 cm on a filtered altitude error, and an altitude weight and a linear pull that pay for
    # closing a large altitude error; the same reward on ctbr-fine2's observation
    # (docs/from-scratch.md, the pilots table)
    "ctbr-real": Interface(fine=(0.2, 0.01, 0.01, 0.01), fine_rate=(0.2, 0.1, 0.1, 0.1), **_PULL_Z),
    "ctbr-real-filter": Interface(fine=_FINE2["fine"], fine_rate=(0.2, 0.1, 0.1, 0.1), altitude_filter=0.5, **_PULL_Z),
    "ctbr-fine2-pull": Interface(**_FINE2, **_PULL_Z),
    # ... and a clipped integral, with a linear pull
    "ctbr-iclip": Interface(integral_clip=(0.1, 0.05, 0.05, 0.05)),
    "ctbr-iclip-pull": Interface(
        integral_clip=(0.1, 0.05, 0.05, 0.05), pull=(2.0, 1.0, 1.0, 1.5), rate_channels=(0.0, 1.0, 1.0, 1.0)
    ),
}


def _named(spec: Any, cls: Any, table: Mapping[str, Any], what: str) -> Any:
    """``spec`` as a ``cls``: itself, the entry of that name in ``table``, or built from its dict."""
    if isinstance(spec, cls):
        return spec
    if isinstance(spec, str):
        if spec not in table:
            raise ValueError(f"unknown {what} {spec!r}; valid: {sorted(table)} (or a {cls.__name__})")
        return table[spec]
    if isinstance(spec, Mapping):
        known = {f.name for f in fields(cls)}
        unknown = set(spec) - known
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()})
    raise TypeError(f"{what} is a name, a {cls.__name__} or its dict, got {spec!r}")


def make_interface(spec: str | Interface | Mapping[str, Any]) -> Interface:
    """An :class:`Interface`: itself, one of ``INTERFACES`` by name, or from its dict."""
    out: Interface = _named(spec, Interface, INTERFACES, "interface")
    return out


@dataclass(frozen=True)
class Episodes:
    """How training episodes start and end (evaluation's stay the benchmark's: :meth:`benchmark`).

    Attributes
    ----------
    window : float or None
        Training episodes last at most this long [s] (None: the scenario's horizon).
    random_start : bool
        Start at a uniformly drawn time of the scenario's horizon (the reference, faults and
        disturbance are those of that time), at least ``window`` before its end.
    tilt, rate, dz, dvz, yaw : float
        Exploring starts: offsets from the reference at the start drawn uniformly within
        +- these: roll and pitch [rad], body rates [rad/s], altitude [m], climb rate [m/s],
        yaw [rad]; all 0: the scenario's own initial state. The defaults cover the benchmark's
        starts (1 m below the reference, 0.16 rad of roll and pitch) with room to spare: a
        policy never met a start it is tested on only at test time.
    fault_ramp : int
        Curriculum: the share of episodes with the scenario's faults and disturbance rises
        linearly from ``fault_start`` to 1 over this many agent steps of the env (0: always 1).
    fault_start : float
        That share at the start.
    error_limit : 4 floats
        Training only: a true tracking error beyond these (z [m], roll, pitch, yaw [rad]; inf:
        none) ends the episode as a failure, ``"error_limit"``: drifting away from the reference
        costs what a crash costs (with a bounded reward, a large error alone is cheaper than the
        risk of a crash, and a policy learns to climb away from the ground).
    floor_margin : float
        Exploring starts begin at least this far above the ground (the scenario's ``z_floor``) [m].
    """

    window: float | None = 5.0
    random_start: bool = True
    tilt: float = math.radians(30.0)
    rate: float = 1.0
    dz: float = 1.5
    dvz: float = 1.0
    yaw: float = math.radians(30.0)
    fault_ramp: int = 0
    fault_start: float = 1.0
    error_limit: tuple[float, float, float, float] = (2.0, 1.0, 1.0, 1.5)
    floor_margin: float = 0.5

    def __post_init__(self) -> None:
        limit = tuple(float(v) for v in self.error_limit)
        if len(limit) != 4 or not all(v > 0 for v in limit):  # inf: no limit
            raise ValueError(f"Episodes.error_limit must be 4 numbers > 0 (inf: none), got {self.error_limit!r}")
        object.__setattr__(self, "error_limit", limit)
        for name, k in (("dz", 0), ("tilt", 1), ("yaw", 3)):
            if getattr(self, name) >= limit[k]:
                raise ValueError(
                    f"Episodes.{name} = {getattr(self, name)!r} reaches error_limit[{k}] = {limit[k]!r}: episodes would "
                    "start outside the box that ends them"
                )
        if not (math.isfinite(self.floor_margin) and self.floor_margin >= 0):
            raise ValueError(f"Episodes.floor_margin must be finite and >= 0 m, got {self.floor_margin!r}")
        if self.window is not None and (
            isinstance(self.window, bool) or not isinstance(self.window, (int, float)) or not 0 < self.window < math.inf
        ):
            raise ValueError(f"Episodes.window must be > 0 seconds or None, got {self.window!r}")
        if not isinstance(self.random_start, (bool, np.bool_)):
            raise ValueError(f"Episodes.random_start must be True or False, got {self.random_start!r}")
        if isinstance(self.fault_ramp, np.integer):
            object.__setattr__(self, "fault_ramp", int(self.fault_ramp))
        for name in ("tilt", "rate", "dz", "dvz", "yaw", "fault_start"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Episodes.{name} must be finite and >= 0, got {value!r}")
        if self.tilt >= math.radians(80.0):
            raise ValueError(f"Episodes.tilt must be below the attitude limit (80 degrees), got {self.tilt!r} rad")
        if (
            not (0 <= self.fault_start <= 1)
            or isinstance(self.fault_ramp, bool)
            or not isinstance(self.fault_ramp, int)
        ):
            raise ValueError(f"Episodes.fault_start must be in [0, 1] and fault_ramp a whole number, got {self}")
        if self.fault_ramp < 0:
            raise ValueError(f"Episodes.fault_ramp must be >= 0 agent steps, got {self.fault_ramp}")

    @classmethod
    def benchmark(cls) -> Episodes:
        """The scenario's own episodes: whole horizon, its initial state, always its faults, no
        error limit."""
        inf = math.inf
        return cls(window=None, random_start=False, tilt=0.0, rate=0.0, dz=0.0, dvz=0.0, yaw=0.0,
                   error_limit=(inf, inf, inf, inf))  # fmt: skip

    @property
    def explores(self) -> bool:
        return any(getattr(self, k) > 0 for k in ("tilt", "rate", "dz", "dvz", "yaw"))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Episodes:
        return make_episodes(dict(d))

    def replace(self, **changes: Any) -> Episodes:
        return replace(self, **changes)


#: Named training episodes (``python -m train --episodes NAME``).
EPISODES: dict[str, Episodes] = {
    "explore": Episodes(),
    "explore-curriculum": Episodes(fault_ramp=2_000_000, fault_start=0.2),
    "benchmark": Episodes.benchmark(),
}


def make_episodes(spec: str | Episodes | Mapping[str, Any]) -> Episodes:
    """:class:`Episodes`: itself, one of ``EPISODES`` by name, or from its dict."""
    out: Episodes = _named(spec, Episodes, EPISODES, "training episodes")
    return out


# ---------------------------------------------------------------------------------------------
# Kernels: one copy of each map, used by the training env's agent step and by LearnedPolicy.
# ---------------------------------------------------------------------------------------------
@kernel(inline="always")
def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@kernel(inline="always")
def _error(obs, i, c):
    """Env ``i``'s measured tracking error on channel ``c`` (z [m]; roll, pitch, yaw wrapped [rad])."""
    e = float(obs[i, D.O_E + c])
    return e if c == 0 else _wrap(e)


@kernel(inline="always")
def _env_action(lp, a0, a1, a2, a3, obs, i):
    """The env's normalised action for agent action ``a`` and env ``i``'s observation ``obs[i]``."""
    mode = int(lp[L_MODE])
    if mode == MODE_RAW:
        return a0, a1, a2, a3
    z = lp[L_SCALE] * a0
    if mode == MODE_HOVER:
        return z, lp[L_SCALE + 1] * a1, lp[L_SCALE + 2] * a2, lp[L_SCALE + 3] * a3
    # CTBR: the torques that give each rate the first-order response of bandwidth K toward its
    # setpoint under the nominal model of eq. (3), qddot = f + b u (the controllers' _affine_obs)
    f, b = D._affine_obs(obs, i, lp[L_PARAMS : L_PARAMS + N_PARAMS])
    k, rmax, o = L_RATE_K, L_RATE_MAX, D.O_QD + 1
    u2 = (lp[k] * (lp[rmax] * a1 - float(obs[i, o])) - f[1]) / b[1]
    u3 = (lp[k + 1] * (lp[rmax + 1] * a2 - float(obs[i, o + 1])) - f[2]) / b[2]
    u4 = (lp[k + 2] * (lp[rmax + 2] * a3 - float(obs[i, o + 2])) - f[3]) / b[3]
    return z, u2 / lp[L_HALF + 1], u3 / lp[L_HALF + 2], u4 / lp[L_HALF + 3]


@kernel(inline="always")
def _integrate(obs, i, integ, lp):
    """Env ``i``'s error integrals after its observation ``obs[i]`` (saturated; angles wrapped),
    and its filtered altitude error (started at the first measurement)."""
    tau = lp[L_ZFILTER]
    if tau > 0.0:
        e = float(obs[i, D.O_E])
        if integ[i, S_ZFILTER_ON] == 0.0:
            integ[i, S_ZFILTER] = e
            integ[i, S_ZFILTER_ON] = 1.0
        else:
            integ[i, S_ZFILTER] += lp[L_DT] * (float(obs[i, D.O_ED]) + (e - integ[i, S_ZFILTER]) / tau)
    if lp[L_INTEGRAL] > 0.0:
        dt = lp[L_DT]
        for c in range(4):
            e = _error(obs, i, c)
            clip = lp[L_ICLIP + c]
            lim = lp[L_INTEGRAL + c]
            k = S_INTEGRAL + c
            integ[i, k] = min(lim, max(-lim, integ[i, k] + dt * min(clip, max(-clip, e))))


@kernel(inline="always")
def _features(obs, i, hist, integ, lp, info, out):
    """Env ``i``'s agent observation into ``out[i]`` (``Interface.obs_layout``)."""
    o = D.O_E
    k = 0
    out[i, 0] = min(E_Z_MAX, max(-E_Z_MAX, float(obs[i, o])))
    out[i, 1] = min(EDOT_Z_MAX, max(-EDOT_Z_MAX, float(obs[i, D.O_ED])))
    k = 2
    if lp[L_ATTITUDE] == 0.0:
        for c in range(1, 4):
            e = float(obs[i, o + c])
            out[i, k] = math.sin(e)
            out[i, k + 1] = math.cos(e)
            k += 2
        for c in range(1, 3):
            a = float(obs[i, D.O_Q + c])
            out[i, k] = math.sin(a)
            out[i, k + 1] = math.cos(a)
            k += 2
    else:
        for c in range(1, 4):
            out[i, k] = _error(obs, i, c)
            k += 1
        for c in range(1, 3):
            out[i, k] = obs[i, D.O_Q + c]
            k += 1
    for c in range(1, 4):
        out[i, k] = obs[i, D.O_ED + c]
        k += 1
    for c in range(4):
        out[i, k] = obs[i, D.O_RD + c]
        out[i, k + 4] = obs[i, D.O_RDD + c]
        k += 1
    k += 4
    out[i, k] = float(obs[i, D.O_OMEGA_T]) / 1000.0
    k += 1
    if lp[L_FINE] > 0.0:
        for c in range(4):
            e = integ[i, S_ZFILTER] if c == 0 and lp[L_ZFILTER] > 0.0 else _error(obs, i, c)
            out[i, k] = math.tanh(e / lp[L_FINE + c])
            k += 1
    if lp[L_FINE_RATE] > 0.0:
        for c in range(4):
            out[i, k] = math.tanh(float(obs[i, D.O_ED + c]) / lp[L_FINE_RATE + c])
            k += 1
    if lp[L_INTEGRAL] > 0.0:
        for c in range(4):
            out[i, k] = integ[i, S_INTEGRAL + c] / lp[L_INTEGRAL + c]
            k += 1
    for h in range(int(lp[L_HISTORY])):
        for c in range(4):
            out[i, k] = hist[i, h, c]
            k += 1
    if lp[L_PRIVILEGED] != 0.0:
        for c in range(4):
            out[i, k + c] = info[i, D.I_SIGMA + c]
            out[i, k + 4 + c] = info[i, D.I_XI + c]
            out[i, k + 8 + c] = info[i, D.I_DIST + c]
            out[i, k + 12 + c] = info[i, D.I_ROTOR_SPEED + c] / 1000.0


@kernel(inline="always")
def _push(hist, i, a0, a1, a2, a3):
    """Env ``i``'s action history with ``a`` as its newest entry."""
    for h in range(hist.shape[1] - 1, 0, -1):
        for c in range(4):
            hist[i, h, c] = hist[i, h - 1, c]
    hist[i, 0, 0], hist[i, 0, 1], hist[i, 0, 2], hist[i, 0, 3] = a0, a1, a2, a3


@kernel(inline="always")
def _cost(ebuf, i, lp, effort, smooth):
    """The reward's cost (in [0, 1]) of env ``i``'s true errors after a control step."""
    c = 0.0
    for k in range(4):
        e = ebuf[i, k] if k == 0 else _wrap(ebuf[i, k])
        x = abs(e) / lp[L_S_TRACK + k]
        pull = lp[L_PULL + k]
        far = x / (TAIL + x) if pull == 0.0 else min(1.0, abs(e) / pull)
        c += lp[L_W_TRACK + k] * 0.5 * (x / (1.0 + x) + far)
    v = 0.0
    for k in range(4):
        v += lp[L_RATE_MASK + k] * ebuf[i, 4 + k] * ebuf[i, 4 + k]
    x = math.sqrt(v) / lp[L_S_RATE]
    c += lp[L_W_RATE] * x / (1.0 + x) + lp[L_W_EFFORT] * effort + lp[L_W_SMOOTH] * smooth
    return c


@kernel()
def features(obs, hist, integ, lp, info, out):
    """Agent observations ``out`` (N, obs_dim) of env observations ``obs`` (N, 30) float32."""
    for i in range(obs.shape[0]):
        _features(obs, i, hist, integ, lp, info, out)


@kernel()
def integrate(obs, integ, lp):
    """The interface state ``integ`` (N, ``STATE_DIM``: the error integrals, the altitude filter)
    after observations ``obs`` (N, 30)."""
    for i in range(obs.shape[0]):
        _integrate(obs, i, integ, lp)


@kernel()
def env_actions(lp, a, obs, out):
    """Env actions ``out`` (N, 4) for agent actions ``a`` (N, 4) and observations ``obs`` (N, 30)."""
    for i in range(obs.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _env_action(lp, a[i, 0], a[i, 1], a[i, 2], a[i, 3], obs, i)


@kernel()
def push_history(hist, a):
    for i in range(a.shape[0]):
        _push(hist, i, a[i, 0], a[i, 1], a[i, 2], a[i, 3])


class LearnedPolicy:
    """A from-scratch agent as a batched policy for :func:`~quad_ftc_gym.rollout.simulate`.

    ``agent_fn`` maps agent observations (N, obs_dim) float32 to agent actions (N, 4); it is
    called at an episode's first control step and every ``agent_period`` steps after, exactly
    when the learning envs ask the agent, with the same observation, and its action is mapped
    to the env's by the same compiled code at every control step. ``act(obs)`` returns env
    actions; all episodes of a batch start together (``reset(n)``). An interface with privileged
    entries needs ``actor_masks_privileged``: the agent ignores them (they are 0 here: a policy
    on a vehicle has no fault state to read).
    """

    law = None

    def __init__(
        self,
        agent_fn: Any,
        interface: Interface,
        agent_period: int,
        nominal: QuadParams,
        control_dt: float,
        name: str = "learned",
        actor_masks_privileged: bool = False,
    ) -> None:
        if interface.privileged and not actor_masks_privileged:
            raise ValueError(
                "an interface with privileged observations is for a critic: a policy on a vehicle cannot see them. "
                "Evaluate an actor that ignores them (agents.policies.AsymmetricActorCriticPolicy), or one trained on "
                "Interface(privileged=False)"
            )
        self.agent_fn = agent_fn
        self.interface = interface
        self.agent_period = int(agent_period)
        self.lp = interface.pack(nominal, control_dt)
        self.name = name
        self.action_map = ActionMap.for_airframe(nominal)
        self._k = 0
        self._a = np.zeros((0, 4))
        self._hist = np.zeros((0, max(1, interface.history), 4))
        self._integ = np.zeros((0, STATE_DIM))
        self._info = np.zeros((0, D.INFO_DIM))

    def reset(self, n_envs: int = 1) -> None:
        self._k = 0
        self._a = np.zeros((n_envs, 4))
        self._hist = np.zeros((n_envs, max(1, self.interface.history), 4))
        self._integ = np.zeros((n_envs, STATE_DIM))
        self._info = np.zeros((n_envs, D.INFO_DIM))

    def act(self, obs: np.ndarray) -> np.ndarray:
        o = np.ascontiguousarray(obs, dtype=np.float32)
        if o.ndim != 2 or o.shape[1] != D.OBS_DIM:
            raise ValueError(f"LearnedPolicy.act takes a batch of observations (N, {D.OBS_DIM}), got {o.shape}")
        if self._a.shape[0] != o.shape[0]:
            self.reset(o.shape[0])
        integrate(o, self._integ, self.lp)  # every control step, as the training env's kernel
        if self._k % self.agent_period == 0:
            agent_obs = np.zeros((o.shape[0], self.interface.obs_dim), dtype=np.float32)
            features(o, self._hist, self._integ, self.lp, self._info, agent_obs)
            a = np.asarray(self.agent_fn(agent_obs), dtype=np.float64)
            if a.shape != (o.shape[0], 4):
                raise ValueError(f"the agent returned actions of shape {a.shape}, expected ({o.shape[0]}, 4)")
            self._a = np.clip(a, -1.0, 1.0)  # NaN stays NaN: the episode ends as "non_finite_action"
            push_history(self._hist, self._a)
        self._k += 1
        out = np.empty((o.shape[0], 4))
        env_actions(self.lp, self._a, o, out)
        return out
