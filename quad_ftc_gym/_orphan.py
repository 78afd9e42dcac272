"""Nothing outlives a killed parent.

A SIGKILL (``kill -9``, the out-of-memory killer, a scheduler's hard stop) runs no handler, so
the clean-up of ``quad_ftc_gym._interrupt`` never happens: the children are reparented and keep
running, and a pool worker that finishes its job blocks for ever writing into a pipe nobody reads.
So each child watches its parent itself:

- ``die_with_parent(parent, sig)``, called by the child at its start with its parent's pid: on
  Linux, ``prctl(PR_SET_PDEATHSIG, sig)`` has the kernel send ``sig`` when the parent dies (even
  while the child holds the GIL in a compiled kernel), and the parent's pid is checked again after
  it, for a parent that died before. Everywhere, a daemon thread polls ``os.getppid()`` and sends
  ``sig`` itself where the kernel cannot, then ends the process ``grace`` seconds later if ``sig``
  has not (a run still saving after that is cut short).
- ``child_env()`` and ``parent_from_env()``: the parent's pid for a child command (a sweep's
  ``python -m train``), which calls ``die_with_parent`` with it at its start.
- ``process_token()`` and ``process_gone(token)``: who made a folder, and whether that process has
  ended, so a later run can tell an abandoned folder from one still being written.

The kernel's parent-death signal fires when the *thread* that started the child ends, not the
process: start children for this from a thread that outlives them (``python -m eval``'s pool and
the sweep's runs start from the main thread, which waits for them).
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["PARENT_PID_ENV", "child_env", "die_with_parent", "parent_from_env",
           "process_gone", "process_token"]  # fmt: skip

#: The environment variable that gives a child command its parent's pid (``child_env``).
PARENT_PID_ENV = "QUAD_FTC_GYM_PARENT_PID"

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _prctl() -> Any:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def _set_parent_death_signal(sig: int) -> bool:
    prctl = _prctl()
    return prctl is not None and prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def die_with_parent(parent: int | None, sig: int = signal.SIGKILL, grace: float = 0.0, poll: float = 0.5) -> None:
    """End this process with ``sig`` when the process ``parent`` (its parent's pid, passed by the
    parent: ``os.getppid()`` here could already be the init process) ends; None: nothing to watch.

    ``sig``: SIGKILL for a child with nothing to save (an evaluation worker), SIGTERM for one that
    saves on it (``python -m train``). ``grace``: seconds after which the process ends anyway.
    """
    if parent is None:
        return
    kernel = _set_parent_death_signal(sig)
    if os.getppid() != parent:  # gone before the kernel was told
        os.kill(os.getpid(), sig)
        kernel = True  # sent: the watchdog only enforces the grace time
    threading.Thread(target=_watch, args=(parent, sig, kernel, grace, poll), name="die-with-parent",
                     daemon=True).start()  # fmt: skip


def _watch(parent: int, sig: int, sent: bool, grace: float, poll: float) -> None:
    while os.getppid() == parent:
        time.sleep(poll)
    if not sent:
        os.kill(os.getpid(), sig)
    time.sleep(grace)
    os._exit(128 + sig)


def child_env() -> dict[str, str]:
    """This process's environment with ``PARENT_PID_ENV`` set to its pid, for a child command that
    calls ``die_with_parent(parent_from_env(), ...)``."""
    return {**os.environ, PARENT_PID_ENV: str(os.getpid())}


def parent_from_env() -> int | None:
    """The parent's pid given by ``child_env`` (None if none), taken out of the environment so that
    this process's own children do not mistake it for theirs."""
    value = os.environ.pop(PARENT_PID_ENV, "")
    return int(value) if value.isdigit() else None


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def _start_time(pid: int) -> int | None:
    """A process's start time (clock ticks since boot; Linux): a pid and it name one process."""
    stat = _read(f"/proc/{pid}/stat")
    return int(stat.rsplit(")", 1)[1].split()[19]) if stat else None


def process_token() -> dict[str, Any]:
    """What names this process across machines, reboots and reused pids (``process_gone``)."""
    try:
        pidns: str | None = os.readlink("/proc/self/ns/pid")
    except OSError:
        pidns = None
    return {"pid": os.getpid(), "host": socket.gethostname(), "machine": _read("/etc/machine-id"),
            "boot": _read("/proc/sys/kernel/random/boot_id"),
            "pidns": pidns, "start": _start_time(os.getpid()),
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}  # fmt: skip


def process_gone(token: dict[str, Any]) -> bool | None:
    """Whether the process of a ``process_token`` has ended: True, False, or None where this process
    cannot tell (another machine, another container's pids)."""
    mine = process_token()
    if token.get("host") != mine["host"] or token.get("machine") != mine["machine"]:
        return None  # another machine (two can share a host name, and a folder on a network disk)
    if token.get("pidns") and mine["pidns"] and token["pidns"] != mine["pidns"]:
        return None
    if token.get("boot") and mine["boot"] and token["boot"] != mine["boot"]:
        return True  # started before a reboot
    pid = int(token["pid"])
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        pass  # alive, another user's
    start = token.get("start")
    return start is not None and _start_time(pid) not in (None, start)  # a new process with that pid
