"""The residual-authority study (docs/residual.md) runs on a tiny grid and gives a ratio table."""

from eval.studies.residual_authority import main


def test_the_study_runs_on_a_tiny_grid():
    table = main(["--bases", "nsmpdc", "--betas", "0.05", "--gains", "20", "--periods", "10", "--episodes", "1"])
    rows = [line for line in table.splitlines() if line.startswith("| nsmpdc |")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[:4] == ["nsmpdc", "0.05", "20", "10"]
    ratios = [float(c) for c in cells[4:12]]  # ITAE and energy, per channel, against the base alone
    assert all(0.0 < r < 10.0 for r in ratios)
    assert cells[12] == "0"  # no failed episode
