"""The actuator-authority study runs, and its table is the one docs/actuators.md shows."""

from pathlib import Path

from eval.studies.actuator_authority import main


def test_the_studys_table_is_the_docs_table(capsys):
    main([])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert len(rows) >= 4  # header, rule and at least two cases
    doc = (Path(__file__).parents[1] / "docs" / "actuators.md").read_text()
    missing = [row for row in rows if row not in doc]
    assert not missing, f"docs/actuators.md is out of date; rerun python -m eval.studies.actuator_authority: {missing}"
