"""Sweeps of training runs: a grid or random search over algorithm, base controller, seed and
hyperparameters, on Ray Tune (or, for plain grids, as local processes).

    pip install -e ".[rl,ray]"
    python -m train.sweep agents/sweeps/first-round.yml                  # Ray on this machine's cores
    python -m train.sweep agents/sweeps/first-round.yml --address auto   # attach to a running Ray cluster
    python -m train.sweep agents/sweeps/first-round.yml                  # again: resumes where it stopped

A sweep file (YAML; the keys of ``train`` are ``python -m train``'s options, those of
``hyperparams`` are entries of the Zoo-format hyperparameter files in ``agents/hyperparams/``):

    name: first-round               # the sweep's folder: <storage>/<name>
    search:                         # a list is a grid axis; a sampler dict is drawn num_samples times
      algo: [ppo, sac]
      base: [nsmpdc, npftc]         # a fixed controller, or none (from scratch)
      seed: [0, 1, 2]
      hyperparams.learning_rate: {loguniform: [1.0e-4, 1.0e-3]}   # also choice, uniform, randint
    num_samples: 1
    budget: 1                       # times the hyperparameter file's n_timesteps
    train: {eval_freq: {ppo: 50000, sac: 10000}}   # a dict keyed by algorithm: one value per algorithm
    hyperparams: {sac: {batch_size: 512}}          # replaced in that algorithm's file
    scheduler: {type: asha, grace_period: 5, reduction_factor: 2}   # or median, or none (the default);
                                    # time is counted in validations; no max_t: the budget ends a trial
    metric: score                   # validation value the scheduler compares (score, best_score,
    mode: min                       #   failures, survival_s) and whether lower or higher is better
    resources: {cpu: 1}             # per trial; torch uses as many threads

Each trial is one ``python -m train`` run, and its Tune trial folder is the run folder:
``<storage>/<name>/<algo>-<base>-seed<seed>/`` (plus ``-<trial id>`` when hyperparameters are
searched) holds ``config.json``, ``checkpoints/``, ``best``, ``final``, ``evaluations.csv``,
``tb/`` and ``summary.json`` beside Tune's own ``result.json``, ``progress.csv`` and
``checkpoint_*``. Every validation is reported to Tune (``score``, ``best_score``, ``failures``,
``survival_s``, ``timesteps``), so a scheduler can stop a trial early, and with it a Tune
checkpoint of what ``python -m train --resume`` needs (``checkpoints/latest``, ``best``,
``evaluations.csv``, the config): an interrupted sweep, run again, restores every unfinished trial
from it on whichever node Ray gives it. The run folders reach the storage through Tune's artifact
syncing (``storage_path``: a local folder, a shared file system or a cloud bucket), never through a
path the nodes share by assumption. ``sweep.json`` and ``sweep.md`` in the sweep folder list the
trials, their status and validation scores.

``--engine local`` runs a grid sweep without Ray: ``python -m train`` subprocesses, ``--jobs`` at
a time, into the same folders (``python -m train.experiment`` is this engine's front end).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from quad_ftc_gym._interrupt import Terminated, sigterm_as_interrupt
from quad_ftc_gym._orphan import child_env
from quad_ftc_gym._ray import RAY_EXTRA, init_ray, require_ray

__all__ = ["EVAL_FREQ", "SweepSpec", "hyperparams_file", "load_sweep", "main", "run_name", "run_sweep"]

REPO = Path(__file__).resolve().parents[1]
HYPERPARAMS = REPO / "agents" / "hyperparams"
#: Agent steps between validations, per algorithm, unless a sweep's ``train`` says otherwise.
EVAL_FREQ = {"ppo": 50_000, "sac": 10_000}
ALGOS = ("ppo", "sac")
SAMPLERS = ("choice", "uniform", "loguniform", "randint")
SCHEDULERS = ("none", "asha", "median")
#: Values reported to Tune at every validation (``metric`` must be one of them).
METRICS = {"score": "min", "best_score": "min", "failures": "min", "survival_s": "max"}


def hyperparams_file(algo: str, base: str, interface: str | None = None) -> Path:
    """The residual agents' file, the from-scratch one for base ``none``, or the learning task's
    for an ``interface``."""
    if interface is not None:
        return HYPERPARAMS / "learn" / f"{algo}.yml"
    return HYPERPARAMS / ("scratch" if base == "none" else "") / f"{algo}.yml"


def run_name(algo: str, base: str, seed: int, budget: float = 1.0) -> str:
    """``<algo>-<base>-seed<seed>[-x<budget>]``; ``base`` is the interface's name for the learning task."""
    return f"{algo}-{base}-seed{seed}" + ("" if budget == 1.0 else f"-x{budget:g}")


def learning_task_name(interface: str, episodes: str | None = None, setting: str | None = None) -> str:
    """An interface's name in run and checkpoint names, with its training episodes unless the
    default (``explore``) and its setting unless the default (``digital``): ``ctbr``,
    ``ctbr-explore-curriculum``, ``ctbr-realistic``."""
    name = interface if episodes in (None, "explore") else f"{interface}-{episodes}"
    return name if setting in (None, "digital") else f"{name}-{setting}"


def _entry(data: dict[str, Any]) -> str:
    """The task a hyperparameter file's entry is for (``agents.hyperparams.ENV_IDS``)."""
    from agents.hyperparams import ENV_IDS

    return next((e for e in ENV_IDS if e in data), ENV_IDS[0])


@dataclass
class SweepSpec:
    """A sweep file, validated (``load_sweep``)."""

    name: str
    search: dict[str, Any]
    num_samples: int = 1
    budget: float = 1.0
    train: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, dict[str, Any]] = field(default_factory=dict)
    scheduler: dict[str, Any] = field(default_factory=lambda: {"type": "none"})
    metric: str = "score"
    mode: str = ""
    resources: dict[str, float] = field(default_factory=lambda: {"cpu": 1})

    def __post_init__(self) -> None:
        from quad_ftc_gym.controllers import BASES
        from train.train import TrainConfig

        def fail(msg: str) -> None:
            raise ValueError(f"sweep {self.name!r}: {msg}")

        if not self.name or "/" in self.name:
            fail("needs a name without '/' (the sweep's folder)")
        fields = set(TrainConfig.__dataclass_fields__) - {"out", "name", "progress", "hyperparams"}
        for section in ("search", "train", "hyperparams", "scheduler", "resources"):
            if not isinstance(getattr(self, section), dict):
                fail(f"{section} must be a mapping, got {getattr(self, section)!r}")
        for key, value in self.search.items():
            if key.startswith("hyperparams."):
                pass
            elif key not in fields:
                fail(f"cannot search {key!r}; searchable: {sorted(fields)} or hyperparams.<entry>")
            if isinstance(value, dict):
                (kind, arg), *more = value.items() if value else [(None, None)]
                if more or kind not in SAMPLERS or not isinstance(arg, list):
                    fail(f"search.{key} must be a list (a grid axis) or one of {SAMPLERS} with a list, got {value!r}")
            elif not isinstance(value, list) or not value:
                fail(f"search.{key} must be a non-empty list or a sampler dict, got {value!r}")
        for key in ("algo", "base", "seed"):
            if key not in self.search and key not in self.train:
                fail(f"say which {key} to train: search.{key} (a list) or train.{key}")
        for algo in self._values("algo"):
            if algo not in ALGOS:
                fail(f"unknown algorithm {algo!r}; valid: {list(ALGOS)}")
        for base in self._values("base"):
            if base not in BASES:
                fail(f"unknown base controller {base!r}; valid: {sorted(BASES)}")
        for key, value in self.train.items():
            if key not in fields:
                fail(f"unknown train option {key!r}; valid: {sorted(fields)}")
            per_algo = isinstance(value, dict) and value and set(value) <= set(ALGOS)
            if per_algo and (missing := [a for a in self._values("algo") if a not in value]):
                fail(f"train.{key} gives values per algorithm but none for {missing}")
        for algo in self.hyperparams:
            if algo not in ALGOS or not isinstance(self.hyperparams[algo], dict):
                fail(f"hyperparams must map an algorithm ({list(ALGOS)}) to entries, got {algo!r}")
        if not (isinstance(self.num_samples, int) and not isinstance(self.num_samples, bool) and self.num_samples >= 1):
            fail(f"num_samples must be an integer >= 1, got {self.num_samples!r}")
        if not (isinstance(self.budget, (int, float)) and 0 < self.budget < math.inf):
            fail(f"budget must be > 0, got {self.budget!r}")
        if self.scheduler.get("type", "none") not in SCHEDULERS:
            fail(f"scheduler.type must be one of {SCHEDULERS}, got {self.scheduler.get('type')!r}")
        if self.metric not in METRICS:
            fail(f"metric must be one of {sorted(METRICS)}, got {self.metric!r}")
        self.mode = self.mode or METRICS[self.metric]
        if self.mode not in ("min", "max"):
            fail(f"mode must be min or max, got {self.mode!r}")
        if unknown := set(self.resources) - {"cpu"}:
            fail(f"resources has {sorted(unknown)}; a trial asks only for cpu (resources: {{cpu: 1}})")
        cpu = self.resources.get("cpu", 1)
        if not (isinstance(cpu, (int, float)) and not isinstance(cpu, bool) and 0 < cpu < math.inf):
            fail(f"resources.cpu must be a number > 0, got {cpu!r}")
        self._check_trials(fail)

    def _check_trials(self, fail: Any) -> None:
        """Every trial's ``TrainConfig`` and hyperparameters, as ``_train_config`` builds them
        (a sampled value at the ends of its range), checked now: a bad one used to fail only when
        its turn came, after the sweep's folder and the trials before it."""
        from agents.hyperparams import hyperparams_entry
        from train.train import TrainConfig

        axes: dict[str, list[Any]] = {}
        for key, value in self.search.items():
            if isinstance(value, list):
                if len({json.dumps(v, sort_keys=True, default=str) for v in value}) < len(value):
                    fail(f"search.{key} = {value!r} lists a value twice: its trials would train the same run")
                axes[key] = value
            else:
                ((kind, arg),) = value.items()
                if kind != "choice" and not (len(arg) == 2 and all(isinstance(a, (int, float)) for a in arg)
                                             and arg[0] < arg[1]):  # fmt: skip
                    fail(f"search.{key}: {kind} takes [low, high] with low < high, got {arg!r}")
                axes[key] = arg if kind == "choice" else [arg[0], arg[1] - 1] if kind == "randint" else list(arg)
        for values in itertools.product(*axes.values()):
            config = dict(zip(axes, values))
            kw, hp = self.trial_settings(config)
            algo, base = kw["algo"], kw["base"]
            file = hyperparams_file(algo, {"baseline": "pid"}.get(base, base), kw.get("interface"))
            where = f"{file.name} with the sweep's hyperparams {hp}" if hp else f"{file.name}"
            try:
                data = yaml.safe_load(file.read_text())
                checked = hyperparams_entry(algo, {**data[_entry(data)], **hp}, where)
                kw.setdefault("timesteps", round(float(checked.get("n_timesteps", 100_000)) * self.budget))
                kw["beta"] = tuple(kw["beta"]) if isinstance(kw.get("beta"), list) else kw.get("beta", TrainConfig.beta)
                TrainConfig(**kw).validate()
            except (TypeError, ValueError) as e:
                fail(f"trial {config}: {e}")

    def _values(self, key: str) -> list[Any]:
        value = self.search.get(key, [self.train.get(key)])
        return value if isinstance(value, list) else next(iter(value.values()))

    @property
    def grid_only(self) -> bool:
        """Every searched value is a list, there is one sample and no scheduler: runnable without Ray."""
        return (all(isinstance(v, list) for v in self.search.values()) and self.num_samples == 1
                and self.scheduler.get("type", "none") == "none")  # fmt: skip

    @property
    def named_by_run(self) -> bool:
        """Trials are told apart by algorithm, base and seed alone (folders ``<algo>-<base>-seed<seed>``)."""
        return self.grid_only and set(self.search) <= {"algo", "base", "seed", "interface"}

    def grid(self) -> list[dict[str, Any]]:
        """The trials' configs of a grid sweep, in order."""
        keys = list(self.search)
        return [dict(zip(keys, values)) for values in itertools.product(*(self.search[k] for k in keys))]

    def trial_settings(self, config: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """A trial's ``TrainConfig`` keywords and hyperparameter overrides."""
        algo = str(config.get("algo", self.train.get("algo")))

        def pick(value: Any) -> Any:  # a dict keyed by algorithm: this algorithm's value
            return value[algo] if isinstance(value, dict) and value and set(value) <= set(ALGOS) else value

        kw = {k: pick(v) for k, v in self.train.items()}
        kw.update({k: v for k, v in config.items() if not k.startswith("hyperparams.")})
        kw.setdefault("eval_freq", EVAL_FREQ[algo])
        hp = dict(self.hyperparams.get(algo, {}))
        hp.update({k.split(".", 1)[1]: v for k, v in config.items() if k.startswith("hyperparams.")})
        return kw, hp

    def folder_name(self, config: dict[str, Any], trial_id: str = "") -> str:
        kw, _ = self.trial_settings(config)
        task = (
            kw["base"]
            if not kw.get("interface")
            else learning_task_name(kw["interface"], kw.get("episodes"), kw.get("setting"))
        )
        name = run_name(kw["algo"], task, int(kw["seed"]), float(self.budget))
        return name if self.named_by_run or not trial_id else f"{name}-{trial_id}"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (errors name the file and the value)."""
    file = Path(path)
    if not file.is_file():
        shipped = sorted(p.name for p in (REPO / "agents" / "sweeps").glob("*.yml"))
        raise FileNotFoundError(f"no sweep file {file} (shipped in agents/sweeps/: {shipped})")
    try:
        data = yaml.safe_load(file.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{file} is not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{file}: a sweep file is a YAML mapping, got {type(data).__name__}")
    known = set(SweepSpec.__dataclass_fields__)
    if unknown := set(data) - known:
        raise ValueError(f"{file}: unknown keys {sorted(unknown)}; valid: {sorted(known)}")
    data.setdefault("name", file.stem)
    try:
        return SweepSpec(**data)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{file}: {e}") from None


# ------------------------------------------------------------------------------------------------
# One trial: a training run in a given folder.


def _hyperparams_for(
    out: Path, algo: str, base: str, overrides: dict[str, Any], given: str | None, interface: str | None = None
) -> str:
    """The hyperparameter file a trial trains with: the shipped one, or a copy with ``overrides``
    replaced, written to ``out`` (the run folder copies it as ``hyperparams.yml``)."""
    src = Path(given) if given else hyperparams_file(algo, base, interface)
    if not overrides:
        return str(src.resolve())
    data = yaml.safe_load(src.read_text())
    data[_entry(data)].update(overrides)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# {src.name} with a sweep's overrides: {json.dumps(overrides)}\n" + yaml.safe_dump(data))
    return str(out)


def _train_config(spec: SweepSpec, config: dict[str, Any], run: Path, inside: bool) -> Any:
    """A trial's ``TrainConfig`` for run folder ``run``; a hyperparameter file with overrides goes
    into the run folder if ``inside`` (a Tune trial's folder exists before the run), else beside it."""
    from agents.hyperparams import load_hyperparams
    from train.train import TrainConfig

    kw, hp = spec.trial_settings(config)
    kw["seed"] = int(kw["seed"])
    where = run / "sweep-hyperparams.yml" if inside else run.parent / f"{run.name}.hyperparams.yml"
    kw["hyperparams"] = _hyperparams_for(where, kw["algo"], kw["base"], hp, kw.get("hyperparams"), kw.get("interface"))
    if "timesteps" not in kw:
        nominal = float(load_hyperparams(kw["algo"], kw["hyperparams"])["n_timesteps"])
        kw["timesteps"] = round(nominal * spec.budget)
    if "beta" in kw:
        kw["beta"] = tuple(kw["beta"])
    kw.setdefault("threads", max(1, int(spec.resources.get("cpu", 1))))
    cfg = TrainConfig(**kw, out=str(run.parent), name=run.name, progress=False)
    cfg.validate()
    return cfg


#: What ``python -m train --resume`` needs of a run folder: the Tune checkpoint of a trial.
RESUME_FILES = ("config.json", "hyperparams.yml", "evaluations.csv", "checkpoints/latest", "best")


def _snapshot(run: Path, dest: Path) -> None:
    for rel in RESUME_FILES:
        src = run / rel
        if src.is_dir():
            shutil.copytree(src, dest / rel)
        elif src.is_file():
            shutil.copyfile(src, dest / rel)


def _restore(snapshot: Path, run: Path) -> None:
    """Put a trial's resume files back into its run folder unless the folder is as far on."""

    def step(folder: Path) -> int:
        meta = folder / "checkpoints" / "latest" / "checkpoint.json"
        return int(json.loads(meta.read_text())["num_timesteps"]) if meta.is_file() else -1

    if step(run) >= step(snapshot):
        return
    for rel in RESUME_FILES:
        src, dst = snapshot / rel, run / rel
        if src.is_dir():
            shutil.rmtree(dst, ignore_errors=True)
            shutil.copytree(src, dst)
        elif src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)


def _best_score(run: Path) -> float:
    """The score of the run's ``best`` checkpoint; inf before one qualifies (not NaN, which
    schedulers' comparisons never rank below anything)."""
    meta = run / "best" / "checkpoint.json"
    if not meta.is_file():
        return math.inf
    return float(json.loads(meta.read_text()).get("validation", {}).get("score", math.inf))


def _trainable(config: dict[str, Any], sweep: dict[str, Any]) -> None:
    """A Ray Tune trial: train (or resume) the run in the trial's folder, reporting each validation."""
    from ray import tune

    from train.train import train

    spec = SweepSpec(**sweep)
    # The trial's working directory, Tune's cwd for the function: what Tune's artifact syncing
    # uploads to the storage (get_trial_dir() is the driver's staging folder, which it does not).
    run = Path.cwd()
    expected = spec.folder_name(config, tune.get_context().get_trial_id())
    if run.name != expected:
        raise RuntimeError(
            f"the trial runs in {run}, not in its Tune working directory {expected!r}; "
            "leave RAY_CHDIR_TO_TRIAL_DIR unset (or 1) so that its run folder reaches the storage"
        )
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:  # a restored trial, maybe on another node: put the resume files back
        with checkpoint.as_directory() as folder:
            _restore(Path(folder), run)
    resume = run if (run / "checkpoints" / "latest" / "checkpoint.json").is_file() else None
    cfg = _train_config(spec, config, run, inside=True)

    def report(row: dict[str, Any], run: Path) -> None:
        metrics = {"timesteps": row["step"], "score": row["score"], "failures": row["failures"],
                   "survival_s": row["survival_s"], "best_score": _best_score(run)}  # fmt: skip
        with tempfile.TemporaryDirectory() as tmp:
            _snapshot(run, Path(tmp))
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))

    # One report per validation (a scheduler's time unit); Tune syncs the finished run folder
    # (summary.json, final/) to the storage when the function returns.
    train(cfg, resume, on_validation=report, run_dir=run)


# ------------------------------------------------------------------------------------------------
# Engines.


def _param_space(spec: SweepSpec) -> dict[str, Any]:
    from ray import tune

    space: dict[str, Any] = {}
    for key, value in spec.search.items():
        if isinstance(value, list):
            space[key] = tune.grid_search(value)
        else:
            ((kind, arg),) = value.items()
            if kind == "choice":
                space[key] = tune.choice(arg)
            else:
                sampler = {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint}[kind]
                space[key] = sampler(*arg)
    return space


def _scheduler(spec: SweepSpec) -> Any:
    from ray.tune.schedulers import ASHAScheduler, MedianStoppingRule

    opts = {k: v for k, v in spec.scheduler.items() if k != "type"}
    kind = spec.scheduler.get("type", "none")
    try:
        if kind == "asha":  # max_t: a trial's budget ends it; a scheduler's cut at its last validation
            opts.setdefault("max_t", 10**6)  # would stop it before its summary and final checkpoint
            return ASHAScheduler(time_attr="training_iteration", **opts)
        if kind == "median":  # Ray's default grace period (60 iterations) outlasts every budget here
            opts.setdefault("grace_period", 5)
            return MedianStoppingRule(time_attr="training_iteration", **opts)
    except TypeError as e:
        raise ValueError(f"sweep {spec.name!r}: bad scheduler options {opts}: {e}") from None
    return None


def _storage(storage: str) -> str:
    return storage if "://" in storage else str(Path(storage).resolve())


def run_sweep(spec: SweepSpec, storage: str = "runs/sweeps", address: str | None = None,
              num_cpus: int | None = None, max_concurrent: int = 0, verbose: int = 1) -> Path | str:  # fmt: skip
    """Run (or resume) a sweep on Ray Tune; returns the sweep's folder (or URI). ``address``:
    a running cluster's (``auto``: the one on this machine), else Ray starts here with
    ``num_cpus`` (default: this machine's cores)."""
    require_ray()
    from ray import tune

    storage = _storage(storage)
    path = f"{storage}/{spec.name}"
    init_ray(address, num_cpus, log_to_driver=verbose > 0)
    trainable = tune.with_resources(
        tune.with_parameters(_trainable, sweep=spec.to_dict()), {"cpu": float(spec.resources.get("cpu", 1))}
    )
    saved = _read_text(f"{path}/sweep.yml")
    t0 = time.perf_counter()
    if "://" not in path and not tune.Tuner.can_restore(path) and any(Path(path).glob("*/config.json")):
        raise ValueError(
            f"{path} holds training runs that are not a Ray Tune sweep (--engine local or python -m train.experiment "
            "wrote them); continue them with --engine local, or give the Ray sweep another name or --storage"
        )
    if tune.Tuner.can_restore(path):
        if saved is not None and yaml.safe_load(saved) != spec.to_dict():
            raise ValueError(
                f"{path} holds a sweep named {spec.name!r} with another definition; give the new one another "
                "name, or delete that folder to start again"
            )
        print(f"resuming the sweep in {path} (finished trials are kept)", flush=True)
        tuner = tune.Tuner.restore(path, trainable, resume_unfinished=True, resume_errored=True)
    else:
        _write_text(f"{path}/sweep.yml", yaml.safe_dump(spec.to_dict(), sort_keys=False))

        def dirname(trial: Any) -> str:
            return spec.folder_name(trial.config, trial.trial_id)

        tuner = tune.Tuner(
            trainable,
            param_space=_param_space(spec),
            tune_config=tune.TuneConfig(
                metric=spec.metric,
                mode=spec.mode,
                scheduler=_scheduler(spec),
                num_samples=spec.num_samples,
                max_concurrent_trials=max_concurrent or None,
                trial_dirname_creator=dirname,
            ),
            run_config=tune.RunConfig(
                name=spec.name,
                storage_path=storage,
                verbose=verbose,
                sync_config=tune.SyncConfig(sync_artifacts=True),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
            ),
        )
    results = tuner.fit()
    wall = time.perf_counter() - t0
    rows = [_trial_row(results[i]) for i in range(len(results))]
    _write_summary(path, spec, rows, wall)
    if any(r["status"] != "finished" and r["status"] != "stopped early" for r in rows):
        print(f"some trials did not finish; run the same command again to resume them ({path})", flush=True)
    return Path(path) if "://" not in path else path


def _trial_row(result: Any) -> dict[str, Any]:
    """A trial's line in the sweep summary: finished (its run wrote ``summary.json``), stopped
    early (Tune ended it before that: a scheduler), error, or unfinished (interrupted, paused)."""
    metrics = result.metrics or {}
    folder = str(result.path).rstrip("/").rsplit("/", 1)[-1]
    try:  # through the result's own file system: the storage may be a bucket
        with result.filesystem.open_input_stream(f"{result.path}/summary.json") as f:
            summary: str | None = f.read().decode()
    except (FileNotFoundError, OSError):
        summary = None
    if summary is not None:
        metrics = {**metrics, "timesteps": json.loads(summary)["timesteps"]}
    if result.error is not None:
        status = "error"
    elif summary is not None:
        status = "finished"
    elif metrics.get("done"):  # Tune ended it (a scheduler), not an interrupt
        status = "stopped early"
    else:
        status = "unfinished"
    config = {k: v for k, v in (result.config or {}).items()}
    return {"trial": folder, "status": status, **config, "timesteps": metrics.get("timesteps"),
            "validations": metrics.get("training_iteration"), "best_score": metrics.get("best_score"),
            "last_score": metrics.get("score"), "error": str(result.error) if result.error else ""}  # fmt: skip


def _fs(path: str) -> tuple[Any, str]:
    import pyarrow.fs

    return pyarrow.fs.FileSystem.from_uri(path) if "://" in path else (pyarrow.fs.LocalFileSystem(), path)


def _read_text(path: str) -> str | None:
    if "://" not in path:
        return Path(path).read_text() if Path(path).is_file() else None
    fs, p = _fs(path)
    try:
        with fs.open_input_stream(p) as f:
            return f.read().decode()
    except (FileNotFoundError, OSError):
        return None


def _write_text(path: str, text: str) -> None:
    if "://" not in path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text)
        return
    fs, p = _fs(path)
    fs.create_dir(p.rsplit("/", 1)[0], recursive=True)
    with fs.open_output_stream(p) as f:
        f.write(text.encode())


def _fmt(value: Any, score: bool = False) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3f}" if score else f"{value:.4g}"
    return "-" if value is None else str(value)


def _write_summary(path: str, spec: SweepSpec, rows: list[dict[str, Any]], wall: float) -> None:
    """``sweep.json`` and ``sweep.md``; ``calls`` lists the wall time of every call that ran the
    sweep (an interrupted and resumed sweep has several), ``wall_time_s`` is their sum."""
    previous = json.loads(_read_text(f"{path}/sweep.json") or "{}")
    calls = previous.get("calls") or ([{"wall_time_s": previous["wall_time_s"]}] if "wall_time_s" in previous else [])
    calls.append({"wall_time_s": round(wall, 1), "ended": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    wall = sum(c["wall_time_s"] for c in calls)
    record = {"sweep": spec.name, "wall_time_s": round(wall, 1), "calls": calls, "metric": spec.metric,
              "mode": spec.mode, "trials": rows}  # fmt: skip
    _write_text(f"{path}/sweep.json", json.dumps(record, indent=1, default=str))
    cols = ["trial", "status", *[k for k in spec.search], "timesteps", "validations", "best_score", "last_score"]
    lines = [f"# Sweep {spec.name}", "",
             f"{len(rows)} trials; wall time {wall:.0f} s over {len(calls)} call(s). Scores: validation ITAE / the base's "
             "(from scratch: / PID's), lower is better; `best_score` is the run's `best` checkpoint's.", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]  # fmt: skip
    lines += [
        "| " + " | ".join(_fmt(r.get(c), c.endswith("score")) for c in cols) + " |"
        for r in sorted(rows, key=lambda r: r["trial"])
    ]
    _write_text(f"{path}/sweep.md", "\n".join(lines) + "\n")
    print("\n".join(lines[4:]), flush=True)


def local_command(spec: SweepSpec, config: dict[str, Any], run: Path) -> list[str]:
    """The ``python -m train`` command of one grid trial (resuming a run with ``checkpoints/latest``)."""
    if (run / "checkpoints" / "latest" / "checkpoint.json").is_file():
        return [sys.executable, "-m", "train", "--resume", str(run), "--no-progress"]
    if run.exists():  # crashed before its first checkpoint: keep it aside, start again
        run.rename(run.with_name(f"{run.name}.failed-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"))
    cfg = _train_config(spec, config, run, inside=False)
    args = [sys.executable, "-m", "train", "--out", cfg.out, "--name", cfg.name, "--no-progress"]
    defaults = type(cfg)()
    for key, value in asdict(cfg).items():
        if key in ("out", "name", "progress") or value == getattr(defaults, key):
            continue
        flag = "--" + key.replace("_", "-")
        args += [flag, *map(str, value)] if isinstance(value, (list, tuple)) else [flag, str(value)]
    return args


def _run_env(jobs: int) -> dict[str, str]:
    """A local run's environment: the sweep's pid (``child_env``) and its share of the cores for
    numba's parallel kernels, which otherwise start a thread per core in each of ``jobs`` runs.
    Measured with two PPO runs from scratch on 2 cores: 2 threads each, 14.9k and 5.4k agent
    steps/s; one thread for the run started second, 14.0k and 17.4k. A ``NUMBA_NUM_THREADS``
    of the caller's is kept."""
    env = child_env()
    env.setdefault("NUMBA_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    return env


def run_local(spec: SweepSpec, storage: str = "runs/sweeps", jobs: int = 2) -> Path:
    """Run (or continue) a grid sweep as ``python -m train`` processes, ``jobs`` at a time; a
    finished run (``summary.json``) is skipped, an unfinished one resumed; each run's output goes
    to ``<run>.log`` beside it."""
    if not spec.grid_only:
        raise ValueError(f"sweep {spec.name!r} samples or schedules trials: run it with --engine ray ({RAY_EXTRA})")
    if not spec.named_by_run:
        raise ValueError(f"sweep {spec.name!r} searches hyperparameters: run it with --engine ray ({RAY_EXTRA})")
    if not (isinstance(jobs, int) and jobs >= 1):  # 0 started nothing and waited for ever
        raise ValueError(f"jobs (runs at a time) must be an integer >= 1, got {jobs!r}")
    path = Path(storage) / spec.name
    path.mkdir(parents=True, exist_ok=True)
    todo = [c for c in spec.grid() if not (path / spec.folder_name(c) / "summary.json").is_file()]
    running: list[tuple[str, subprocess.Popen[bytes], float]] = []
    failed = []
    t0 = time.perf_counter()
    try:
        with sigterm_as_interrupt():
            while todo or running:
                while todo and len(running) < jobs:
                    config = todo.pop(0)
                    name = spec.folder_name(config)
                    with (path / f"{name}.log").open("a") as log:
                        cmd = local_command(spec, config, path / name)
                        # A sweep killed by SIGKILL (no handler runs) still stops its runs: each
                        # is given the sweep's pid, watches it (train.main: die_with_parent) and
                        # on its end saves and stops, as after a kill passed on (_stop_runs).
                        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_run_env(jobs))
                    running.append((name, proc, time.perf_counter()))
                    print(f"started {name}", flush=True)
                time.sleep(2.0)
                for item in list(running):
                    name, proc, start = item
                    if proc.poll() is not None:
                        running.remove(item)
                        if proc.returncode != 0:
                            failed.append(name)
                        status = "done" if proc.returncode == 0 else f"FAILED (exit {proc.returncode})"
                        print(f"{status}: {name} in {time.perf_counter() - start:.0f} s", flush=True)
    except KeyboardInterrupt as e:
        _stop_runs([proc for _, proc, _ in running], forward=isinstance(e, Terminated))
        print(f"\ninterrupted; the running runs saved their checkpoints. Continue with the same command: "
              f"finished runs are kept, the others resume (runs in {path})", flush=True)  # fmt: skip
        raise
    print(f"sweep finished in {time.perf_counter() - t0:.0f} s; runs in {path}")
    if failed:
        raise RuntimeError(f"failed runs (see their .log files in {path}): {failed}")
    return path


def _stop_runs(procs: list[subprocess.Popen[bytes]], forward: bool, save_time: float = 300.0) -> None:
    """Stop the sweep's ``python -m train`` processes so that each saves its checkpoint: pass a
    kill on at once (``forward``); after a Ctrl-C, which the whole process group received, give
    them a few seconds to stop by themselves first (a second signal would cut their save short)."""
    deadline = time.monotonic() + (0.0 if forward else 10.0)
    while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
        time.sleep(0.2)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)  # python -m train saves on SIGTERM like on Ctrl-C
    for p in procs:
        try:
            p.wait(save_time)
        except subprocess.TimeoutExpired:
            p.kill()


def main(argv: list[str] | None = None) -> Path | str:
    p = argparse.ArgumentParser(prog="python -m train.sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("config", help="a sweep file (agents/sweeps/*.yml)")
    p.add_argument("--storage", default="runs/sweeps", help="where sweeps go: a folder or a URI Tune can write")
    p.add_argument("--engine", choices=["ray", "local"], default="ray")
    p.add_argument("--address", default=None, help="a Ray cluster to attach to ('auto': the one on this machine)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a Ray started here (default: all cores)")
    p.add_argument("--max-concurrent", type=int, default=0, help="trials at once (0: as many as the CPUs allow)")
    p.add_argument("--jobs", type=int, default=2, help="--engine local: runs at a time")
    a = p.parse_args(argv)
    for action in p._actions:  # which options were given, whatever their values
        action.default = argparse.SUPPRESS
    given = set(vars(p.parse_args(argv)))
    ray_only = sorted(given & {"address", "num_cpus", "max_concurrent"})
    if a.engine == "local" and ray_only:
        p.error(f"{', '.join('--' + k.replace('_', '-') for k in ray_only)} needs --engine ray")
    if a.engine == "ray" and "jobs" in given:
        p.error("--jobs is for --engine local; with Ray, --max-concurrent caps the trials at once")
    if a.address and "num_cpus" in given:
        p.error("--num-cpus sizes a Ray started here; a cluster (--address) has its own CPUs")
    for key, low in (("jobs", 1), ("num_cpus", 1), ("max_concurrent", 0)):
        if getattr(a, key) is not None and getattr(a, key) < low:
            p.error(f"--{key.replace('_', '-')} must be >= {low}, got {getattr(a, key)}")
    try:
        spec = load_sweep(a.config)
        if a.engine == "local":
            return run_local(spec, a.storage, a.jobs)
        return run_sweep(spec, a.storage, a.address, a.num_cpus, a.max_concurrent)
    except (FileNotFoundError, ValueError, ImportError, RuntimeError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
