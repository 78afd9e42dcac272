"""A Ray started by ``init_ray`` ends with the process that started it, even one killed by SIGKILL."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from processes import alive, descendants

ROOT = Path(__file__).resolve().parents[1]

DRIVER = """
import time
import ray
from quad_ftc_gym._ray import init_ray

init_ray(num_cpus=2)

@ray.remote(num_cpus=1)
def sleep():
    time.sleep(600)

refs = [sleep.remote() for _ in range(2)]
time.sleep(10)  # the tasks are running
print("ready", flush=True)
ray.get(refs)
"""


@pytest.mark.long
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds Ray's processes through /proc")
def test_a_ray_started_here_ends_when_its_driver_is_killed_by_sigkill():
    # Ray's own fate sharing ends its GCS, raylet and workers; its dashboard and runtime-env
    # agents outlived the driver by about a minute, ignoring SIGTERM, before init_ray's reaper.
    pytest.importorskip("ray")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", DRIVER], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        ray = descendants(proc.pid)
        names = {Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")[0] for p in ray if alive(p)}
        assert {b"ray::DashboardAgent", b"ray::RuntimeEnvAgent", b"ray::sleep"} <= names
        proc.kill()
        proc.wait()
        t0 = time.monotonic()
        while any(alive(p) for p in ray) and time.monotonic() - t0 < 15:
            time.sleep(0.5)
        left = [Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")[0] for p in ray if alive(p)]
        assert not left, f"outlived the driver: {left}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
