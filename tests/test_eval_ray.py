"""``python -m eval --engine ray``: episodes in shards as Ray tasks, the same numbers as a local run."""

from __future__ import annotations

import sys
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
