"""The kernel-level tests again with numba's bounds checks on (``NUMBA_BOUNDSCHECK=1``, kernels
compiled afresh, never from the cache).

Compiled kernels do not check indices: a test that hands a kernel an array narrower than its
layout (``test_observe_reports_state_reference_and_errors`` passed an 8-column error buffer after
the buffer grew to ``EBUF_DIM`` = 14) writes past the end of it, corrupts the heap and crashes the
process later, somewhere else, only sometimes (a segfault in alternate runs of
``tests/test_dynamics.py`` on a loaded machine). With bounds checks the same write is an
``IndexError`` in the test that makes it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
#: Files whose tests call the compiled kernels with arrays they build themselves.
KERNEL_TESTS = ("test_dynamics.py", "test_sensors.py", "test_rotor_dynamics.py", "test_delay.py", "test_borrow.py",
                "test_rollout.py", "test_vector_env.py", "test_env.py")  # fmt: skip


@pytest.mark.long
def test_the_kernel_tests_pass_with_bounds_checks():
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "QUAD_FTC_GYM_CACHE": "0"}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *(str(TESTS / f) for f in KERNEL_TESTS)],
        cwd=TESTS.parent, env=env, capture_output=True, text=True, timeout=1800, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
