"""Starting Ray for ``train.sweep`` and ``python -m eval --engine ray``.

Ray is an optional dependency (the ``ray`` extra); nothing imports it at import time.
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["RAY_EXTRA", "init_ray", "require_ray"]

RAY_EXTRA = 'Ray is an optional dependency: pip install -e ".[ray]"'


def require_ray() -> Any:
    """The ``ray`` module, or an ImportError that says which extra to install."""
    try:
        import ray
        from ray import tune  # noqa: F401  (the extra installs ray[tune]: fail here, not mid-sweep)
    except ImportError as e:
        raise ImportError(f"{RAY_EXTRA} ({e})") from None
    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None, log_to_driver: bool = True) -> None:
    """Attach to the Ray cluster at ``address`` (``auto``: ``RAY_ADDRESS``, else the one ``ray
    start`` started on this machine), or start Ray here with ``num_cpus`` (default: every core);
    nothing if Ray is running in this process already.

    Without an address a new local Ray is started even if a cluster runs on this machine
    (``address="local"``): plain ``ray.init()`` would attach to that cluster, and a command
    would run on resources the user did not ask for, or fail on ``num_cpus``.

    Ray starts its workers at niceness 15, so on a machine doing anything else they crawl (a
    training validation took 30x longer beside two other trainings). A Ray started here runs them
    at 0, like any other process the user starts, unless ``RAY_worker_niceness`` says otherwise.
    """
    ray = require_ray()
    if ray.is_initialized():
        return
    if address is None:
        os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(address=address or "local", num_cpus=None if address else (num_cpus or os.cpu_count()),
             include_dashboard=False, log_to_driver=log_to_driver)  # fmt: skip
