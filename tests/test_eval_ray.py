"""``python -m eval --engine ray``: episodes in shards as Ray tasks, the same numbers as a local run."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from eval.evaluate import main
from quad_ftc_gym._ray import require_ray


@pytest.mark.long
def test_ray_evaluation_equals_local_evaluation_number_for_number(tmp_path: Path, tiny_checkpoint: Path) -> None:
    ray = pytest.importorskip("ray")
    # Fixed controllers and an agent; the realistic setting draws sensor noise; 5 episodes in shards of 2.
    common = ["--policies", "pid", "npftc", str(tiny_checkpoint), "--scenarios", "heldout-faults",
              "--settings", "digital", "realistic", "--heldout", "5", "--no-figures"]  # fmt: skip
    try:
        on_ray = main([*common, "--engine", "ray", "--shard", "2", "--out", str(tmp_path / "ray")])
    finally:
        ray.shutdown()
    local = main([*common, "--jobs", "1", "--out", str(tmp_path / "local")])
    ray_rows = (on_ray / "results.csv").read_text()
    assert ray_rows == (local / "results.csv").read_text()
    assert ray_rows.count("\n") == 1 + 5 * 4 * (3 + 3 + 1)  # pid, npftc, nsmpdc (the agent's base) x 2, agent


def test_ray_engine_without_ray_names_the_extra(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ImportError, match=r'pip install -e "\.\[ray\]"'):
        require_ray()
    with pytest.raises(SystemExit):
        main(["--policies", "pid", "--engine", "ray"])
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err


def test_address_without_the_ray_engine_is_refused(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--policies", "pid", "--address", "auto"])
    assert "--address needs --engine ray" in capsys.readouterr().err


@pytest.fixture
def ray_cluster(tmp_path: Path):
    """A one-CPU Ray cluster as ``ray start --head`` starts it, on a port of its own; its address.
    Stopped by ending its ``--block`` process (``ray stop`` would stop every Ray on the machine)."""
    pytest.importorskip("ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ray_bin = Path(sys.executable).with_name("ray")
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a length limit
    command = [str(ray_bin), "start", "--head", "--block", f"--port={port}", "--num-cpus=1", f"--temp-dir={temp}",
               "--include-dashboard=false", "--disable-usage-stats"]  # fmt: skip
    log = (tmp_path / "head.log").open("w")
    head = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        status = [str(ray_bin), "status", f"--address={address}"]
        while subprocess.run(status, capture_output=True, check=False).returncode:
            assert head.poll() is None, (tmp_path / "head.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "the Ray head did not come up"
            time.sleep(1)
        yield address
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        head.wait(timeout=120)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.long
def test_a_cluster_is_used_when_named_and_never_by_accident(tmp_path: Path, ray_cluster: str) -> None:
    import ray

    # Named: the evaluation runs on the cluster's one CPU, with the local run's numbers.
    common = ["--policies", "pid", "--scenarios", "heldout-faults", "--settings", "realistic", "--heldout", "2",
              "--no-figures"]  # fmt: skip
    try:
        on_cluster = main([*common, "--engine", "ray", "--address", ray_cluster, "--shard", "1",
                           "--out", str(tmp_path / "ray")])  # fmt: skip
        assert ray.cluster_resources()["CPU"] == 1.0
    finally:
        ray.shutdown()  # disconnects; the cluster runs on
    local = main([*common, "--jobs", "1", "--out", str(tmp_path / "local")])
    assert (on_cluster / "results.csv").read_text() == (local / "results.csv").read_text()
    # Not named: a Ray of its own with the CPUs asked for, even with RAY_ADDRESS pointing at the cluster.
    probe = "import ray\nfrom quad_ftc_gym._ray import init_ray\ninit_ray(num_cpus=2)\nprint(ray.cluster_resources()['CPU'])"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=False,
                         env={**os.environ, "RAY_ADDRESS": ray_cluster})  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-1] == "2.0"
