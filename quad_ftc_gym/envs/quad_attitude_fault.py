"""``QuadAttitudeFault-v0``: quadrotor attitude and altitude under actuator faults."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.actuators import ActionMap, RotorDynamics
from quad_ftc_gym.batch import SimBatch, action_space, info_fields, observation_space, with_effects
from quad_ftc_gym.scenarios import Scenario, make_scenario
from quad_ftc_gym.sensors import SensorModel

__all__ = ["QuadAttitudeFaultEnv", "OBS_LAYOUT", "step_info"]

#: Observation entries, in order, with units (the table of the env docstring).
OBS_LAYOUT: tuple[tuple[str, str], ...] = (
    *((f"q.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m", "rad", "rad", "rad"))),
    *((f"qdot.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m/s", "rad/s", "rad/s", "rad/s"))),
    *((f"ref.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m", "rad", "rad", "rad"))),
    *((f"ref_dot.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m/s", "rad/s", "rad/s", "rad/s"))),
    *((f"ref_ddot.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m/s^2", "rad/s^2", "rad/s^2", "rad/s^2"))),
    *((f"e.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m", "rad", "rad", "rad"))),
    *((f"e_dot.{c}", u) for c, u in zip(("z", "phi", "theta", "psi"), ("m/s", "rad/s", "rad/s", "rad/s"))),
    ("omega_t", "rad/s"),
    ("t", "s"),
)


def step_info(sim: SimBatch, i: int) -> dict[str, Any]:
    """The ``info`` dict of env ``i``'s last step from the batch's arrays (copied, never views)."""
    obs = sim.obs[i].copy() if sim.cfg.item(i, D.C_SENSE) != 0.0 else None
    info = info_fields(sim.info[i].copy(), sim.rew[i], sim.saturated.item(i), obs)  # floats of rew[i]: copies
    info["termination_reason"] = D.REASONS[sim.reason.item(i)]
    return info


class QuadAttitudeFaultEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""Quadrotor attitude (roll, pitch, yaw) and altitude with actuator faults.

    ## Description

    The quadrotor of Ranjan & Kumari (eqs. (1)-(4)): altitude z and attitude (phi, theta, psi),
    driven by four rotors through the mixer (2), with drag, the gyroscopic term through
    Omega_t, model uncertainty (the plant's inertia and drag differ from the nominal model a
    controller is given), external disturbances and actuator faults: loss of effectiveness and
    bias on each virtual channel, ``u_f = sigma(t) u + xi`` (eq. (4)), and loss of effectiveness
    of single rotors, on time windows. What an episode contains is a *scenario*
    (:mod:`quad_ftc_gym.scenarios`). Channel order is (z, phi, theta, psi) everywhere
    (docs/conventions.md). Integration: RK4 with the command held over the control period,
    ``n_substeps`` physics steps per env step.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, one entry per channel, mapped by one affine map
    ``u_cmd = center + half * a`` (:class:`~quad_ftc_gym.actuators.ActionMap`):

    | index | command | centre (a = 0) | half range (default airframe) | unit |
    |---|---|---|---|---|
    | 0 | total thrust u1 | m g = 19.62 | 137.2 | N |
    | 1 | roll torque u2 | 0 | 15.68 | N m |
    | 2 | pitch torque u3 | 0 | 15.68 | N m |
    | 3 | yaw torque u4 | 0 | 156.8 | N m |

    The rotor speeds that realise ``u_cmd`` are clipped to the actuator limits (digital
    setting; the action is clipped to the box first) or applied as given (ideal setting, where
    actions outside the box are allowed). Float64 actions are used at full precision. An action
    of any other shape than ``(4,)`` raises ``ValueError`` (numpy would broadcast a scalar or a
    ``(1,)`` array to all four channels); one that is not real numbers (complex, bool, strings)
    raises ``TypeError``; a NaN or inf action raises and changes nothing. The vector env's
    ``advance`` and ``restart`` take a mask of one flag per sub-env (bools, or 0/1 integers).

    ## Observation Space

    ``Box(-inf, inf, (30,), float32)``: everything a model-based controller needs.

    | index | entry | unit |
    |---|---|---|
    | 0-3 | q = (z, phi, theta, psi) | m, rad |
    | 4-7 | qdot | m/s, rad/s |
    | 8-11 | reference r(t) | m, rad |
    | 12-15 | rdot(t) | m/s, rad/s |
    | 16-19 | rddot(t) | m/s^2, rad/s^2 |
    | 20-23 | error e = q - r | m, rad |
    | 24-27 | edot = qdot - rdot | m/s, rad/s |
    | 28 | Omega_t of the last command (0 at reset) | rad/s |
    | 29 | time t | s |

    ## Rewards

    ``reward = tracking + rate + effort + termination`` with ``tracking = -sum_i w_i |e_i|``,
    ``rate = -w_rate sum_i edot_i^2`` and ``effort = -w_effort |a|^2`` (``a`` after clipping),
    at the end of the step, and ``termination = -w_failure * (control steps left in the
    horizon)`` on the step a failure ends the episode (0 otherwise and at truncation): a crash
    costs the rest of the episode, as if it were flown at a weighted error of ``w_failure``.
    Weights in :class:`~quad_ftc_gym.scenarios.RewardWeights` (default w = 1, w_rate = 0.01,
    w_effort = 0.001, w_failure = 1). Each term is in ``info`` (``reward_tracking``,
    ``reward_rate``, ``reward_effort``, ``reward_termination``).

    ## Starting State

    From the scenario: a fixed state, one of a fixed set, or uniform in a box, drawn with the
    env's ``np_random``; or ``options["initial_state"]``.

    ## Faults

    A :class:`~quad_ftc_gym.faults.FaultSchedule` per episode, from the scenario (the paper's
    Section IV schedule, none, random draws or the held-out family) or
    ``options["fault_schedule"]``. ``info`` reports sigma and xi of each channel and each
    rotor's effectiveness; ``reset`` reports the whole schedule.

    ## Episode End

    *Terminated* on physical failure, with ``info["termination_reason"]``: ``"attitude_limit"``
    (abs(phi) or abs(theta) above 80 degrees), ``"ground"`` (z below ``z_floor``, -1 m),
    ``"rate_limit"`` (a rate above 50 rad/s or m/s; 1e4, a blow-up detector, in the ideal setting), ``"non_finite_state"`` (the integration blew up, or the state
    left float32's range, or an ideal-setting action so large that its inputs or effort overflow;
    the last finite state is returned, and the observation and reward stay finite). *Truncated* at the scenario's horizon (``max_steps`` control
    steps): the horizon is part of the scenario and ``reset`` may switch scenario, so the env
    counts steps itself and the registration sets no ``max_episode_steps``.
    A non-finite action raises ``ValueError``.

    ## Info

    ``t`` (time of the observation), ``fault_sigma``, ``fault_xi``, ``rotor_sigma``,
    ``disturbance``, ``u_cmd``, ``u_applied`` (after saturation and faults), ``rotor_speed``,
    ``saturated`` (values at the start of the step, held by it), ``reward_*`` and
    ``termination_reason`` ("" while running).

    ## Arguments

    ``scenario`` (name or :class:`~quad_ftc_gym.scenarios.Scenario`, default
    ``"paper-tracking"``), ``setting`` (a name from ``quad_ftc_gym.setting_names()``, default ``"digital"``, or a
    :class:`~quad_ftc_gym.settings.Setting`), the effects of the realistic setting, each on its own:
    ``delay`` (a command delay in whole control periods; docs/actuators.md), ``rotor`` (a
    ``RotorDynamics`` or its dict: rotors that lag; docs/actuators.md) and ``sensor`` (a
    ``SensorModel`` or its dict: a measured observation; docs/sensors.md), ``False`` for none;
    ``render_mode`` (``"rgb_array"``). ``reset`` takes the same three as options for one episode.
    With a sensor model, ``info`` also has ``state``, ``error`` (the truth) and ``measurement``.

    >>> import gymnasium as gym, quad_ftc_gym
    >>> env = gym.make("QuadAttitudeFault-v0", scenario="paper-tracking")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    ## Version History

    * v0: initial release. Since then, without changing the default task: the ``realistic``
      setting and the ``delay``, ``rotor`` and ``sensor`` keywords. Changing the reward: the
      termination term (``RewardWeights.failure``, default 1). Before it,
      a crash ended the episode with no penalty and, every step's reward being negative, crashing
      early returned about what flying the whole horizon badly did, which pulls a learner toward
      crashing. Observations, dynamics, episode ends and every evaluation metric are unchanged;
      ``RewardWeights(failure=0.0)`` gives the old reward. The id stays ``v0``: the package has not
      been released with the old reward.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self, scenario: str | Scenario = "paper-tracking", setting: str | None = None, render_mode: str | None = None,
        delay: int | None = None, rotor: RotorDynamics | Mapping[str, Any] | bool | None = None,
        sensor: SensorModel | Mapping[str, Any] | bool | None = None,
    ) -> None:  # fmt: skip
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.scenario = with_effects(make_scenario(scenario, setting), delay=delay, rotor=rotor, sensor=sensor)
        self.action_space = action_space()
        self.observation_space = observation_space()
        self.action_map = ActionMap.for_airframe(self.scenario.nominal)
        self._sim = SimBatch(1, self.scenario, parallel=False)
        self._needs_reset = True

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._sim.dt

    @property
    def active_scenario(self) -> Scenario:
        """The scenario of the current episode (``reset`` options may change it)."""
        return self._sim.scenarios[0]

    @property
    def fault_schedule(self):
        return self._sim.schedules[0]

    @property
    def state(self) -> np.ndarray:
        """True state (8,) [z, phi, theta, psi, zdot, phidot, thetadot, psidot] (a copy)."""
        return self._sim.x[0].copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._needs_reset = True  # until this reset succeeds: a failed one leaves nothing to step
        info = self._sim.reset_one(0, self.np_random, options)
        self.action_map = ActionMap.for_airframe(self.active_scenario.nominal)
        self._needs_reset = False
        return self._sim.obs[0].copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        sim = self._sim
        sim.step(action, single=True)  # checked there: real numbers, shape (4,)
        terminated, truncated = sim.terminated.item(0), sim.truncated.item(0)  # the kernel decides
        self._needs_reset = terminated or truncated
        return sim.obs[0].copy(), sim.rew.item(0, 3), terminated, truncated, step_info(sim, 0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        from quad_ftc_gym.render import draw_frame

        return draw_frame(self._sim.x[0], self._sim.obs[0], self._sim.info[0])
