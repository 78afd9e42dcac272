"""The engine: N episodes in packed arrays, stepped by one compiled kernel.

:class:`SimBatch` holds the arrays of ``dynamics``' three bundles (:class:`~quad_ftc_gym.dynamics.Episode`,
:class:`~quad_ftc_gym.dynamics.SimState`, :class:`~quad_ftc_gym.dynamics.StepOut`), draws and packs
episodes (``reset_one``) and steps them (``step``). The kernel decides how an episode ends
(``terminated``: a termination reason; ``truncated``: the horizon, ``max_steps``); the single env,
the vector env and ``rollout`` only read it. The single env is a batch of one, the vector env a
batch of N, ``rollout.simulate`` a batch of its episodes, so they cannot disagree
(``tests/test_vector_env.py`` and ``tests/test_rollout.py`` check it anyway).

The envs' spaces are defined here once (:func:`observation_space`, :func:`action_space`); the
batched ones are ``gymnasium.vector.utils.batch_space`` of these.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from quad_ftc_gym import dynamics as D
from quad_ftc_gym._cache import compiled_for
from quad_ftc_gym._checks import is_whole, real_array
from quad_ftc_gym.actuators import ActionMap, RotorDynamics
from quad_ftc_gym.disturbances import Disturbance, make_disturbance
from quad_ftc_gym.faults import FaultSchedule, RandomFaults, make_fault_source
from quad_ftc_gym.scenarios import Scenario, UniformInitialState, _state8, make_scenario
from quad_ftc_gym.sensors import S_DIM, SensorModel, sensor_rows
from quad_ftc_gym.signals import pack_signals

#: The realistic setting's effects (``Setting`` fields) that ``gym.make`` keywords and reset
#: options set: ``delay`` (whole control periods; 0: none), ``rotor`` (a ``RotorDynamics``, its
#: dict, or False: none), ``sensor`` (a ``SensorModel``, its dict, or False: none). ``None`` keeps
#: the scenario's own.
EFFECTS = ("delay", "rotor", "sensor")
_EFFECT_SET = frozenset(EFFECTS)
#: Packed scenarios, schedules, disturbances and references a batch keeps (``SimBatch._cached``).
_PACK_CACHE_SIZE = 256

RESET_OPTIONS = frozenset(
    {"scenario", "fault_schedule", "initial_state", "disturbance", "fault_index", "initial_index", *EFFECTS}
)

#: Batches at least this large use the multi-core kernel.
PARALLEL_THRESHOLD = 64

#: Position of ``active`` among ``step_batch``'s arguments (after SimState's fields and ``actions``).
_ACTIVE_ARG = len(D.SimState._fields) + 1
#: Positions of StepOut's fields among them (after ``active``, Episode's fields, dt and nsub).
_OUT_ARG = {name: _ACTIVE_ARG + 1 + len(D.Episode._fields) + 2 + k for k, name in enumerate(D.StepOut._fields)}
#: The outputs a vector env steps into (``SimBatch.step(outputs=...)``) and returns.
STEP_OUTPUTS = ("obs", "rew", "info", "saturated", "terminated", "truncated")


__all__ = [
    "PARALLEL_THRESHOLD",
    "STEP_OUTPUTS",
    "RESET_OPTIONS",
    "SimBatch",
    "action_space",
    "config_row",
    "with_effects",
    "EFFECTS",
    "hover_rotor_speeds",
    "info_fields",
    "observation_space",
    "validate_options",
]


def observation_space() -> spaces.Box:
    """One env's observation space: ``dynamics.OBS_LAYOUT``, float32, unbounded."""
    return spaces.Box(-np.inf, np.inf, shape=(D.OBS_DIM,), dtype=np.float32)


def action_space() -> spaces.Box:
    """One env's action space: normalised inputs (z, phi, theta, psi) in [-1, 1]."""
    return spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)


def validate_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = set(options) - RESET_OPTIONS
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid options: {sorted(RESET_OPTIONS)}")
    for key in ("fault_index", "initial_index"):
        value = options.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0):
            raise ValueError(f"reset option {key!r} must be a whole number >= 0 (an index), got {value!r}")
    return dict(options)


def _effect(name: str, value: Any) -> Any:
    """An effect's keyword or option value as the ``Setting`` field it sets (validated there)."""
    if name == "delay":
        return 0 if value is False else value
    if value is False:
        return None
    if isinstance(value, Mapping):
        return (RotorDynamics if name == "rotor" else SensorModel).from_dict(dict(value))
    return value


def with_effects(scen: Scenario, **effects: Any) -> Scenario:
    """``scen`` with the effects given (``EFFECTS``: ``delay``, ``rotor``, ``sensor``); an effect
    given as ``None`` keeps the scenario's own."""
    unknown = set(effects) - set(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effect(s) {sorted(unknown)}; valid: {list(EFFECTS)}")
    changes = {k: _effect(k, v) for k, v in effects.items() if v is not None}
    return scen.replace(**changes) if changes else scen


def config_row(scen: Scenario) -> np.ndarray:
    """The per-env config vector (see ``dynamics.C_*``)."""
    amap = ActionMap.for_airframe(scen.nominal)
    wmin, wmax = scen.actuator.w_bounds()
    c = np.zeros(D.CFG_DIM)
    c[D.C_CENTER : D.C_CENTER + 4] = amap.center
    c[D.C_HALF : D.C_HALF + 4] = amap.half
    c[D.C_WMIN] = wmin if np.isfinite(wmin) else -1e300
    c[D.C_WMAX] = wmax if np.isfinite(wmax) else 1e300
    c[D.C_LIMITED] = 1.0 if scen.actuator.limited else 0.0
    c[D.C_ATT_LIMIT] = scen.attitude_limit
    c[D.C_Z_FLOOR] = scen.z_floor
    c[D.C_RATE_LIMIT] = scen.rate_limit
    c[D.C_W_TRACK : D.C_W_TRACK + 4] = scen.reward.track
    c[D.C_W_RATE] = scen.reward.rate
    c[D.C_W_EFFORT] = scen.reward.effort
    c[D.C_W_FAIL] = scen.reward.failure
    c[D.C_DELAY] = scen.setting.delay or 0
    rotor = scen.setting.rotor
    c[D.C_ROTOR_TAU] = 0.0 if rotor is None else rotor.tau
    c[D.C_ROTOR_SLEW] = np.inf if rotor is None or rotor.slew is None else rotor.slew
    sensor = scen.setting.sensor
    if sensor is not None:
        c[D.C_SENSE] = 1.0
        c[D.C_SENSOR : D.C_SENSOR + S_DIM] = sensor_rows(sensor, scen.control_dt)
    return c


def hover_rotor_speeds(scen: Scenario) -> np.ndarray:
    """The rotor speeds (4,) [rad/s] the action 0 (nominal hover) commands on ``scen``'s plant, within
    its limits: where a reset starts rotors that are plant states."""
    amap = ActionMap.for_airframe(scen.nominal)
    w = D.inverse_mixer(np.asarray(amap.center, dtype=float), scen.plant.pack())
    wmin, wmax = scen.actuator.w_bounds()
    return D.rotor_speeds(np.clip(w, wmin, wmax))[0]


# Indices of the ``info`` entries into the info rows' last axis, made once (building them was a
# fifth of a single env's ``info``).
_SIGMA, _XI, _ROTOR_SIGMA, _DIST, _UCMD, _UAPP, _ROTOR_SPEED = (
    (Ellipsis, slice(start, start + 4))
    for start in (D.I_SIGMA, D.I_XI, D.I_ROTOR_SIGMA, D.I_DIST, D.I_UCMD, D.I_UAPP, D.I_ROTOR_SPEED)
)
_STATE, _ERROR = (Ellipsis, slice(D.I_STATE, D.I_STATE + 8)), (Ellipsis, slice(D.I_ERROR, D.I_ERROR + 8))


def info_fields(inf: np.ndarray, rew: np.ndarray, sat: Any, obs: np.ndarray | None = None) -> dict[str, Any]:
    """The numeric ``info`` entries of kernel info rows ``inf`` (..., 31 or 47), reward rows ``rew``
    (..., 5) and the saturation flags ``sat`` (...): one env's rows (1-D and a flag) or a batch's
    (2-D and (N,)). The arrays are views of ``inf`` and ``obs``: pass copies, the kernel reuses its.
    For one env, ``t`` and the reward terms are Python floats; for a batch, views of ``inf`` and
    ``rew``.

    With the observation rows ``obs`` (the envs pass them when a ``SensorModel`` makes the
    observation a measurement, and then ``inf`` has the truth columns): ``state`` and ``error``
    (e, edot) are the truth at the observation's time, ``measurement`` what the observation says
    the state is (a view of ``obs``, float32 as the observation)."""
    if inf.ndim == 1:
        t, terms = inf.item(D.I_T_OBS), rew.tolist()
    elif inf.ndim == 2:
        t, terms = inf[:, D.I_T_OBS], rew.T  # rew.T: 80 ns, np.moveaxis 4 us of a vector step
    else:
        raise ValueError(f"info rows of one env (1-D) or a batch (2-D), got {inf.ndim}-D")
    out = {
        "t": t,
        "fault_sigma": inf[_SIGMA],
        "fault_xi": inf[_XI],
        "rotor_sigma": inf[_ROTOR_SIGMA],
        "disturbance": inf[_DIST],
        "u_cmd": inf[_UCMD],
        "u_applied": inf[_UAPP],
        "rotor_speed": inf[_ROTOR_SPEED],
        "saturated": sat,
        "reward_tracking": terms[0],
        "reward_rate": terms[1],
        "reward_effort": terms[2],
        "reward_termination": terms[4],  # column 3 is the reward
    }
    if obs is not None:
        if inf.shape[-1] < D.INFO_TRUTH_DIM:
            raise ValueError(
                f"info rows of {inf.shape[-1]} columns have no truth columns (a batch that measures has {D.INFO_TRUTH_DIM})"
            )
        out["state"] = inf[_STATE]
        out["error"] = inf[_ERROR]
        out["measurement"] = obs[..., :8]
    return out


class SimBatch:
    """Packed state, schedules and signals of ``n`` episodes sharing one control period.

    ``limit`` (control steps) caps every episode's horizon, ``max_steps``, below its scenario's
    (the vector env's ``max_episode_steps``). After :meth:`step`, ``terminated`` and ``truncated``
    (N,) say which stepped episodes ended.
    """

    def __init__(self, n: int, scenario: Scenario, parallel: bool | None = None, limit: int | None = None) -> None:
        if not is_whole(n):
            raise ValueError(f"number of envs must be a whole number >= 1, got {n!r}")
        n = int(n)
        if limit is not None and not is_whole(limit):
            raise ValueError(f"an episode step limit must be an integer >= 1, got {limit!r}")
        self.limit = limit
        self.n = n
        self.base = scenario
        self.scenarios: list[Scenario] = [scenario] * n
        self.dt = scenario.control_dt
        self.nsub = scenario.n_substeps
        self.parallel = n >= PARALLEL_THRESHOLD if parallel is None else parallel
        self._kernel = D.step_batch_parallel if self.parallel else D.step_batch
        self.steps = np.zeros(n, dtype=np.int64)
        self.x = np.zeros((n, 8))
        self.actions = np.zeros((n, 4))
        self.plant = np.tile(scenario.plant.pack(), (n, 1))
        self.cfg = np.tile(config_row(scenario), (n, 1))
        self.events = FaultSchedule.none().pack(4)[None].repeat(n, axis=0)
        self.dist_off = np.zeros((n, 4))
        self.dist_sin = np.zeros((n, 4, 1, 3))
        self.ref_off = np.zeros((n, 4))
        self.ref_sin = np.zeros((n, 4, 1, 3))
        self.ref_step = np.zeros((n, 4, 1, 3))
        self.ref_step[..., 1] = 1.0
        self.active = np.ones(n, dtype=np.bool_)
        self.obs = np.zeros((n, D.OBS_DIM), dtype=np.float32)
        self.rew = np.zeros((n, 5))
        self.info = np.zeros((n, D.INFO_TRUTH_DIM if scenario.setting.sensor is not None else D.INFO_DIM))
        self.reason = np.zeros(n, dtype=np.int8)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.saturated = np.zeros(n, dtype=np.bool_)
        self.n_ended = 0  # episodes the last step ended (terminated or truncated)
        self.ebuf = np.zeros((n, D.EBUF_DIM))
        self.ebuf[:, D.E_DCACHE_T] = np.nan
        self.abuf = np.zeros((n, max(1, scenario.setting.delay or 0), 4))
        self.rotor = np.zeros((n, 4))
        self.sens = np.zeros((n, 7))
        self.rng = np.zeros(n, dtype=np.uint64)
        self.max_steps = np.full(n, self._horizon(scenario), dtype=np.int64)
        self.schedules: list[FaultSchedule] = [FaultSchedule.none()] * n
        self.disturbances: list[Disturbance] = [Disturbance.none()] * n
        self._cache: dict[tuple[int, ...], tuple[Any, Any]] = {}
        self._flat: tuple[Any, ...] | None = None
        self._direct: tuple[tuple[Any, ...], Any] | None = None  # (_flat, the kernel's entry point for it)
        self._any_sensing: bool | None = None

    @property
    def sensing(self) -> np.ndarray:
        """(N,) bool: the env's observation is a measurement (its episode has a ``SensorModel``)."""
        return self.cfg[:, D.C_SENSE] != 0.0

    @property
    def any_sensing(self) -> bool:
        """Whether any env's observation is a measurement (read once per reset, not per step)."""
        if self._any_sensing is None:
            self._any_sensing = bool(self.sensing.any())
        return self._any_sensing

    def _horizon(self, scen: Scenario) -> int:
        return scen.max_steps if self.limit is None else min(scen.max_steps, self.limit)

    # The kernel's bundles, as views of the packed arrays (rebuilt when an array grows).
    def episode(self) -> D.Episode:
        return D.Episode(
            plant=self.plant, cfg=self.cfg, events=self.events, dist_off=self.dist_off, dist_sin=self.dist_sin,
            ref_off=self.ref_off, ref_sin=self.ref_sin, ref_step=self.ref_step, max_steps=self.max_steps,
        )  # fmt: skip

    def sim_state(self) -> D.SimState:
        return D.SimState(
            steps=self.steps, x=self.x, ebuf=self.ebuf, abuf=self.abuf, rotor=self.rotor, sens=self.sens, rng=self.rng
        )

    def step_out(self) -> D.StepOut:
        return D.StepOut(
            obs=self.obs, rew=self.rew, info=self.info, reason=self.reason, terminated=self.terminated,
            truncated=self.truncated, saturated=self.saturated,
        )  # fmt: skip

    def _flat_args(self) -> tuple[Any, ...]:
        """``step_batch``'s arguments, from the bundles by field name, with this batch's own
        ``actions`` and ``active`` arrays (built once: a step only unpacks the tuple)."""
        if self._flat is None:
            self._flat = (
                *self.sim_state(), self.actions, self.active, *self.episode(), self.dt, self.nsub, *self.step_out()
            )  # fmt: skip
        return self._flat

    # ---------------------------------------------------------------------------------------------
    def _grow(self, name: str, axis: int, size: int, pad_inf: bool = False) -> None:
        arr = getattr(self, name)
        if arr.shape[axis] >= size:
            return
        shape = list(arr.shape)
        shape[axis] = size
        new = np.zeros(shape)
        if name == "events":
            new[:, :, 1] = np.inf
            new[:, :, 2] = np.inf
        if name == "ref_step":
            new[..., 1] = 1.0
        index = tuple(slice(0, s) for s in arr.shape)
        new[index] = arr
        setattr(self, name, new)
        self._flat = None

    def _cached(self, obj: Any, extra: tuple[int, ...], make: Any) -> Any:
        """``make(obj)``, computed once per (object, array capacities): scenarios, schedules,
        disturbances and references are frozen, so a fixed one is packed once, not at every reset.

        The least recently used entry goes when the cache is full: the schedules and disturbances
        that a random source draws for each episode age out, while the ones every reset uses stay.
        """
        key = (id(obj), *extra)
        hit = self._cache.pop(key, None)
        if hit is None or hit[0] is not obj:
            if len(self._cache) >= _PACK_CACHE_SIZE:
                del self._cache[next(iter(self._cache))]  # the least recently used
            hit = (obj, make(obj))
        self._cache[key] = hit  # (again) the most recently used
        return hit[1]

    def _scenario_rows(self, scen: Scenario) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, tuple[Any, Any]]:
        """What a scenario fixes for its episodes, computed once per scenario: its packed plant,
        config row, horizon, hover rotor speeds and its effects' dicts (rotor, sensor) for the reset info."""

        def make(s: Scenario) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, tuple[Any, Any]]:
            rotor = None if s.setting.rotor is None else s.setting.rotor.to_dict()
            sensor = None if s.setting.sensor is None else s.setting.sensor.to_dict()
            return s.plant.pack(), config_row(s), self._horizon(s), hover_rotor_speeds(s), (rotor, sensor)

        return self._cached(scen, (), make)

    def _pack(self, i: int, scen: Scenario, sched: FaultSchedule, dist: Disturbance) -> None:
        """Write episode ``i``'s scenario, schedule and disturbance into the packed arrays.

        Every array grows and every row is packed before the first is written, so a failure (an
        allocation that does not fit in memory) leaves the batch as it was: a row never describes
        an episode whose arrays were not made for it (the kernel reads a command delay's ring of
        ``abuf`` as long as ``cfg`` says).
        """
        plant, cfg, max_steps, hover, _ = self._scenario_rows(scen)
        ref = scen.reference
        if scen.setting.sensor is not None:
            self._grow("info", 1, D.INFO_TRUTH_DIM)  # room for the truth beside a measurement
        self._grow("abuf", 1, scen.setting.delay or 0)
        self._grow("events", 1, len(sched.events))
        self._grow("dist_sin", 2, max(len(s.sines) for s in dist.channels))
        self._grow("ref_sin", 2, max(len(s.sines) for s in ref.channels))
        self._grow("ref_step", 2, max(len(s.steps) for s in ref.channels))
        cap, k, j = self.events.shape[1], self.ref_sin.shape[2], self.ref_step.shape[2]
        events = self._cached(sched, (cap,), lambda s: s.pack(cap))
        kd = self.dist_sin.shape[2]
        dist_rows = self._cached(dist, (kd,), lambda d: pack_signals(d.channels, kd, 0))
        ref_rows = self._cached(ref, (k, j), lambda r: pack_signals(r.channels, k, j))

        self.plant[i] = plant
        self.cfg[i] = cfg
        self._any_sensing = None
        self.rotor[i] = hover
        self.max_steps[i] = max_steps
        self.events[i] = events
        self.dist_off[i], self.dist_sin[i], _ = dist_rows
        self.ref_off[i], self.ref_sin[i], self.ref_step[i] = ref_rows

    def reset_one(
        self,
        i: int,
        rng: np.random.Generator,
        options: Mapping[str, Any] | None = None,
        *,
        start_step: int = 0,
        window: int | None = None,
        offset: np.ndarray | None = None,
        z_min: float = -np.inf,
    ) -> dict[str, Any]:
        """Start episode ``i``: draw or take its scenario, faults, disturbance and initial state.

        The learning envs' training episodes (``quad_ftc_gym.envs.learn``) start later and end
        sooner: ``start_step`` (control steps) is the episode's time at its start, ``window``
        (control steps) caps its length from there, and ``offset`` (8,) sets the initial state
        to the reference at that time plus ``offset`` (instead of the scenario's initial state),
        its altitude at least ``z_min``. The defaults are the benchmark's episodes."""
        opts = validate_options(options)
        scen = make_scenario(opts["scenario"]) if "scenario" in opts else self.base
        if not _EFFECT_SET.isdisjoint(opts):
            scen = with_effects(scen, **{k: opts[k] for k in EFFECTS if k in opts})
        if scen.control_dt != self.dt or scen.n_substeps != self.nsub:
            raise ValueError(
                f"scenario {scen.name!r} has control_dt={scen.control_dt}, n_substeps={scen.n_substeps}, but this env "
                f"was built with control_dt={self.dt}, n_substeps={self.nsub}; make a new env for another setting"
            )
        fault_src = make_fault_source(opts["fault_schedule"]) if "fault_schedule" in opts else scen.faults
        if opts.get("fault_index") is not None and isinstance(fault_src, (FaultSchedule, RandomFaults)):
            raise ValueError(
                f"reset option 'fault_index' picks a schedule of a held-out family, but this episode's faults are "
                f"{type(fault_src).__name__}, which has no index; use fault_schedule='heldout' (or a held-out scenario)"
            )
        sched = fault_src.sample(rng, opts.get("fault_index"))
        dist_src = make_disturbance(opts["disturbance"]) if "disturbance" in opts else scen.disturbance
        dist = dist_src.sample(rng)
        if offset is not None:
            x0 = np.zeros(8)  # set once the reference is packed, below
        elif "initial_state" in opts:
            x0 = _state8(opts["initial_state"], "options['initial_state']")
        else:
            if opts.get("initial_index") is not None and isinstance(scen.initial_state, UniformInitialState):
                raise ValueError(
                    f"reset option 'initial_index' picks one of a fixed set of initial states, but scenario "
                    f"{scen.name!r} draws them from {type(scen.initial_state).__name__}; leave it out"
                )
            x0 = scen.sample_initial_state(rng, opts.get("initial_index"))

        self._pack(i, scen, sched, dist)  # first: if it fails, episode i is still the one it was
        self.scenarios[i] = scen
        self.schedules[i] = sched
        self.disturbances[i] = dist
        if not (is_whole(start_step, 0) and start_step < max(self.max_steps[i], 1)) or (
            window is not None and not is_whole(window)
        ):
            raise ValueError(
                f"an episode must start within its horizon of {self.max_steps[i]} control steps (got start_step "
                f"{start_step!r}) and last a whole number >= 1 of them (got window {window!r})"
            )
        t0 = start_step * self.dt  # the kernel's time of a step, bit for bit
        if offset is not None:
            ref = D.eval_signal(self.ref_off[i], self.ref_sin[i], self.ref_step[i], t0)
            x0 = np.concatenate([ref[:, 0], ref[:, 1]]) + offset
            x0[0] = max(x0[0], z_min)
        if window is not None:
            self.max_steps[i] = min(self.max_steps[i], start_step + window)
        self.steps[i] = start_step
        self.x[i] = x0
        self.reason[i] = 0
        # terminated, truncated and saturated keep saying how the last step went (the vector env
        # returns those arrays; a same-step autoreset must not clear them): the next step sets them.
        self.rew[i] = 0.0
        self.ebuf[i, D.E_DCACHE_T] = np.nan  # new disturbance: no cached value
        self.abuf[i] = 0.0  # nothing commanded yet: the delayed periods apply hover (action 0)
        self.info[i] = 0.0
        sensor = scen.setting.sensor
        if sensor is not None:  # drawn after the episode's own draws, which stay those of no sensing
            self.rng[i] = rng.integers(0, 2**64, dtype=np.uint64)
            self.sens[i, 0:3] = rng.normal(0.0, 1.0, 3) * sensor.gyro_bias  # turn-on bias
            self.sens[i, 3:6] = rng.normal(0.0, 1.0, 3) * sensor.attitude_drift  # stationary start
        j = slice(i, i + 1)
        D.observe(self.x[j], np.full(1, t0), self.ref_off[j], self.ref_sin[j], self.ref_step[j], np.zeros(1),
                  self.obs[j], self.ebuf[j], self.sens[j], self.rng[j], self.cfg[j])  # fmt: skip
        rotor, sensor = self._scenario_rows(scen)[4]  # flat dicts, copied for each info
        return {
            "scenario": scen.id,
            "setting": scen.setting.name,
            "delay": scen.setting.delay or 0,
            "rotor": None if rotor is None else dict(rotor),
            "sensor": None if sensor is None else dict(sensor),
            "fault_schedule": sched.to_dict(),
            "initial_state": x0.copy(),
            "t": t0,
        }

    def step(
        self,
        actions: np.ndarray,
        active: np.ndarray | None = None,
        outputs: tuple[np.ndarray, ...] | None = None,
        *,
        refuse: bool = True,
        single: bool = False,
    ) -> bool:
        """Advance the active episodes by one control period (results in obs, rew, info, reason,
        terminated and truncated; the episodes outside ``active`` read as neither; ``n_ended``
        counts the episodes that ended). Returns True.

        If an active episode's action is not finite, nothing is stepped: ``refuse`` raises a
        ValueError naming it, else the step returns False with those episodes' ``reason`` at
        ``R_BAD_ACTION`` (what the compiled closed loop reads from the kernel).

        ``actions``: real numbers (N, 4), or one env's (4,) where ``single`` (``check_actions``).
        ``active``: a C-contiguous bool (N,) array (callers with a user's mask check it with
        ``quad_ftc_gym._checks.bool_mask``; the kernel reads it as it is).

        ``outputs``: new arrays of ``STEP_OUTPUTS`` (obs, rew, info and the flags), shaped and typed as
        the current ones, to step into: they become this batch's, with the rows of the envs outside
        ``active`` copied from the current ones. The vector env steps into new arrays so that it
        returns them without copying them out of the other core's cache afterwards.
        """
        self.actions[...] = self.check_actions(actions, single)
        act = self.active if active is None else active
        if outputs is not None:
            before = tuple(getattr(self, name) for name in STEP_OUTPUTS)
            if not act.all():
                keep = ~act
                for dst, src in zip(outputs, before):
                    dst[keep] = src[keep]
            self.use_outputs(outputs)
        args = self._flat_args()
        if active is not None:  # another mask in the place of self.active
            args = (*args[:_ACTIVE_ARG], act, *args[_ACTIVE_ARG + 1 :])
        # numba's dispatcher types all 27 arguments on every call, 0.8 us of a single env's step.
        # While the arguments are the same arrays (until one grows or is swapped), call the compiled
        # function that the dispatcher chose for them directly.
        direct = self._direct
        if direct is not None and direct[0] is args:
            ended = direct[1](*args)
        else:
            ended = self._kernel(*args)
            if outputs is None and args is self._flat:
                self._direct = (args, compiled_for(self._kernel, *args))
        if ended < 0:  # nothing was stepped
            if outputs is not None:
                self.use_outputs(before)
            if refuse:
                self.raise_bad_action(act)
            return False
        self.n_ended = ended
        return True

    def check_actions(self, actions: Any, single: bool = False) -> np.ndarray:
        """``actions`` as an array the kernel may read: real numbers, one row of four per episode
        (N, 4), or one env's (4,) where ``single`` (a batch of one behind the single env). Raises
        instead of letting numpy broadcast a row to every episode, or drop the imaginary part of a
        complex action."""
        a = real_array(actions, "actions")
        if single:
            if a.shape != (4,):  # numpy would broadcast a scalar or a (1,) action to all four channels
                raise ValueError(
                    f"action must have shape (4,) (z, phi, theta, psi, each in [-1, 1]), got shape {a.shape}"
                )
        elif a.shape != (self.n, 4):
            raise ValueError(
                f"actions must have shape ({self.n}, 4), one row (z, phi, theta, psi) per env, got {a.shape}"
            )
        return a

    def __getstate__(self) -> dict[str, Any]:
        # The compiled function of the direct call does not pickle; it is found again on the next step.
        return {**self.__dict__, "_direct": None}

    def use_outputs(self, arrays: tuple[np.ndarray, ...]) -> None:
        """Make ``arrays`` (of ``STEP_OUTPUTS``, shaped and typed as the current ones) the batch's
        output arrays from now on, as they are."""
        for name, arr in zip(STEP_OUTPUTS, arrays):
            setattr(self, name, arr)
        if self._flat is not None:
            flat = list(self._flat)
            for name, arr in zip(STEP_OUTPUTS, arrays):
                flat[_OUT_ARG[name]] = arr
            self._flat = tuple(flat)

    def raise_bad_action(self, act: np.ndarray) -> None:
        """After a step the kernel refused: raise a ValueError naming the first env of ``act`` whose
        action was not finite (for callers that run the kernel themselves, as the residual env)."""
        bad = act & (self.reason == D.R_BAD_ACTION)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"action {self.actions[i].tolist()} for env {i} is not finite; actions must be finite numbers in "
                "[-1, 1] (check the policy's output for NaN or inf)"
            )
