"""Fixed controllers that act like policies (see ``base.Controller``)."""

from quad_ftc_gym.controllers.base import Controller
from quad_ftc_gym.controllers.npftc import NPFTC, NPFTCGains

__all__ = ["NPFTC", "Controller", "NPFTCGains"]
