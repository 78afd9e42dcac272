"""Starting Ray for ``train.sweep`` and ``python -m eval --engine ray``.

Ray is an optional dependency (the ``ray`` extra); nothing imports it at import time.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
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
    context = ray.init(address=address or "local", num_cpus=None if address else (num_cpus or os.cpu_count()),
                       include_dashboard=False, log_to_driver=log_to_driver)  # fmt: skip
    if address is None:
        _reap_when_done(context.address_info["session_dir"])


#: Kills, once its standard input ends (the driver has exited, however), every Ray process of this
#: machine with a file open in the Ray session ``argv[1]`` (each writes its logs there): what is left.
#: A Ray process is one whose title starts with ``ray::`` or whose command runs from Ray's package
#: folder ``argv[2]``; a user's ``tail -f`` of a session log is neither.
_REAPER = """
import os, signal, sys, time
# A Ctrl-C or a scheduler's SIGTERM reaches the whole process group: the reaper outlives the
# driver's clean-up, and ends by itself a few seconds after the driver.
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
sys.stdin.buffer.read()
session = os.path.realpath(sys.argv[1]) + "/"
package = os.fsencode(os.path.realpath(sys.argv[2]) + "/")
for _ in range(3):
    time.sleep(1.0)
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read()
            if not (cmd.startswith(b"ray::") or package in cmd) or int(pid) == os.getpid():
                continue
            fds = f"/proc/{pid}/fd"
            if any(os.readlink(f"{fds}/{fd}").startswith(session) for fd in os.listdir(fds)):
                os.kill(int(pid), signal.SIGKILL)
        except OSError:
            pass
"""

_REAPERS: list[subprocess.Popen[bytes]] = []  # kept open: their stdin's end is the driver's exit


def _reap_when_done(session_dir: str) -> None:
    """Ray shares the fate of the driver that started it: its GCS, raylet and workers get SIGKILL
    when the driver dies. Not its agents (ray::DashboardAgent, ray::RuntimeEnvAgent, started by
    the raylet: ray-project/ray#52385), which outlive a driver killed by SIGKILL by about a minute, ignoring
    SIGTERM. A small process waits for the driver's end and kills what is left of its session
    (Linux: it reads ``/proc``; elsewhere nothing is started)."""
    if not Path("/proc/self/environ").is_file():
        return
    import ray

    package = str(Path(ray.__file__).resolve().parent)
    _REAPERS.append(subprocess.Popen([sys.executable, "-c", _REAPER, session_dir, package], stdin=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip
