"""The compiled-kernel cache is part of correctness (docs/design.md, "The numba cache").

Every test here runs ordinary entry points as separate Python processes on a fresh cache folder
(``XDG_CACHE_HOME`` pointing at a temporary directory), because what goes wrong with numba's
on-disk cache goes wrong *between* processes: one process writes a kernel, a later one loads it.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
import pkgutil
import random
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any
from unittest import mock

import pytest
from numba.core.dispatcher import Dispatcher

from quad_ftc_gym import _cache

pytestmark = pytest.mark.slow  # every test here but two starts fresh interpreters

# Each snippet is one entry point a user runs; it prints a digest of the numbers it produced.
PRELUDE = (
    "import hashlib, json, sys\n"
    "import numpy as np\n"
    "def digest(*arrays):\n"
    "    h = hashlib.sha256()\n"
    "    for a in arrays:\n"
    "        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())\n"
    "    print(json.dumps(h.hexdigest()))\n"
)


def env_snippet(num_envs: int | None) -> str:
    """The single env (``None``) or the native vector env, 30 steps of a fixed action sequence."""
    make = (
        "env = gym.make('QuadAttitudeFault-v0')\n"
        if num_envs is None
        else f"env = gym.make_vec('QuadAttitudeFault-v0', num_envs={num_envs}, vectorization_mode='vector_entry_point')\n"
    )
    shape = "(4,)" if num_envs is None else f"({num_envs}, 4)"
    return (
        "import gymnasium as gym, quad_ftc_gym\n" + make + "obs, _ = env.reset(seed=0)\n"
        "out = [obs]\n"
        "for k in range(30):\n"
        f"    obs, r, *_ = env.step(np.full({shape}, 0.1 * np.sin(k), np.float32))\n"
        "    out += [obs, np.asarray(r)]\n"
        "digest(*out)\n"
    )


def residual_snippet(num_envs: int | None) -> str:
    """The residual task on NSMPDC: the single wrapper (``None``) or the batched version."""
    if num_envs is None:
        make, shape = "env = gym.make('QuadAttitudeFaultResidual-v0', base='nsmpdc')\n", "(4,)"
    else:
        make = (
            f"from quad_ftc_gym.residual import ResidualVectorEnv\nenv = ResidualVectorEnv({num_envs}, base='nsmpdc')\n"
        )
        shape = f"({num_envs}, 4)"
    return (
        "import gymnasium as gym, quad_ftc_gym\n" + make + "obs, _ = env.reset(seed=0)\n"
        "out = [obs]\n"
        "for k in range(5):\n"
        f"    obs, r, *_ = env.step(np.full({shape}, 0.5, np.float32))\n"
        "    out += [obs, np.asarray(r)]\n"
        "digest(*out)\n"
    )


def simulate_snippet(controller: str, episodes: int) -> str:
    seeds = f"seeds=list(range({episodes}))" if episodes > 1 else "seeds=0"
    return (
        "from quad_ftc_gym import rollout\n"
        "from quad_ftc_gym.scenarios import make_scenario\n"
        f"from quad_ftc_gym.controllers import {controller}\n"
        "s = make_scenario('paper-tracking', 'digital').replace(horizon=0.5)\n"
        f"tr = rollout.simulate({controller}(s.nominal, s.control_dt), s, {seeds})\n"
        "digest(tr.obs, tr.info)\n"
    )


EVAL = (
    "import tempfile\n"
    "from pathlib import Path\n"
    "from eval.evaluate import main\n"
    "run = main(['--policies', 'npftc', 'nsmpdc', 'pid', '--scenarios', 'paper-tracking', '--settings', 'digital',\n"
    "            '--no-figures', '--jobs', '1', '--out', tempfile.mkdtemp()])\n"
    "print(json.dumps(hashlib.sha256((Path(run) / 'results.csv').read_bytes()).hexdigest()))\n"
)

TRAIN = (
    "import csv, tempfile\n"
    "from pathlib import Path\n"
    "from train.train import main\n"
    "out = Path(tempfile.mkdtemp())\n"
    "(out / 'tiny.yml').write_text(\"QuadAttitudeFaultResidual-v0:\\n  n_envs: 2\\n  policy: 'MlpPolicy'\\n\"\n"
    "    \"  n_steps: 64\\n  batch_size: 64\\n  n_epochs: 1\\n  policy_kwargs: 'dict(net_arch=[16, 16])'\\n\")\n"
    "run = main(['--algo', 'ppo', '--base', 'nsmpdc', '--timesteps', '128', '--n-envs', '2', '--eval-freq', '128',\n"
    "            '--eval-episodes', '1', '--checkpoint-freq', '128', '--no-progress', '--threads', '1',\n"
    "            '--out', str(out), '--name', 'r', '--hyperparams', str(out / 'tiny.yml')])\n"
    "rows = list(csv.DictReader((Path(run) / 'evaluations.csv').open()))\n"
    "digest([[float(r[k]) for k in r if k.startswith(('score', 'itae', 'energy'))] for r in rows])\n"
)

#: Every entry point that compiles kernels, as a user runs it.
ENTRY_POINTS = {
    "env": env_snippet(None),
    "vector-1": env_snippet(1),
    "vector-64": env_snippet(64),
    **{f"simulate-{c.lower()}-{n}": simulate_snippet(c, n) for c in ("NPFTC", "NSMPDC", "PID") for n in (1, 64)},
    "residual-env": residual_snippet(None),
    "residual-vector-64": residual_snippet(64),
    "eval": EVAL,
    "train": TRAIN,
}

VECTOR_ENV_64 = (
    "import gymnasium as gym, quad_ftc_gym\n"
    "v = gym.make_vec('QuadAttitudeFault-v0', num_envs=64, vectorization_mode='vector_entry_point')\n"
    "o, _ = v.reset(seed=0)\n"
    "o, r, *_ = v.step(np.zeros((64, 4), np.float32))\n"
    "digest(o, r)\n"
)


def run(
    snippet: str,
    cache_home: Path,
    *,
    check: bool = True,
    env: dict[str, str] | None = None,
    warnings: str | None = None,
) -> subprocess.CompletedProcess[str]:
    """Run ``snippet`` in a fresh interpreter whose user cache is ``cache_home`` (``warnings``:
    a ``-W`` filter for it)."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CACHE", "QUAD_FTC_GYM_CACHE"))}
    env = {**base, "XDG_CACHE_HOME": str(cache_home), **(env or {})}
    flags = ["-W", warnings] if warnings else []
    out = subprocess.run(
        [sys.executable, "-X", "faulthandler", *flags, "-c", PRELUDE + snippet],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    if check:
        assert out.returncode == 0, f"exit code {out.returncode}\n{out.stderr[-3000:]}"
    return out


def test_vector_env_then_a_batch_then_one_episode_does_not_crash(tmp_path: Path) -> None:
    """Issue 9: the third process used to die with SIGSEGV on a cache written by the first two
    (a cached caller of the parallel kernel, compiled against a cache-loaded copy of it, was
    saved without numba's instruction to start the threading layer on load)."""
    run(VECTOR_ENV_64, tmp_path)
    run(simulate_snippet("NPFTC", 64), tmp_path)
    third = run(simulate_snippet("NPFTC", 1), tmp_path, check=False)
    assert third.returncode == 0, f"exit code {third.returncode}\n{third.stderr[-3000:]}"
    assert third.stdout.strip() == in_this_process(simulate_snippet("NPFTC", 1))


def in_this_process(snippet: str) -> str:
    """What ``snippet`` prints when this test process runs it (its kernels compiled or loaded
    here, not from the cache under test)."""
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(PRELUDE + snippet, {"__name__": "__main__"})
    return out.getvalue().strip()


NUMBA_AS_SHIPPED = (
    "from numba.core import caching\n"
    "from quad_ftc_gym import _cache\n"
    "_cache._CacheImpl.reduce = caching.CompileResultCacheImpl.reduce\n"
    "_cache._CacheImpl.rebuild = caching.CompileResultCacheImpl.rebuild\n"
)


@pytest.mark.parametrize("fixed", [True, False], ids=["this-cache", "numba-as-shipped"])
def test_the_cache_left_by_a_run_is_sound(tmp_path: Path, fixed: bool) -> None:
    """Every entry passes its checksum and index check, and every entry whose code calls the
    threading layer starts it on load, including a caller compiled against a cache-loaded
    parallel kernel. With numba's own load and save (the second case) the audit finds the
    closed loop that crashed issue 9."""
    prelude = "" if fixed else NUMBA_AS_SHIPPED
    run(prelude + VECTOR_ENV_64, tmp_path)
    run(prelude + simulate_snippet("NSMPDC", 64), tmp_path)
    (folder,) = (tmp_path / "quad_ftc_gym" / "numba").iterdir()
    cached = {p.name.split("-")[0] for p in folder.glob("*.nbi")}
    assert {"dynamics._step_batch_parallel", "rollout._closed_loop_nsmpdc_parallel"} <= cached
    # The serial and the parallel loop share one compile of the env step (one signature, int64).
    (index,) = folder.glob("dynamics._step_one-*.nbi")
    assert len(_cache._CacheFile(str(folder), index.name[: -len(".nbi")], _cache.source_key())._load_index()) == 1
    problems = _cache.audit(folder)
    if fixed:
        assert problems == []
    else:
        assert len(problems) == 1
        assert problems[0].startswith("rollout._closed_loop_nsmpdc_parallel-")
        assert "does not start it on load" in problems[0]


def corrupt(folder: Path) -> list[str]:
    """Damage the cache in every way a disk, a killed process or a race can: a truncated data
    file, garbage in place of one, an index that is not a pickle, and a data file that holds
    another kernel's machine code than its index entry says."""
    done = []
    closed_loop = next(folder.glob("rollout._closed_loop_npftc-*.1.nbc"))
    closed_loop.write_bytes(closed_loop.read_bytes()[: closed_loop.stat().st_size // 2])
    done.append(closed_loop.name)
    body = next(folder.glob("dynamics._step_one-*.1.nbc"))
    body.write_bytes(os.urandom(body.stat().st_size))
    done.append(body.name)
    index = next(folder.glob("dynamics.observe-*.nbi"))
    index.write_bytes(b"not a pickle")
    done.append(index.name)
    serial = next(folder.glob("dynamics._step_batch-*.1.nbc"))
    serial.write_bytes(next(folder.glob("dynamics._rk4_rotors-*.1.nbc")).read_bytes())  # another kernel's code
    done.append(serial.name)
    return done


def test_a_damaged_cache_is_recompiled_not_loaded_even_under_a_warning_filter_of_error(tmp_path: Path) -> None:
    """The second run recompiles what was damaged with ``-W error::RuntimeWarning``: a user's
    warning filter must not turn the cache's report of a bad entry into a failed recompile."""
    snippet = simulate_snippet("NPFTC", 1)
    first = run(snippet, tmp_path).stdout
    (folder,) = (tmp_path / "quad_ftc_gym" / "numba").iterdir()
    damaged = corrupt(folder)
    assert len(damaged) == 4
    again = run(snippet, tmp_path, warnings="error::RuntimeWarning")
    assert again.stdout == first
    for name in damaged:  # each one reported, none loaded
        assert name in again.stderr
    assert _cache.audit(folder) == []  # rewritten on the way
    assert run(snippet, tmp_path).stdout == first


#: A lazily imported module's small kernel (the PID law alone) and a dynamics kernel: a few
#: seconds to compile, where an entry point that simulates compiles the whole step (about a minute).
PID_LAW = (
    "from quad_ftc_gym import dynamics\n"
    "from quad_ftc_gym.controllers import PID\n"
    "from quad_ftc_gym.scenarios import make_scenario\n"
    "s = make_scenario('paper-tracking', 'digital')\n"
    "obs = np.zeros(30)\n"
    "obs[20:24] = [0.1, -0.2, 0.3, 0.05]  # tracking errors\n"
    "digest(PID(s.nominal, s.control_dt).act(obs), dynamics.rotor_speeds(np.full(4, 1e5))[0])\n"
)


def test_caching_can_be_turned_off(tmp_path: Path) -> None:
    out = run(PID_LAW, tmp_path, env={"QUAD_FTC_GYM_CACHE": "0"})
    assert out.stdout.strip()
    assert not (tmp_path / "quad_ftc_gym").exists()
    assert run(PID_LAW, tmp_path).stdout == out.stdout  # and on, it caches the same numbers
    assert list((tmp_path / "quad_ftc_gym").glob("numba/*/pid.pid_law-*.nbi"))


def test_there_is_one_parallel_kernel() -> None:
    """numba names a parfor's gufunc after the parfor's memory address, so two parallel kernels
    compiled in different processes can share a symbol name, and a caller linking both would run
    one's body in place of the other's. Until kernels get names of their own (docs/design.md),
    the package keeps a single ``parallel=True`` kernel."""
    import quad_ftc_gym

    parallel = set()
    for info in pkgutil.walk_packages(quad_ftc_gym.__path__, "quad_ftc_gym."):
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher) and obj.targetoptions.get("parallel"):
                parallel.add(f"{obj.py_func.__module__}.{obj.py_func.__qualname__}")
    assert parallel == {"quad_ftc_gym.dynamics._step_batch_parallel"}


def test_two_processes_saving_one_kernel_at_once_keep_both_entries(tmp_path: Path) -> None:
    """Invariant 2: numba picks a data file number from the index it read; two saves of different
    signatures at once (here two threads, each with its own lock handle, as two processes have)
    used to pick the same number and lose an entry. The index update is held under the lock."""
    cache_file = _cache._CacheFile(str(tmp_path), "module.f-1.py311", "stamp")
    save_index = _cache._CacheFile._save_index
    barrier = threading.Barrier(2, timeout=10)

    def slow_save_index(self: Any, overloads: Any) -> None:
        time.sleep(0.2)  # widen the window between reading the index and writing it
        save_index(self, overloads)

    def save(key: str) -> None:
        barrier.wait()
        cache_file.save(key, ("payload", key))

    with mock.patch.object(_cache._CacheFile, "_save_index", slow_save_index):
        threads = [threading.Thread(target=save, args=(k,)) for k in ("sig-a", "sig-b")]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    index = cache_file._load_index()
    assert sorted(index) == ["sig-a", "sig-b"]
    assert len(set(index.values())) == 2
    for key, name in index.items():
        assert cache_file.read(name, key) == ("payload", key)


def shuffled(seed: int) -> list[str]:
    names = list(ENTRY_POINTS)
    random.Random(seed).shuffle(names)
    return names


def run_all(names: list[str], cache_home: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """Run the entry points in this order, two processes at a time on one cache folder."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        outs = pool.map(lambda name: run(ENTRY_POINTS[name], cache_home, env=env), names)
        return {name: out.stdout.strip().splitlines()[-1] for name, out in zip(names, outs)}


def run_in_one_process(names: list[str], cache_home: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """Run the entry points in this order, one after the other in a single interpreter (each in
    fresh globals): every kernel is compiled once, not once per process, and the numbers must not
    depend on what the process ran before."""
    snippet = (
        "import contextlib, io\n"
        f"snippets = {[(name, PRELUDE + ENTRY_POINTS[name]) for name in names]!r}\n"
        "lines = {}\n"
        "for name, code in snippets:\n"
        "    with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "        exec(code, {'__name__': '__main__'})\n"
        "    lines[name] = out.getvalue().strip().splitlines()[-1]\n"
        "print(json.dumps(lines))\n"
    )
    return json.loads(run(snippet, cache_home, env=env).stdout.strip().splitlines()[-1])


@pytest.mark.stress
def test_entry_points_in_any_order_and_two_at_a_time_give_the_numbers_of_an_uncached_run(tmp_path: Path) -> None:
    """The stress test of issue 9: every entry point that compiles, as separate processes, in
    shuffled orders, two at a time, each order on a fresh cache; none crashes, each prints the
    numbers it prints with the disk cache off (all of them run in one process, so a number that
    depends on what ran before fails too), and the cache each order leaves is sound."""
    t0 = time.perf_counter()
    reference = run_in_one_process(list(ENTRY_POINTS), tmp_path / "off", env={"QUAD_FTC_GYM_CACHE": "0"})
    print(f"uncached reference: {time.perf_counter() - t0:.0f} s")
    for seed in (0, 1):  # two shuffled orders, two at a time; the reference was a third, one at a time
        home = tmp_path / f"order{seed}"
        t0 = time.perf_counter()
        assert run_all(shuffled(seed), home) == reference, f"order {shuffled(seed)}"
        print(f"order {seed}: {time.perf_counter() - t0:.0f} s")
        (folder,) = (home / "quad_ftc_gym" / "numba").iterdir()
        assert _cache.audit(folder) == []


def test_a_module_edited_after_the_import_is_compiled_not_cached(tmp_path: Path) -> None:
    """The folder key is computed at import; the controllers (like ``rollout``) are imported
    later, on first use. A copy of one edited in between must not be cached under the old
    sources' key, where the unedited code would later load it."""
    package = tmp_path / "src" / "quad_ftc_gym"
    shutil.copytree(Path(_cache.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    snippet = (
        "import sys\n"
        f"sys.path.insert(0, {str(package.parent)!r})\n"
        "import quad_ftc_gym\n"
        "assert 'quad_ftc_gym.controllers.pid' not in sys.modules\n"
        f"law = {str(package / 'controllers' / 'pid.py')!r}\n"
        "open(law, 'a').write('\\n# edited\\n')\n" + PID_LAW
    )
    out = run(snippet, tmp_path)
    assert "pid.py changed after the package was imported" in out.stderr
    (folder,) = (tmp_path / "quad_ftc_gym" / "numba").iterdir()
    assert not list(folder.glob("pid.pid_law-*")), "the edited module's kernels were cached"
    assert list(folder.glob("dynamics.*"))  # the others were


def test_a_kernel_outside_the_package_is_cached_by_its_own_file(tmp_path: Path) -> None:
    """A user's compiled law declared with ``kernel()`` in their own file: cached across
    processes, and an edit of that file is never answered with the old machine code."""
    module = tmp_path / "user_law.py"
    snippet = (
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import user_law\n"
        "print(json.dumps([float(user_law.f(np.ones(3)).sum()), len(user_law.f.stats.cache_hits)]))\n"
    )
    source = "from quad_ftc_gym._cache import kernel\n\n@kernel()\ndef f(x):\n    return x * {k}\n"
    module.write_text(source.format(k=2.0))
    assert run(snippet, tmp_path).stdout.split() == ["[6.0,", "0]"]
    assert run(snippet, tmp_path).stdout.split() == ["[6.0,", "1]"]  # loaded from the cache
    module.write_text(source.format(k=3.0))
    assert run(snippet, tmp_path).stdout.split() == ["[9.0,", "0]"]
