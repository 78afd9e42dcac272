"""A kill (SIGTERM: a cluster scheduler's time limit, ``kill``, a sweep stopping a trial) handled
like Ctrl-C by the commands, so that they clean up: ``python -m train`` saves its checkpoint,
``python -m eval`` removes its unfinished run folder and stops its workers. A SIGKILL runs no
handler: ``quad_ftc_gym._orphan`` is how the children end then."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["Terminated", "sigterm_as_interrupt"]


class Terminated(KeyboardInterrupt):
    """The KeyboardInterrupt of a SIGTERM (a Ctrl-C is a plain KeyboardInterrupt): a command that
    runs others passes a kill on to them, where a Ctrl-C has reached them already."""


def _interrupt(signum: int, frame: Any) -> None:
    raise Terminated(f"signal {signum}")


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises ``Terminated`` (a KeyboardInterrupt) in the main thread. Nothing changes
    outside the main thread (a Ray Tune trial), where Python cannot install signal handlers.
    ``ray.init`` inside the block installs Ray's own handler (``sys.exit``: SystemExit), so
    cleanup code catches BaseException, not only KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        if previous is not None:  # None: a handler installed from C, which Python cannot put back
            signal.signal(signal.SIGTERM, previous)
