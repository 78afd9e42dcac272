"""Product output describes the product: no string a user can see (a docstring shown by
``--help``, a printed or raised message) refers to this project's issue tracker, which users do not
have. Comments may: they are for the developers. Another project's tracker is named with its
number sign (``numba issue #8578``) and is fine."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("quad_ftc_gym", "eval", "train", "agents", "benchmarks")
TRACKER = re.compile(r"\bissues? \d+", re.IGNORECASE)


def tracker_references(source: str) -> list[tuple[int, str]]:
    """(line, text) of every string constant in ``source`` that names an issue by number."""
    return [
        (node.lineno, m.group(0))
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
        for m in TRACKER.finditer(node.value)
    ]


def test_the_check_finds_our_issues_in_a_docstring_and_a_message_not_in_a_comment_or_numbas():
    source = (
        '"""The demo; the evaluation is issue 4 (numba issue #8578)."""\n'
        "# issue 5: a comment\n"
        'raise ValueError(f"see Issue 12 for {1}")\n'
    )
    assert tracker_references(source) == [(1, "issue 4"), (3, "Issue 12")]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_user_visible_string_names_an_issue(package):
    found = [
        f"{path.relative_to(ROOT)}:{line}: {text!r}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for line, text in tracker_references(path.read_text())
    ]
    assert not found, "say what the product does, not which issue asked for it:\n" + "\n".join(found)
