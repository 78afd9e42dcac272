"""The README's two set-up commands: CI runs the second one, as it stands, before anything else."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def test_ci_runs_the_readmes_test_command_first_one_step_a_line():
    """``.ci/run`` runs the README's second command's steps one a line (under ``set -e``, so
    that a failing step stops it), first, in the README's order; slower tests may follow."""
    install, test = readme_commands()
    assert install.endswith("-m eval") and "pytest" in test
    ci = [
        ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith(("#", "set ", "cd "))
    ]
    steps = [step.strip() for step in test.split("&&")]
    assert ci[: len(steps)] == steps
    assert not any("stress" in step or "long" in step for step in steps), "the slow tests stay out of the README's"
