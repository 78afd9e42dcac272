"""Fixed controllers that act like policies (see ``base.Controller``).

``CONTROLLERS`` maps the names evaluation and training use to the classes; it is the one table of
the package's controllers. ``COMPILED_LAWS`` follows from it: the compiled law of every
:class:`~quad_ftc_gym.controllers.base.CompiledController` in it, by name, which is what
``rollout`` builds one compiled closed loop for; ``BASE_LAWS`` adds Hover's, for the residual
env's compiled agent step. A new compiled controller is its module and one
line in ``CONTROLLERS`` (docs/design.md, "How to add").
"""

from typing import Any

from quad_ftc_gym.controllers.base import CompiledController, Controller, Hover, NoState
from quad_ftc_gym.controllers.indi import INDI, INDIGains
from quad_ftc_gym.controllers.npftc import NPFTC, NPFTCGains
from quad_ftc_gym.controllers.npftc_implicit import ImplicitNPFTC, ImplicitNPFTCGains
from quad_ftc_gym.controllers.nsmpdc import NSMPDC, NSMPDCGains
from quad_ftc_gym.controllers.pid import PID, PIDGains

CONTROLLERS: dict[str, type[Controller]] = {
    "npftc": NPFTC,
    "npftc-implicit": ImplicitNPFTC,
    "nsmpdc": NSMPDC,
    "pid": PID,
    "indi": INDI,
}

#: What an agent can sit on (``quad_ftc_gym.residual``, ``agents.residual``): every fixed controller,
#: and ``"none"`` (:class:`~quad_ftc_gym.controllers.base.Hover`, action 0) for an agent that learns
#: from scratch with full authority.
BASES: dict[str, type[Controller]] = {**CONTROLLERS, "none": Hover}

#: The compiled law (its bundle entry ``core``) of each compiled controller in ``CONTROLLERS``,
#: by the controller's name.
COMPILED_LAWS: dict[str, Any] = {
    name: cls.core for name, cls in CONTROLLERS.items() if issubclass(cls, CompiledController)
}


#: The compiled law of each base in ``BASES``: ``COMPILED_LAWS`` and Hover's, by name, which is
#: what ``residual`` builds one compiled agent step for.
BASE_LAWS: dict[str, Any] = {**COMPILED_LAWS, "none": Hover.core}


def compiled_law_name(controller: Controller) -> str | None:
    """The ``COMPILED_LAWS`` name of ``controller``'s law; None for a controller without one.

    Raises
    ------
    TypeError
        For a :class:`CompiledController` whose law is not in the table: it would otherwise run
        through the Python path without a word, several times slower.
    """
    if not isinstance(controller, CompiledController):
        return None
    for name, law in COMPILED_LAWS.items():
        if law is controller.core:
            return name
    raise TypeError(
        f"{type(controller).__name__}'s compiled law {getattr(controller.core, '__name__', controller.core)!r} is not "
        f"in quad_ftc_gym.controllers.CONTROLLERS (compiled laws: {sorted(COMPILED_LAWS)}); add the controller "
        "there, or derive it from Controller to run it through the Python path"
    )


def base_law_name(controller: Controller) -> str | None:
    """The ``BASE_LAWS`` name of a residual base's law: :func:`compiled_law_name`, and ``"none"``
    for :class:`Hover`; None for a controller without one. Raises as :func:`compiled_law_name`."""
    if isinstance(controller, Hover):
        return "none"
    return compiled_law_name(controller)


__all__ = [
    "BASE_LAWS",
    "COMPILED_LAWS",
    "BASES",
    "CONTROLLERS",
    "Hover",
    "INDI",
    "INDIGains",
    "ImplicitNPFTC",
    "ImplicitNPFTCGains",
    "NPFTC",
    "NSMPDC",
    "PID",
    "CompiledController",
    "Controller",
    "NoState",
    "NPFTCGains",
    "NSMPDCGains",
    "PIDGains",
    "base_law_name",
    "compiled_law_name",
]
