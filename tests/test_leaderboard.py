"""docs/leaderboard.md is generated from result files, never typed (eval.leaderboard)."""

from __future__ import annotations

import json

import pytest

from eval.leaderboard import LEADERBOARD, RESULTS_DIR, load_results, main, render
from eval.scores import scores_record
from quad_ftc_gym.benchmark import TASKS
from quad_ftc_gym.channels import CHANNELS


def test_docs_leaderboard_is_what_its_result_files_give():
    assert RESULTS_DIR.is_dir() and list(RESULTS_DIR.glob("*.json")), "docs/leaderboard/ has no result files"
    assert LEADERBOARD.read_text() == render(load_results(RESULTS_DIR)), (
        "docs/leaderboard.md is stale or edited by hand: run python -m eval.leaderboard"
    )


def _rows(policy: str, task_id: str, factor: float, failed: bool = False) -> list[dict]:
    """Evaluation rows of one episode whose ITAE is the task's first reference's divided by ``factor``."""
    task = next(t for t in TASKS.values() if t.id == task_id)
    zero = task.references[task.reference_policies[0]]["itae"]
    return [
        {"policy": policy, "task": task_id, "episode": 0, "channel": c, "itae": zero[k] / factor, "failed": failed,
         "control_energy": 1.0, "input_tv_rate": 2.0, "saturated_fraction": 0.0}
        for k, c in enumerate(CHANNELS)
    ]  # fmt: skip


def _write(folder, name, rows, created):
    rec = scores_record(rows, f"python -m eval --made-by {name}", run=name, kinds={"a": "external", "b": "external"})
    rec["created"] = created
    (folder / f"{name}.json").write_text(json.dumps(rec))


def test_rows_are_ranked_the_newest_file_wins_and_old_versions_are_left_out(tmp_path):
    task = "paper-tracking-digital-v1"
    _write(tmp_path, "run1", _rows("a", task, 1.0) + _rows("b", task, 10.0), "2026-01-01T00:00:00Z")
    _write(tmp_path, "run2", _rows("a", task, 100.0), "2026-02-01T00:00:00Z")
    old = json.loads((tmp_path / "run1.json").read_text())
    old["rows"][0]["task"] = "paper-tracking-digital-v0"
    (tmp_path / "run0.json").write_text(json.dumps({**old, "created": "2025-01-01T00:00:00Z"}))
    text = render(load_results(tmp_path))
    section = text.split(f"## {task}")[1].split("\n## ")[0]
    ranked = [
        line.split("|")[2].strip()
        for line in section.splitlines()
        if line.startswith("| 1 ") or line.startswith("| 2 ")
    ]
    assert ranked == ["a", "b"]  # a from run2 (ITAE 100x below PID) above b (10x)
    assert (
        "`python -m eval --made-by run2`" in text
        and "superseded by a newer file: a on paper-tracking-digital-v1 in `run1.json`" in text
    )
    assert "1 row(s) of task versions that are no longer current" in text
    out = tmp_path / "board.md"
    main(["--results", str(tmp_path), "--out", str(out)])
    assert out.read_text() == text
    main(["--results", str(tmp_path), "--out", str(out), "--check"])
    out.write_text(text + "edited by hand\n")
    with pytest.raises(SystemExit, match="stale"):
        main(["--results", str(tmp_path), "--out", str(out), "--check"])


def test_a_file_that_is_not_a_scores_file_is_refused(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="is not a 'quad-ftc-gym scores' file"):
        load_results(tmp_path)
    (tmp_path / "x.json").write_text("{broken")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_results(tmp_path)


def _run(tmp_path, name, created="2026-02-01T00:00:00Z"):
    """An evaluation run folder ``name`` with a scores.json, and a leaderboard folder with one older file."""
    board = tmp_path / "leaderboard"
    board.mkdir(exist_ok=True)
    _write(board, "old", _rows("a", "paper-tracking-digital-v1", 1.0), "2026-01-01T00:00:00Z")
    run = tmp_path / "runs" / name
    run.mkdir(parents=True, exist_ok=True)
    _write(run, "scores", _rows("b", "paper-tracking-digital-v1", 10.0), created)
    return run, board


def test_add_checks_the_scores_file_before_copying_it_in(tmp_path, capsys):
    run, board = _run(tmp_path, "new")
    out = tmp_path / "board.md"
    good = (run / "scores.json").read_text()
    (run / "scores.json").write_text(good[: len(good) // 2])  # truncated
    with pytest.raises(SystemExit):
        main(["--add", str(run), "--results", str(board), "--out", str(out)])
    assert f"{run / 'scores.json'} is not valid JSON" in capsys.readouterr().err
    (run / "scores.json").write_text(json.dumps({"format": "something else"}))
    with pytest.raises(SystemExit):
        main(["--add", str(run), "--results", str(board), "--out", str(out)])
    assert "is not a 'quad-ftc-gym scores' file" in capsys.readouterr().err
    rec = json.loads(good)
    del rec["rows"][0]["score"]  # the right format, but a row the leaderboard cannot show
    (run / "scores.json").write_text(json.dumps(rec))
    with pytest.raises(SystemExit):
        main(["--add", str(run), "--results", str(board), "--out", str(out)])
    assert "row 0 is not a score row (policy and task names, score, " in capsys.readouterr().err
    assert [p.name for p in board.iterdir()] == ["old.json"] and not out.exists()  # nothing copied in
    (run / "scores.json").write_text(good)
    main(["--add", str(run), "--results", str(board), "--out", str(out)])
    assert sorted(p.name for p in board.iterdir()) == ["new.json", "old.json"]
    assert (board / "new.json").read_text() == good and "| b |" in out.read_text()
    main(["--results", str(board), "--out", str(out), "--check"])


def test_add_never_replaces_a_file_of_the_same_name(tmp_path, capsys):
    run, board = _run(tmp_path, "new")
    out = tmp_path / "board.md"
    main(["--add", str(run), "--results", str(board), "--out", str(out)])
    first = (board / "new.json").read_text()
    _write(run, "scores", _rows("b", "paper-tracking-digital-v1", 100.0), "2026-03-01T00:00:00Z")
    with pytest.raises(SystemExit):
        main(["--add", str(run), "--results", str(board), "--out", str(out)])
    assert f"{board / 'new.json'} exists already; to replace it, remove it first" in capsys.readouterr().err
    assert (board / "new.json").read_text() == first
    main(["--results", str(board), "--out", str(out), "--check"])


def test_add_refuses_the_same_scores_under_another_run_name(tmp_path, capsys):
    """Issue 27: a run folder copied under another name was added a second time, and its rows
    listed as superseded by themselves."""
    import shutil

    run, board = _run(tmp_path, "new")
    out = tmp_path / "board.md"
    main(["--add", str(run), "--results", str(board), "--out", str(out)])
    copy = run.with_name("new-copy")
    shutil.copytree(run, copy)
    with pytest.raises(SystemExit):
        main(["--add", str(copy), "--results", str(board), "--out", str(out)])
    err = capsys.readouterr().err
    assert f"{copy / 'scores.json'} holds the same scores as {board / 'new.json'} (a copy of its run folder?)" in err
    other = run.with_name("other")
    shutil.copytree(run, other)
    with pytest.raises(SystemExit):  # twice in one --add
        main(["--add", str(other), str(other.with_name("new-copy")), "--results", str(board), "--out", str(out)])
    assert "holds the same scores as" in capsys.readouterr().err
    assert sorted(p.name for p in board.iterdir()) == ["new.json", "old.json"]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--results", "{file}"], r"--results {file} is a file: pass the folder of scores files"),
        (["--results", "{tmp}/missing"], r"--results {tmp}/missing does not exist: pass the folder"),
        (["--out", "{tmp}"], r"--out {tmp} is a folder: pass the path of the markdown file"),
        (["--out", "{tmp}/no/board.md"], r"--out {tmp}/no/board.md is in {tmp}/no, which does not exist"),
        (["--add", "{tmp}", "--check"], r"--check only compares .* leave out --add"),
    ],
)
def test_bad_paths_are_refused_before_anything_is_written(args, match, tmp_path, capsys):
    """An empty --results (a file, a typo) rendered "No results yet" over the leaderboard; an --out
    that is a folder was a raw IsADirectoryError."""
    _, board = _run(tmp_path, "new")
    (tmp_path / "file.json").write_text("{}")
    fill = {"tmp": str(tmp_path), "file": str(tmp_path / "file.json")}
    default = {"--results": str(board), "--out": str(tmp_path / "board.md")}
    argv = [a.format(**fill) for a in args]
    argv += [x for k, v in default.items() if k not in argv for x in (k, v)]
    with pytest.raises(SystemExit):
        main(argv)
    assert __import__("re").search(match.format(**fill), capsys.readouterr().err)
    assert not (tmp_path / "board.md").exists() and sorted(p.name for p in board.iterdir()) == ["old.json"]
