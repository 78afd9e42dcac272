"""Train a residual PPO or SAC agent on top of a fixed controller.

    python -m train --algo sac --base npftc --timesteps 100000 --seed 0
    python -m train --resume runs/train/sac-npftc-seed0-20261213-230000          # continue a run

Each run gets a folder ``<out>/<algo>-<base>-seed<seed>-<UTC time>/`` with

- ``config.json``: every setting, the hyperparameters used and the package version;
- ``hyperparams.yml``: the hyperparameter entry in RL Baselines3 Zoo's format;
- ``checkpoints/latest`` (with SAC's replay buffer, for ``--resume``) and ``checkpoints/step_<n>`` (a run resumes
  from one copied over latest);
- ``best``: the checkpoint with the best validation score (below), ``final``: the last one;
- ``evaluations.csv``: one row per validation, with training throughput;
- ``tb/``: tensorboard logs (``tensorboard --logdir runs/train``).

Validation runs the deterministic agent every ``--eval-freq`` agent steps on held-out fault
schedules 900 to 900 + ``--eval-episodes`` - 1 of ``heldout-faults`` (evaluation uses 0-99, so
model selection never sees the test schedules), in the training setting. The score is the mean
over channels of ITAE / (the base controller's ITAE) on the same schedules; a candidate
qualifies for ``best`` only if no more of its episodes fail than the base's and no channel's
control energy is more than ``--energy-margin`` (10 %) above the base controller's. The first validation (step 0) is the
base controller itself, since the residual starts at zero, so ``best`` is never worse than the
base on the validation schedules.

From scratch (``--base none``): the agent's action is the env's action (``beta`` 1 on every
channel unless given, held for ``--agent-period`` control steps like a residual), there is no base
to start from, and the score is the same ratio against PID (the benchmark's 0 point,
``quad_ftc_gym.benchmark``); ``best`` is the validation with the fewest failed episodes, then the
longest mean time flown, then the lowest score (an early crash has a small ITAE: among failing
candidates the score alone would pick the one that crashes first).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from agents.checkpoint import ResidualSpec, read_checkpoint
from quad_ftc_gym._interrupt import sigterm_as_interrupt
from quad_ftc_gym._orphan import die_with_parent, parent_from_env
from quad_ftc_gym.residual import DEFAULT_AGENT_PERIOD, DEFAULT_BETA, VALIDATION_START, validation_metrics
from quad_ftc_gym.settings import setting_names

__all__ = ["TrainConfig", "main", "parse_args", "train", "validation_metrics"]

ENERGY_MARGIN = 0.10
#: Residual scale of an agent without a base (``--base none``): the whole action range.
SCRATCH_BETA = (1.0, 1.0, 1.0, 1.0)
#: The hyperparameters of the learning task (``--interface``), one file per algorithm.
LEARN_HYPERPARAMS = Path(__file__).parents[1] / "agents" / "hyperparams" / "learn"
#: What a from-scratch agent's validation score is measured against.
SCRATCH_REFERENCE = "pid"


def scratch_rank(failures: float, survival: float, score: float) -> tuple[float, float, float]:
    """Model selection without a base (``--base none``), lower is better: the fewest failed
    validation episodes, then the longest mean flight, then the lowest score (an early crash has a
    small ITAE: among failing candidates the score alone would pick the one that crashes first)."""
    return (failures, -survival, score)


#: ``on_validation(row, run)``: a validation's ``evaluations.csv`` row and the run folder.
OnValidation = Callable[[dict[str, Any], Path], None]


@dataclass
class TrainConfig:
    algo: str = "sac"
    base: str = "npftc"
    scenario: str = "random-faults"
    setting: str = "digital"
    timesteps: int | None = None
    """Agent steps in total (default: the hyperparameter file's n_timesteps)."""
    seed: int = 0
    n_envs: int | None = None
    """Sub-envs (default: the hyperparameter file's n_envs)."""
    agent_period: int = DEFAULT_AGENT_PERIOD
    beta: tuple[float, ...] = DEFAULT_BETA
    n_substeps: int = 1
    """RK4 substeps per control step while training (1 is accurate to ~4e-9 m, docs/integration.md)."""
    hyperparams: str | None = None
    eval_freq: int = 20_000
    eval_episodes: int = 8
    checkpoint_freq: int = 50_000
    energy_margin: float = ENERGY_MARGIN
    threads: int = 1
    out: str = "runs/train"
    name: str | None = None
    progress: bool = True
    interface: str | None = None
    """From scratch on the learning interface of this name (``quad_ftc_gym.interface.INTERFACES``:
    ctbr, hover, raw; needs ``--base none``), or None: the residual task on v0's action box."""
    episodes: str = "explore"
    """Training episodes on the learning interface (``quad_ftc_gym.interface.EPISODES``)."""

    def validate(self) -> None:
        from agents.residual import ALGOS
        from quad_ftc_gym.controllers import BASES
        from quad_ftc_gym.scenarios import scenario_names

        ints = ("seed", "eval_freq", "eval_episodes", "checkpoint_freq", "threads", "agent_period", "n_substeps")
        for key in (*ints, "timesteps", "n_envs"):  # argparse gives ints; a sweep file or a caller may not
            value = getattr(self, key)
            if (isinstance(value, bool) or not isinstance(value, int)) and not (value is None and key not in ints):
                raise ValueError(f"--{key.replace('_', '-')} must be an integer, got {value!r}")
        if not (isinstance(self.energy_margin, (int, float)) and not isinstance(self.energy_margin, bool)):
            raise ValueError(f"--energy-margin must be a number, got {self.energy_margin!r}")
        from quad_ftc_gym.interface import EPISODES, INTERFACES

        if self.interface is not None:
            if self.interface not in INTERFACES:
                raise ValueError(f"unknown interface {self.interface!r}; valid: {sorted(INTERFACES)}")
            if self.base != "none":
                raise ValueError(f"--interface trains from scratch: give --base none, not --base {self.base}")
            if INTERFACES[self.interface].privileged and self.algo != "ppo":
                raise ValueError(f"--interface {self.interface} has privileged entries for an asymmetric critic, which "
                                 "only PPO has here (agents.policies); use --algo ppo or an interface without them")  # fmt: skip
        if self.episodes not in EPISODES:
            raise ValueError(f"unknown training episodes {self.episodes!r}; valid: {sorted(EPISODES)}")
        if self.interface is not None and self.hyperparams is None:  # the learning task's own files
            self.hyperparams = str(LEARN_HYPERPARAMS / f"{self.algo}.yml")
        for key in ("algo", "base", "scenario", "setting"):
            if not isinstance(getattr(self, key), str):
                raise ValueError(f"--{key} must be a name, got {getattr(self, key)!r}")
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {sorted(ALGOS)}")
        if self.base == "baseline":
            self.base = "pid"
        if self.base == "none" and tuple(self.beta) == DEFAULT_BETA:
            self.beta = SCRATCH_BETA
        if self.base not in BASES:
            raise ValueError(f"unknown base controller {self.base!r}; valid: {sorted(BASES)} or 'baseline'")
        if self.scenario not in scenario_names():
            raise ValueError(f"unknown scenario {self.scenario!r}; valid scenarios: {scenario_names()}")
        if self.setting not in setting_names():
            raise ValueError(f"unknown setting {self.setting!r}; valid settings: {setting_names()}")
        if not (0 <= self.seed < 2**32):  # what numpy and SB3 can seed with
            raise ValueError(f"--seed must be in [0, 2**32 - 1], got {self.seed}")
        for key in ("eval_freq", "eval_episodes", "checkpoint_freq", "threads", "agent_period", "n_substeps"):
            if getattr(self, key) < 1:
                raise ValueError(f"--{key.replace('_', '-')} must be >= 1, got {getattr(self, key)}")
        if self.eval_episodes > 1000 - VALIDATION_START:
            raise ValueError(
                f"--eval-episodes must be <= {1000 - VALIDATION_START} (validation uses held-out schedules "
                f"{VALIDATION_START}-999), got {self.eval_episodes}"
            )
        if self.timesteps is not None and self.timesteps < 1:
            raise ValueError(f"--timesteps must be >= 1, got {self.timesteps}")
        if self.n_envs is not None and self.n_envs < 1:
            raise ValueError(f"--n-envs must be >= 1, got {self.n_envs}")
        if not (0 <= self.energy_margin < math.inf):
            raise ValueError(f"--energy-margin must be >= 0, got {self.energy_margin}")
        self.spec()  # beta and the rest of what the agent sits on

    def spec(self) -> ResidualSpec:
        """What the agent sits on (validated by :class:`ResidualSpec`)."""
        from quad_ftc_gym.interface import make_interface

        interface = None if self.interface is None else make_interface(self.interface)
        return ResidualSpec(self.algo, self.base, self.beta, self.agent_period, self.scenario, self.setting,
                            self.n_substeps, interface)  # fmt: skip


def parse_args(argv: list[str] | None = None) -> tuple[TrainConfig, Path | None]:
    d = TrainConfig()
    p = argparse.ArgumentParser(
        prog="python -m train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--algo", choices=["ppo", "sac"], default=d.algo)
    p.add_argument(
        "--base",
        default=d.base,
        help="a fixed controller (npftc, nsmpdc, pid or 'baseline', ...) or 'none' (from scratch)",
    )
    p.add_argument("--scenario", default=d.scenario, help="training scenario (default random-faults)")
    p.add_argument("--setting", choices=setting_names(), default=d.setting)
    p.add_argument("--timesteps", type=int, default=None, help="agent steps (default: from the hyperparameters)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--agent-period", type=int, default=d.agent_period, help="control steps per agent decision")
    p.add_argument("--beta", type=float, nargs=4, default=list(d.beta), metavar=("Z", "PHI", "THETA", "PSI"))
    p.add_argument("--n-substeps", type=int, default=d.n_substeps)
    p.add_argument("--hyperparams", default=None, help="Zoo-format YAML file (default agents/hyperparams/<algo>.yml)")
    p.add_argument("--eval-freq", type=int, default=d.eval_freq, help="agent steps between validations")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    p.add_argument("--checkpoint-freq", type=int, default=d.checkpoint_freq)
    p.add_argument("--energy-margin", type=float, default=d.energy_margin)
    p.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads (1: fastest for small MLPs)")
    p.add_argument("--out", default=d.out)
    p.add_argument("--name", default=None, help="run folder name (default <algo>-<base>-seed<seed>-<time>)")
    p.add_argument("--interface", default=None, help="from scratch on the learning interface (ctbr, hover, raw; "
                   "with --base none; default: the residual task)")  # fmt: skip
    p.add_argument("--episodes", default=d.episodes, help="training episodes on the learning interface "
                   "(explore, explore-curriculum, benchmark)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                   help="continue the run in RUN_DIR from checkpoints/latest with the run's own config.json "
                        "(no other options but --timesteps, a new total, and --no-progress)")  # fmt: skip
    a = p.parse_args(argv)
    if a.resume is not None:  # the run's own config; --timesteps may raise the total
        for action in p._actions:  # which options were given, whatever their values
            action.default = argparse.SUPPRESS
        ignored = sorted(set(vars(p.parse_args(argv))) - {"resume", "timesteps", "no_progress"})
        if ignored:
            p.error(f"--resume continues a run with its own config.json; {', '.join('--' + k.replace('_', '-') for k in ignored)} "
                    "cannot change it (only --timesteps, a new total, and --no-progress can be given with --resume)")  # fmt: skip
        if a.timesteps is not None and a.timesteps < 1:
            p.error(f"--timesteps must be >= 1, got {a.timesteps}")
        return TrainConfig(timesteps=a.timesteps, progress=not a.no_progress), a.resume
    cfg = TrainConfig(
        a.algo, a.base, a.scenario, a.setting, a.timesteps, a.seed, a.n_envs, a.agent_period, tuple(a.beta),
        a.n_substeps, a.hyperparams, a.eval_freq, a.eval_episodes, a.checkpoint_freq, a.energy_margin, a.threads,
        a.out, a.name, not a.no_progress, a.interface, a.episodes,
    )  # fmt: skip
    try:
        cfg.validate()
    except ValueError as e:
        p.error(str(e))
    return cfg, None


# ------------------------------------------------------------------------------------------------
def _json_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, type):
        return f"{obj.__module__}.{obj.__qualname__}"
    return obj


def _callback(
    run: Path, cfg: TrainConfig, spec: Any, state: dict[str, Any], total: int, on_validation: OnValidation | None
) -> Any:
    """Validation, checkpoints, best model, throughput and the progress bar, as one SB3 callback;
    ``on_validation(row, run)`` after each validation, once ``checkpoints/latest`` holds it."""
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.residual import live_policy, save_checkpoint
    from quad_ftc_gym.controllers import CONTROLLERS
    from quad_ftc_gym.scenarios import make_scenario

    val_scen = make_scenario("heldout-faults", spec.setting).replace(n_substeps=spec.n_substeps)
    scratch = spec.base == "none"
    indices = list(range(VALIDATION_START, VALIDATION_START + cfg.eval_episodes))
    csv_path = run / "evaluations.csv"

    class TrainCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, initial=self.num_timesteps, unit="step", desc=run.name,
                            disable=not cfg.progress, mininterval=1.0, smoothing=0.05)  # fmt: skip
            self.t_start = time.perf_counter()
            self.steps_start = self.num_timesteps
            self.last_eval = state.get("last_eval", -1)
            self.last_ckpt = self.num_timesteps
            self.validation_time = 0.0
            if self.last_eval < 0:
                self._validate()

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.bar.n)
            if self.num_timesteps - self.last_eval >= cfg.eval_freq:
                self._validate()
            if self.num_timesteps - self.last_ckpt >= cfg.checkpoint_freq:  # with the state: resumable over latest
                save_checkpoint(run / "checkpoints" / f"step_{self.num_timesteps}", self.model, self._vecnorm(), spec,
                                extra=self.train_state())  # fmt: skip
                self.last_ckpt = self.num_timesteps
            return True

        def _on_training_end(self) -> None:
            self.bar.n = self.num_timesteps
            self.bar.close()

        def _vecnorm(self) -> Any:
            return self.model.get_vec_normalize_env()

        def throughput(self) -> float:
            """Agent steps per second of training (rollouts and updates, validation excluded);
            0 before the first step."""
            wall = time.perf_counter() - self.t_start - self.validation_time
            steps = self.num_timesteps - self.steps_start
            return steps / wall if steps > 0 and wall > 0 else 0.0

        def train_state(self) -> dict[str, Any]:
            """What a resume needs besides the agent (the validation record), as checkpoint.json extras."""
            return {"train_state": {**state, "wall_time": state["wall_time"] + self.elapsed()}}

        def save_latest(self) -> None:
            save_checkpoint(run / "checkpoints" / "latest", self.model, self._vecnorm(), spec, replay_buffer=True,
                            extra=self.train_state())  # fmt: skip

        def elapsed(self) -> float:
            return time.perf_counter() - self.t_start

        def _validate(self) -> None:
            fps = self.throughput()  # before this validation's own time
            t0 = time.perf_counter()
            m = validation_metrics(live_policy(self.model, self._vecnorm(), spec, val_scen), val_scen, indices)
            if "base_itae" not in state:
                # step 0: the zero residual is the base controller; from scratch, PID is measured
                ref = m
                if scratch:
                    ref = validation_metrics(CONTROLLERS[SCRATCH_REFERENCE].for_scenario(val_scen), val_scen, indices)
                state["base_itae"] = ref["itae"].tolist()
                state["base_energy"] = ref["energy"].tolist()
                state["base_failures"] = int(ref["failures"])
            ratio = m["itae"] / np.asarray(state["base_itae"])
            energy_ratio = m["energy"] / np.asarray(state["base_energy"])
            score = float(ratio.mean())
            if scratch:  # nothing to stay close to: the fewest failures, the longest flight, the lowest score
                ok = True
                rank = scratch_rank(m["failures"], m["survival"], score)
                best = rank < scratch_rank(state.get("best_failures", math.inf), state.get("best_survival", -math.inf),
                                           state.get("best_score", math.inf))  # fmt: skip
            else:
                ok = m["failures"] <= state["base_failures"] and bool(np.all(energy_ratio <= 1.0 + cfg.energy_margin))
                best = ok and score < state.get("best_score", math.inf)
            if best:  # the state records a best score only once its checkpoint exists
                save_checkpoint(run / "best", self.model, self._vecnorm(), spec,
                                extra={"validation": {"score": score, "itae_ratio": ratio.tolist(),
                                                      "failures": int(m["failures"]), "survival": m["survival"]}})  # fmt: skip
                state["best_score"] = score
                state["best_failures"] = int(m["failures"])
                state["best_survival"] = m["survival"]
                state["best_step"] = int(self.num_timesteps)
            val_s = time.perf_counter() - t0
            self.validation_time += val_s
            row = {
                "step": int(self.num_timesteps),
                "wall_time": round(state["wall_time"] + self.elapsed(), 2),
                "score": score,
                **{f"itae_{c}": float(v) for c, v in zip(("z", "phi", "theta", "psi"), m["itae"])},
                **{f"energy_ratio_{c}": float(v) for c, v in zip(("z", "phi", "theta", "psi"), energy_ratio)},
                "failures": int(m["failures"]),
                "survival_s": round(m["survival"], 3),
                "qualifies": ok,
                "best": best,
                "agent_steps_per_s": round(fps, 1),
                "control_steps_per_s": round(fps * spec.agent_period, 1),
                "validation_s": round(val_s, 2),
            }
            new = not csv_path.exists()
            with csv_path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)
            for key in ("score", "failures", "agent_steps_per_s"):
                self.logger.record(f"validation/{key}", row[key])
            self.logger.dump(self.num_timesteps)  # SAC dumps only at episode ends: write these now
            self.last_eval = state["last_eval"] = int(self.num_timesteps)
            # latest follows every validation, so best/, the CSV and latest never disagree on resume
            self.save_latest()
            if on_validation is not None:
                on_validation(row, run)
            self.bar.set_postfix(score=f"{score:.3f}", best=f"{state.get('best_score', math.nan):.3f}")

    return TrainCallback()


def _reconcile(run: Path, state: dict[str, Any], step: int) -> dict[str, Any]:
    """Make a resumed run's record agree with ``checkpoints/latest`` (at ``step``): drop
    evaluations.csv rows written after it, and keep the best score of ``best/`` if that checkpoint
    is newer than the state saved in latest (a crash between the two saves)."""
    csv_path = run / "evaluations.csv"
    if csv_path.is_file():
        with csv_path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        keep = [r for r in rows if int(r["step"]) <= step]
        if len(keep) < len(rows) and rows:
            with csv_path.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(keep)
    best = run / "best" / "checkpoint.json"
    if best.is_file():
        meta = json.loads(best.read_text())
        val = meta.get("validation", {})
        score = val.get("score")
        if score is not None and int(meta["num_timesteps"]) > state.get("best_step", -1):
            state["best_score"], state["best_step"] = score, int(meta["num_timesteps"])
            for key in ("failures", "survival"):
                if key in val:
                    state[f"best_{key}"] = val[key]
    return state


def _resume_hint(run: Path, algo: str) -> str:
    """What to do when ``run``'s checkpoints/latest cannot be resumed from: copy an intact earlier
    checkpoint that keeps the training state over it, or start a new run."""

    def resumable(path: Path) -> bool:
        try:
            return "train_state" in read_checkpoint(path)[2]
        except (FileNotFoundError, ValueError):
            return False

    ckpts = run / "checkpoints"
    found = [p for p in ckpts.glob("step_*") if p.name.removeprefix("step_").isdigit()]
    steps = [p for p in sorted(found, key=lambda p: int(p.name.removeprefix("step_"))) if resumable(p)]
    if not steps:
        return "Start a new run (python -m train with another --name)"
    latest = ckpts / "latest"
    buffer = " (SAC's replay buffer, which only latest keeps, starts again empty)" if algo == "sac" else ""
    return (
        f"To resume from an earlier checkpoint ({', '.join(p.name for p in steps)}), copy it over checkpoints/latest "
        f"(rm -rf {latest} && cp -r {steps[-1]} {latest}){buffer}, or start a new run (another --name)"
    )


def _last_throughput(run: Path) -> float:
    """The training throughput of ``run``'s last validation (``evaluations.csv``), 0 if none."""
    try:
        with (run / "evaluations.csv").open(newline="") as f:
            last = list(csv.DictReader(f))[-1]
        return float(last["agent_steps_per_s"])
    except (FileNotFoundError, IndexError, KeyError, ValueError):
        return 0.0


def _run_folder(cfg: TrainConfig, run_dir: Path | None = None) -> Path:
    """A new run's folder, refused if it holds a run; :func:`train` makes it once the agent is built."""
    if run_dir is not None:  # a folder made for the run (a Ray Tune trial's): fine unless it holds a run
        if (run_dir / "config.json").exists():
            raise FileExistsError(f"{run_dir} holds a run already; continue it with --resume {run_dir}")
        return run_dir
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    from train.sweep import learning_task_name

    task = cfg.base if cfg.interface is None else learning_task_name(cfg.interface, cfg.episodes, cfg.setting)
    run = Path(cfg.out) / (cfg.name or f"{cfg.algo}-{task}-seed{cfg.seed}-{stamp}")
    if run.exists():
        raise FileExistsError(f"run folder {run} exists; continue it with --resume {run} or pick another --name")
    return run


def train(
    cfg: TrainConfig,
    resume: Path | None = None,
    on_validation: OnValidation | None = None,
    run_dir: Path | None = None,
) -> Path:
    """Train (or continue) a run; returns its folder. ``on_validation(row, run)`` is called after
    every validation with its ``evaluations.csv`` row, once ``checkpoints/latest`` holds that step
    (``train.sweep`` reports it to Ray Tune). ``run_dir``: a new run's folder, which may exist
    if empty (default ``<out>/<name>``)."""
    import torch

    import quad_ftc_gym
    from agents.hyperparams import load_hyperparams
    from agents.residual import ALGOS, build_agent, make_train_env, save_checkpoint

    asked = cfg.timesteps  # with resume: a new total, or None (the run's own)
    if resume is not None:
        config_file = resume / "config.json"
        if not config_file.is_file():
            raise FileNotFoundError(f"{resume} is not a training run folder (no config.json)")
        try:
            saved = json.loads(config_file.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(
                f"corrupt run {resume}: config.json is not valid JSON ({e}); restore it, or start a new run"
            ) from None
        override = {"progress": cfg.progress, **({"timesteps": cfg.timesteps} if cfg.timesteps else {})}
        try:
            cfg = TrainConfig(**{**saved["config"], "beta": tuple(saved["config"]["beta"]), **override})
            hp = load_hyperparams(cfg.algo, resume / "hyperparams.yml")
        except Exception as e:  # a config.json without a key, with an unknown one, or a hyperparams.yml cut short
            raise ValueError(
                f"corrupt run {resume}: its config.json or hyperparams.yml cannot be read ({type(e).__name__}: {e}); "
                "restore them, or start a new run"
            ) from e
        run = resume
    else:
        cfg.validate()
        hp = load_hyperparams(cfg.algo, cfg.hyperparams)
        run = _run_folder(cfg, run_dir)
    torch.set_num_threads(cfg.threads)
    n_envs = int(cfg.n_envs or hp.get("n_envs", 8))
    total = int(cfg.timesteps or hp.get("n_timesteps", 100_000))
    spec = cfg.spec()
    env = make_train_env(spec, n_envs, hp.get("normalize", {}), episodes=cfg.episodes)

    if resume is None:  # the folder is made only once the agent is: bad input leaves nothing behind
        try:  # what load_hyperparams cannot see: values that are wrong together (SB3's own checks)
            actor_dim = None if spec.interface is None else spec.interface.actor_dim
            model = build_agent(cfg.algo, env, hp, seed=cfg.seed, tensorboard_log=str(run / "tb"), actor_dim=actor_dim)
        except (TypeError, ValueError, AssertionError) as e:
            raise ValueError(
                f"stable-baselines3 refuses the hyperparameters of {cfg.hyperparams or f'agents/hyperparams/{cfg.algo}.yml'} "
                f"({type(e).__name__}: {e})"
            ) from e
        run.mkdir(parents=True, exist_ok=run_dir is not None)
        cfg.n_envs, cfg.timesteps = n_envs, total
        (run / "config.json").write_text(json.dumps(
            {"config": asdict(cfg), "hyperparams": _json_ready(hp), "package_version": quad_ftc_gym.__version__,
             "torch": torch.__version__, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, indent=1))  # fmt: skip
        src = (
            Path(cfg.hyperparams)
            if cfg.hyperparams
            else Path(__file__).parents[1] / "agents" / "hyperparams" / f"{cfg.algo}.yml"
        )
        shutil.copyfile(src, run / "hyperparams.yml")
        state: dict[str, Any] = {"wall_time": 0.0}
    else:
        from stable_baselines3.common.vec_env import VecNormalize

        latest = run / "checkpoints" / "latest"
        if not latest.is_dir():
            raise FileNotFoundError(f"{run} has no checkpoints/latest to resume from. {_resume_hint(run, cfg.algo)}")
        try:  # what evaluation checks (format, spec, the files' hashes), and the training state
            _, latest_spec, meta = read_checkpoint(latest)
            if "train_state" not in meta:
                raise ValueError(f"{latest} has no training state (it was not saved as a run's latest)")
            if latest_spec != spec:
                raise ValueError(f"{latest} is an agent of {latest_spec}, but the run's config.json trains {spec}")
        except (FileNotFoundError, ValueError) as e:
            raise ValueError(f"cannot resume {run}: {e}. {_resume_hint(run, cfg.algo)}") from None
        done = int(meta["num_timesteps"])
        if not asked:  # the run's total, or the steps done if an earlier --resume --timesteps went past it
            total = max(total, done)
        if total < done:  # before anything is written: the run is left as it is
            raise ValueError(
                f"cannot resume {run} to {total} steps: it has trained {done} already (--timesteps is the new "
                f"total, not the steps to add); give --timesteps above {done}"
            )
        if total == done and (run / "summary.json").is_file():
            print(f"{run} has trained its {total} steps already (summary.json); nothing to do. "
                  f"To train on, give a larger total: --resume {run} --timesteps N (N > {total})")  # fmt: skip
            return run
        file = "vecnormalize.pkl"  # the file that fails to load is named (a pickle the hashes do not cover)
        try:
            env = VecNormalize.load(str(latest / file), env.venv)
            file = "model.zip"
            model = ALGOS[cfg.algo].load(latest / file, env=env, device="cpu", tensorboard_log=str(run / "tb"))
            file = "replay_buffer.pkl"
            if (latest / file).is_file() and hasattr(model, "load_replay_buffer"):
                model.load_replay_buffer(latest / file)
        except Exception as e:
            raise ValueError(
                f"cannot resume {run}: checkpoints/latest/{file} cannot be loaded ({type(e).__name__}: {e}). "
                f"{_resume_hint(run, cfg.algo)}"
            ) from e
        state = _reconcile(run, dict(meta["train_state"]), int(model.num_timesteps))
        if spec.interface is not None:  # the curriculum goes on where it was
            env.set_attr("agent_steps", int(model.num_timesteps))
        print(f"resuming {run} at step {model.num_timesteps} of {total}")
    callback = _callback(run, cfg, spec, state, total, on_validation)
    start = int(model.num_timesteps)
    remaining = max(0, total - start)
    try:
        with sigterm_as_interrupt():  # a kill saves like Ctrl-C
            model.learn(remaining, callback=callback, reset_num_timesteps=resume is None, tb_log_name="run")
    except KeyboardInterrupt:
        callback.save_latest()
        print(f"\ninterrupted at step {model.num_timesteps}; saved. Continue with: python -m train --resume {run}")
        raise
    callback.save_latest()
    fps = callback.throughput()
    if model.num_timesteps == start and resume is not None:  # a run cut off after its last step: finish it with
        fps = _last_throughput(run)  # the throughput it trained at, not the 0 of this call, which trained nothing
    state["wall_time"] += callback.elapsed()
    save_checkpoint(run / "final", model, env, spec)
    summary = {
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(state["wall_time"], 1),
        "agent_steps_per_s": round(fps, 1),
        "control_steps_per_s": round(fps * spec.agent_period, 1),
        "best_step": state.get("best_step"),
        "best_score": state.get("best_score"),
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {run}: best validation score {summary['best_score']} at step {summary['best_step']} "
          f"(1.0 = {SCRATCH_REFERENCE if spec.base == 'none' else 'the base controller'}), {summary['agent_steps_per_s']} agent steps/s")  # fmt: skip
    return run


#: Seconds a run whose parent died (a sweep's, killed by SIGKILL) has to save before it ends anyway.
ORPHAN_SAVE_TIME = 300.0


def main(argv: list[str] | None = None) -> Path:
    # Started by a sweep (train.sweep --engine local): save and stop, as on SIGTERM, if it dies.
    die_with_parent(parent_from_env(), signal.SIGTERM, grace=ORPHAN_SAVE_TIME)
    cfg, resume = parse_args(argv)
    try:
        return train(cfg, resume)
    except (FileExistsError, FileNotFoundError, ValueError) as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
