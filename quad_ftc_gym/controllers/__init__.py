"""Fixed controllers that act like policies (see ``base.Controller``).

``CONTROLLERS`` maps the names evaluation and training use to the classes.
"""

from quad_ftc_gym.controllers.base import Controller
from quad_ftc_gym.controllers.npftc import NPFTC, NPFTCGains
from quad_ftc_gym.controllers.nsmpdc import NSMPDC, NSMPDCGains
from quad_ftc_gym.controllers.pid import PID, PIDGains

CONTROLLERS: dict[str, type[Controller]] = {"npftc": NPFTC, "nsmpdc": NSMPDC, "pid": PID}

__all__ = ["CONTROLLERS", "NPFTC", "NSMPDC", "PID", "Controller", "NPFTCGains", "NSMPDCGains", "PIDGains"]
