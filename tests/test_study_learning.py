"""The learning study's statistics: the seeds' bootstrap interval and the pilots' table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eval.studies.learning import channels_table, mean_ci, pilots_table


def test_the_bootstrap_interval_of_the_mean_is_the_binomials_quantiles():
    # Resampling [0, 0, 0, 0, 1] makes the mean Binomial(5, 0.2) / 5: P(0) = 0.33 > 2.5 %, and the
    # 97.5 % quantile is 3 / 5 (P(X <= 2) = 0.942, P(X <= 3) = 0.993).
    assert mean_ci([0, 0, 0, 0, 1]) == pytest.approx((0.0, 0.6))
    assert mean_ci([0.3] * 5) == pytest.approx((0.3, 0.3))
    assert mean_ci([2.0]) == (2.0, 2.0)


def test_the_pilots_table_reads_each_runs_validation_at_its_algorithms_steps(tmp_path):
    def run(name: str, steps: list[int], interface: str = "ctbr", **cfg: str) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        (folder / "config.json").write_text(json.dumps({"config": {"interface": interface, "episodes": "explore",
                                                                   "seed": 0, **cfg}}))  # fmt: skip
        rows = ["step,wall_time,score,failures"] + [
            f"{s},{i},{10.0 / (i + 1)},{int(i == 0)}" for i, s in enumerate(steps)
        ]
        (folder / "evaluations.csv").write_text("\n".join(rows) + "\n")
        return folder

    long = run("long", [0, 4_000_448, 8_000_896, 12_001_344, 24_002_688], algo="ppo")
    short = run("short", [0, 4_000_448, 8_000_896], interface="ctbr-iclip", setting="realistic")
    killed = run("killed", [0, 1_000_448])
    sac = run("sac", [0, 500_032, 1_000_064], algo="sac", hyperparams="agents/hyperparams/variants/sac-x.yml")
    ppo, sac_table = pilots_table([long, short, killed, sac]).split("\n\n")
    d = tmp_path.name  # rows name their run folder/run
    lines = ppo.splitlines()
    assert lines[0].startswith("| PPO run | setting | interface | episodes | hyperparameters | seed | 4M | 8M |")
    assert (
        lines[2]
        == f"| `{d}/long` | digital | ctbr | explore | learn | 0 | 5.00 (0) | 3.33 (0) | 2.50 (0) | 2.00 (0) |  |"
    )
    assert lines[3] == f"| `{d}/short` | realistic | ctbr-iclip | explore | learn | 0 | 5.00 (0) | 3.33 (0) |  |  |  |"
    assert len(lines) == 4  # a run stopped before 4M steps has no row
    assert sac_table.splitlines()[0].endswith("| seed | 0.5M | 1M | 1.5M | 3M | 6M | 10M |")
    assert (
        sac_table.splitlines()[2]
        == f"| `{d}/sac` | digital | ctbr | explore | sac-x | 0 | 5.00 (0) | 3.33 (0) |  |  |  |  |"
    )


def test_the_verdict_places_the_median_seed_among_the_fixed_controllers():
    from eval.studies.learning import verdict

    task = "heldout-faults-digital"
    records = [
        {"algo": "ppo", "interface": "ctbr", "episodes": "explore", "setting": "digital", "tasks": [task],
         task: {"score": s, "failures": f, "episodes": 100}}
        for s, f in ((-0.2, 0), (0.1, 0), (0.3, 1), (-0.5, 0), (0.05, 0))
    ]  # fmt: skip
    refs = {task: {"pid": 0.0, "indi": 0.77, "npftc": 1.0}}
    assert verdict(records, refs) == (
        "- PPO ctbr (explore, 5 seeds) on `heldout-faults-digital-v1`: the median seed scores 0.050 with 1 of 500 "
        "episodes failed over all seeds; above PID; below INDI (0.770), NPFTC (1.000)."
    )


def test_the_channels_table_is_the_median_over_seeds_of_each_best_checkpoints_ratio():
    def record(ratio: list[float]) -> dict:
        return {"algo": "ppo", "interface": "ctbr-fine2", "episodes": "explore", "setting": "digital",
                "itae_ratio": ratio}  # fmt: skip

    rows = [record([2.0, 0.5, 1.0, 2.0]), record([3.0, 0.4, 1.0, 1.0]), record([4.0, 2.5, 1.0, 2.0])]
    assert channels_table(rows).splitlines()[2] == "| PPO | ctbr-fine2 | digital | 3 | 3.00 | 0.50 | 1.00 | 2.00 |"


def test_a_recipe_is_told_apart_by_what_its_hyperparameters_change(tmp_path):
    import yaml

    from eval.studies.learning import _algorithm, hyperparams_change
    from train.sweep import hyperparams_file

    shipped = yaml.safe_load(hyperparams_file("sac", "none", "ctbr-fine2").read_text())
    for name, change in (("plain", {}), ("nstep", {"n_steps": 8, "n_timesteps": 1.0e6})):
        run = tmp_path / name
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"config": {"algo": "sac", "interface": "ctbr-fine2"}}))
        data = {key: {**entry, **change} for key, entry in shipped.items()}
        (run / "hyperparams.yml").write_text(yaml.safe_dump(data))
    assert hyperparams_change(tmp_path / "plain") == ""
    assert hyperparams_change(tmp_path / "nstep") == "n_steps 8"  # the step count is the budget's, not a recipe's
    assert _algorithm({"algo": "sac", "change": "n_steps 8"}) == "SAC (n_steps 8)"
    assert _algorithm({"algo": "ppo", "change": ""}) == "PPO"
