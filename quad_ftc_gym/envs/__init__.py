"""Gymnasium environments."""

from quad_ftc_gym.envs.quad_attitude_fault import QuadAttitudeFaultEnv
from quad_ftc_gym.envs.vector import QuadAttitudeFaultVectorEnv

__all__ = ["QuadAttitudeFaultEnv", "QuadAttitudeFaultVectorEnv"]
