"""Evaluate fixed controllers and trained residual agents: tidy metrics, Table I, figures.

    python -m eval                       # the paper evaluation: NPFTC, NSMPDC, PID and the shipped
                                         # residual agents (checkpoints/); ideal and digital
    python -m eval --policies npftc --scenarios heldout-faults --settings digital --seeds 0 1 2
    python -m eval --policies runs/train/<run>/best --scenarios heldout-faults --heldout 100

A policy is a fixed controller's name or a checkpoint folder written by ``python -m train``. A
residual agent runs only in the setting it was trained in (its control rate), and its base
controller is evaluated with it on the same episodes: ``residual_vs_base.md`` compares the pairs.

Every run writes a new folder ``<out>/<UTC time>[-<tag>]/`` with ``config.json``, ``results.csv``
and ``results.json`` (one row per policy x scenario x setting x episode x channel), ``table.md``
(Table I's layout, the paper's numbers beside ours) and the figures. The folder is assembled under
a hidden temporary name and renamed when complete, so an interrupted run never leaves a partial
folder under a real name and never touches an earlier run.

Ideal setting: ``paper-tracking`` runs the env's fixed 10 us step (within 0.001 % of continuous
time there, docs/integration.md); ``paper-regulation`` (Fig. 2, initial errors up to 1 rad and
1.5 m) runs the continuous-time yardstick, since no fixed step stands for continuous time from
errors that large.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.channels import CHANNELS
from quad_ftc_gym.continuous import simulate_continuous
from quad_ftc_gym.controllers import CONTROLLERS
from quad_ftc_gym.metrics import EPISODE_METRICS, EpisodeSamples, episode_metrics
from quad_ftc_gym.rollout import simulate
from quad_ftc_gym.scenarios import make_scenario, scenario_names
from quad_ftc_gym.settings import make_setting, setting_names

#: Residual agents shipped with the repository (python -m eval includes them by default).
SHIPPED_CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"

#: Table I of the paper (error band 0.01): (convergence time [s], ITAE) per channel and scheme.
PAPER_TABLE_I: dict[tuple[str, str], tuple[float, float]] = {
    ("phi", "npftc"): (1.1548, 0.07193), ("phi", "nsmpdc"): (2.8756, 0.1019),
    ("theta", "npftc"): (1.0113, 0.08151), ("theta", "nsmpdc"): (1.8653, 0.1174),
    ("psi", "npftc"): (0.9275, 0.03104), ("psi", "nsmpdc"): (1.4536, 0.4366),
    ("z", "npftc"): (0.9275, 0.2169), ("z", "nsmpdc"): (1.4536, 1.1460),
}  # fmt: skip

METRICS = tuple(EPISODE_METRICS)  # results.csv columns, in the table's order


def shipped_checkpoints() -> list[str]:
    """The shipped checkpoint folders, if this is a source checkout with the RL extra installed."""
    if not SHIPPED_CHECKPOINTS.is_dir():
        return []
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("note: the shipped residual agents need the rl extra (pip install -e '.[rl]'); skipping them")
        return []
    return [os.path.relpath(p.parent) for p in sorted(SHIPPED_CHECKPOINTS.glob("*/checkpoint.json"))]


@dataclass
class EvalConfig:
    policies: list[str] = field(default_factory=lambda: ["npftc", "nsmpdc", "pid", *shipped_checkpoints()])
    """Fixed controllers by name (quad_ftc_gym.controllers.CONTROLLERS) or checkpoint folders."""
    scenarios: list[str] = field(default_factory=lambda: ["paper-tracking", "paper-regulation"])
    """Registered scenario names."""
    settings: list[str] = field(default_factory=setting_names)
    """Registered setting names (quad_ftc_gym.setting_names(); default: all of them)."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """One episode per seed (and per fixed initial state, for scenarios with a set of them)."""
    heldout: int = 0
    """For heldout-faults: evaluate schedules 0..heldout-1 (paired across policies); 0: one per seed."""
    out: Path = Path("runs/eval")
    """Parent folder of the run folder."""
    tag: str = ""
    """Suffix of the run folder's name."""
    figures: bool = True
    """Write the PNG figures (needs matplotlib: pip install -e '.[plot]')."""
    jobs: int = 0
    """Worker processes (0: one per core for runs of PARALLEL_FROM jobs or more, else 1)."""


def parse_args(argv: list[str] | None = None) -> EvalConfig:
    d = EvalConfig()
    p = argparse.ArgumentParser(
        prog="python -m eval", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--policies", nargs="+", default=d.policies, metavar="NAME_OR_CHECKPOINT")
    p.add_argument("--scenarios", nargs="+", default=d.scenarios, metavar="NAME")
    p.add_argument("--settings", nargs="+", default=d.settings, choices=setting_names())
    p.add_argument("--seeds", nargs="+", type=int, default=d.seeds)
    p.add_argument("--heldout", type=int, default=d.heldout, help="number of held-out schedules (heldout-faults)")
    p.add_argument("--out", type=Path, default=d.out)
    p.add_argument("--tag", default=d.tag)
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--jobs", type=int, default=d.jobs, help="worker processes (default: one per core for large runs)")
    a = p.parse_args(argv)
    cfg = EvalConfig(a.policies, a.scenarios, a.settings, a.seeds, a.heldout, a.out, a.tag, not a.no_figures, a.jobs)
    validate(cfg, p)
    return cfg


def validate(cfg: EvalConfig, parser: argparse.ArgumentParser | None = None) -> None:
    def fail(msg: str) -> None:
        if parser is not None:
            parser.error(msg)
        raise ValueError(msg)

    for name in cfg.policies:
        if name in CONTROLLERS:
            continue
        looks_like_path = os.sep in name or Path(name).exists() or name.endswith(".json")
        if not looks_like_path:
            fail(f"unknown policy {name!r}; valid policies: {sorted(CONTROLLERS)} or a checkpoint folder")
        try:
            ckpt = load_policy_checkpoint(name)
        except (FileNotFoundError, ValueError, ImportError) as e:
            fail(f"policy {name!r}: {e}. Fixed controllers: {sorted(CONTROLLERS)}")
        else:
            if ckpt.spec.base not in cfg.policies:
                cfg.policies.append(ckpt.spec.base)  # compared pairwise with its base
    for name in cfg.scenarios:
        if name not in scenario_names():
            fail(f"unknown scenario {name!r}; valid scenarios: {scenario_names()}")
    if cfg.jobs < 0:
        fail(f"--jobs must be >= 0 (0: automatic), got {cfg.jobs}")
    if not 0 <= cfg.heldout <= 900:
        fail(f"--heldout must be in [0, 900] (schedules 900-999 are the training validation set), got {cfg.heldout}")


_LOADED: dict[str, Any] = {}


def load_policy_checkpoint(path: str) -> Any:
    """A checkpoint policy (cached per path for the run)."""
    if path not in _LOADED:
        try:
            from agents.residual import load_checkpoint
        except ImportError as e:
            raise ImportError(f"checkpoint policies need the rl extra: pip install -e '.[rl]' ({e})") from None
        _LOADED[path] = load_checkpoint(path)
    return _LOADED[path]


def policy_label(name: str) -> str:
    """Table name of a policy: the controller's name, or the checkpoint's folder (with its run's
    name for best/final/latest folders of a training run)."""
    if name in CONTROLLERS:
        return name
    folder = Path(name)
    folder = folder.parent if folder.name == "checkpoint.json" else folder
    folder = folder.resolve()
    if folder.name in ("best", "final", "latest") or folder.name.startswith("step_"):
        parent = folder.parent.parent if folder.parent.name == "checkpoints" else folder.parent
        return f"{parent.name}/{folder.name}"
    return folder.name


def episodes(scenario: str, cfg: EvalConfig) -> list[tuple[int, dict[str, Any]]]:
    """(seed, reset options) of every episode of ``scenario``."""
    scen = make_scenario(scenario)
    if scenario == "heldout-faults" and cfg.heldout > 0:
        return [(k, {"fault_index": k}) for k in range(cfg.heldout)]
    states = getattr(scen.initial_state, "states", None)
    if states is not None and len(states) > 1:
        return [(s, {"initial_index": k}) for s in cfg.seeds for k in range(len(states))]
    return [(s, {"fault_index": s} if scenario == "heldout-faults" else {}) for s in cfg.seeds]


@dataclass
class Run:
    """One policy x scenario x setting: its episodes on a common grid."""

    policy: str
    scenario: str
    setting: str
    t: np.ndarray
    error: np.ndarray  # (E, R, 4)
    state: np.ndarray  # (E, R, 8)
    reference: np.ndarray  # (E, R, 4)
    u: np.ndarray  # (E, R, 4) applied inputs (nan where not recorded)
    saturated: np.ndarray  # (E,) fraction of steps
    reason: list[str]
    end_time: np.ndarray  # (E,)
    windows: list[list[tuple[str, float, float]]]
    episodes: list[tuple[int, dict[str, Any]]]
    wall: float


def skip_reason(policy: str, scenario: str, setting: str) -> str | None:
    """Why a checkpoint policy is not evaluated on ``scenario`` in ``setting`` (None: it is)."""
    if policy in CONTROLLERS:
        return None
    if load_policy_checkpoint(policy).spec.setting != setting:
        return "trained in the other setting (a checkpoint runs only in its training setting)"
    if _yardstick(scenario, setting):
        return f"{setting} paper-regulation runs the continuous-time yardstick, which takes fixed controllers only"
    return None


def _yardstick(scenario: str, setting: str) -> bool:
    """``paper-regulation`` (initial errors up to 1 rad and 1.5 m) in a setting that stands for
    continuous time runs ``simulate_continuous``: no fixed step resolves those transients."""
    return scenario == "paper-regulation" and make_setting(setting).continuous_time


def run_one(policy: str, scenario: str, setting: str, cfg: EvalConfig) -> Run | None:
    """Evaluate one policy on one scenario and setting; None where ``skip_reason`` gives one."""
    if skip_reason(policy, scenario, setting) is not None:
        return None
    scen = make_scenario(scenario, setting)
    eps = episodes(scenario, cfg)
    t0 = time.perf_counter()
    agent = None
    if policy not in CONTROLLERS:
        agent = load_policy_checkpoint(policy).policy(scen, name=policy_label(policy))
    if agent is None and _yardstick(scenario, setting):
        ctrl_cls = CONTROLLERS[policy]
        trajs = [simulate_continuous(ctrl_cls(scen.nominal, scen.control_dt), scen, seed=s, options=o) for s, o in eps]
        t = trajs[0].t
        x = np.stack([tr.x for tr in trajs])
        err = np.stack([tr.error for tr in trajs])
        ref = x[:, :, :4] - err
        u = np.full(err.shape, np.nan)
        sat = np.zeros(len(eps))
        reason = [""] * len(eps)
        end_time = np.full(len(eps), t[-1])
        sched = [make_scenario(scenario).faults.sample(np.random.default_rng(s)) for s, _ in eps]
    else:
        every = max(1, round(1e-4 / scen.control_dt))  # 0.1 ms grid in the ideal setting
        tr = simulate(
            agent if agent is not None else CONTROLLERS[policy](scen.nominal, scen.control_dt),
            scen,
            seeds=[s for s, _ in eps],
            options=[o for _, o in eps],
            record_every=every,
            policy=agent.act if agent is not None else None,
        )
        t = tr.t
        x = tr.state  # the true state and errors, not the observation (a measurement in general)
        err = tr.error
        ref = x[:, :, :4] - err
        u = tr.u_applied
        sat = tr.info[:, 1:, D.I_SAT].mean(axis=1)
        reason = tr.reason
        end_time = tr.end_step * scen.control_dt
        sched = tr.schedules
    return Run(policy_label(policy), scenario, setting, t, err, x, ref, u, sat, reason, end_time,
               [s.windows for s in sched], eps, time.perf_counter() - t0)  # fmt: skip


def metric_rows(run: Run) -> list[dict[str, Any]]:
    """One row per episode and channel: ``EPISODE_METRICS`` on the episode's grid up to its end."""
    rows = []
    for k, (seed, opts) in enumerate(run.episodes):
        end = run.end_time[k]
        keep = run.t <= end + 1e-12
        windows = [(a, b) for _, a, b in run.windows[k]]
        vals = episode_metrics(EpisodeSamples(run.t[keep], run.error[k, keep].T, run.u[k, keep].T, windows))
        for ch, name in enumerate(CHANNELS):
            rows.append({
                "policy": run.policy, "scenario": run.scenario, "setting": run.setting, "seed": seed,
                "episode": k, "options": json.dumps(opts), "channel": name,
                **{m: float(vals[m][ch]) for m in METRICS},
                "saturated_fraction": float(run.saturated[k]), "failed": bool(run.reason[k]),
                "reason": run.reason[k], "end_time": float(end),
            })  # fmt: skip
    return rows


def _setting_order(name: str) -> tuple[int, str]:
    """Registered settings in registry order, any other name after them."""
    names = setting_names()
    return (names.index(name), "") if name in names else (len(names), name)


def table_i(rows: list[dict[str, Any]]) -> str:
    """Table I's layout for paper-tracking: ours per setting beside the paper's numbers."""
    pick = [r for r in rows if r["scenario"] == "paper-tracking"]
    if not pick:
        return "(paper-tracking not evaluated)\n"
    settings = sorted({r["setting"] for r in pick}, key=_setting_order)
    policies = list(dict.fromkeys(r["policy"] for r in pick))
    head = (
        "| state | scheme | " + " | ".join(f"T {s} [s] | ITAE {s}" for s in settings) + " | T paper [s] | ITAE paper |"
    )
    lines = [head, "|---|---|" + "---|---|" * len(settings) + "---|---|"]
    for ch in ("phi", "theta", "psi", "z"):
        for pol in policies:
            cells = []
            for s in settings:
                sel = [r for r in pick if r["channel"] == ch and r["policy"] == pol and r["setting"] == s]
                if not sel:
                    cells.append("- | -")
                    continue
                conv = np.mean([r["convergence_time"] for r in sel])
                it = np.mean([r["itae"] for r in sel])
                cells.append(f"{conv:.4f} | {it:.5f}")
            paper = PAPER_TABLE_I.get((ch, pol))
            ref = f"{paper[0]:.4f} | {paper[1]:.5f}" if paper else "- | -"
            lines.append(f"| {ch} | {pol} | " + " | ".join(cells) + f" | {ref} |")
    note = ("\nConvergence time: first time after which abs(e) <= 0.01 holds until the first fault onset; "
            "ITAE: integral of t abs(e) over the 35 s episode (trapezoid rule). The paper's z rows repeat "
            "its psi convergence times (NOTES section 3).\n")  # fmt: skip
    return "\n".join(lines) + "\n" + note


def monte_carlo(rows: list[dict[str, Any]]) -> str:
    """Mean +- std and worst case over the episodes of every policy x scenario x setting with more
    than one episode. Episodes are paired: every policy ran the same seeds and schedules."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["setting"], r["policy"]), []).append(r)
    lines: list[str] = []
    for (scen, setting, pol), rs in groups.items():
        n = len({r["episode"] for r in rs})
        if n < 2:
            continue
        if not lines:
            lines = ["| scenario | setting | policy | channel | episodes | failed | ITAE mean +- std | ITAE worst "
                     "| T conv mean +- std [s] | max abs(e) in faults, worst | recovery worst [s] | energy mean |",
                     "|---|---|---|---|--:|--:|---|--:|---|--:|--:|--:|"]  # fmt: skip
        for ch in CHANNELS:
            sel = [r for r in rs if r["channel"] == ch]
            ok = [r for r in sel if not r["failed"]]

            def stat(key: str, pool: list[dict[str, Any]] = ok) -> np.ndarray:
                return np.array([r[key] for r in pool], dtype=float)

            it, conv = stat("itae"), stat("convergence_time")
            worst_fault = (
                np.nanmax(stat("max_abs_in_faults"))
                if ok and np.isfinite(stat("max_abs_in_faults")).any()
                else math.nan
            )
            rec = stat("recovery_time")
            worst_rec = "not recovered" if np.isnan(rec).any() else f"{rec.max():.3f}" if rec.size else "-"
            lines.append(
                f"| {scen} | {setting} | {pol} | {ch} | {n} | {n - len(ok)} | {it.mean():.4f} +- {it.std():.4f} | {it.max():.4f} "
                f"| {np.nanmean(conv):.3f} +- {np.nanstd(conv):.3f} | {worst_fault:.4f} | {worst_rec} | {stat('control_energy').mean():.1f} |"
            )
    if not lines:
        return ""
    return "\n".join(lines) + "\n\nFailed episodes are left out of the statistics and counted in 'failed'.\n"


@dataclass
class Paired:
    """An agent against its base on the same episodes of one scenario, setting and channel."""

    episodes: int
    failed: int
    base_failed: int
    itae: np.ndarray  # (K,) agent, on the K episodes neither failed
    base_itae: np.ndarray
    energy: np.ndarray
    base_energy: np.ndarray

    def itae_change(self) -> float:
        """Mean ITAE of the agent over the base's, minus 1, in per cent."""
        return 100 * (self.itae.mean() / self.base_itae.mean() - 1) if self.itae.size else math.nan

    def energy_change(self) -> float:
        return 100 * (self.energy.mean() / self.base_energy.mean() - 1) if self.energy.size else math.nan


def paired_channel(
    rows: list[dict[str, Any]], agent: str, base: str, scenario: str, setting: str, channel: str
) -> Paired | None:
    """``agent`` against ``base`` on the episodes both ran (None if there are none); episodes
    where either failed are counted and left out of the arrays."""
    theirs = {r["episode"]: r for r in rows
              if (r["policy"], r["scenario"], r["setting"], r["channel"]) == (base, scenario, setting, channel)}  # fmt: skip
    pairs = [(r, theirs[r["episode"]]) for r in rows
             if (r["policy"], r["scenario"], r["setting"], r["channel"]) == (agent, scenario, setting, channel)
             and r["episode"] in theirs]  # fmt: skip
    if not pairs:
        return None
    ok = [(a, b) for a, b in pairs if not a["failed"] and not b["failed"]]

    def col(key: str, side: int) -> np.ndarray:
        return np.array([pair[side][key] for pair in ok], dtype=float)

    return Paired(len(pairs), sum(a["failed"] for a, _ in pairs), sum(b["failed"] for _, b in pairs),
                  col("itae", 0), col("itae", 1), col("control_energy", 0), col("control_energy", 1))  # fmt: skip


def residual_vs_base(rows: list[dict[str, Any]], bases: dict[str, str]) -> str:
    """Every residual agent against its base controller on the same episodes (paired): mean ITAE
    and control energy of both, the change, and on how many episodes the agent's ITAE is lower.
    Episodes where either failed are left out of the means and counted."""
    lines = ["| scenario | setting | agent | base | channel | episodes | failed agent / base | ITAE agent | ITAE base "
             "| ITAE change | agent better | energy change |",
             "|---|---|---|---|---|--:|--:|--:|--:|--:|--:|--:|"]  # fmt: skip
    for agent, base in bases.items():
        for scen, setting in sorted({(r["scenario"], r["setting"]) for r in rows if r["policy"] == agent}):
            for ch in CHANNELS:
                pc = paired_channel(rows, agent, base, scen, setting, ch)
                if pc is None:
                    continue
                if pc.itae.size:
                    cells = (f"{pc.itae.mean():.4f} | {pc.base_itae.mean():.4f} | {pc.itae_change():+.1f} % "
                             f"| {int((pc.itae < pc.base_itae).sum())}/{pc.itae.size} | {pc.energy_change():+.1f} %")  # fmt: skip
                else:
                    cells = "- | - | - | - | -"
                lines.append(f"| {scen} | {setting} | {agent} | {base} | {ch} | {pc.episodes} "
                             f"| {pc.failed} / {pc.base_failed} | {cells} |")  # fmt: skip
    if len(lines) == 2:
        return ""
    return "\n".join(lines) + (
        "\n\nITAE change: mean ITAE of the agent over the base's, minus 1, on the episodes neither failed; "
        "'agent better': episodes with lower ITAE; energy: integral of u^2 of that channel.\n"
    )


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


#: Runs with at least this many jobs use one worker process per core by default.
PARALLEL_FROM = 8


def _init_worker() -> None:
    try:
        import torch

        torch.set_num_threads(1)  # one process per core already
    except ImportError:
        pass


def run_all(jobs: list[tuple[str, str, str]], cfg: EvalConfig) -> list[Run | None]:
    """``run_one`` for every job, in job order, on ``cfg.jobs`` worker processes (a progress bar
    counts finished jobs). Workers are spawned, not forked: the parent may hold torch threads."""
    n = cfg.jobs or ((os.cpu_count() or 1) if len(jobs) >= PARALLEL_FROM else 1)
    if n <= 1:
        return [run_one(p, s, st, cfg) for p, s, st in tqdm(jobs, desc="evaluating", unit="run")]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # The slow jobs (short control periods, the continuous-time yardstick) go first.
    order = sorted(range(len(jobs)), key=lambda i: make_setting(jobs[i][2]).control_dt)
    results: list[Run | None] = [None] * len(jobs)
    with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn"), initializer=_init_worker) as pool:
        futures = {pool.submit(run_one, *jobs[i], cfg): i for i in order}
        for fut in tqdm(as_completed(futures), total=len(jobs), desc=f"evaluating ({n} processes)", unit="run"):
            results[futures[fut]] = fut.result()
    return results


def new_run_folder(out: Path, tag: str) -> tuple[Path, Path]:
    """(temporary folder to fill, final name); the final name never exists yet."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    name = stamp + (f"-{tag}" if tag else "")
    final = out / name
    k = 1
    while final.exists():
        final = out / f"{name}-{k}"
        k += 1
    tmp = out / f".incomplete-{final.name}-{os.getpid()}"
    tmp.mkdir(parents=True)
    return tmp, final


def main(argv: list[str] | None = None) -> Path:
    cfg = parse_args(argv)
    if cfg.figures:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            sys.exit("figures need matplotlib: pip install -e '.[plot]' (or pass --no-figures)")
    tmp, final = new_run_folder(cfg.out, cfg.tag)
    try:
        jobs = [(p, s, st) for s in cfg.scenarios for st in cfg.settings for p in cfg.policies]
        runs: list[Run] = []
        skipped: list[str] = []
        for (p, s, st), run in zip(jobs, run_all(jobs, cfg)):
            if run is None:
                skipped.append(f"{policy_label(p)} on {s} ({st}): {skip_reason(p, s, st)}")
            else:
                runs.append(run)
        bases = {policy_label(p): load_policy_checkpoint(p).spec.base for p in cfg.policies if p not in CONTROLLERS}
        rows = [r for run in runs for r in metric_rows(run)]
        (tmp / "config.json").write_text(json.dumps({**asdict(cfg), "out": str(cfg.out)}, indent=1))
        write_csv(tmp / "results.csv", rows)
        (tmp / "results.json").write_text(json.dumps(rows, indent=1))
        table = table_i(rows)
        (tmp / "table.md").write_text(table)
        mc = monte_carlo(rows)
        if mc:
            (tmp / "montecarlo.md").write_text(mc)
        pairs = residual_vs_base(rows, bases)
        if pairs:
            (tmp / "residual_vs_base.md").write_text(pairs)
        if cfg.figures:
            from eval.figures import write_figures

            write_figures(runs, tmp)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(table)
    if mc:
        print(mc)
    if pairs:
        print(pairs)
    for note in skipped:
        print(f"skipped: {note}")
    failures = [r for r in rows if r["failed"] and r["channel"] == "z"]
    for r in failures:
        print(f"FAILED: {r['policy']} on {r['scenario']} ({r['setting']}) episode {r['episode']}: {r['reason']}")
    print(f"wrote {final} ({sum(run.wall for run in runs):.1f} s of simulation)")
    return final


if __name__ == "__main__":
    main()
