"""Imports flow one way: the library never loads torch, stable-baselines3 or matplotlib, and
importing it registers the env ids (single and vector entry points)."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "stable_baselines3", "matplotlib", "tensorboard")


def run_python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    return out.stdout


def test_import_does_not_load_heavy_dependencies():
    code = (
        "import json, sys\n"
        "import quad_ftc_gym\n"
        "import quad_ftc_gym.envs, quad_ftc_gym.dynamics, quad_ftc_gym.scenarios\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n"
    )
    assert json.loads(run_python(code)) == []


def test_making_and_stepping_an_env_does_not_load_heavy_dependencies():
    code = (
        "import json, sys\n"
        "import gymnasium as gym, quad_ftc_gym\n"
        "env = gym.make('QuadAttitudeFault-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0); env.step(env.action_space.sample()); env.render()\n"
        "venv = gym.make_vec('QuadAttitudeFault-v0', num_envs=2)\n"
        "venv.reset(seed=0); venv.step(venv.action_space.sample())\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))\n"
    )
    assert json.loads(run_python(code)) == []


def test_import_registers_the_env():
    code = (
        "import gymnasium as gym, quad_ftc_gym\n"
        "spec = gym.spec('QuadAttitudeFault-v0')\n"
        "print(spec.entry_point); print(spec.vector_entry_point); print(spec.max_episode_steps)\n"
    )
    assert run_python(code).split() == [
        "quad_ftc_gym.envs:QuadAttitudeFaultEnv",
        "quad_ftc_gym.envs:QuadAttitudeFaultVectorEnv",
        "None",
    ]


def test_the_namespaced_id_imports_the_package_on_demand():
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'quad_ftc_gym' not in sys.modules\n"
        "env = gym.make('quad_ftc_gym:QuadAttitudeFault-v0')\n"
        "print(type(env.unwrapped).__name__)\n"
    )
    assert run_python(code).strip() == "QuadAttitudeFaultEnv"


def test_evaluation_modules_import_one_way():
    """The command (eval.evaluate) imports the runs, tables and figures; none of them, nor the
    studies, imports the command or the training package back."""
    code = (
        "import json, sys\n"
        "import eval.runs, eval.tables, eval.paper, eval.figures, eval.residual_report\n"
        "import eval.studies.residual_authority, eval.studies.actuator_authority, eval.studies.integration_study\n"
        "print(json.dumps(sorted(m for m in ('eval.evaluate', 'train', 'train.train') if m in sys.modules)))\n"
    )
    assert json.loads(run_python(code)) == []
