"""The agent experiments of docs/results.md: every algorithm x base controller x seed.

    python -m train.experiment                     # 2 algorithms x 2 bases x 3 seeds, 2 runs at a time
    python -m train.experiment --algos sac --bases npftc --seeds 0
    python -m train.experiment --bases none        # from scratch (agents/hyperparams/scratch/)
    python -m train.experiment --algos ppo --bases none --budget 5   # 5x the hyperparameter file's steps
    python -m train.experiment --interface ctbr --seeds 0 1 2 3 4     # from scratch on QuadAttitudeFaultLearn-v0

The experiment is a grid sweep (``train.sweep``, one mechanism for both): ``--engine local``
(the default) runs ``python -m train`` for each combination, ``--engine ray`` the same trials on
Ray Tune (``python -m train.sweep``; the runs then carry Tune's files too). Runs go into ``<out>/<algo>-<base>-seed<seed>`` (total steps
from the hyperparameter files, times ``--budget``, which then suffixes the name: ``-x5``; base
``none`` trains from scratch with ``agents/hyperparams/scratch/<algo>.yml``), ``--jobs`` at a time, one torch thread each; a finished run
(with ``summary.json``) is skipped, an unfinished one is resumed. Each run's output goes to
``<out>/<algo>-<base>-seed<seed>.log``. Then evaluate the best checkpoints:

    python -m eval --policies <out>/*/best --scenarios paper-tracking heldout-faults \\
        --settings digital --heldout 100 --tag residual

and ship, for every algorithm x base, the best checkpoint by *validation* score (schedules
900-907, never the test schedules) into ``checkpoints/<algo>-<base>/``:

    python -m train.experiment --ship
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np

from train.sweep import EVAL_FREQ, SweepSpec, hyperparams_file, learning_task_name, run_local, run_name, run_sweep
from train.train import scratch_rank

__all__ = ["EVAL_FREQ", "experiment_sweep", "hyperparams_file", "reselect", "run_name", "ship", "ship_name"]


#: Validation and checkpoint intervals of the learning task's runs [agent steps]: PPO there
#: trains 10-20x faster than on the residual task.
LEARN_EVAL_FREQ = {"ppo": 1_000_000, "sac": 100_000}
LEARN_CHECKPOINT_FREQ = {"ppo": 4_000_000, "sac": 500_000}


def experiment_sweep(
    out: Path,
    algos: list[str],
    bases: list[str],
    seeds: list[int],
    budget: float = 1.0,
    interface: str | None = None,
    episodes: str | None = None,
    setting: str | None = None,
) -> SweepSpec:
    """The experiment as a grid sweep named after ``out``'s folder (``train.sweep``): its runs go
    to ``out/<algo>-<base>-seed<seed>[-x<budget>]`` with either engine (``<algo>-<interface>-...``
    on the learning task, where the base is ``none``)."""
    train: dict[str, object] = {
        "eval_freq": {a: (EVAL_FREQ if interface is None else LEARN_EVAL_FREQ)[a] for a in algos}
    }
    if interface is not None:
        train.update(interface=interface, checkpoint_freq={a: LEARN_CHECKPOINT_FREQ[a] for a in algos},
                     **({} if episodes is None else {"episodes": episodes}),
                     **({} if setting is None else {"setting": setting}))  # fmt: skip
    return SweepSpec(out.name, {"algo": algos, "base": bases, "seed": seeds}, budget=budget, train=train)


def ship_name(
    algo: str,
    base: str,
    budget: float = 1.0,
    interface: str | None = None,
    episodes: str | None = None,
    setting: str | None = None,
) -> str:
    """``checkpoints/`` folder of an algorithm x base (x budget): ``sac-npftc``, ``ppo-scratch-x5``,
    and on the learning task ``ppo-ctbr`` (``ppo-ctbr-<episodes>`` on other training episodes,
    ``ppo-ctbr-realistic`` in another setting than digital)."""
    if interface is not None:
        task = learning_task_name(interface, episodes, setting)
    else:
        task = "scratch" if base == "none" else base
    return f"{algo}-{task}" + ("" if budget == 1.0 else f"-x{budget:g}")


SHIP_DIR = Path(__file__).resolve().parents[1] / "checkpoints"


def reselect(run: Path, eval_episodes: int = 8) -> Path | None:
    """Re-validate every saved checkpoint (``checkpoints/step_*`` and ``final``) of a from-scratch
    run with the current selection rule (``python -m train``: fewest failures, longest mean flight,
    lowest score against PID) and make the winner the run's ``best``; returns it (None: the run is
    not from scratch). For runs whose ``best`` was picked by an earlier rule."""
    from agents.residual import load_checkpoint
    from quad_ftc_gym.controllers import CONTROLLERS
    from quad_ftc_gym.residual import VALIDATION_START, validation_metrics
    from quad_ftc_gym.scenarios import make_scenario
    from train.train import SCRATCH_REFERENCE

    cfg = json.loads((run / "config.json").read_text())["config"]
    if cfg["base"] != "none":
        return None
    scen = make_scenario("heldout-faults", cfg["setting"]).replace(n_substeps=cfg["n_substeps"])
    idx = list(range(VALIDATION_START, VALIDATION_START + eval_episodes))
    ref = validation_metrics(CONTROLLERS[SCRATCH_REFERENCE].for_scenario(scen), scen, idx)
    ranked = []
    candidates = sorted(run.glob("checkpoints/step_*"), key=lambda p: int(p.name[5:])) + [run / "final"]
    for folder in candidates:
        ck = load_checkpoint(folder)
        m = validation_metrics(ck.policy(scen), scen, idx)
        score = float(np.mean(m["itae"] / ref["itae"]))
        ranked.append((scratch_rank(m["failures"], m["survival"], score), folder, m, score))
        print(f"{folder}: {m['failures']} failed, {m['survival']:.2f} s flown, score {score:.3f}", flush=True)
    (failures, _, score), folder, m, _ = min(ranked, key=lambda r: r[0])
    best = run / "best"
    tmp = run / ".best-reselected"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(folder, tmp)
    meta = json.loads((tmp / "checkpoint.json").read_text())
    meta["validation"] = {"score": score, "itae_ratio": (m["itae"] / ref["itae"]).tolist(), "failures": int(failures),
                          "survival": m["survival"], "reselected_from": folder.name}  # fmt: skip
    (tmp / "checkpoint.json").write_text(json.dumps(meta, indent=1))
    shutil.rmtree(best, ignore_errors=True)
    tmp.rename(best)
    summary_file = run / "summary.json"
    summary = json.loads(summary_file.read_text())
    summary.update(best_step=int(meta["num_timesteps"]), best_score=score, best_failures=int(failures),
                   best_survival=m["survival"], reselected=True)  # fmt: skip
    summary_file.write_text(json.dumps(summary, indent=1))
    print(f"{run}: best is now {folder.name} ({failures} failed, {m['survival']:.2f} s flown, score {score:.3f})")
    return best


def _budget(run: Path, cfg: dict) -> float:
    """The run's total steps as a multiple of its hyperparameter file's ``n_timesteps``."""
    from agents.hyperparams import load_hyperparams

    if "timesteps" not in cfg or not (run / "hyperparams.yml").is_file():
        return 1.0
    nominal = float(load_hyperparams(cfg["algo"], run / "hyperparams.yml")["n_timesteps"])
    return round(float(cfg["timesteps"]) / nominal, 3)


def check_learns_below(learns_below: float | None) -> None:
    """``ship``'s threshold must be a validation score: in (0, 1]."""
    if learns_below is not None and not 0 < learns_below <= 1:
        raise ValueError(f"learns_below must be in (0, 1] (a validation score, ITAE / base ITAE), got {learns_below}")


def ship(out: Path, dest: Path = SHIP_DIR, learns_below: float | None = None) -> list[Path]:
    """Copy the best run's ``best`` checkpoint of every algorithm x base x budget to
    ``dest/<ship_name>`` and list their provenance in ``dest/README.md`` (rows of checkpoints
    shipped from other experiments are kept). Residual runs: the lowest validation score; from
    scratch: the fewest validation failures, then the longest mean flight, then the score.

    ``learns_below``: ship a residual agent only where it learns, i.e. its best seed's validation
    score (ITAE / base ITAE) is below this; an agent that does not is left out, and a copy shipped
    earlier under its name is removed with its row."""
    check_learns_below(learns_below)
    groups: dict[tuple[str, str, float, str | None, str | None, str | None], list[tuple[tuple[float, ...], Path]]] = {}
    for summary in sorted(out.glob("*/summary.json")):
        run = summary.parent
        cfg = json.loads((run / "config.json").read_text())["config"]
        best = run / "best" / "checkpoint.json"
        if not best.is_file():
            print(f"skipping {run}: no best checkpoint (no validation qualified)")
            continue
        if Path(cfg.get("hyperparams") or "").parent.name == "variants":
            print(f"skipping {run}: a hyperparameter variant (agents/hyperparams/variants/), not the shipped protocol")
            continue
        score = json.loads(summary.read_text())["best_score"]
        val = json.loads(best.read_text()).get("validation", {})
        rank: tuple[float, ...] = (score,)
        if cfg["base"] == "none":
            rank = scratch_rank(val.get("failures", 0), val.get("survival", 0.0), score)
        interface = cfg.get("interface")
        key = (cfg["algo"], cfg["base"], _budget(run, cfg), interface, cfg.get("episodes") if interface else None,
               cfg.get("setting") if interface else None)  # fmt: skip
        groups.setdefault(key, []).append((rank, run))
    if not groups:
        raise SystemExit(f"no finished runs (summary.json) in {out}")
    rows: dict[str, list[str]] = {}
    readme = dest / "README.md"
    if readme.is_file():  # keep the rows of checkpoints shipped from elsewhere
        for line in readme.read_text().splitlines():
            if line.startswith("| `"):
                cells = [c.strip() for c in line.strip("|").split("|")]
                if len(cells) == 5:  # written before the validation-flights column
                    cells.insert(4, "-")
                rows[cells[0].strip("`")] = cells
    shipped = []
    for (algo, base, budget, interface, episodes, setting), runs in sorted(groups.items(), key=lambda g: str(g[0])):
        rank, run = min(runs)
        score = rank[-1]  # the validation score, last in every rank
        target = dest / ship_name(algo, base, budget, interface, episodes, setting)
        if learns_below is not None and base != "none" and not score < learns_below:
            print(f"not shipping {target.name}: its best seed ({run.name}) scores {score:.3f} on validation, "
                  f"not below {learns_below:g}: too close to {base} alone")  # fmt: skip
            if target.is_dir():
                shutil.rmtree(target)
                print(f"removed {target}, shipped earlier")
            rows.pop(target.name, None)
            continue
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(run / "best", target)  # best/ never holds a replay buffer
        meta = json.loads((run / "best" / "checkpoint.json").read_text())
        val = meta.get("validation", {})
        flown = f"{val['failures']} failed, {val['survival']:.1f} s" if base == "none" else "-"
        rows[target.name] = [f"`{target.name}`", f"`{run.name}`", str(meta["num_timesteps"]),
                             f"{score:.3f}", flown, str(len(runs))]  # fmt: skip
        shipped.append(target)
    header = "| checkpoint | from run | agent steps | validation score | validation flights | seeds |"
    body = ["| " + " | ".join(cells) + " |" for _, cells in sorted(rows.items())]
    readme.write_text(
        "# Shipped agents\n\n"
        "Written by `python -m train.experiment --ship` from the runs of `python -m train.experiment`: for every "
        "algorithm x base (x budget), the run whose `best` checkpoint is best on the validation schedules "
        "(held-out schedules 900-907; never the test schedules 0-99). Residual agents: the lowest validation score "
        "(mean ITAE / base ITAE over channels). From scratch (`*-scratch*`, base `none`): the fewest failed "
        "validation episodes, then the longest mean flight, then the score (mean ITAE / PID ITAE). "
        "With `--learns-below S`, a residual agent ships only where it learns: if its best seed's validation score is "
        "below S (docs/residual.md says which experiments were shipped with it and lists the agents left out). "
        "`python -m eval` evaluates the residual agents beside their base controllers; docs/results.md says how "
        "long the experiments take.\n\n" + header + "\n|---|---|--:|--:|---|--:|\n" + "\n".join(body) + "\n"
    )
    return shipped


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=["ppo", "sac"], choices=["ppo", "sac"])
    p.add_argument("--bases", nargs="+", default=["nsmpdc", "npftc"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--budget", type=float, default=1.0, help="multiple of the hyperparameter file's n_timesteps")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (--engine local)")
    p.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local: python -m train processes; ray: a Ray Tune sweep (python -m train.sweep)",
    )
    p.add_argument("--interface", default=None, help="from scratch on the learning task (ctbr, hover, raw; "
                   "QuadAttitudeFaultLearn-v0; agents/hyperparams/learn/); --bases must then be none, its default")  # fmt: skip
    p.add_argument("--episodes", default=None, help="with --interface: the training episodes (default explore)")
    p.add_argument("--setting", default=None, choices=["ideal", "digital", "realistic"],
                   help="with --interface: the setting trained and validated in (default digital)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/experiment"))
    p.add_argument("--ship", action="store_true", help="only copy the best checkpoints to checkpoints/")
    p.add_argument("--learns-below", type=float, metavar="SCORE",
                   help="with --ship: ship a residual agent only if its best validation score is below SCORE")  # fmt: skip
    p.add_argument("--reselect", action="store_true",
                   help="only re-validate the saved checkpoints of the from-scratch runs in --out and reselect best")  # fmt: skip
    a = p.parse_args(argv)
    for action in p._actions:  # which options were given, whatever their values
        action.default = argparse.SUPPRESS
    given = set(vars(p.parse_args(argv)))
    if a.learns_below is not None and not a.ship:
        p.error("--learns-below chooses what --ship copies; pass it with --ship")
    if a.ship and a.reselect:
        p.error("--ship and --reselect are two steps; run --reselect first, then --ship")
    if a.interface is not None and "bases" not in given:
        a.bases = ["none"]
    if a.episodes is not None and a.interface is None:
        p.error("--episodes chooses the learning task's training episodes; pass it with --interface")
    if a.setting is not None and a.interface is None:
        p.error("--setting chooses the learning task's setting; pass it with --interface")
    if (a.ship or a.reselect) and (
        unused := sorted(
            given & {"algos", "bases", "seeds", "budget", "jobs", "engine", "interface", "episodes", "setting"}
        )
    ):
        p.error(f"{'--ship' if a.ship else '--reselect'} works on every run in --out; "
                f"{', '.join('--' + k for k in unused)} would be ignored")  # fmt: skip
    if "jobs" in given and a.engine == "ray":
        p.error("--jobs is for --engine local; Ray runs as many trials as the CPUs allow")
    if a.jobs < 1:
        p.error(f"--jobs must be >= 1, got {a.jobs}")
    if a.reselect:
        for summary in sorted(a.out.glob("*/summary.json")):
            reselect(summary.parent)
        return
    if a.ship:
        try:
            check_learns_below(a.learns_below)
        except ValueError as e:
            p.error(str(e))
        for target in ship(a.out, learns_below=a.learns_below):
            print(f"shipped {target}")
        return
    if not 0 < a.budget < math.inf:
        p.error(f"--budget must be > 0 and finite, got {a.budget}")
    if not a.out.name:
        p.error(f"--out {a.out} names no folder of its own (the experiment's runs go into <out>/<run>): give one")
    try:
        spec = experiment_sweep(a.out, a.algos, a.bases, a.seeds, a.budget, a.interface, a.episodes, a.setting)
        if a.engine == "ray":
            run_sweep(spec, str(a.out.parent))
        else:
            run_local(spec, str(a.out.parent), a.jobs)
    except (ValueError, ImportError, RuntimeError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
