"""quad-ftc-gym: a faulty quadrotor for comparing fault-tolerant control with reinforcement learning.

``import quad_ftc_gym`` registers ``QuadAttitudeFault-v0`` (single env and native vector env) and
``QuadAttitudeFaultResidual-v0`` (the residual task on a fixed controller, docs/residual.md).
"""

from gymnasium.envs.registration import register, registry

from quad_ftc_gym.actuators import ActionMap, ActuatorModel
from quad_ftc_gym.channels import CHANNELS, ROTORS
from quad_ftc_gym.disturbances import BandLimitedNoise, Disturbance, RandomSinusoids
from quad_ftc_gym.envs import QuadAttitudeFaultEnv, QuadAttitudeFaultVectorEnv
from quad_ftc_gym.faults import FaultEvent, FaultSchedule, HeldOutFaults, RandomFaults
from quad_ftc_gym.params import PAPER_UNCERTAINTY, QuadParams, Uncertainty
from quad_ftc_gym.references import Reference
from quad_ftc_gym.scenarios import Scenario, make_scenario, scenario_names
from quad_ftc_gym.settings import Setting, make_setting, register_setting, setting_names
from quad_ftc_gym.signals import Signal, Sine, SmoothStep

__version__ = "0.1.0"

__all__ = [
    "ActionMap",
    "ActuatorModel",
    "BandLimitedNoise",
    "CHANNELS",
    "Disturbance",
    "FaultEvent",
    "FaultSchedule",
    "HeldOutFaults",
    "PAPER_UNCERTAINTY",
    "QuadAttitudeFaultEnv",
    "QuadAttitudeFaultVectorEnv",
    "QuadParams",
    "ROTORS",
    "RandomFaults",
    "RandomSinusoids",
    "Reference",
    "Scenario",
    "Setting",
    "Signal",
    "Sine",
    "SmoothStep",
    "Uncertainty",
    "make_scenario",
    "make_setting",
    "register_setting",
    "scenario_names",
    "setting_names",
]

ENV_ID = "QuadAttitudeFault-v0"
#: The learning task (quad_ftc_gym.envs.learn): the same vehicle, an interface built for learning.
LEARN_ENV_ID = "QuadAttitudeFaultLearn-v0"
RESIDUAL_ENV_ID = "QuadAttitudeFaultResidual-v0"
# The env counts its scenario's horizon itself (docs/design.md): no max_episode_steps. gym.make
# adds no PassiveEnvChecker (disable_env_checker=True): Gymnasium 1.4's checker breaks the first
# step after a first reset that raised, and this env raises on every bad reset option
# (docs/design.md, "Upstream"); tests/test_env.py runs Gymnasium's full env checker instead.
for _id, _entry, _vector in (
    (ENV_ID, "quad_ftc_gym.envs:QuadAttitudeFaultEnv", "quad_ftc_gym.envs:QuadAttitudeFaultVectorEnv"),
    (RESIDUAL_ENV_ID, "quad_ftc_gym.residual:make_residual_env", "quad_ftc_gym.residual:ResidualVectorEnv"),
    (LEARN_ENV_ID, "quad_ftc_gym.envs.learn:LearnEnv", "quad_ftc_gym.envs.learn:LearnVectorEnv"),
):
    if _id not in registry:
        register(
            id=_id, entry_point=_entry, vector_entry_point=_vector, max_episode_steps=None, disable_env_checker=True
        )
