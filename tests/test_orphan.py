"""A child that calls ``die_with_parent`` ends when its parent dies by SIGKILL, which runs no clean-up."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from processes import alive

from quad_ftc_gym._orphan import process_gone, process_token

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds processes through /proc")

# The child: watches the pid given, says it is ready, then sleeps (ignoring SIGTERM if asked, and
# without the kernel's parent-death signal if asked, as on a system without prctl).
CHILD = """
import os, signal, sys, time
import quad_ftc_gym._orphan as orphan
parent, sig, grace, kernel, deaf = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4], sys.argv[5]
if kernel == "no":
    orphan._prctl = lambda: None
if deaf == "yes":
    signal.signal(signal.SIGTERM, lambda *a: None)
orphan.die_with_parent(parent, sig, grace=grace, poll=0.2)
print(os.getpid(), flush=True)
time.sleep(60)
"""

# The parent: starts the child with its own pid and prints the child's pid.
PARENT = """
import os, subprocess, sys, time
child = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(os.getpid()), *sys.argv[2:]], stdout=subprocess.PIPE)
print(child.stdout.readline().decode().strip(), flush=True)
time.sleep(60)
"""


def _kill_parent_and_wait(args: list[str], within: float) -> float:
    """Seconds until the child of a parent killed by SIGKILL is gone (fails after ``within``)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, CHILD, *args], stdout=subprocess.PIPE, env=env,
                              start_new_session=True)  # fmt: skip
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        parent.kill()
        parent.wait()
        t0 = time.monotonic()
        while alive(child):
            assert time.monotonic() - t0 < within, "the child outlived its parent"
            time.sleep(0.05)
        return time.monotonic() - t0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(parent.pid, signal.SIGKILL)  # the child too, should it be there


@pytest.mark.parametrize("kernel", ["yes", "no"])
def test_a_child_ends_when_its_parent_is_killed(kernel):
    # With the kernel's parent-death signal (Linux) or by the watchdog thread alone.
    _kill_parent_and_wait([str(int(signal.SIGKILL)), "0", kernel, "no"], within=5.0)


def test_a_child_that_does_not_stop_on_sigterm_ends_after_its_grace_time():
    took = _kill_parent_and_wait([str(int(signal.SIGTERM)), "1.0", "yes", "yes"], within=5.0)
    assert took >= 0.9


def test_a_child_whose_parent_died_before_it_looked_ends_at_once():
    # The race the kernel cannot cover: the parent was gone before prctl was called.
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(dead.pid), str(int(signal.SIGKILL)), "0", "yes", "no"],
                          env=env, capture_output=True, timeout=30, check=False)  # fmt: skip
    assert proc.returncode == -signal.SIGKILL and not proc.stdout


def test_a_process_token_tells_a_live_process_from_an_ended_one():
    mine = process_token()
    assert process_gone(mine) is False
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    assert process_gone({**mine, "pid": done.pid}) is True
    assert process_gone({**mine, "start": (mine["start"] or 0) + 1}) is (mine["start"] is not None)  # a reused pid
    if mine["boot"]:
        assert process_gone({**mine, "boot": "another boot"}) is True
    assert process_gone({**mine, "host": mine["host"] + "-elsewhere"}) is None
